//! What int8 costs: the int8 engine (calibrated with min/max over other seeded sequences) against the
//! f32 reference on the same RGB8 frames, both carrying their own ConvLSTM state; also how often the
//! int8 cell state saturates. Figures are printed; the bounds are loose guards against a broken int8
//! path, not the accuracy targets (those come from the trained models).

use dsn_core::Model;
use dsn_quantize::{convert, AlignedBlob, TargetPrecision};
use dsn_tests::{blob_frames, onnx, run_blob, stray};

fn check(preset: &str, n: usize, bound: f32) {
    let path = onnx(preset);
    let f32_blob = convert(&path, TargetPrecision::F32, None).unwrap();
    let m = AlignedBlob::from_bytes(&f32_blob);
    let meta = *Model::parse(m.bytes()).unwrap().meta();
    let (h, w) = (meta.input_height as usize, meta.input_width as usize);
    let calib: Vec<Vec<Vec<u8>>> = (0..3).map(|k| blob_frames(200 + k, h, w, 8)).collect();
    let q_blob = dsn_quantize::convert_int8(&path, None, &calib).unwrap();
    let fr = blob_frames(77, h, w, n);
    let ((a, _), (b, saturations)) = (run_blob(&f32_blob, &fr), run_blob(&q_blob, &fr));
    let st = stray(&b, &a);
    let (d, p, s) = (st.disparity, st.pose, st.state);
    println!("{preset} int8 vs f32 over {n} frames: disparity max rel {d:.3e}, mean |rel| {:.3e}; pose {p:.3e}; state {s:.3e}; cell saturations {saturations}", st.mean_abs_rel);
    assert!(d < bound, "{preset}: int8 strays from f32 ({d:e}; pose {p:e}, state {s:e})");
}

#[test]
fn tiny_int8_close_to_f32() {
    check("tiny", 10, 0.25);
}
