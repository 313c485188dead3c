//! `dsn-quantize verify`: what a blob costs against the float model it came from, on sequences with
//! ground truth. The float side is the ONNX model run by tract, the blob side the dsn core; each
//! carries its own ConvLSTM state.
//!
//! Depth metrics follow docs/results.md (and reference/evaluate.py): the **paper** protocol scores
//! the last frame of non-overlapping 10-frame windows with the state reset at each window's start;
//! the **sequence** protocol runs a whole sequence with the state carried and scores every frame.
//! Pose metrics (sequence protocol): RPE at delta 1 and ATE after a rigid alignment of the chained
//! motions. Per frame of the sequence protocol, the blob is compared with float: the mean relative
//! difference of depth, the normwise relative error of disparity, and the largest pose difference.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Result};
use dsn_core::{Executor, Model};
use dsn_runtime::metrics::{ate, depth_metrics, rpe, Alignment, DepthMetrics, DepthMetricsMean};
use dsn_runtime::Pose;
use tract_onnx::prelude::*;

use crate::AlignedBlob;

/// A verify data set: one sequence folder (dsn-sim's TUM layout, with depth and ground truth), or a
/// folder of them.
pub fn sequence_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.join("rgb.txt").is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let entries = std::fs::read_dir(dir).map_err(|e| anyhow!("data folder {}: {e}", dir.display()))?;
    let mut out: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.join("rgb.txt").is_file()).collect();
    out.sort();
    if out.is_empty() {
        bail!("data folder {} holds no sequences (folders with rgb.txt)", dir.display());
    }
    Ok(out)
}

/// One step's outputs: disparity `[H*W]` in 1/mm and pose `[rx, ry, rz, tx, ty, tz]` (rad, mm).
type Step = (Vec<f32>, [f32; 6]);

/// The float model: the ONNX graph in tract, its state fed back frame to frame.
struct FloatModel {
    plan: TypedRunnableModel<TypedModel>,
    state_shapes: Vec<[usize; 4]>,
    state: Vec<Tensor>,
    h: usize,
    w: usize,
}

impl FloatModel {
    fn new(onnx: &Path, model: &Model<'_>) -> Result<FloatModel> {
        let plan = tract_onnx::onnx()
            .model_for_path(onnx)
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| anyhow!("{}: {e}", onnx.display()))?;
        let meta = model.meta();
        let mut state_shapes = vec![];
        for k in 0..meta.state_count as usize {
            let t = model.state_tensor(k).and_then(|i| model.tensor(i).ok()).ok_or_else(|| anyhow!("state tensor {k} missing"))?;
            let (h, w, c) = t.hwc();
            state_shapes.push([1, c, h, w]);
        }
        let mut f = FloatModel { plan, state_shapes, state: vec![], h: meta.input_height as usize, w: meta.input_width as usize };
        f.reset()?;
        Ok(f)
    }

    fn reset(&mut self) -> Result<()> {
        self.state = self.state_shapes.iter().map(|s| Tensor::zero::<f32>(s)).collect::<TractResult<_>>().map_err(|e| anyhow!("{e}"))?;
        Ok(())
    }

    fn step(&mut self, rgb: &[u8]) -> Result<Step> {
        let (h, w) = (self.h, self.w);
        let mut chw = vec![0f32; 3 * h * w];
        for (p, px) in rgb.chunks_exact(3).enumerate() {
            for c in 0..3 {
                chw[c * h * w + p] = px[c] as f32 / 255.0;
            }
        }
        let image = tract_ndarray::Array4::from_shape_vec((1, 3, h, w), chw).map_err(|e| anyhow!("{e}"))?.into_tensor();
        let mut inputs: TVec<TValue> = tvec![image.into()];
        inputs.extend(self.state.iter().map(|s| s.clone().into()));
        let outs = self.plan.run(inputs).map_err(|e| anyhow!("tract: {e}"))?;
        if outs.len() != 2 + self.state.len() {
            bail!("the ONNX model has {} outputs, expected disparity, pose and {} states", outs.len(), self.state.len());
        }
        let disp = outs[0].as_slice::<f32>().map_err(|e| anyhow!("{e}"))?.to_vec();
        let p = outs[1].as_slice::<f32>().map_err(|e| anyhow!("{e}"))?;
        let pose: [f32; 6] = p.get(..6).and_then(|s| s.try_into().ok()).ok_or_else(|| anyhow!("pose output has {} values", p.len()))?;
        self.state = outs[2..].iter().map(|t| t.clone().into_tensor()).collect();
        Ok((disp, pose))
    }
}

/// Runs the dsn executor on RGB8 frames.
fn blob_step(exec: &mut Executor<'_, '_>, w: usize, rgb: &[u8]) -> Result<Step> {
    for (y, row) in rgb.chunks_exact(3 * w).enumerate() {
        exec.write_input_row(y, row).map_err(|e| anyhow!("{e}"))?;
    }
    exec.run().map_err(|e| anyhow!("{e}"))?;
    let v = exec.disparity().map_err(|e| anyhow!("{e}"))?;
    let disp = (0..v.len()).map(|i| v.get(i).unwrap_or(0.0)).collect();
    Ok((disp, exec.pose().map_err(|e| anyhow!("{e}"))?))
}

/// Depth in mm from disparity in 1/mm (non-positive disparity gives an invalid 0).
fn depth_of(disp: &[f32]) -> Vec<f32> {
    disp.iter().map(|&d| if d > 0.0 { 1.0 / d } else { f32::INFINITY }).collect()
}

/// The blob against float on one frame.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct FrameDiff {
    /// Mean over pixels of `|depth_blob - depth_float| / depth_float`.
    pub depth_mean_rel: f64,
    /// `max |disp_blob - disp_float| / max |disp_float|`.
    pub disparity_normwise: f64,
    /// Largest rotation difference, radians.
    pub rotation_rad: f64,
    /// Largest translation difference, mm.
    pub translation_mm: f64,
}

fn diff(blob: &Step, float: &Step) -> FrameDiff {
    let (mut rel, mut dmax, mut fmax) = (0f64, 0f64, 0f64);
    for (&b, &f) in blob.0.iter().zip(&float.0) {
        rel += ((1.0 / b as f64) - (1.0 / f as f64)).abs() * f as f64;
        dmax = dmax.max((b - f).abs() as f64);
        fmax = fmax.max(f.abs() as f64);
    }
    let (p, q) = (&blob.1, &float.1);
    FrameDiff {
        depth_mean_rel: rel / blob.0.len().max(1) as f64,
        disparity_normwise: if fmax > 0.0 { dmax / fmax } else { 0.0 },
        rotation_rad: (0..3).map(|k| (p[k] - q[k]).abs() as f64).fold(0.0, f64::max),
        translation_mm: (3..6).map(|k| (p[k] - q[k]).abs() as f64).fold(0.0, f64::max),
    }
}

/// Depth and pose metrics of one engine over a data set.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct EngineMetrics {
    /// Mean over paper-protocol scored frames: abs-rel, sc-inv, RMSE (mm).
    pub paper_abs_rel: f64,
    /// Paper protocol sc-inv.
    pub paper_sc_inv: f64,
    /// Paper protocol RMSE, mm.
    pub paper_rmse_mm: f64,
    /// Sequence protocol abs-rel (every frame, state carried).
    pub sequence_abs_rel: f64,
    /// Sequence protocol sc-inv.
    pub sequence_sc_inv: f64,
    /// RPE (delta 1) translation RMSE, mm, mean over sequences.
    pub rpe_t_mm: f64,
    /// RPE rotation RMSE, degrees, mean over sequences.
    pub rpe_r_deg: f64,
    /// ATE RMSE after a rigid alignment, mm, mean over sequences.
    pub ate_mm: f64,
}

/// Per sequence: its name and the per-frame blob-against-float differences (sequence protocol).
#[derive(Clone, Debug, serde::Serialize)]
pub struct SequenceDiff {
    /// The sequence folder's name.
    pub name: String,
    /// One entry per frame.
    pub frames: Vec<FrameDiff>,
}

/// The verify result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Verify {
    /// The float model's metrics.
    pub float: EngineMetrics,
    /// The blob's metrics.
    pub blob: EngineMetrics,
    /// Relative change of each depth metric, `(blob - float) / float`, for abs-rel and sc-inv of
    /// the paper protocol.
    pub paper_abs_rel_change: f64,
    /// See `paper_abs_rel_change`.
    pub paper_sc_inv_change: f64,
    /// Per-frame differences.
    pub sequences: Vec<SequenceDiff>,
}

#[derive(Default)]
struct Acc {
    paper: DepthMetricsMean,
    seq: DepthMetricsMean,
    rpe_t: f64,
    rpe_r: f64,
    ate: f64,
    n: usize,
}

impl Acc {
    fn finish(&self) -> Result<EngineMetrics> {
        let p: DepthMetrics = self.paper.mean().ok_or_else(|| anyhow!("no paper-protocol frames (sequences shorter than the window?)"))?;
        let s: DepthMetrics = self.seq.mean().ok_or_else(|| anyhow!("no frames"))?;
        let n = self.n.max(1) as f64;
        Ok(EngineMetrics {
            paper_abs_rel: p.abs_rel,
            paper_sc_inv: p.sc_inv,
            paper_rmse_mm: p.rmse,
            sequence_abs_rel: s.abs_rel,
            sequence_sc_inv: s.sc_inv,
            rpe_t_mm: self.rpe_t / n,
            rpe_r_deg: self.rpe_r / n,
            ate_mm: self.ate / n,
        })
    }
}

fn score(acc: &mut DepthMetricsMean, disp: &[f32], gt: &[f32]) -> Result<()> {
    let m = depth_metrics(&depth_of(disp), gt, None).map_err(|e| anyhow!("depth metrics: {e:?}"))?;
    acc.add(&m);
    Ok(())
}

fn pose_scores(acc: &mut Acc, steps: &[Step], gt: &[Pose]) -> Result<()> {
    let mut traj = vec![Pose::IDENTITY];
    for s in &steps[1..] {
        let last = *traj.last().expect("non-empty");
        traj.push(last.compose(&Pose::from_network(s.1)));
    }
    let r = rpe(&traj, gt, 1).map_err(|e| anyhow!("RPE: {e:?}"))?;
    let a = ate(&traj, gt, Alignment::Rigid).map_err(|e| anyhow!("ATE: {e:?}"))?;
    acc.rpe_t += r.trans_rmse_mm;
    acc.rpe_r += r.rot_rmse_rad.to_degrees();
    acc.ate += a.rmse_mm;
    acc.n += 1;
    Ok(())
}

/// Runs `blob` and the float `onnx` over every sequence under `data`, `window` frames per paper
/// window. `progress` draws a bar on a terminal.
pub fn verify(blob: &Path, onnx: &Path, data: &Path, window: usize, progress: bool) -> Result<Verify> {
    if window == 0 {
        bail!("the window must be at least one frame");
    }
    let b = AlignedBlob::read(blob).map_err(|e| anyhow!("cannot read {}: {e}", blob.display()))?;
    let model = Model::parse(b.bytes()).map_err(|e| anyhow!("{}: {e}", blob.display()))?;
    let meta = *model.meta();
    let (h, w) = (meta.input_height as usize, meta.input_width as usize);
    let mut float = FloatModel::new(onnx, &model)?;
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, dsn_core::as_bytes_mut(&mut arena)).map_err(|e| anyhow!("{e}"))?;
    let dirs = sequence_dirs(data)?;
    let mut seqs = vec![];
    for d in &dirs {
        let s = dsn_sim::read_sequence(d).map_err(|e| anyhow!("{}: {e}", d.display()))?;
        if (s.size.width as usize, s.size.height as usize) != (w, h) {
            bail!("{}: frames are {} x {}, the model needs {w} x {h}", d.display(), s.size.width, s.size.height);
        }
        if s.frames.is_empty() {
            bail!("{}: no frames", d.display());
        }
        seqs.push(s);
    }
    let total: usize = seqs.iter().map(|s| 2 * s.frames.len()).sum();
    let mut bar = crate::progress::Progress::new("verifying", total, progress);
    let (mut fa, mut ba) = (Acc::default(), Acc::default());
    let mut diffs = vec![];
    for (dir, s) in dirs.iter().zip(&seqs) {
        let n = s.frames.len();
        // Paper protocol.
        for start in (0..n.saturating_sub(window - 1)).step_by(window) {
            float.reset()?;
            exec.reset_state();
            let (mut f, mut q) = (None, None);
            for fr in &s.frames[start..start + window] {
                f = Some(float.step(&fr.rgb)?);
                q = Some(blob_step(&mut exec, w, &fr.rgb)?);
                bar.inc();
            }
            let gt = &s.frames[start + window - 1].depth_mm;
            score(&mut fa.paper, &f.expect("window >= 1").0, gt)?;
            score(&mut ba.paper, &q.expect("window >= 1").0, gt)?;
        }
        // Sequence protocol.
        float.reset()?;
        exec.reset_state();
        let (mut fs, mut qs, mut frames) = (vec![], vec![], vec![]);
        for fr in &s.frames {
            let f = float.step(&fr.rgb)?;
            let q = blob_step(&mut exec, w, &fr.rgb)?;
            score(&mut fa.seq, &f.0, &fr.depth_mm)?;
            score(&mut ba.seq, &q.0, &fr.depth_mm)?;
            frames.push(diff(&q, &f));
            fs.push(f);
            qs.push(q);
            bar.inc();
        }
        let gt: Vec<Pose> = s
            .frames
            .iter()
            .map(|f| Pose::from_quaternion(f.pose.q.map(|v| v as f32), f.pose.t.map(|v| v as f32)))
            .collect();
        if n >= 2 {
            pose_scores(&mut fa, &fs, &gt)?;
            pose_scores(&mut ba, &qs, &gt)?;
        }
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        diffs.push(SequenceDiff { name, frames });
    }
    bar.finish();
    let (float, blob) = (fa.finish()?, ba.finish()?);
    let change = |b: f64, f: f64| if f != 0.0 { (b - f) / f } else { 0.0 };
    Ok(Verify {
        paper_abs_rel_change: change(blob.paper_abs_rel, float.paper_abs_rel),
        paper_sc_inv_change: change(blob.paper_sc_inv, float.paper_sc_inv),
        float,
        blob,
        sequences: diffs,
    })
}

impl Verify {
    /// The side-by-side table and a per-sequence summary of the per-frame differences (all frames
    /// when `per_frame`).
    pub fn table(&self, per_frame: bool) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let (f, b) = (&self.float, &self.blob);
        let _ = writeln!(s, "{:<26} {:>12} {:>12} {:>9}", "metric", "float", "blob", "change");
        let mut row = |name: &str, x: f64, y: f64| {
            let c = if x != 0.0 { format!("{:+.2}%", 100.0 * (y - x) / x) } else { "-".into() };
            let _ = writeln!(s, "{name:<26} {x:>12.5} {y:>12.5} {c:>9}");
        };
        row("paper abs-rel", f.paper_abs_rel, b.paper_abs_rel);
        row("paper sc-inv", f.paper_sc_inv, b.paper_sc_inv);
        row("paper RMSE mm", f.paper_rmse_mm, b.paper_rmse_mm);
        row("sequence abs-rel", f.sequence_abs_rel, b.sequence_abs_rel);
        row("sequence sc-inv", f.sequence_sc_inv, b.sequence_sc_inv);
        row("RPE translation mm", f.rpe_t_mm, b.rpe_t_mm);
        row("RPE rotation deg", f.rpe_r_deg, b.rpe_r_deg);
        row("ATE mm", f.ate_mm, b.ate_mm);
        let _ = writeln!(s, "\nblob against float, per frame (sequence protocol):");
        let _ = writeln!(s, "{:<12} {:>16} {:>16} {:>16} {:>14}", "sequence", "depth rel mean", "depth rel max", "disp normwise max", "pose max");
        for q in &self.sequences {
            let mean = q.frames.iter().map(|d| d.depth_mean_rel).sum::<f64>() / q.frames.len().max(1) as f64;
            let max = q.frames.iter().map(|d| d.depth_mean_rel).fold(0.0, f64::max);
            let dn = q.frames.iter().map(|d| d.disparity_normwise).fold(0.0, f64::max);
            let pm = q.frames.iter().map(|d| d.rotation_rad.max(d.translation_mm)).fold(0.0, f64::max);
            let _ = writeln!(s, "{:<12} {mean:>16.3e} {max:>16.3e} {dn:>16.3e} {pm:>14.3e}", q.name);
            if per_frame {
                for (i, d) in q.frames.iter().enumerate() {
                    let _ = writeln!(
                        s,
                        "  frame {i:>4}   depth rel {:.3e}   disp {:.3e}   rot {:.3e} rad   trans {:.3e} mm",
                        d.depth_mean_rel, d.disparity_normwise, d.rotation_rad, d.translation_mm
                    );
                }
            }
        }
        s
    }
}
