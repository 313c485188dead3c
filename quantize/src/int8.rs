//! int8 conversion (docs/numerics.md section 4): calibration over whole sequences with the
//! ConvLSTM state carried frame to frame, range estimators, requantizing concats, per-channel symmetric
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

/// How an int8 tensor's real range is chosen from what calibration saw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Estimator {
    /// The smallest and largest value seen (nothing clipped).
    MinMax,
    /// Clip each tail at this percentile of all values seen (e.g. 99.99 clips the lowest and the
    /// highest 0.01 %). In (50, 100].
    Percentile(f64),
    /// The clip range that minimises the mean squared quantization error (rounding plus clipping)
    /// over the histogram of values seen.
    Mse,
}

impl std::str::FromStr for Estimator {
    type Err = String;
    /// `minmax`, `mse`, `percentile` (99.99) or `percentile:P` with P in (50, 100].
    fn from_str(s: &str) -> Result<Estimator, String> {
        match s {
            "minmax" => Ok(Estimator::MinMax),
            "mse" => Ok(Estimator::Mse),
            "percentile" => Ok(Estimator::Percentile(99.99)),
            _ => {
                let p = s.strip_prefix("percentile:").and_then(|p| p.parse::<f64>().ok());
                match p {
                    Some(p) if p > 50.0 && p <= 100.0 => Ok(Estimator::Percentile(p)),
                    _ => Err(format!("unknown range estimator {s:?}: use minmax, mse, percentile or percentile:P with 50 < P <= 100")),
                }
            }
        }
    }
}

impl std::fmt::Display for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Estimator::MinMax => write!(f, "minmax"),
            Estimator::Percentile(p) => write!(f, "percentile:{p}"),
            Estimator::Mse => write!(f, "mse"),
        }
    }
}

/// What calibration measured: per IR tensor the smallest and largest value seen (`seen`) and the
/// range the estimator chose (`chosen`, inside `seen`; equal to it for min/max and for the input,
/// the cell states and the heads, which are never clipped).
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The estimator used.
    pub estimator: Estimator,
    /// Per IR tensor: `(min, max)` over every frame of every sequence.
    pub seen: Ranges,
    /// Per IR tensor: the range int8 parameters are derived from.
    pub chosen: Ranges,
    /// Frames run.
    pub frames: usize,
}

/// Bins of the calibration histograms.
const BINS: usize = 2048;

/// Checks calibration data against the graph's input size.
fn check_sequences(g: &Graph, sequences: &[Sequence]) -> Result<()> {
    let [h, w, _] = g.tensors[g.input].shape;
    if sequences.is_empty() || sequences.iter().any(|s| s.is_empty()) {
        bail!("calibration data is empty: give at least one sequence of at least one frame");
    }
    for (i, s) in sequences.iter().enumerate() {
        if let Some(f) = s.iter().position(|f| f.len() != h * w * 3) {
            bail!("calibration sequence {i}, frame {f}: {} bytes, the model needs {h} x {w} x 3 = {}", s[f].len(), h * w * 3);
        }
    }
    Ok(())
}

/// Runs every blob of `blobs` in lockstep over `sequences` (each engine's state reset before every
/// sequence, then carried), calling `visit(engines)` after every frame, in the order of `blobs`.
fn run_lockstep(blobs: &[&[u8]], sequences: &[Sequence], progress: &mut crate::progress::Progress, mut visit: impl FnMut(&[Executor<'_, '_>]) -> Result<()>) -> Result<()> {
    let aligned: Vec<AlignedBlob> = blobs.iter().map(|b| AlignedBlob::from_bytes(b)).collect();
    let models = aligned.iter().map(|b| Model::parse(b.bytes()).map_err(|e| anyhow!("calibration blob: {e}"))).collect::<Result<Vec<_>>>()?;
    let mut arenas: Vec<Vec<dsn_core::Block64>> = models.iter().map(|m| vec![dsn_core::Block64::default(); dsn_core::blocks_for(m.arena_len())]).collect();
    let mut execs = models
        .iter()
        .zip(arenas.iter_mut())
        .map(|(m, a)| Executor::new(m, dsn_core::as_bytes_mut(a)).map_err(|e| anyhow!("{e}")))
        .collect::<Result<Vec<_>>>()?;
    for seq in sequences {
        for e in execs.iter_mut() {
            e.reset_state();
        }
        for frame in seq {
            for e in execs.iter_mut() {
                crate::step_rgb8(e, frame)?;
            }
            visit(&execs)?;
            progress.inc();
        }
    }
    Ok(())
}

/// The f32 blob of `g` with every tensor readable after a step (no aliasing).
fn flat_f32_blob(g: &Graph) -> Result<Vec<u8>> {
    let plan = flat_plan(g, &|t| g.tensors[t].shape.iter().product::<usize>() * 4);
    Ok(crate::write::write_float(g, &plan, dsn_core::Precision::F32)?)
}

/// Runs the f32 model over `sequences` and records every tensor's range (min/max).
pub fn calibrate(g: &Graph, sequences: &[Sequence]) -> Result<Ranges> {
    Ok(calibrate_with(g, sequences, Estimator::MinMax, false)?.chosen)
}

/// Tensors whose range an estimator may clip: int8 activations other than the input.
fn clippable(g: &Graph, t: usize) -> bool {
    let lstm_internal = g.layers.iter().any(|l| l.op == Op::ConvLstm && (l.inputs[2] == t || l.inputs.get(3) == Some(&t) || l.outputs.get(1) == Some(&t)));
    t != g.input && t != g.disparity && t != g.pose && !lstm_internal
}

/// Runs the f32 model over `sequences` (the state carried through each, reset before it) and
/// chooses every tensor's range with `estimator`. A histogram estimator runs the sequences twice
/// (the first pass finds the histogram bounds). `progress` draws a bar on a terminal's stderr.
pub fn calibrate_with(g: &Graph, sequences: &[Sequence], estimator: Estimator, progress: bool) -> Result<Calibration> {
    check_sequences(g, sequences)?;
    let bytes = flat_f32_blob(g)?;
    let index = blob_index(g);
    let n = g.tensors.len();
    let frames: usize = sequences.iter().map(|s| s.len()).sum();
    let passes = if estimator == Estimator::MinMax { 1 } else { 2 };
    let mut bar = crate::progress::Progress::new("calibrating", frames * passes, progress);
    let mut seen = vec![(f32::INFINITY, f32::NEG_INFINITY); n];
    run_lockstep(&[&bytes], sequences, &mut bar, |execs| {
        let exec = &execs[0];
        for (t, r) in seen.iter_mut().enumerate() {
            let v = exec.tensor(index[t]).map_err(|e| anyhow!("{e}"))?;
            for i in 0..v.len() {
                let x = v.get(i).unwrap_or(0.0);
                if !x.is_finite() {
                    bail!("calibration: tensor {} is not finite ({x}) on the float model", g.tensors[t].name);
                }
                r.0 = r.0.min(x);
                r.1 = r.1.max(x);
            }
        }
        Ok(())
    })?;
    let mut chosen = seen.clone();
    if estimator != Estimator::MinMax {
        let mut hist = vec![vec![0u64; BINS]; n];
        run_lockstep(&[&bytes], sequences, &mut bar, |execs| {
            let exec = &execs[0];
            for (t, h) in hist.iter_mut().enumerate() {
                let (lo, hi) = seen[t];
                let v = exec.tensor(index[t]).map_err(|e| anyhow!("{e}"))?;
                let k = if hi > lo { BINS as f64 / (hi - lo) as f64 } else { 0.0 };
                for i in 0..v.len() {
                    let x = v.get(i).unwrap_or(0.0);
                    let b = (((x - lo) as f64) * k) as usize;
                    h[b.min(BINS - 1)] += 1;
                }
            }
            Ok(())
        })?;
        for t in 0..n {
            if clippable(g, t) {
                chosen[t] = match estimator {
                    Estimator::Percentile(p) => percentile_range(&hist[t], seen[t], p),
                    Estimator::Mse => mse_range(&hist[t], seen[t]),
                    Estimator::MinMax => seen[t],
                };
            }
        }
    }
    bar.finish();
    Ok(Calibration { estimator, seen: Ranges(seen), chosen: Ranges(chosen), frames })
}

/// The real value at the lower edge of histogram bin `b` over `[lo, hi]`.
fn bin_edge(b: usize, (lo, hi): (f32, f32)) -> f32 {
    lo + (hi - lo) * b as f32 / BINS as f32
}

/// The range that leaves out `100 - p` percent of the values on each side.
pub fn percentile_range(hist: &[u64], seen: (f32, f32), p: f64) -> (f32, f32) {
    let total: u64 = hist.iter().sum();
    if total == 0 || seen.1 <= seen.0 {
        return seen;
    }
    let tail = ((100.0 - p) / 100.0 * total as f64).floor() as u64;
    let (mut lo_bin, mut acc) = (0, 0u64);
    while lo_bin < BINS - 1 && acc + hist[lo_bin] <= tail {
        acc += hist[lo_bin];
        lo_bin += 1;
    }
    let (mut hi_bin, mut acc) = (BINS - 1, 0u64);
    while hi_bin > lo_bin && acc + hist[hi_bin] <= tail {
        acc += hist[hi_bin];
        hi_bin -= 1;
    }
    (bin_edge(lo_bin, seen).max(seen.0), bin_edge(hi_bin + 1, seen).min(seen.1))
}

/// Mean squared error of quantizing the histogram's values (at bin centres) with the int8
/// parameters of `[lo, hi]`.
fn quant_mse(hist: &[u64], seen: (f32, f32), lo: f32, hi: f32) -> f64 {
    let (s, zp) = int8_params(lo, hi);
    let (s, zp) = (s as f64, zp as f64);
    let width = (seen.1 - seen.0) as f64 / BINS as f64;
    let mut err = 0.0;
    for (b, &c) in hist.iter().enumerate() {
        if c == 0 {
            continue;
        }
        let x = seen.0 as f64 + (b as f64 + 0.5) * width;
        let q = ((x / s).round() + zp).clamp(-128.0, 127.0);
        let d = x - (q - zp) * s;
        err += c as f64 * d * d;
    }
    err
}

/// The clip range, on a grid of shrink factors of each side of the seen range, with the least
/// quantization MSE over the histogram.
pub fn mse_range(hist: &[u64], seen: (f32, f32)) -> (f32, f32) {
    if seen.1 <= seen.0 {
        return seen;
    }
    let factors: Vec<f32> = (0..=24).map(|i| 1.0 - 0.03 * i as f32).collect();
    let (lo0, hi0) = (seen.0.min(0.0), seen.1.max(0.0));
    let mut best = (quant_mse(hist, seen, seen.0, seen.1), seen);
    for &a in &factors {
        for &b in &factors {
            let (lo, hi) = (lo0 * a, hi0 * b);
            let e = quant_mse(hist, seen, lo, hi);
            if e < best.0 {
                best = (e, (lo.max(seen.0), hi.min(seen.1)));
            }
        }
    }
    best.1
}

/// `(scale, zero_point)` of an int8 tensor with real range `[lo, hi]` (extended to contain 0).
pub fn int8_params(lo: f32, hi: f32) -> (f32, i32) {
    let (lo, hi) = (lo.min(0.0) as f64, hi.max(0.0) as f64);
    let scale = if hi - lo > 0.0 { ((hi - lo) / 255.0) as f32 } else { 1.0 / 255.0 };
    let zp = (-128.0 - lo / scale as f64).round().clamp(-128.0, 127.0) as i32;
    (scale, zp)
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
    // Every tensor takes its own range; a concat requantizes its inputs onto its output's grid
    // (docs/numerics.md 4.1), so the recurrent state and the image keep their own fine scales.
    let (a, b) = g.disp_ab;
    let mut tq: Vec<(DType, f32, i32)> = Vec::with_capacity(n);
    for (t, &(lo, hi)) in ranges.0.iter().enumerate().take(n) {
        if !lo.is_finite() || !hi.is_finite() {
            bail!("tensor {}: no finite calibrated range", g.tensors[t].name);
        }
        let (s, zp) = if t == g.input { (1.0 / 255.0, -128) } else { int8_params(lo, hi) };
        tq.push((DType::I8, s, zp));
    }
    if tq.len() != n {
        bail!("calibration has {} ranges for {n} tensors", tq.len());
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
        if l.op == Op::Concat {
            let (_, s_y, _) = tq[l.outputs[0]];
            let mut table = vec![];
            for &t in &l.inputs {
                let m = mult(tq[t].1 as f64 / s_y as f64, name, "concat")?;
                table.extend([m.m, m.shift]);
            }
            layers.push(Some((vec![], table, [l.inputs.len(), 2, 1, 1])));
            continue;
        }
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
    Ok(Int8Parts { tensors: tq, layers, pack: true })
}

/// The disparity head's bias correction (docs/numerics.md section 6): runs float and the quantized
/// `parts` side by side over `sequences` (each carrying its own state), takes the mean over every
/// pixel and frame of `logit(float) - logit(int8)` of the normalised disparity `(d - b) / a`, and adds
/// it to the head's int32 bias in accumulator units. Removes the depth bias that the layers' rounding
/// and clipping leave (a depth bias of 0.3 % moves abs-rel by up to 0.3 % of depth, several percent of
/// the metric). Returns the correction in Q3.12 logit units.
pub fn correct_disparity_bias(g: &Graph, parts: &mut Int8Parts, sequences: &[Sequence], progress: bool) -> Result<f64> {
    check_sequences(g, sequences)?;
    let li = g.layers.iter().position(|l| l.op == Op::DisparityHead).ok_or_else(|| anyhow!("the graph has no disparity head"))?;
    let (a, b) = g.disp_ab;
    let logit = |d: f32| {
        let p = (((d - b) / a) as f64).clamp(1e-6, 1.0 - 1e-6);
        (p / (1.0 - p)).ln()
    };
    let frames: usize = sequences.iter().map(|s| s.len()).sum();
    let mut bar = crate::progress::Progress::new("bias correction", frames, progress);
    let (float, quant) = (crate::write::write_f32(g, &crate::plan::plan(g))?, write_parts(g, parts, false)?);
    let (mut sum, mut count) = (0f64, 0u64);
    run_lockstep(&[&float, &quant], sequences, &mut bar, |execs| {
        let (f, q) = (execs[0].disparity().map_err(|e| anyhow!("{e}"))?, execs[1].disparity().map_err(|e| anyhow!("{e}"))?);
        for i in 0..f.len() {
            sum += logit(f.get(i).unwrap_or(0.0)) - logit(q.get(i).unwrap_or(0.0));
            count += 1;
        }
        Ok(())
    })?;
    bar.finish();
    let delta = sum / count.max(1) as f64;
    // The head's accumulator is g / (s_x * s_w); g = logit.
    let l = &g.layers[li];
    let wts = l.weights.as_ref().ok_or_else(|| anyhow!("disparity head without weights"))?;
    let amax = wts.weight.iter().fold(0f32, |m, v| m.max(v.abs()));
    let s_w = if amax > 0.0 { amax as f64 / 127.0 } else { 1.0 };
    let s_x = parts.tensors[l.inputs[0]].1 as f64;
    let layer = parts.layers[li].as_mut().ok_or_else(|| anyhow!("disparity head not quantized"))?;
    let step = (delta / (s_x * s_w)).round();
    let bias = layer.1[0] as f64 + step;
    layer.1[0] = i32_of(bias, &l.name)?;
    let (_, abs_w) = sums(&layer.0, wts.kernel * wts.kernel, wts.cin, 1, 0, 0..wts.cin);
    overflow_check(&l.name, layer.1[0] as i64, abs_w, 1)?;
    Ok(delta * 4096.0)
}

/// Quantizes `g` with calibrated ranges, then applies the disparity bias correction over
/// `sequences` ([`correct_disparity_bias`]): what `convert --precision int8` ships.
pub fn quantize_corrected(g: &Graph, cal: &Calibration, sequences: &[Sequence], progress: bool) -> Result<Int8Parts> {
    let mut parts = quantize(g, &cal.chosen)?;
    correct_disparity_bias(g, &mut parts, sequences, progress)?;
    Ok(parts)
}

/// The int8 blob of `g`, calibrated over `sequences` with min/max ranges.
pub fn write_int8_blob(g: &Graph, sequences: &[Sequence]) -> Result<Vec<u8>> {
    let ranges = calibrate(g, sequences)?;
    let parts = quantize(g, &ranges)?;
    write_parts(g, &parts, false)
}

/// The int8 blob of quantized `parts`: planned with liveness sharing, or `flat` (no tensor shares
/// bytes, so every tensor can be read after a step, as the report needs).
pub fn write_parts(g: &Graph, parts: &Int8Parts, flat: bool) -> Result<Vec<u8>> {
    let size = |t: usize| g.tensors[t].shape.iter().product::<usize>() * parts.tensors[t].0.size();
    let plan = if flat { flat_plan(g, &size) } else { crate::plan::plan_sized(g, &size) };
    crate::write::write_int8(g, &plan, parts).map_err(|e: WriteError| anyhow!("{e}"))
}

/// One row of the quantization report: a layer's output tensor.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TensorReport {
    /// The layer that writes the tensor.
    pub layer: String,
    /// Its op name.
    pub op: String,
    /// The tensor.
    pub tensor: String,
    /// Stored type: `i8` or `i16`.
    pub dtype: String,
    /// The smallest and largest float value calibration saw.
    pub seen: (f32, f32),
    /// The range the estimator chose (the int8 grid covers it).
    pub chosen: (f32, f32),
    /// Real units per integer step.
    pub scale: f32,
    /// The integer that stands for 0.0.
    pub zero_point: i32,
    /// The smallest and largest per-channel weight scale of the layer (`max |w| / 127`), when it has
    /// weights.
    pub weight_scale: Option<(f32, f32)>,
    /// Signal-to-quantization-noise ratio of the int8 tensor against float over the report frames,
    /// dB: `10 log10(sum f^2 / sum (q - f)^2)`, errors accumulated through the network (each engine
    /// runs on its own outputs and state). Infinite when equal.
    pub sqnr_db: f64,
}

/// The quantization report: how ranges were chosen and what each layer's output lost.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    /// The estimator, as `--estimator` spells it.
    pub estimator: String,
    /// Frames calibration ran.
    pub calibration_frames: usize,
    /// Frames the SQNR was measured on.
    pub report_frames: usize,
    /// One row per layer output.
    pub tensors: Vec<TensorReport>,
}

impl Report {
    /// The report as an aligned text table.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "estimator {}, calibration over {} frames, SQNR over {} frames", self.estimator, self.calibration_frames, self.report_frames);
        let _ = writeln!(
            s,
            "{:<22} {:<14} {:<4} {:>21} {:>21} {:>10} {:>5} {:>19} {:>8}",
            "layer", "op", "type", "seen", "chosen", "scale", "zp", "weight scale", "SQNR dB"
        );
        for r in &self.tensors {
            let ws = r.weight_scale.map(|(a, b)| format!("{a:.2e}..{b:.2e}")).unwrap_or_else(|| "-".into());
            let _ = writeln!(
                s,
                "{:<22} {:<14} {:<4} {:>10.4},{:<10.4} {:>10.4},{:<10.4} {:>10.3e} {:>5} {:>19} {:>8.2}",
                r.layer, r.op, r.dtype, r.seen.0, r.seen.1, r.chosen.0, r.chosen.1, r.scale, r.zero_point, ws, r.sqnr_db
            );
        }
        s
    }
}

/// An int8 conversion's blob and its report.
pub struct Int8Output {
    /// The blob (liveness-planned, as it ships).
    pub blob: Vec<u8>,
    /// The per-layer report.
    pub report: Report,
}

/// Calibrates `g` over `sequences` with `estimator`, quantizes it, and measures every layer
/// output's SQNR against float over the first `report_frames` frames (0: all) of the sequences.
/// `pack`: add the packed weights of the fast kernels (docs/kernels.md section 8).
pub fn convert_int8_with(g: &Graph, sequences: &[Sequence], estimator: Estimator, report_frames: usize, pack: bool, progress: bool) -> Result<Int8Output> {
    let cal = calibrate_with(g, sequences, estimator, progress)?;
    let mut parts = quantize_corrected(g, &cal, sequences, progress)?;
    parts.pack = pack;
    let blob = write_parts(g, &parts, false)?;
    // SQNR: float and int8 engines side by side on the same frames.
    let limit = if report_frames == 0 { usize::MAX } else { report_frames };
    let mut subset: Vec<Sequence> = vec![];
    let mut left = limit;
    for s in sequences {
        if left == 0 {
            break;
        }
        let take = s.len().min(left);
        subset.push(s[..take].to_vec());
        left -= take;
    }
    let frames: usize = subset.iter().map(|s| s.len()).sum();
    let index = blob_index(g);
    let n = g.tensors.len();
    let mut bar = crate::progress::Progress::new("measuring SQNR", frames, progress);
    let (float, quant) = (flat_f32_blob(g)?, write_parts(g, &parts, true)?);
    let (mut sig, mut noise) = (vec![0f64; n], vec![0f64; n]);
    run_lockstep(&[&float, &quant], &subset, &mut bar, |execs| {
        for t in 0..n {
            let f = execs[0].tensor(index[t]).map_err(|e| anyhow!("{e}"))?;
            let q = execs[1].tensor(index[t]).map_err(|e| anyhow!("{e}"))?;
            for i in 0..f.len() {
                let (x, y) = (f.get(i).unwrap_or(0.0) as f64, q.get(i).unwrap_or(0.0) as f64);
                sig[t] += x * x;
                noise[t] += (y - x) * (y - x);
            }
        }
        Ok(())
    })?;
    bar.finish();
    let mut tensors = vec![];
    for l in &g.layers {
        let weight_scale = l.weights.as_ref().map(|w| {
            let (mut a, mut b) = (f32::INFINITY, 0f32);
            for co in 0..w.cout {
                let m = w.weight.iter().skip(co).step_by(w.cout).fold(0f32, |m, v| m.max(v.abs())) / 127.0;
                a = a.min(m);
                b = b.max(m);
            }
            (a, b)
        });
        for &t in &l.outputs {
            let (dtype, scale, zero_point) = parts.tensors[t];
            let sqnr_db = if noise[t] == 0.0 { f64::INFINITY } else { 10.0 * (sig[t] / noise[t]).log10() };
            tensors.push(TensorReport {
                layer: l.name.clone(),
                op: format!("{:?}", l.op),
                tensor: g.tensors[t].name.clone(),
                dtype: if dtype == DType::I8 { "i8".into() } else { "i16".into() },
                seen: cal.seen.0[t],
                chosen: cal.chosen.0[t],
                scale,
                zero_point,
                weight_scale,
                sqnr_db,
            });
        }
    }
    let report = Report { estimator: estimator.to_string(), calibration_frames: cal.frames, report_frames: frames, tensors };
    Ok(Int8Output { blob, report })
}

/// Reads calibration sequences from `dir` for a model of input size `h` x `w` (see [`crate::calib`]:
/// TUM sequence folders or raw `*.rgb` files, cut at the runtime's resets). Missing, empty or wrongly
/// sized data is an error that names the folder or file.
pub fn read_calibration(dir: &std::path::Path, h: usize, w: usize) -> Result<Vec<Sequence>> {
    let spec = crate::calib::InputSpec { height: h, width: w, intrinsics: None };
    Ok(crate::calib::read_calibration_dir(dir, spec)?.0)
}
