//! The bit-exact cases shared by the Rust engines and the independent numpy simulator
//! (reference/dsn_sim_numpy.py), and the committed digests of what the simulator computes for them.
//!
//! A case is a blob (made here, from the committed ONNX or the quantizer's micro graph), seeded
//! RGB8 frames and the frames before which the state is reset. Its digests are one CRC-32 (zlib's)
//! per frame and compared tensor (disparity, pose, then every state tensor in table order), of the
//! bytes exactly as the blob stores the tensor. `tests/data/numpy_digests.txt` holds them, stamped
//! with the simulator's version and each blob's CRC-32, so the Rust suite compares against numpy's
//! results without Python; CI regenerates the file with numpy live and fails if it differs
//! (`numpy_regenerates_the_committed_digests` in tests/tests/bit_exact.rs).
//!
//! Commands:
//! - compare numpy with the committed file (needs numpy):
//!   `cargo test -p dsn-tests --test bit_exact -- --ignored numpy_regenerates`
//! - rewrite the file from numpy: the same with `DSN_BLESS=1`
//! - the first differing element of one case, numpy live against the engine:
//!   `cargo run --release -p dsn-tests --example numpy_diff -- CASE`

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use dsn_core::{DType, Executor, Model};
use dsn_quantize::{convert, AlignedBlob, TargetPrecision};

use crate::{onnx, Rng};

/// One bit-exact case.
#[derive(Clone, Copy, Debug)]
pub struct Case {
    /// Name used in the digest file and on the command line, e.g. `int8_tiny`.
    pub name: &'static str,
    /// Seed of the frames ([`frames`]).
    pub seed: u64,
    /// Number of frames.
    pub frames: usize,
    /// Frames before which the state is zeroed (it is zero before frame 0 too).
    pub resets: &'static [usize],
}

/// Every case: the micro graphs, tiny and edge at f16 and int8 (numpy takes about two minutes for
/// all of them, the engines seconds).
pub const CASES: [Case; 7] = [
    Case { name: "f16_micro", seed: 1, frames: 30, resets: &[17] },
    Case { name: "f16_tiny", seed: 2, frames: 30, resets: &[20] },
    Case { name: "int8_micro", seed: 3, frames: 30, resets: &[17] },
    Case { name: "int8_tiny", seed: 4, frames: 10, resets: &[6] },
    Case { name: "f16_edge", seed: 11, frames: 30, resets: &[20] },
    Case { name: "int8_edge", seed: 12, frames: 30, resets: &[20] },
    Case { name: "int8_tiny_30", seed: 12, frames: 30, resets: &[20] },
];

/// The case of that name.
pub fn case(name: &str) -> Option<Case> {
    CASES.iter().copied().find(|c| c.name == name)
}

/// The committed digest file.
pub fn digests_path() -> PathBuf {
    crate::data_dir().join("numpy_digests.txt")
}

/// `n` seeded RGB8 frames `[H, W, 3]`: smooth blobs drifting right, plus noise and a few saturated
/// pixels, so that every sign and both ends of the byte range occur.
pub fn frames(seed: u64, h: usize, w: usize, n: usize) -> Vec<u8> {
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

/// Calibration sequences for int8: three seeded 6-frame sequences at the model's input size.
pub fn calibration(h: usize, w: usize) -> Vec<Vec<Vec<u8>>> {
    (0..3).map(|k| frames(100 + k, h, w, 6).chunks_exact(h * w * 3).map(|f| f.to_vec()).collect()).collect()
}

/// Input height and width of a blob.
pub fn dims(blob: &[u8]) -> (usize, usize) {
    let b = AlignedBlob::from_bytes(blob);
    let m = Model::parse(b.bytes()).expect("parse");
    (m.meta().input_height as usize, m.meta().input_width as usize)
}

/// The case's blob, made from the committed models by the quantizer (deterministic).
pub fn blob(case: &Case) -> Vec<u8> {
    let int8 = |preset: &str| {
        let f32_blob = convert(&onnx(preset), TargetPrecision::F32, None).expect("convert to f32");
        let (h, w) = dims(&f32_blob);
        dsn_quantize::convert_int8(&onnx(preset), None, &calibration(h, w)).expect("int8")
    };
    match case.name {
        "f16_micro" => dsn_quantize::micro::micro_blob_f16(),
        "int8_micro" => dsn_quantize::micro::micro_blob_int8(&calibration(8, 8)).expect("int8 micro"),
        "f16_tiny" => convert(&onnx("tiny"), TargetPrecision::F16, None).expect("convert tiny to f16"),
        "f16_edge" => convert(&onnx("edge"), TargetPrecision::F16, None).expect("convert edge to f16"),
        "int8_tiny" | "int8_tiny_30" => int8("tiny"),
        "int8_edge" => int8("edge"),
        other => panic!("no blob for case {other}"),
    }
}

/// The case's frames at the blob's input size.
pub fn case_frames(case: &Case, blob: &[u8]) -> Vec<u8> {
    let (h, w) = dims(blob);
    frames(case.seed, h, w, case.frames)
}

/// One compared tensor: its name, element type and index in the blob's tensor table.
#[derive(Clone, Debug)]
pub struct Compared {
    /// Tensor name (`disparity`, `pose`, or the state tensor's name).
    pub name: String,
    /// Index in the blob's tensor table.
    pub index: usize,
    /// Element type as stored.
    pub dtype: DType,
    /// Stored size in bytes.
    pub len: usize,
}

/// The compared tensors of a blob, in the simulator's output order.
pub fn compared(blob: &[u8]) -> Vec<Compared> {
    let b = AlignedBlob::from_bytes(blob);
    let model = Model::parse(b.bytes()).expect("parse");
    let meta = *model.meta();
    let mut idx = vec![("disparity".to_string(), meta.disparity_tensor as usize), ("pose".to_string(), meta.pose_tensor as usize)];
    for k in 0..meta.state_count as usize {
        let i = model.state_tensor(k).expect("state tensor");
        idx.push((model.tensor_name(i).to_string(), i));
    }
    idx.into_iter()
        .map(|(name, i)| {
            let t = model.tensor(i).expect("tensor");
            Compared { name, index: i, dtype: t.dtype, len: t.len as usize }
        })
        .collect()
}

/// Runs the Rust executor over a case: per frame, the stored bytes of every compared tensor.
pub fn run_rust(blob: &[u8], rgb: &[u8], resets: &[usize]) -> Vec<Vec<Vec<u8>>> {
    let tensors = compared(blob);
    let blob = AlignedBlob::from_bytes(blob);
    let model = Model::parse(blob.bytes()).expect("parse");
    let meta = *model.meta();
    let frame_len = meta.input_height as usize * meta.input_width as usize * 3;
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, dsn_core::as_bytes_mut(&mut arena)).expect("executor");
    let mut out = vec![];
    for (t, frame) in rgb.chunks_exact(frame_len).enumerate() {
        if resets.contains(&t) {
            exec.reset_state();
        }
        dsn_quantize::step_rgb8(&mut exec, frame).unwrap();
        out.push(tensors.iter().map(|c| exec.tensor_bytes(c.index).unwrap().to_vec()).collect());
    }
    out
}

/// The Python interpreter for the simulator: `$DSN_PYTHON`, else `python3`.
pub fn python() -> String {
    std::env::var("DSN_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Path of the simulator.
pub fn simulator() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../reference/dsn_sim_numpy.py")
}

/// The simulator's version (`dsn_sim_numpy.py --version`). Panics with the install command when
/// the interpreter cannot run it (no numpy).
pub fn simulator_version() -> String {
    let out = Command::new(python()).arg(simulator()).arg("--version").output().expect("run python");
    assert!(
        out.status.success(),
        "`{} {} --version` failed (numpy missing? `python3 -m pip install -r reference/requirements-ci.txt`, or set DSN_PYTHON):\n{}",
        python(),
        simulator().display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

/// Runs the simulator on a case in a fresh temporary folder: per frame, the bytes of every compared
/// tensor, split as [`compared`] says.
pub fn run_numpy(tag: &str, blob: &[u8], rgb: &[u8], resets: &[usize]) -> Vec<Vec<Vec<u8>>> {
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
    let tensors = compared(blob);
    let per_frame: usize = tensors.iter().map(|t| t.len).sum();
    let (h, w) = dims(blob);
    let n = rgb.len() / (h * w * 3);
    assert_eq!(bytes.len(), per_frame * n, "{tag}: the simulator wrote {} bytes, expected {n} frames of {per_frame}", bytes.len());
    let mut at = 0;
    (0..n)
        .map(|_| {
            tensors
                .iter()
                .map(|t| {
                    let b = bytes[at..at + t.len].to_vec();
                    at += t.len;
                    b
                })
                .collect()
        })
        .collect()
}

/// The digests of one case: its blob's CRC-32 and, per frame and compared tensor, (name, length,
/// CRC-32).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CaseDigests {
    /// CRC-32 of the whole blob file.
    pub blob_crc: u32,
    /// Number of frames.
    pub frames: usize,
    /// Reset frames.
    pub resets: Vec<usize>,
    /// `[frame][tensor]` = (tensor name, byte length, CRC-32).
    pub tensors: Vec<Vec<(String, usize, u32)>>,
}

/// Digests of a run (from [`run_rust`] or [`run_numpy`]).
pub fn digest(case: &Case, blob: &[u8], run: &[Vec<Vec<u8>>]) -> CaseDigests {
    let names = compared(blob);
    CaseDigests {
        blob_crc: dsn_core::crc32::crc32(blob),
        frames: run.len(),
        resets: case.resets.to_vec(),
        tensors: run
            .iter()
            .map(|frame| frame.iter().zip(&names).map(|(b, t)| (t.name.clone(), b.len(), dsn_core::crc32::crc32(b))).collect())
            .collect(),
    }
}

/// A digest file: the simulator's version and the digests of each case by name.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DigestFile {
    /// `dsn_sim_numpy.py --version` of the simulator that computed the digests.
    pub simulator: String,
    /// Digests per case name.
    pub cases: BTreeMap<String, CaseDigests>,
}

impl DigestFile {
    /// The file's text (what is committed).
    pub fn render(&self) -> String {
        let mut s = String::new();
        s.push_str("# Digests of the numpy simulator's outputs (reference/dsn_sim_numpy.py) for the bit-exact cases\n");
        s.push_str("# of tests/src/numpy_cases.rs: per case, the CRC-32 of its blob; per frame and tensor, the byte\n");
        s.push_str("# length and CRC-32 (zlib's) of the tensor as stored. Written by numpy, never by the engine:\n");
        s.push_str("#   DSN_BLESS=1 cargo test -p dsn-tests --test bit_exact -- --ignored numpy_regenerates\n");
        s.push_str(&format!("simulator {}\n", self.simulator));
        for (name, c) in &self.cases {
            let resets: Vec<String> = c.resets.iter().map(|r| r.to_string()).collect();
            s.push_str(&format!("case {name} blob_crc32 {:08x} frames {} resets {}\n", c.blob_crc, c.frames, if resets.is_empty() { "-".into() } else { resets.join(",") }));
            for (t, frame) in c.tensors.iter().enumerate() {
                for (tensor, len, crc) in frame {
                    s.push_str(&format!("{name} {t} {tensor} {len} {crc:08x}\n"));
                }
            }
        }
        s
    }

    /// Parses the file's text; an error names the line.
    pub fn parse(text: &str) -> Result<DigestFile, String> {
        let mut file = DigestFile::default();
        for (k, line) in text.lines().enumerate() {
            let bad = |why: &str| format!("numpy_digests.txt line {}: {why}: {line:?}", k + 1);
            let line_t = line.trim();
            if line_t.is_empty() || line_t.starts_with('#') {
                continue;
            }
            let w: Vec<&str> = line_t.split_whitespace().collect();
            match w[0] {
                "simulator" => file.simulator = w[1..].join(" "),
                "case" => {
                    if w.len() != 8 || w[2] != "blob_crc32" || w[4] != "frames" || w[6] != "resets" {
                        return Err(bad("expected `case NAME blob_crc32 HEX frames N resets I,J`"));
                    }
                    let blob_crc = u32::from_str_radix(w[3], 16).map_err(|_| bad("blob CRC"))?;
                    let frames = w[5].parse().map_err(|_| bad("frame count"))?;
                    let resets = if w[7] == "-" { vec![] } else { w[7].split(',').map(|r| r.parse().map_err(|_| bad("reset"))).collect::<Result<_, _>>()? };
                    file.cases.insert(w[1].to_string(), CaseDigests { blob_crc, frames, resets, tensors: vec![vec![]; frames] });
                }
                name => {
                    if w.len() != 5 {
                        return Err(bad("expected `CASE FRAME TENSOR LEN CRC`"));
                    }
                    let c = file.cases.get_mut(name).ok_or_else(|| bad("digest before its case line"))?;
                    let t: usize = w[1].parse().map_err(|_| bad("frame"))?;
                    let len = w[3].parse().map_err(|_| bad("length"))?;
                    let crc = u32::from_str_radix(w[4], 16).map_err(|_| bad("CRC"))?;
                    c.tensors.get_mut(t).ok_or_else(|| bad("frame beyond the case's count"))?.push((w[2].to_string(), len, crc));
                }
            }
        }
        Ok(file)
    }

    /// Reads a digest file.
    pub fn load(path: &Path) -> Result<DigestFile, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        DigestFile::parse(&text)
    }
}

/// Compares a case's digests with the committed ones; the error names the first differing frame and
/// tensor and the command that shows the first differing element.
pub fn check(name: &str, got: &CaseDigests, want: &CaseDigests, who: &str) -> Result<(), String> {
    let hint = format!("first differing element: cargo run --release -p dsn-tests --example numpy_diff -- {name}");
    if got.blob_crc != want.blob_crc {
        return Err(format!(
            "{name}: the case's blob has CRC-32 {:08x}, the digests were made for {:08x}: the model or the converter changed; \
             regenerate the digests with numpy (DSN_BLESS=1 cargo test -p dsn-tests --test bit_exact -- --ignored numpy_regenerates)",
            got.blob_crc, want.blob_crc
        ));
    }
    if got.frames != want.frames || got.resets != want.resets {
        return Err(format!("{name}: {} frames with resets {:?} against {} with {:?} committed", got.frames, got.resets, want.frames, want.resets));
    }
    for (t, (g, w)) in got.tensors.iter().zip(&want.tensors).enumerate() {
        if g.len() != w.len() {
            return Err(format!("{name}: frame {t}: {} tensors against {} committed", g.len(), w.len()));
        }
        for (a, b) in g.iter().zip(w) {
            if a != b {
                return Err(format!(
                    "{name}: frame {t}, tensor {}: {who} {} bytes CRC-32 {:08x}, numpy's committed {} bytes {:08x} ({hint})",
                    a.0, a.1, a.2, b.1, b.2
                ));
            }
        }
    }
    Ok(())
}

/// Element `i` of a stored tensor as text, by its dtype.
pub fn element(bytes: &[u8], dtype: DType, i: usize) -> String {
    let s = dtype.size();
    let b = &bytes[i * s..(i + 1) * s];
    match dtype {
        DType::I8 => format!("{}", b[0] as i8),
        DType::I16 => format!("{}", i16::from_le_bytes([b[0], b[1]])),
        DType::I32 => format!("{}", i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        DType::F16 => {
            let bits = u16::from_le_bytes([b[0], b[1]]);
            format!("{} ({bits:#06x})", half::f16::from_bits(bits))
        }
        DType::F32 => {
            let bits = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            format!("{} ({bits:#010x})", f32::from_bits(bits))
        }
    }
}
