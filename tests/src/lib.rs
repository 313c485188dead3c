//! Shared helpers for the cross-crate suites in `tests/tests/`: paths to the committed models, a
//! seeded generator, layout conversions between ONNX's NCHW and the core's `[H, W, C]`, and the error
//! measures the suites assert on.

use std::path::PathBuf;

pub mod numpy_cases;

/// `tests/data/` of this repository.
pub fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data")
}

/// Path of a committed ONNX model, e.g. `onnx("tiny")`.
pub fn onnx(preset: &str) -> PathBuf {
    data_dir().join(format!("{preset}.onnx"))
}

/// The data splits reference/make_data.sh renders with dsn-sim (all 192x256, 90 degree horizontal
/// field of view, the seed's variety preset).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Validation: seeds 1001..=1004, 60 frames each (the int8 calibration set).
    Val,
    /// Test: seeds 2001..=2008, 60 frames; 2009 deforming; 2010 deforming with jumps.
    Test,
}

/// The sim settings of one sequence of a split, as reference/make_data.sh gives them.
pub fn split_config(seed: u64) -> dsn_sim::SimConfig {
    let size = dsn_sim::Size { width: 256, height: 192 };
    let mut cfg = dsn_sim::SimConfig::preset(seed, size);
    cfg.intrinsics = dsn_sim::Intrinsics::from_hfov(size, 90.0);
    if seed == 2009 || seed == 2010 {
        cfg.deforming = true;
    }
    if seed == 2010 {
        cfg.motion = dsn_sim::Motion::Jumps;
    }
    cfg
}

/// Seeds of a split.
pub fn split_seeds(split: Split) -> Vec<u64> {
    match split {
        Split::Val => (1001..=1004).collect(),
        Split::Test => (2001..=2010).collect(),
    }
}

/// Renders the sequences `seeds` (60 frames each, settings of [`split_config`]) into
/// `dir/seq{seed}` in the TUM layout, as reference/make_data.sh does; replaces what is there.
pub fn render_split(dir: &std::path::Path, seeds: &[u64]) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).expect("split folder");
    for &seed in seeds {
        let out = dir.join(format!("seq{seed}"));
        dsn_sim::write_sequence_with(&split_config(seed), 60, &out, &dsn_sim::WriteOptions { force: true }).expect("render");
    }
    dir.to_path_buf()
}

/// A fresh temporary folder for one test (removed first if a previous run left it).
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("dsn-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The seeded generator of every crate's tests (xorshift64* through [`Rng::new`], the stream the
/// numpy digests record).
pub use dsn_blob::Rng;

/// What one engine produced over a sequence: per frame the disparity, pose and every state tensor
/// (dequantized or widened to f32).
pub struct Run {
    /// Disparity per frame, 1/mm.
    pub disparity: Vec<Vec<f32>>,
    /// Pose per frame.
    pub pose: Vec<[f32; 6]>,
    /// State tensors per frame.
    pub states: Vec<Vec<Vec<f32>>>,
}

/// Runs a blob of any precision over RGB8 `frames` with the state carried; returns the outputs and
/// the executor's cell-state saturation count.
pub fn run_blob(blob: &[u8], frames: &[Vec<u8>]) -> (Run, u64) {
    let blob = dsn_quantize::AlignedBlob::from_bytes(blob);
    let model = dsn_core::Model::parse(blob.bytes()).unwrap();
    let states = model.meta().state_count as usize;
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(model.arena_len())];
    let mut exec = dsn_core::Executor::new(&model, dsn_core::as_bytes_mut(&mut arena)).unwrap();
    let mut r = Run { disparity: vec![], pose: vec![], states: vec![] };
    let view = |v: dsn_core::TensorView<'_>| (0..v.len()).map(|i| v.get(i).unwrap()).collect::<Vec<f32>>();
    for f in frames {
        dsn_quantize::step_rgb8(&mut exec, f).unwrap();
        r.disparity.push(view(exec.disparity().unwrap()));
        r.pose.push(exec.pose().unwrap());
        r.states.push((0..states).map(|k| view(exec.state_tensor(k).unwrap())).collect());
    }
    (r, exec.cell_saturations())
}

/// `n` seeded RGB8 frames `[h, w, 3]`: six coloured blobs drifting right two pixels a frame, plus
/// a little noise.
pub fn blob_frames(seed: u64, h: usize, w: usize, n: usize) -> Vec<Vec<u8>> {
    let mut rng = Rng::new(seed);
    let blobs: Vec<(f32, f32, f32, [f32; 3])> =
        (0..6).map(|_| (rng.unit() * w as f32, rng.unit() * h as f32, 10.0 + rng.unit() * 40.0, [rng.unit(), rng.unit(), rng.unit()])).collect();
    (0..n)
        .map(|t| {
            let mut f = Vec::with_capacity(h * w * 3);
            for y in 0..h {
                for x in 0..w {
                    for ch in 0..3 {
                        let mut v = 0.15f32;
                        for &(bx, by, r, col) in &blobs {
                            v += col[ch] * (-((x as f32 - bx - 2.0 * t as f32).powi(2) + (y as f32 - by).powi(2)) / (r * r)).exp();
                        }
                        f.push((v.clamp(0.0, 1.0) * 255.0) as u8 ^ (rng.byte() & 7));
                    }
                }
            }
            f
        })
        .collect()
}

/// How far `got` strays from `want` over the frames: worst-frame normwise relative error
/// ([`rel_err`]) of disparity, pose and the states, and the mean over frames of the mean absolute
/// relative disparity difference.
#[derive(Clone, Copy, Debug, Default)]
pub struct Stray {
    /// Disparity, worst frame.
    pub disparity: f32,
    /// Pose, worst frame.
    pub pose: f32,
    /// Any state tensor, worst frame.
    pub state: f32,
    /// Mean `|got - want| / want` of the disparity.
    pub mean_abs_rel: f64,
}

/// [`Stray`] of `got` against `want` (same frames).
pub fn stray(got: &Run, want: &Run) -> Stray {
    let mut s = Stray::default();
    let n = want.disparity.len();
    for t in 0..n {
        s.disparity = s.disparity.max(rel_err(&got.disparity[t], &want.disparity[t]));
        s.pose = s.pose.max(rel_err(&got.pose[t], &want.pose[t]));
        for (x, y) in got.states[t].iter().zip(&want.states[t]) {
            s.state = s.state.max(rel_err(x, y));
        }
        s.mean_abs_rel += got.disparity[t].iter().zip(&want.disparity[t]).map(|(x, y)| ((x - y) / y).abs() as f64).sum::<f64>() / want.disparity[t].len() as f64;
    }
    s.mean_abs_rel /= n.max(1) as f64;
    s
}

/// `[C, H, W]` (NCHW with N = 1) to `[H, W, C]`.
pub fn chw_to_hwc(x: &[f32], c: usize, h: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0f32; x.len()];
    for ch in 0..c {
        for p in 0..h * w {
            out[p * c + ch] = x[ch * h * w + p];
        }
    }
    out
}

/// `[H, W, C]` to `[C, H, W]`.
pub fn hwc_to_chw(x: &[f32], c: usize, h: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0f32; x.len()];
    for ch in 0..c {
        for p in 0..h * w {
            out[ch * h * w + p] = x[p * c + ch];
        }
    }
    out
}

/// Normwise relative error: `max_i |got_i - want_i| / max_i |want_i|` (the L-infinity norm of the
/// difference over that of the reference). `f32::INFINITY` when lengths differ or a value is not
/// finite; 0 when both are all zeros.
pub fn rel_err(got: &[f32], want: &[f32]) -> f32 {
    if got.len() != want.len() || got.iter().chain(want).any(|v| !v.is_finite()) {
        return f32::INFINITY;
    }
    let diff = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    let norm = want.iter().map(|v| v.abs()).fold(0f32, f32::max);
    if norm == 0.0 {
        if diff == 0.0 {
            0.0
        } else {
            f32::INFINITY
        }
    } else {
        diff / norm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_round_trip_and_error_measure() {
        let x: Vec<f32> = (0..24).map(|v| v as f32).collect();
        let hwc = chw_to_hwc(&x, 2, 3, 4);
        assert_eq!(hwc[1], 12.0); // pixel 0, channel 1
        assert_eq!(hwc_to_chw(&hwc, 2, 3, 4), x);
        assert_eq!(rel_err(&[1.0, 2.0], &[1.0, 2.0]), 0.0);
        assert!((rel_err(&[1.0, 2.1], &[1.0, 2.0]) - 0.05).abs() < 1e-6);
        assert_eq!(rel_err(&[1.0], &[1.0, 2.0]), f32::INFINITY);
        assert_eq!(rel_err(&[f32::NAN], &[1.0]), f32::INFINITY);
    }
}
