//! What int8 costs: the int8 engine (calibrated with min/max over other seeded sequences) against the
//! f32 reference on the same RGB8 frames, both carrying their own ConvLSTM state; also how often the
//! int8 cell state saturates. Figures are printed; the bounds are loose guards against a broken int8
//! path, not the accuracy targets (those come from the trained models).

use dsn_core::{Executor, Model};
use dsn_quantize::{convert, AlignedBlob, TargetPrecision};
use dsn_tests::{onnx, rel_err, Rng};

struct Run {
    disparity: Vec<Vec<f32>>,
    pose: Vec<[f32; 6]>,
    states: Vec<Vec<Vec<f32>>>,
}

fn run(blob: &[u8], frames: &[Vec<u8>]) -> (Run, u64) {
    let blob = AlignedBlob::from_bytes(blob);
    let model = Model::parse(blob.bytes()).unwrap();
    let meta = *model.meta();
    let w = meta.input_width as usize;
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(model.arena_len())];
    let mut exec = Executor::new(&model, dsn_core::as_bytes_mut(&mut arena)).unwrap();
    let mut r = Run { disparity: vec![], pose: vec![], states: vec![] };
    for f in frames {
        for (y, row) in f.chunks_exact(3 * w).enumerate() {
            exec.write_input_row(y, row).unwrap();
        }
        exec.run().unwrap();
        let view = |v: dsn_core::TensorView<'_>| (0..v.len()).map(|i| v.get(i).unwrap()).collect::<Vec<f32>>();
        r.disparity.push(view(exec.disparity().unwrap()));
        r.pose.push(exec.pose().unwrap());
        r.states.push((0..meta.state_count as usize).map(|k| view(exec.state_tensor(k).unwrap())).collect());
    }
    (r, exec.cell_saturations())
}

fn frames(seed: u64, h: usize, w: usize, n: usize) -> Vec<Vec<u8>> {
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

fn check(preset: &str, n: usize, bound: f32) {
    let path = onnx(preset);
    let f32_blob = convert(&path, TargetPrecision::F32, None).unwrap();
    let m = AlignedBlob::from_bytes(&f32_blob);
    let meta = *Model::parse(m.bytes()).unwrap().meta();
    let (h, w) = (meta.input_height as usize, meta.input_width as usize);
    let calib: Vec<Vec<Vec<u8>>> = (0..3).map(|k| frames(200 + k, h, w, 8)).collect();
    let q_blob = dsn_quantize::convert_int8(&path, None, &calib).unwrap();
    let fr = frames(77, h, w, n);
    let ((a, _), (b, saturations)) = (run(&f32_blob, &fr), run(&q_blob, &fr));
    let (mut d, mut p, mut s) = (0f32, 0f32, 0f32);
    let mut mean_abs_rel = 0f64;
    for t in 0..n {
        d = d.max(rel_err(&b.disparity[t], &a.disparity[t]));
        p = p.max(rel_err(&b.pose[t], &a.pose[t]));
        for (x, y) in b.states[t].iter().zip(&a.states[t]) {
            s = s.max(rel_err(x, y));
        }
        mean_abs_rel += b.disparity[t].iter().zip(&a.disparity[t]).map(|(x, y)| ((x - y) / y).abs() as f64).sum::<f64>() / a.disparity[t].len() as f64;
    }
    mean_abs_rel /= n as f64;
    println!("{preset} int8 vs f32 over {n} frames: disparity max rel {d:.3e}, mean |rel| {mean_abs_rel:.3e}; pose {p:.3e}; state {s:.3e}; cell saturations {saturations}");
    assert!(d < bound, "{preset}: int8 disparity strays from f32 ({d:e}; pose {p:e}, state {s:e})");
}

#[test]
fn tiny_int8_close_to_f32() {
    check("tiny", 10, 0.25);
}
