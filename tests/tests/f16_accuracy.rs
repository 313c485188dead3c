//! What f16 costs: the f16 engine against the f32 reference on the same RGB8 frames, both carrying
//! their own ConvLSTM state. Figures are printed; the bounds are loose guards against a broken f16
//! path (a wrong rounding or order shows up as an error orders of magnitude above them), not accuracy
//! targets (those come from the trained models; see docs/numerics.md).

use dsn_core::Model;
use dsn_quantize::{convert, AlignedBlob, TargetPrecision};
use dsn_tests::{blob_frames, onnx, run_blob, stray};

fn check(preset: &str, n: usize, bound: f32) {
    let path = onnx(preset);
    let f32_blob = convert(&path, TargetPrecision::F32, None).unwrap();
    let f16_blob = convert(&path, TargetPrecision::F16, None).unwrap();
    let m = AlignedBlob::from_bytes(&f32_blob);
    let meta = *Model::parse(m.bytes()).unwrap().meta();
    let fr = blob_frames(77, meta.input_height as usize, meta.input_width as usize, n);
    let ((a, _), (b, _)) = (run_blob(&f32_blob, &fr), run_blob(&f16_blob, &fr));
    let st = stray(&b, &a);
    let (d, p, s) = (st.disparity, st.pose, st.state);
    println!("{preset} f16 vs f32 over {n} frames: disparity max rel {d:.3e}, mean |rel| {:.3e}; pose {p:.3e}; state {s:.3e}", st.mean_abs_rel);
    assert!(d < bound && p < bound && s < bound, "{preset}: f16 strays from f32 (disparity {d:e}, pose {p:e}, state {s:e})");
}

#[test]
fn tiny_f16_close_to_f32() {
    check("tiny", 10, 2e-2);
}

#[test]
fn edge_f16_close_to_f32() {
    check("edge", 5, 2e-2);
}
