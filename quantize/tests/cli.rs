//! The `dsn-quantize` CLI end to end: convert, inspect, and failures that leave nothing behind.

use std::path::PathBuf;
use std::process::Command;

fn exe() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dsn-quantize"))
}

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(name)
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsn-quantize-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn convert_then_inspect_tiny() {
    let out = tmp("tiny.dsn");
    let st = exe().args(["convert", data("tiny.onnx").to_str().unwrap(), "-o", out.to_str().unwrap(), "--precision", "f32"]).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let committed = std::fs::read(data("tiny.dsn")).unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), committed, "tests/data/tiny.dsn is stale: regenerate it from tiny.onnx");
    let st = exe().args(["inspect", out.to_str().unwrap()]).output().unwrap();
    assert!(st.status.success());
    let text = String::from_utf8(st.stdout).unwrap();
    // Parameter and MAC counts from the PyTorch reference (reference/model.py count(), written into
    // the ONNX metadata by export.py); the persistent arena is the cells' h and c in f32.
    let (params, macs) = reference_counts("tiny.onnx");
    let graph = dsn_quantize::onnx_import::import(&data("tiny.onnx"), None).unwrap();
    let (persistent, layers) = (persistent_f32_bytes(&graph), graph.layers.len());
    for needle in [format!("layers      {layers}"), format!("parameters  {params}"), format!("MACs/frame  {macs}"), "conv_lstm".into(), "disparity_head".into(), "pose_head".into(), format!("arena       persistent {persistent} bytes")] {
        assert!(text.contains(&needle), "inspect output lacks '{needle}':\n{text}");
    }
    assert_eq!(text.matches("conv_lstm").count(), 3);
}

/// `dsn.params` and `dsn.macs` of a committed ONNX model: what PyTorch counted at export.
fn reference_counts(name: &str) -> (u64, u64) {
    let meta = dsn_quantize::onnx_import::metadata(&data(name)).unwrap();
    let get = |key: &str| -> u64 {
        let v = meta.iter().find(|(k, _)| k == key).unwrap_or_else(|| panic!("{name}: no {key} metadata"));
        v.1.parse().unwrap_or_else(|e| panic!("{name}: {key} '{}': {e}", v.1))
    };
    let (params, macs) = (get("dsn.params"), get("dsn.macs"));
    assert!(params > 100_000 && macs > 10_000_000, "{name}: implausible counts {params}, {macs}");
    (params, macs)
}

/// The bytes of a model's ConvLSTM state (h and c of every cell) in f32, from its imported graph.
fn persistent_f32_bytes(g: &dsn_quantize::ir::Graph) -> usize {
    assert_eq!(g.states.len(), 6, "three cells, h and c each");
    g.states.iter().map(|&t| g.tensors[t].shape.iter().product::<usize>() * 4).sum()
}

#[test]
fn edge_blob_is_current() {
    let out = tmp("edge.dsn");
    let st = exe().args(["convert", data("edge.onnx").to_str().unwrap(), "-o", out.to_str().unwrap()]).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(data("edge.dsn")).unwrap(), "tests/data/edge.dsn is stale");
    let text = String::from_utf8(exe().args(["inspect", out.to_str().unwrap()]).output().unwrap().stdout).unwrap();
    let (params, macs) = reference_counts("edge.onnx");
    assert!(text.contains(&format!("parameters  {params}")), "{text}");
    assert!(text.contains(&format!("MACs/frame  {macs}")), "{text}");
}

#[test]
fn failures_write_nothing() {
    let out = tmp("never.dsn");
    let st = exe().args(["convert", "/nonexistent.onnx", "-o", out.to_str().unwrap()]).output().unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("/nonexistent.onnx"));
    let garbage = tmp("garbage.onnx");
    std::fs::write(&garbage, b"\x08\x01\x12\x04junk").unwrap();
    let st = exe().args(["convert", garbage.to_str().unwrap(), "-o", out.to_str().unwrap()]).output().unwrap();
    assert!(!st.status.success());
    assert!(!out.exists());
    let st = exe().args(["convert", data("tiny.onnx").to_str().unwrap(), "-o", out.to_str().unwrap(), "--precision", "int8"]).output().unwrap();
    assert!(!st.status.success(), "int8 without --calib must fail");
    assert!(String::from_utf8_lossy(&st.stderr).contains("--calib"));
    assert!(!out.exists());
    // An empty calibration folder, and a wrong estimator: clear errors, nothing written.
    let empty = tmp("empty-calib");
    let _ = std::fs::remove_dir_all(&empty);
    std::fs::create_dir_all(&empty).unwrap();
    let tiny = data("tiny.onnx");
    let st = exe().args(["convert", tiny.to_str().unwrap(), "-o", out.to_str().unwrap(), "--precision", "int8", "--calib", empty.to_str().unwrap()]).output().unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("holds no sequences"), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(!out.exists());
    let st = exe().args(["convert", tiny.to_str().unwrap(), "-o", out.to_str().unwrap(), "--precision", "int8", "--calib", empty.to_str().unwrap(), "--estimator", "median"]).output().unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("unknown range estimator"));
    assert!(!out.exists());
    let st = exe().args(["verify", data("tiny.dsn").to_str().unwrap(), "--onnx", tiny.to_str().unwrap(), "--data", empty.to_str().unwrap()]).output().unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("holds no sequences"));
    let st = exe().args(["inspect", garbage.to_str().unwrap()]).output().unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("truncated") || String::from_utf8_lossy(&st.stderr).contains("magic"));
}

#[test]
fn rust_consts_state_the_blob_sizes() {
    let out = tmp("tiny-consts.dsn");
    let rs = tmp("tiny-consts.rs");
    let st = exe()
        .args(["convert", data("tiny.onnx").to_str().unwrap(), "-o", out.to_str().unwrap(), "--precision", "f32", "--rust-consts", rs.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let blob = std::fs::read(&out).unwrap();
    let text = std::fs::read_to_string(&rs).unwrap();
    let konst = |name: &str| -> String {
        let line = text.lines().find(|l| l.contains(&format!("const {name}:"))).unwrap_or_else(|| panic!("no {name} in:\n{text}"));
        line.rsplit("= ").next().unwrap().trim_end_matches(';').to_string()
    };
    assert_eq!(konst("BLOB_BYTES"), blob.len().to_string());
    assert_eq!(konst("BLOB_CRC32"), format!("0x{:08x}", dsn_core::crc32::crc32(&blob)));
    assert_eq!(konst("PERSISTENT_BYTES"), persistent_f32_bytes(&dsn_quantize::onnx_import::import(&data("tiny.onnx"), None).unwrap()).to_string());
    let (p, s, t): (usize, usize, usize) = (konst("PERSISTENT_BYTES").parse().unwrap(), konst("SCRATCH_BYTES").parse().unwrap(), konst("TENSOR_ARENA_BYTES").parse().unwrap());
    assert!(t >= p + s && t < p + s + 64, "tensors {t} against persistent {p} + scratch {s}");
}

/// The firmware includes data/micro-int8.rs for data/micro-int8.dsn: the two must not drift apart.
#[test]
fn firmware_consts_match_its_blob() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware/data");
    let bytes = std::fs::read(dir.join("micro-int8.dsn")).unwrap();
    let blob = dsn_quantize::AlignedBlob::from_bytes(&bytes);
    let m = dsn_core::Model::parse(blob.bytes()).unwrap();
    let want = dsn_quantize::inspect::rust_consts(&m, blob.bytes(), "micro-int8.dsn");
    assert_eq!(std::fs::read_to_string(dir.join("micro-int8.rs")).unwrap(), want, "firmware/data/micro-int8.rs is stale: rerun firmware/make-data.sh");
}
