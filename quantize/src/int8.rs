//! int8 conversion (docs/numerics.md section 4): min/max calibration over whole sequences with the
//! ConvLSTM state carried frame to frame, concat groups sharing one range, per-channel symmetric
//! weights, folded biases, requantization multipliers, the cell-state exponent, and the proof that no
//! int32 reduction overflows. Nothing is written unless every layer passes.

use anyhow::{anyhow, bail, Result};
use dsn_core::kernels::int8::Multiplier;
use dsn_core::{Activation, DType, Executor, Model, Op};

use crate::ir::{Graph, TensorRole};
use crate::write::{Int8Parts, WriteError};
use crate::AlignedBlob;

/// A sequence of RGB8 frames `[H, W, 3]` at the model's input size, run with the state carried from
/// frame to frame and reset to zero before its first frame (the runtime's schedule).
pub type Sequence = Vec<Vec<u8>>;

/// Calibrated real ranges per IR tensor: `(min, max)` over every frame of every sequence.
#[derive(Clone, Debug)]
pub struct Ranges(pub Vec<(f32, f32)>);

/// A plan in which no two tensors share bytes, so every tensor is readable after a step.
fn flat_plan(g: &Graph, bytes: &dyn Fn(usize) -> usize) -> crate::plan::Plan {
    use dsn_core::blob::align_up;
    let mut offsets = vec![0; g.tensors.len()];
    let (mut p, mut s) = (0, 0);
    for &t in &g.states {
        offsets[t] = p;
        p = align_up(p + bytes(t));
    }
    for (t, off) in offsets.iter_mut().enumerate() {
        if g.tensors[t].role != TensorRole::State {
            *off = s;
            s = align_up(s + bytes(t));
        }
    }
    crate::plan::Plan { offsets, persistent_len: p, scratch_len: s }
}

/// The blob tensor index of each IR tensor (the writer puts states first, then the rest in order).
fn blob_index(g: &Graph) -> Vec<usize> {
    let mut order: Vec<usize> = g.states.clone();
    order.extend((0..g.tensors.len()).filter(|t| !g.states.contains(t)));
    let mut index = vec![0; g.tensors.len()];
    for (i, &t) in order.iter().enumerate() {
        index[t] = i;
    }
    index
}

/// Runs the f32 model over `sequences` and records every tensor's range.
pub fn calibrate(g: &Graph, sequences: &[Sequence]) -> Result<Ranges> {
    let [h, w, _] = g.tensors[g.input].shape;
    if sequences.is_empty() || sequences.iter().any(|s| s.is_empty()) {
        bail!("calibration data is empty: give at least one sequence of at least one frame");
    }
    for (i, s) in sequences.iter().enumerate() {
        if let Some(f) = s.iter().position(|f| f.len() != h * w * 3) {
            bail!("calibration sequence {i}, frame {f}: {} bytes, the model needs {h} x {w} x 3 = {}", s[f].len(), h * w * 3);
        }
    }
    let plan = flat_plan(g, &|t| g.tensors[t].shape.iter().product::<usize>() * 4);
    let bytes = crate::write::write_float(g, &plan, dsn_core::Precision::F32)?;
    let blob = AlignedBlob::from_bytes(&bytes);
    let model = Model::parse(blob.bytes()).map_err(|e| anyhow!("calibration blob: {e}"))?;
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, dsn_core::as_bytes_mut(&mut arena)).map_err(|e| anyhow!("{e}"))?;
    let index = blob_index(g);
    let mut ranges = vec![(f32::INFINITY, f32::NEG_INFINITY); g.tensors.len()];
    for seq in sequences {
        exec.reset_state();
        for frame in seq {
            for (y, row) in frame.chunks_exact(3 * w).enumerate() {
                exec.write_input_row(y, row).map_err(|e| anyhow!("{e}"))?;
            }
            exec.run().map_err(|e| anyhow!("{e}"))?;
            for (t, r) in ranges.iter_mut().enumerate() {
                let v = exec.tensor(index[t]).map_err(|e| anyhow!("{e}"))?;
                for i in 0..v.len() {
                    let x = v.get(i).unwrap_or(0.0);
                    r.0 = r.0.min(x);
                    r.1 = r.1.max(x);
                }
            }
        }
    }
    Ok(Ranges(ranges))
}

/// `(scale, zero_point)` of an int8 tensor with real range `[lo, hi]` (extended to contain 0).
pub fn int8_params(lo: f32, hi: f32) -> (f32, i32) {
    let (lo, hi) = (lo.min(0.0) as f64, hi.max(0.0) as f64);
    let scale = if hi - lo > 0.0 { ((hi - lo) / 255.0) as f32 } else { 1.0 / 255.0 };
    let zp = (-128.0 - lo / scale as f64).round().clamp(-128.0, 127.0) as i32;
    (scale, zp)
}

fn find(parent: &mut [usize], mut t: usize) -> usize {
    while parent[t] != t {
        parent[t] = parent[parent[t]];
        t = parent[t];
    }
    t
}

fn mult(m: f64, layer: &str, what: &str) -> Result<Multiplier> {
    Multiplier::from_real(m).ok_or_else(|| anyhow!("layer {layer}: {what} multiplier {m:e} is outside the contract's range [2^-32, 2^30)"))
}

/// Quantizes one output channel `co` of `[K*K*Cin, Cout]` weights over the input channels `rows`
/// (a range of Cin): per-channel symmetric scale and the int8 values written into `q`.
#[allow(clippy::too_many_arguments)]
fn quantize_channel(w: &[f32], taps: usize, cin: usize, cout: usize, co: usize, rows: std::ops::Range<usize>, q: &mut [i8], sign: f32) -> f64 {
    let idx = |t: usize, ci: usize| (t * cin + ci) * cout + co;
    let mut amax = 0f32;
    for t in 0..taps {
        for ci in rows.clone() {
            amax = amax.max((w[idx(t, ci)] * sign).abs());
        }
    }
    let s = if amax > 0.0 { amax as f64 / 127.0 } else { 1.0 };
    for t in 0..taps {
        for ci in rows.clone() {
            let v = (w[idx(t, ci)] * sign) as f64 / s;
            q[idx(t, ci)] = v.round().clamp(-127.0, 127.0) as i8;
        }
    }
    s
}

/// Sum and absolute sum of the int8 weights of channel `co` over `rows`.
fn sums(q: &[i8], taps: usize, cin: usize, cout: usize, co: usize, rows: std::ops::Range<usize>) -> (i64, i64) {
    let (mut s, mut a) = (0i64, 0i64);
    for t in 0..taps {
        for ci in rows.clone() {
            let v = q[(t * cin + ci) * cout + co] as i64;
            s += v;
            a += v.abs();
        }
    }
    (s, a)
}

fn i32_of(v: f64, layer: &str) -> Result<i32> {
    if v.abs() >= 2f64.powi(31) {
        bail!("layer {layer}: a bias does not fit int32 (|{v:e}| >= 2^31)");
    }
    Ok(v as i32)
}

fn overflow_check(layer: &str, bias: i64, abs_w: i64, times: i64) -> Result<()> {
    let bound = (bias.abs() + 128 * abs_w) * times;
    if bound >= 1i64 << 31 {
        bail!("layer {layer}: an int32 reduction could overflow (bound {bound} >= 2^31)");
    }
    Ok(())
}

/// The int8 parameters of every tensor and layer of `g` from calibrated `ranges`.
pub fn quantize(g: &Graph, ranges: &Ranges) -> Result<Int8Parts> {
    let n = g.tensors.len();
    // Concat groups share one range.
    let mut parent: Vec<usize> = (0..n).collect();
    for l in &g.layers {
        if l.op == Op::Concat {
            for &t in l.inputs.iter().chain(&l.outputs) {
                let (a, b) = (find(&mut parent, t), find(&mut parent, l.outputs[0]));
                parent[a] = b;
            }
        }
    }
    let mut group = vec![(f32::INFINITY, f32::NEG_INFINITY); n];
    for t in 0..n {
        let r = find(&mut parent, t);
        let (lo, hi) = ranges.0[t];
        group[r] = (group[r].0.min(lo), group[r].1.max(hi));
    }
    let (a, b) = g.disp_ab;
    let mut tq: Vec<(DType, f32, i32)> = vec![(DType::I8, 1.0, 0); n];
    for t in 0..n {
        let (lo, hi) = group[find(&mut parent, t)];
        if !lo.is_finite() || !hi.is_finite() {
            bail!("tensor {}: no finite calibrated range", g.tensors[t].name);
        }
        let (s, zp) = int8_params(lo, hi);
        tq[t] = (DType::I8, s, zp);
    }
    let mut pose_scale = 1.0f32;
    {
        let (lo, hi) = ranges.0[g.pose];
        let amax = lo.abs().max(hi.abs());
        if amax > 0.0 {
            pose_scale = amax / 32767.0;
        }
    }
    let disp_scale = a / 32768.0;
    tq[g.disparity] = (DType::I16, disp_scale, -(b / disp_scale).round() as i32);
    tq[g.pose] = (DType::I16, pose_scale, 0);
    let mut layers = vec![];
    for l in &g.layers {
        let name = &l.name;
        let Some(w) = &l.weights else {
            if l.op == Op::Activation {
                bail!("layer {name}: a standalone {} activation is outside the int8 contract (fuse it into the layer before)", l.act.name());
            }
            layers.push(None);
            continue;
        };
        if matches!(l.act, Activation::Sigmoid | Activation::Tanh) {
            bail!("layer {name}: activation {} cannot be fused at int8", l.act.name());
        }
        let (taps, cin, cout) = (w.kernel * w.kernel, w.cin, w.cout);
        let (_, s_x, zp_x) = tq[l.inputs[0]];
        let mut q = vec![0i8; w.weight.len()];
        let (table, dims) = match l.op {
            Op::Conv | Op::ConvTranspose => {
                let (_, s_y, _) = tq[l.outputs[0]];
                let slope = if let Activation::LeakyRelu(sl) = l.act { sl as f64 } else { 1.0 };
                let mut table = Vec::with_capacity(cout * 5);
                for co in 0..cout {
                    let s_w = quantize_channel(&w.weight, taps, cin, cout, co, 0..cin, &mut q, 1.0);
                    let (sw, aw) = sums(&q, taps, cin, cout, co, 0..cin);
                    let big_b = (w.bias[co] as f64 / (s_x as f64 * s_w)).round();
                    let bias = i32_of(big_b - zp_x as f64 * sw as f64, name)?;
                    overflow_check(name, bias as i64, aw, 1)?;
                    let m = s_x as f64 * s_w / s_y as f64;
                    let pos = mult(m, name, "output")?;
                    let neg = if slope >= 0.0 { mult(m * slope, name, "LeakyReLU")? } else { bail!("layer {name}: negative LeakyReLU slope") };
                    table.extend([bias, pos.m, pos.shift, neg.m, neg.shift]);
                }
                (table, [cout, 5, 1, 1])
            }
            Op::DisparityHead => {
                let s_w = quantize_channel(&w.weight, taps, cin, cout, 0, 0..cin, &mut q, 1.0);
                let (sw, aw) = sums(&q, taps, cin, cout, 0, 0..cin);
                let bias = i32_of((w.bias[0] as f64 / (s_x as f64 * s_w)).round() - zp_x as f64 * sw as f64, name)?;
                overflow_check(name, bias as i64, aw, 1)?;
                let m = mult(s_x as f64 * s_w * 4096.0, name, "disparity")?;
                (vec![bias, m.m, m.shift], [1, 3, 1, 1])
            }
            Op::PoseHead => {
                let pixels = g.tensors[l.inputs[0]].shape[0] * g.tensors[l.inputs[0]].shape[1];
                let mut table = vec![];
                for k in 0..6 {
                    let ps = g.pose_scale[k];
                    let sign = if ps < 0.0 { -1.0 } else { 1.0 };
                    let s_w = quantize_channel(&w.weight, 1, cin, 6, k, 0..cin, &mut q, sign);
                    let (sw, aw) = sums(&q, 1, cin, 6, k, 0..cin);
                    let bias = i32_of(((w.bias[k] * sign) as f64 / (s_x as f64 * s_w)).round() - zp_x as f64 * sw as f64, name)?;
                    overflow_check(name, bias as i64, aw, pixels as i64)?;
                    let m = mult(s_x as f64 * s_w * ps.abs() as f64 / (pixels as f64 * pose_scale as f64), name, "pose")?;
                    table.extend([bias, m.m, m.shift]);
                }
                (table, [6, 3, 1, 1])
            }
            Op::ConvLstm => {
                let (hs, cs, gates) = (l.inputs[1], l.inputs[2], l.inputs[3]);
                let (_, s_h, zp_h) = tq[hs];
                let c = g.tensors[hs].shape[2];
                let cx = cin - c;
                let mut table = Vec::with_capacity((cout + 1) * 6);
                for co in 0..cout {
                    let s_wx = quantize_channel(&w.weight, taps, cin, cout, co, 0..cx, &mut q, 1.0);
                    let s_wh = quantize_channel(&w.weight, taps, cin, cout, co, cx..cin, &mut q, 1.0);
                    let (sx, ax) = sums(&q, taps, cin, cout, co, 0..cx);
                    let (sh, ah) = sums(&q, taps, cin, cout, co, cx..cin);
                    let bias_x = i32_of((w.bias[co] as f64 / (s_x as f64 * s_wx)).round() - zp_x as f64 * sx as f64, name)?;
                    let bias_h = i32_of(-(zp_h as f64) * sh as f64, name)?;
                    overflow_check(name, bias_x as i64, ax, 1)?;
                    overflow_check(name, bias_h as i64, ah, 1)?;
                    let mx = mult(s_x as f64 * s_wx * 4096.0, name, "gate (x part)")?;
                    let mh = mult(s_h as f64 * s_wh * 4096.0, name, "gate (h part)")?;
                    table.extend([bias_x, mx.m, mx.shift, bias_h, mh.m, mh.shift]);
                }
                // Cell-state exponent: the largest k in [9, 14] with 1.5x headroom over max |c|.
                let (lo, hi) = ranges.0[cs];
                let cmax = lo.abs().max(hi.abs()) as f64;
                let k = (9..=14).rev().find(|&k| cmax * 2f64.powi(k) * 1.5 < 32767.0).unwrap_or(9);
                let mo = mult(2f64.powi(-30) / s_h as f64, name, "h output")?;
                table.extend([mo.m, mo.shift, k, 0, 0, 0]);
                tq[cs] = (DType::I16, f32::from_bits(((127 - k) as u32) << 23), 0);
                tq[gates] = (DType::I16, 1.0 / 4096.0, 0);
                (table, [cout + 1, 6, 1, 1])
            }
            Op::Concat | Op::Activation => bail!("layer {name}: weights on an op that has none"),
        };
        layers.push(Some((q, table, dims)));
    }
    Ok(Int8Parts { tensors: tq, layers })
}

/// The int8 blob of `g`, calibrated over `sequences`.
pub fn write_int8_blob(g: &Graph, sequences: &[Sequence]) -> Result<Vec<u8>> {
    let ranges = calibrate(g, sequences)?;
    let parts = quantize(g, &ranges)?;
    let plan = crate::plan::plan_sized(g, &|t| g.tensors[t].shape.iter().product::<usize>() * parts.tensors[t].0.size());
    crate::write::write_int8(g, &plan, &parts).map_err(|e: WriteError| anyhow!("{e}"))
}

/// Reads calibration sequences from `dir`: every `*.rgb` file (in name order) is one sequence of raw
/// RGB8 frames `[H, W, 3]`, concatenated. Missing, empty or wrongly sized data is an error that names
/// the file.
pub fn read_calibration(dir: &std::path::Path, h: usize, w: usize) -> Result<Vec<Sequence>> {
    let entries = std::fs::read_dir(dir).map_err(|e| anyhow!("calibration folder {}: {e}", dir.display()))?;
    let mut files: Vec<std::path::PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "rgb"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("calibration folder {} holds no *.rgb sequences", dir.display());
    }
    let frame = h * w * 3;
    let mut out = vec![];
    for f in files {
        let bytes = std::fs::read(&f).map_err(|e| anyhow!("{}: {e}", f.display()))?;
        if bytes.is_empty() || bytes.len() % frame != 0 {
            bail!("{}: {} bytes is not a whole number of {h} x {w} RGB8 frames ({frame} bytes each)", f.display(), bytes.len());
        }
        out.push(bytes.chunks_exact(frame).map(|c| c.to_vec()).collect());
    }
    Ok(out)
}
