//! The committed quantized blobs are what the documented commands make: the f16 blobs equal a fresh
//! conversion of the committed ONNX models, and the tiny int8 blob equals a fresh calibration over
//! the validation split (rendered here as reference/make_data.sh renders it) with the estimator the
//! README names. (The edge int8 blob comes from the same command; calibrating edge takes minutes, so
//! it is checked by the accuracy and bit-exact suites rather than rebuilt here.)

use dsn_quantize::{convert, AlignedBlob, TargetPrecision};
use dsn_tests::{data_dir, onnx, render_split, split_seeds, temp_dir, Split};

/// The estimator the committed int8 blobs were calibrated with.
const ESTIMATOR: &str = "mse";

fn committed(name: &str) -> Vec<u8> {
    let path = data_dir().join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn f16_blobs_equal_a_fresh_conversion() {
    for preset in ["tiny", "edge"] {
        let fresh = convert(&onnx(preset), TargetPrecision::F16, None).unwrap();
        assert!(fresh == committed(&format!("{preset}-f16.dsn")), "tests/data/{preset}-f16.dsn is stale: rerun the conversion in README.md");
    }
}

#[test]
fn tiny_int8_blob_equals_a_fresh_calibration() {
    let dir = render_split(&temp_dir("calib-val"), &split_seeds(Split::Val));
    let graph = dsn_quantize::onnx_import::import(&onnx("tiny"), None).unwrap();
    let [h, w, _] = graph.tensors[graph.input].shape;
    let spec = dsn_quantize::calib::InputSpec { height: h, width: w, intrinsics: Some(graph.intrinsics) };
    let (seqs, summary) = dsn_quantize::calib::read_calibration_dir(&dir, spec).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!((summary.sequences, summary.frames), (4, 240));
    let cal = dsn_quantize::int8::calibrate_with(&graph, &seqs, ESTIMATOR.parse().unwrap(), false).unwrap();
    let parts = dsn_quantize::int8::quantize_corrected(&graph, &cal, &seqs, false).unwrap();
    let fresh = dsn_quantize::int8::write_parts(&graph, &parts, false).unwrap();
    assert!(fresh == committed("tiny-int8.dsn"), "tests/data/tiny-int8.dsn is stale: rerun the calibration in README.md");
    let blob = AlignedBlob::from_bytes(&fresh);
    dsn_core::Model::parse(blob.bytes()).unwrap();
}
