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

/// A verify data set: one sequence folder with depth and ground truth in a layout `dsn_dataset`
/// reads (dsn-sim, a board recording, TUM RGB-D, 7-Scenes), or a folder of them.
pub fn sequence_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    dsn_dataset::sequence_dirs(dir).map_err(|e| anyhow!("data folder {}: {e} (it holds no sequences)", dir.display()))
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

/// An engine that runs the model one frame at a time, carrying its own state.
trait Engine {
    fn reset(&mut self) -> Result<()>;
    fn step(&mut self, rgb: &[u8]) -> Result<Step>;
}

impl Engine for FloatModel {
    fn reset(&mut self) -> Result<()> {
        FloatModel::reset(self)
    }
    fn step(&mut self, rgb: &[u8]) -> Result<Step> {
        FloatModel::step(self, rgb)
    }
}

/// The dsn core running a blob.
struct BlobEngine<'m, 'a> {
    exec: Executor<'m, 'a>,
}

impl Engine for BlobEngine<'_, '_> {
    fn reset(&mut self) -> Result<()> {
        self.exec.reset_state();
        Ok(())
    }
    fn step(&mut self, rgb: &[u8]) -> Result<Step> {
        blob_step(&mut self.exec, rgb)
    }
}

/// Which engine stands for float.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FloatEngine {
    /// tract running the ONNX graph (independent of dsn).
    Tract,
    /// dsn's f32 reference path on the ONNX converted in memory (checked against tract by
    /// the float reference suite).
    Dsn,
}

/// Runs the dsn executor on one RGB8 frame.
fn blob_step(exec: &mut Executor<'_, '_>, rgb: &[u8]) -> Result<Step> {
    crate::step_rgb8(exec, rgb)?;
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
    /// Mean over pixels of `(depth_blob - depth_float) / depth_float`: the bias of the blob's depth.
    pub depth_bias_rel: f64,
    /// `max |disp_blob - disp_float| / max |disp_float|`.
    pub disparity_normwise: f64,
    /// Largest rotation difference, radians.
    pub rotation_rad: f64,
    /// Largest translation difference, mm.
    pub translation_mm: f64,
}

fn diff(blob: &Step, float: &Step) -> FrameDiff {
    let (mut rel, mut bias, mut dmax, mut fmax) = (0f64, 0f64, 0f64, 0f64);
    for (&b, &f) in blob.0.iter().zip(&float.0) {
        let r = ((1.0 / b as f64) - (1.0 / f as f64)) * f as f64;
        rel += r.abs();
        bias += r;
        dmax = dmax.max((b - f).abs() as f64);
        fmax = fmax.max(f.abs() as f64);
    }
    let (p, q) = (&blob.1, &float.1);
    FrameDiff {
        depth_mean_rel: rel / blob.0.len().max(1) as f64,
        depth_bias_rel: bias / blob.0.len().max(1) as f64,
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
    /// RPE (delta 1) translation RMSE, mm, mean over the segments between cuts (of at least three frames).
    pub rpe_t_mm: f64,
    /// RPE rotation RMSE, degrees, mean over segments.
    pub rpe_r_deg: f64,
    /// ATE RMSE after a rigid alignment, mm, mean over segments.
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

/// One blob's result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BlobResult {
    /// The blob's path.
    pub path: String,
    /// Its metrics.
    pub metrics: EngineMetrics,
    /// `(blob - float) / float` of the paper protocol's abs-rel.
    pub paper_abs_rel_change: f64,
    /// `(blob - float) / float` of the paper protocol's sc-inv.
    pub paper_sc_inv_change: f64,
    /// Per-frame differences against float (empty when only the paper protocol ran).
    pub sequences: Vec<SequenceDiff>,
}

/// The verify result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Verify {
    /// What stood for float.
    pub float_engine: String,
    /// The float model's metrics.
    pub float: EngineMetrics,
    /// Each blob's.
    pub blobs: Vec<BlobResult>,
    /// Sequences under the data folder that could not be read or scored, with why.
    pub skipped: Vec<SkippedSequence>,
}

/// A sequence `verify` did not score.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SkippedSequence {
    /// Its folder.
    pub path: String,
    /// Why (the reader's message, naming the file and line at fault).
    pub reason: String,
}

/// What [`verify`] runs.
#[derive(Clone, Copy, Debug)]
pub struct VerifyOptions {
    /// Frames per paper-protocol window (10 in the paper).
    pub window: usize,
    /// Also run the sequence protocol (every frame, state carried; pose metrics and per-frame
    /// differences). Without it only the paper protocol runs.
    pub sequence: bool,
    /// What stands for float.
    pub float: FloatEngine,
    /// Draw a progress bar on a terminal.
    pub progress: bool,
    /// Intrinsics for sequences whose folder lacks them (`dsn_dataset::Options::intrinsics`).
    pub intrinsics: Option<dsn_dataset::Intrinsics>,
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
    fn finish(&self, sequence: bool) -> Result<EngineMetrics> {
        let p: DepthMetrics = self.paper.mean().ok_or_else(|| anyhow!("no paper-protocol frames (sequences shorter than the window?)"))?;
        let s: DepthMetrics = if sequence { self.seq.mean().ok_or_else(|| anyhow!("no frames"))? } else { DepthMetrics::default() };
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

/// RPE and ATE of one sequence, per segment between cuts (no motion is scored across a cut, where
/// the state was reset): each segment of at least three frames counts once in the mean.
fn pose_scores(acc: &mut Acc, steps: &[Step], gt: &[Pose], cuts: &[bool]) -> Result<()> {
    let mut start = 0;
    while start < steps.len() {
        let end = (start + 1..steps.len()).find(|&i| cuts[i]).unwrap_or(steps.len());
        if end - start >= 3 {
            let mut traj = vec![Pose::IDENTITY];
            for s in &steps[start + 1..end] {
                let last = *traj.last().expect("non-empty");
                traj.push(last.compose(&Pose::from_network(s.1)));
            }
            let g = &gt[start..end];
            let r = rpe(&traj, g, 1).map_err(|e| anyhow!("RPE: {e:?}"))?;
            let a = ate(&traj, g, Alignment::Rigid).map_err(|e| anyhow!("ATE: {e:?}"))?;
            acc.rpe_t += r.trans_rmse_mm;
            acc.rpe_r += r.rot_rmse_rad.to_degrees();
            acc.ate += a.rmse_mm;
            acc.n += 1;
        }
        start = end;
    }
    Ok(())
}

/// Runs every blob of `blobs` and the float `onnx` over every sequence under `data`.
pub fn verify(blobs: &[PathBuf], onnx: &Path, data: &Path, opts: VerifyOptions) -> Result<Verify> {
    if opts.window == 0 {
        bail!("the window must be at least one frame");
    }
    if blobs.is_empty() {
        bail!("no blob to verify");
    }
    let mut files = vec![];
    for p in blobs {
        files.push(AlignedBlob::read(p).map_err(|e| anyhow!("cannot read {}: {e}", p.display()))?);
    }
    let float_blob = match opts.float {
        FloatEngine::Dsn => Some(AlignedBlob::from_bytes(&crate::convert(onnx, crate::TargetPrecision::F32, None)?)),
        FloatEngine::Tract => None,
    };
    let mut models = vec![];
    for (p, f) in blobs.iter().zip(&files).chain(float_blob.iter().map(|f| (&blobs[0], f))) {
        models.push(Model::parse(f.bytes()).map_err(|e| anyhow!("{}: {e}", p.display()))?);
    }
    let meta = *models[0].meta();
    let (h, w) = (meta.input_height as usize, meta.input_width as usize);
    for (p, m) in blobs.iter().zip(&models) {
        if (m.meta().input_height as usize, m.meta().input_width as usize) != (h, w) {
            bail!("{}: input size differs from {}", p.display(), blobs[0].display());
        }
    }
    let mut arenas: Vec<Vec<dsn_core::Block64>> = models.iter().map(|m| vec![dsn_core::Block64::default(); dsn_core::blocks_for(m.arena_len())]).collect();
    let mut engines: Vec<Box<dyn Engine + '_>> = vec![];
    let mut blob_engines: Vec<Box<dyn Engine + '_>> = vec![];
    for (m, a) in models.iter().zip(arenas.iter_mut()) {
        let exec = Executor::new(m, dsn_core::as_bytes_mut(a)).map_err(|e| anyhow!("{e}"))?;
        blob_engines.push(Box::new(BlobEngine { exec }));
    }
    if opts.float == FloatEngine::Dsn {
        engines.push(blob_engines.pop().expect("the float blob's engine"));
    } else {
        engines.push(Box::new(FloatModel::new(onnx, &models[0])?));
    }
    engines.extend(blob_engines);
    let all_dirs = sequence_dirs(data)?;
    let spec = crate::calib::InputSpec { height: h, width: w, intrinsics: Some([meta.intrinsics.fx, meta.intrinsics.fy, meta.intrinsics.cx, meta.intrinsics.cy]) };
    let (mut dirs, mut seqs, mut skipped) = (vec![], vec![], vec![]);
    for d in &all_dirs {
        // A sequence that cannot be read or scored is reported and the others are verified.
        let read = dsn_dataset::open(d, &dsn_dataset::Options { intrinsics: opts.intrinsics, ..Default::default() })
            .map_err(|e| anyhow!("{e}"))
            .and_then(|ds| crate::data::view_frames(&ds, spec, true))
            .and_then(|f| {
                if f.is_empty() {
                    bail!("{}: no frames", d.display())
                } else if f.iter().any(|x| x.depth_mm.is_none() || x.pose.is_none()) {
                    bail!("{}: verify needs true depth and a true pose for every frame, and some frame lacks one", d.display())
                } else {
                    Ok(f)
                }
            });
        match read {
            Ok(f) => {
                dirs.push(d.clone());
                seqs.push(f);
            }
            Err(e) => {
                eprintln!("dsn-quantize verify: skipping {}: {e}", d.display());
                skipped.push(SkippedSequence { path: d.display().to_string(), reason: e.to_string() });
            }
        }
    }
    if seqs.is_empty() {
        bail!("data folder {}: no sequence could be verified ({} skipped)", data.display(), skipped.len());
    }
    let per_seq = if opts.sequence { 2 } else { 1 };
    let total: usize = seqs.iter().map(|s| per_seq * s.len()).sum();
    let mut bar = crate::progress::Progress::new("verifying", total, opts.progress);
    let mut acc: Vec<Acc> = engines.iter().map(|_| Acc::default()).collect();
    let mut diffs: Vec<Vec<SequenceDiff>> = engines.iter().map(|_| vec![]).collect();
    let window = opts.window;
    for (dir, s) in dirs.iter().zip(&seqs) {
        let n = s.len();
        for start in (0..n.saturating_sub(window - 1)).step_by(window) {
            let mut last = vec![];
            for (k, fr) in s[start..start + window].iter().enumerate() {
                // The state starts from zero at the window and again at a cut inside it.
                if k == 0 || fr.cut {
                    for e in engines.iter_mut() {
                        e.reset()?;
                    }
                }
                last = engines.iter_mut().map(|e| e.step(&fr.rgb)).collect::<Result<Vec<_>>>()?;
                bar.inc();
            }
            let gt = s[start + window - 1].depth_mm.as_deref().expect("checked when read");
            for (a, step) in acc.iter_mut().zip(&last) {
                score(&mut a.paper, &step.0, gt)?;
            }
        }
        if !opts.sequence {
            continue;
        }
        let mut steps: Vec<Vec<Step>> = engines.iter().map(|_| vec![]).collect();
        let mut frames: Vec<Vec<FrameDiff>> = engines.iter().map(|_| vec![]).collect();
        for fr in s {
            if fr.cut {
                for e in engines.iter_mut() {
                    e.reset()?;
                }
            }
            let out = engines.iter_mut().map(|e| e.step(&fr.rgb)).collect::<Result<Vec<_>>>()?;
            for (k, o) in out.iter().enumerate() {
                score(&mut acc[k].seq, &o.0, fr.depth_mm.as_deref().expect("checked when read"))?;
                if k > 0 {
                    frames[k].push(diff(o, &out[0]));
                }
            }
            for (st, o) in steps.iter_mut().zip(out) {
                st.push(o);
            }
            bar.inc();
        }
        let gt: Vec<Pose> = s.iter().map(|f| f.pose.expect("checked when read")).collect();
        let cuts: Vec<bool> = s.iter().map(|f| f.cut).collect();
        for (a, st) in acc.iter_mut().zip(&steps) {
            pose_scores(a, st, &gt, &cuts)?;
        }
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        for (d, f) in diffs.iter_mut().zip(frames) {
            d.push(SequenceDiff { name: name.clone(), frames: f });
        }
    }
    bar.finish();
    let metrics = acc.iter().map(|a| a.finish(opts.sequence)).collect::<Result<Vec<_>>>()?;
    let change = |b: f64, f: f64| if f != 0.0 { (b - f) / f } else { 0.0 };
    let float = metrics[0].clone();
    let blobs = blobs
        .iter()
        .zip(metrics.into_iter().skip(1))
        .zip(diffs.into_iter().skip(1))
        .map(|((p, m), d)| BlobResult {
            path: p.display().to_string(),
            paper_abs_rel_change: change(m.paper_abs_rel, float.paper_abs_rel),
            paper_sc_inv_change: change(m.paper_sc_inv, float.paper_sc_inv),
            metrics: m,
            sequences: d,
        })
        .collect();
    let float_engine = match opts.float {
        FloatEngine::Tract => "tract (ONNX)",
        FloatEngine::Dsn => "dsn f32",
    };
    Ok(Verify { float_engine: float_engine.into(), float, blobs, skipped })
}

impl Verify {
    /// The side-by-side table and, per blob, a per-sequence summary of the per-frame differences
    /// (every frame when `per_frame`).
    pub fn table(&self, per_frame: bool) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "float: {}", self.float_engine);
        for (k, b) in self.blobs.iter().enumerate() {
            let _ = writeln!(s, "blob {}: {}", k + 1, b.path);
        }
        let _ = write!(s, "{:<22} {:>10}", "metric", "float");
        for k in 0..self.blobs.len() {
            let _ = write!(s, " {:>10} {:>8}", format!("blob {}", k + 1), "change");
        }
        let _ = writeln!(s);
        type Row = (&'static str, fn(&EngineMetrics) -> f64);
        let rows: [Row; 8] = [
            ("paper abs-rel", |m| m.paper_abs_rel),
            ("paper sc-inv", |m| m.paper_sc_inv),
            ("paper RMSE mm", |m| m.paper_rmse_mm),
            ("sequence abs-rel", |m| m.sequence_abs_rel),
            ("sequence sc-inv", |m| m.sequence_sc_inv),
            ("RPE translation mm", |m| m.rpe_t_mm),
            ("RPE rotation deg", |m| m.rpe_r_deg),
            ("ATE mm", |m| m.ate_mm),
        ];
        let with_sequence = self.blobs.iter().any(|b| !b.sequences.is_empty());
        for (name, get) in rows.iter().take(if with_sequence { 8 } else { 3 }) {
            let x = get(&self.float);
            let _ = write!(s, "{name:<22} {x:>10.5}");
            for b in &self.blobs {
                let y = get(&b.metrics);
                let c = if x != 0.0 { format!("{:+.2}%", 100.0 * (y - x) / x) } else { "-".into() };
                let _ = write!(s, " {y:>10.5} {c:>8}");
            }
            let _ = writeln!(s);
        }
        for (k, b) in self.blobs.iter().enumerate().filter(|(_, b)| !b.sequences.is_empty()) {
            let _ = writeln!(s, "\nblob {} against float, per frame (sequence protocol):", k + 1);
            let _ = writeln!(
                s,
                "{:<12} {:>15} {:>15} {:>15} {:>17} {:>12} {:>12}",
                "sequence", "depth rel mean", "depth rel max", "depth bias", "disp normwise max", "rot max rad", "trans max mm"
            );
            for q in &b.sequences {
                let n = q.frames.len().max(1) as f64;
                let mean = q.frames.iter().map(|d| d.depth_mean_rel).sum::<f64>() / n;
                let bias = q.frames.iter().map(|d| d.depth_bias_rel).sum::<f64>() / n;
                let max = |f: fn(&FrameDiff) -> f64| q.frames.iter().map(f).fold(0.0, f64::max);
                let _ = writeln!(
                    s,
                    "{:<12} {mean:>15.3e} {:>15.3e} {bias:>+15.3e} {:>17.3e} {:>12.3e} {:>12.3e}",
                    q.name,
                    max(|d| d.depth_mean_rel),
                    max(|d| d.disparity_normwise),
                    max(|d| d.rotation_rad),
                    max(|d| d.translation_mm)
                );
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
        }
        s
    }
}
