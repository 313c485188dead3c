//! Bit-exact: the Rust engines against the independent numpy simulator (reference/dsn_sim_numpy.py),
//! byte for byte on every output and every state tensor of every frame.
//!
//! The simulator runs as a subprocess: `$DSN_PYTHON` if set, else `python3`, which must import numpy
//! (reference/requirements-ci.txt); without numpy the suite fails.
//!
//! Default run: the f16 and int8 micro models over 30 frames (reset at 17), f16 tiny over 30 frames
//! (reset at 20) and int8 tiny over 10 frames (reset at 6); `--ignored` adds edge at f16 and int8 and
//! tiny at int8, 30 frames each. Edge over 30 frames is `--ignored` (about a minute of numpy).

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use dsn_core::{Executor, Model};
use dsn_quantize::{convert, AlignedBlob, TargetPrecision};
use dsn_tests::{onnx, Rng};

fn python() -> String {
    std::env::var("DSN_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn simulator() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../reference/dsn_sim_numpy.py")
}

/// Whether the interpreter can run the simulator. A missing numpy fails the suite: the check it
/// makes cannot be replaced by anything else.
fn numpy_available() -> bool {
    let ok = Command::new(python()).args(["-c", "import numpy"]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(
        ok,
        "`{} -c 'import numpy'` failed: run `python3 -m pip install -r reference/requirements-ci.txt` or set DSN_PYTHON",
        python()
    );
    ok
}

/// `n` seeded RGB8 frames `[H, W, 3]`: smooth blobs drifting right, plus noise and a few saturated
/// pixels, so that every sign and both ends of the byte range occur.
fn frames(seed: u64, h: usize, w: usize, n: usize) -> Vec<u8> {
    let mut rng = Rng::new(seed);
    let blobs: Vec<(f32, f32, f32, [f32; 3])> = (0..5)
        .map(|_| (rng.unit() * w as f32, rng.unit() * h as f32, 2.0 + rng.unit() * (w as f32 / 3.0), [rng.unit(), rng.unit(), rng.unit()]))
        .collect();
    let mut out = Vec::with_capacity(n * h * w * 3);
    for t in 0..n {
        for y in 0..h {
            for x in 0..w {
                for ch in 0..3 {
                    let mut v = 0.1f32;
                    for &(bx, by, r, col) in &blobs {
                        let d2 = ((x as f32 - bx - 1.5 * t as f32).powi(2) + (y as f32 - by).powi(2)) / (r * r);
                        v += col[ch] * (-d2).exp();
                    }
                    let noise = rng.byte();
                    let b = if noise == 0 { 0 } else if noise == 255 { 255 } else { ((v * 200.0) as i32 + noise as i32 / 16).clamp(0, 255) as u8 };
                    out.push(b);
                }
            }
        }
    }
    out
}

/// Runs the Rust executor over the frames, resetting the state before the frames in `resets`, and
/// returns per frame the bytes of disparity, pose and every state tensor, concatenated.
/// One frame's compared tensors: (name, stored bytes) for disparity, pose and each state tensor.
type FrameBytes = Vec<(String, Vec<u8>)>;

fn run_rust(blob: &[u8], rgb: &[u8], resets: &[usize]) -> (Vec<FrameBytes>, usize) {
    let blob = AlignedBlob::from_bytes(blob);
    let model = Model::parse(blob.bytes()).expect("parse");
    let meta = *model.meta();
    let (h, w) = (meta.input_height as usize, meta.input_width as usize);
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, dsn_core::as_bytes_mut(&mut arena)).expect("executor");
    let mut names = vec![("disparity".to_string(), meta.disparity_tensor as usize), ("pose".to_string(), meta.pose_tensor as usize)];
    for k in 0..meta.state_count as usize {
        let i = model.state_tensor(k).unwrap();
        names.push((model.tensor_name(i).to_string(), i));
    }
    let n = rgb.len() / (h * w * 3);
    let mut out = vec![];
    for t in 0..n {
        if resets.contains(&t) {
            exec.reset_state();
        }
        let frame = &rgb[t * h * w * 3..(t + 1) * h * w * 3];
        for y in 0..h {
            exec.write_input_row(y, &frame[y * w * 3..(y + 1) * w * 3]).unwrap();
        }
        exec.run().unwrap();
        out.push(names.iter().map(|(name, i)| (name.clone(), exec.tensor_bytes(*i).unwrap().to_vec())).collect());
    }
    (out, n)
}

/// Runs the numpy simulator on the same blob and frames in a fresh temporary folder.
fn run_numpy(tag: &str, blob: &[u8], rgb: &[u8], resets: &[usize]) -> Vec<u8> {
    let dir = std::env::temp_dir().join(format!("dsn-bit-exact-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (bp, fp, op) = (dir.join("model.dsn"), dir.join("frames.rgb"), dir.join("out.bin"));
    std::fs::write(&bp, blob).unwrap();
    std::fs::write(&fp, rgb).unwrap();
    let resets: Vec<String> = resets.iter().map(|r| r.to_string()).collect();
    let status = Command::new(python())
        .arg(simulator())
        .args([&bp, &fp, &op])
        .arg(format!("--reset-at={}", resets.join(",")))
        .status()
        .expect("run the simulator");
    assert!(status.success(), "{tag}: simulator failed");
    let bytes = std::fs::read(&op).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    bytes
}

fn compare(tag: &str, blob: &[u8], rgb: &[u8], resets: &[usize]) {
    let t0 = Instant::now();
    let (rust, n) = run_rust(blob, rgb, resets);
    let t1 = Instant::now();
    let numpy = run_numpy(tag, blob, rgb, resets);
    let t2 = Instant::now();
    let total: usize = rust.iter().flatten().map(|(_, b)| b.len()).sum();
    assert_eq!(numpy.len(), total, "{tag}: simulator wrote {} bytes, the engine {total}", numpy.len());
    let mut at = 0;
    for (t, tensors) in rust.iter().enumerate() {
        for (name, bytes) in tensors {
            let theirs = &numpy[at..at + bytes.len()];
            if let Some(i) = bytes.iter().zip(theirs).position(|(a, b)| a != b) {
                panic!("{tag}: frame {t}, tensor {name}: first differing byte {i} of {} (engine {:#04x}, numpy {:#04x})", bytes.len(), bytes[i], theirs[i]);
            }
            at += bytes.len();
        }
    }
    println!(
        "{tag}: {n} frames bit-exact ({total} bytes); engine {:.2} s, numpy {:.2} s",
        (t1 - t0).as_secs_f64(),
        (t2 - t1).as_secs_f64()
    );
}

fn dims(blob: &[u8]) -> (usize, usize) {
    let b = AlignedBlob::from_bytes(blob);
    let m = Model::parse(b.bytes()).unwrap();
    (m.meta().input_height as usize, m.meta().input_width as usize)
}

fn frames_for(blob: &[u8], seed: u64, n: usize) -> Vec<u8> {
    let (h, w) = dims(blob);
    frames(seed, h, w, n)
}

#[test]
fn f16_micro_matches_numpy() {
    if !numpy_available() {
        return;
    }
    let blob = dsn_quantize::micro::micro_blob_f16();
    compare("f16 micro", &blob, &frames_for(&blob, 1, 30), &[17]);
}

#[test]
fn f16_tiny_matches_numpy() {
    if !numpy_available() {
        return;
    }
    let blob = convert(&onnx("tiny"), TargetPrecision::F16, None).expect("convert tiny to f16");
    compare("f16 tiny", &blob, &frames_for(&blob, 2, 30), &[20]);
}

/// Calibration sequences for int8: three seeded 6-frame sequences at the model's input size.
fn calibration(h: usize, w: usize) -> Vec<Vec<Vec<u8>>> {
    (0..3).map(|k| frames(100 + k, h, w, 6).chunks_exact(h * w * 3).map(|f| f.to_vec()).collect()).collect()
}

#[test]
fn int8_micro_matches_numpy() {
    if !numpy_available() {
        return;
    }
    let blob = dsn_quantize::micro::micro_blob_int8(&calibration(8, 8)).expect("int8 micro");
    compare("int8 micro", &blob, &frames_for(&blob, 3, 30), &[17]);
}

#[test]
fn int8_tiny_matches_numpy() {
    if !numpy_available() {
        return;
    }
    let f32_blob = convert(&onnx("tiny"), TargetPrecision::F32, None).unwrap();
    let (h, w) = dims(&f32_blob);
    let blob = dsn_quantize::convert_int8(&onnx("tiny"), None, &calibration(h, w)).expect("int8 tiny");
    compare("int8 tiny", &blob, &frames_for(&blob, 4, 10), &[6]);
}

/// The full check beyond the default run: edge over 30 frames at f16 and int8, and tiny over
/// 30 frames at int8 (a reset at frame 20 each). A few minutes of numpy and engine on one core, so
/// it is not part of the default run: `cargo test -p dsn-tests --test bit_exact -- --ignored`.
#[test]
#[ignore]
fn edge_f16_int8_and_tiny_int8_30_frames_match_numpy() {
    if !numpy_available() {
        return;
    }
    let blob = convert(&onnx("edge"), TargetPrecision::F16, None).expect("convert edge to f16");
    compare("f16 edge", &blob, &frames_for(&blob, 11, 30), &[20]);
    for preset in ["edge", "tiny"] {
        let f32_blob = convert(&onnx(preset), TargetPrecision::F32, None).unwrap();
        let (h, w) = dims(&f32_blob);
        let blob = dsn_quantize::convert_int8(&onnx(preset), None, &calibration(h, w)).expect("int8");
        compare(&format!("int8 {preset}"), &blob, &frames_for(&blob, 12, 30), &[20]);
    }
}
