//! The float reference check: the core's f32 path against tract running the same ONNX, over a
//! 20-frame sequence with the ConvLSTM state carried frame to frame on both sides (each side feeds
//! back its own state). On every frame, disparity, pose and every state tensor must agree within a
//! normwise relative error (`dsn_tests::rel_err`) of 1e-4.

use dsn_core::{Executor, Model};
use dsn_quantize::{convert, AlignedBlob, TargetPrecision};
use dsn_tests::{chw_to_hwc, hwc_to_chw, onnx, rel_err, Rng};
use tract_onnx::prelude::*;

const FRAMES: usize = 20;
const TOLERANCE: f32 = 1e-4;

/// A smooth random image in [0, 1], `[H, W, 3]`: a few blobs plus noise, changing with the frame.
fn frame_image(rng: &mut Rng, h: usize, w: usize, t: usize) -> Vec<f32> {
    let mut img = vec![0f32; h * w * 3];
    let blobs: Vec<(f32, f32, f32, [f32; 3])> =
        (0..6).map(|_| (rng.unit() * w as f32, rng.unit() * h as f32, 10.0 + rng.unit() * 40.0, [rng.unit(), rng.unit(), rng.unit()])).collect();
    let shift = t as f32 * 2.0;
    for y in 0..h {
        for x in 0..w {
            for ch in 0..3 {
                let mut v = 0.15;
                for &(bx, by, r, col) in &blobs {
                    let d2 = ((x as f32 - bx - shift).powi(2) + (y as f32 - by).powi(2)) / (r * r);
                    v += col[ch] * (-d2).exp();
                }
                img[(y * w + x) * 3 + ch] = (v + 0.05 * rng.unit()).clamp(0.0, 1.0);
            }
        }
    }
    img
}

struct Worst {
    disparity: f32,
    pose: f32,
    state: f32,
}

fn check(preset: &str) -> Worst {
    let path = onnx(preset);
    let blob = AlignedBlob::from_bytes(&convert(&path, TargetPrecision::F32, None).expect("convert"));
    let model = Model::parse(blob.bytes()).expect("parse");
    let mut arena = aligned_arena(model.arena_len());
    let mut exec = Executor::new(&model, dsn_core::as_bytes_mut(&mut arena)).expect("executor");

    let tract = tract_onnx::onnx().model_for_path(&path).unwrap().into_optimized().unwrap().into_runnable().unwrap();
    let meta = *model.meta();
    let (h, w) = (meta.input_height as usize, meta.input_width as usize);
    let n_states = meta.state_count as usize;
    // tract's state, NCHW, starting at zero like the core's.
    let mut state_shapes = vec![];
    let mut tract_state: Vec<Tensor> = vec![];
    for k in 0..n_states {
        let t = model.tensor(model.state_tensor(k).unwrap()).unwrap();
        let (sh, sw, c) = t.hwc();
        assert_eq!(model.tensor_name(model.state_tensor(k).unwrap()), format!("lstm{}_{}", k / 2, if k % 2 == 0 { "h" } else { "c" }));
        state_shapes.push((c, sh, sw));
        tract_state.push(Tensor::zero::<f32>(&[1, c, sh, sw]).unwrap());
    }
    let mut rng = Rng::new(0x5eed ^ preset.len() as u64);
    let mut worst = Worst { disparity: 0.0, pose: 0.0, state: 0.0 };
    for t in 0..FRAMES {
        let img = frame_image(&mut rng, h, w, t);
        exec.input_f32_mut().unwrap().copy_from_slice(&img);
        exec.run().unwrap();

        let mut inputs: TVec<TValue> = tvec![tract_ndarray::Array4::from_shape_vec((1, 3, h, w), hwc_to_chw(&img, 3, h, w)).unwrap().into_tensor().into()];
        inputs.extend(tract_state.iter().map(|s| s.clone().into()));
        let outs = tract.run(inputs).unwrap();
        assert_eq!(outs.len(), 2 + n_states);

        let disp_ref = outs[0].as_slice::<f32>().unwrap();
        let disp = exec.disparity().unwrap();
        let e = rel_err(disp.as_f32().unwrap(), disp_ref);
        assert!(e <= TOLERANCE, "{preset} frame {t}: disparity relative error {e:e}");
        worst.disparity = worst.disparity.max(e);
        // Random weights must still give a disparity map with structure, or the check proves little.
        let (lo, hi) = disp_ref.iter().fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        assert!(hi - lo > 1e-3, "{preset} frame {t}: disparity is flat ({lo}..{hi})");

        let pose_ref = outs[1].as_slice::<f32>().unwrap();
        let e = rel_err(&exec.pose().unwrap(), pose_ref);
        assert!(e <= TOLERANCE, "{preset} frame {t}: pose relative error {e:e} ({:?} vs {pose_ref:?})", exec.pose().unwrap());
        worst.pose = worst.pose.max(e);

        for k in 0..n_states {
            let (c, sh, sw) = state_shapes[k];
            let want = chw_to_hwc(outs[2 + k].as_slice::<f32>().unwrap(), c, sh, sw);
            let got = exec.state_tensor(k).unwrap();
            let e = rel_err(got.as_f32().unwrap(), &want);
            assert!(e <= TOLERANCE, "{preset} frame {t}: state {k} relative error {e:e}");
            worst.state = worst.state.max(e);
        }
        tract_state = outs[2..].iter().map(|v| v.clone().into_tensor()).collect();
    }
    // The sequence must exercise the state: frame-20 state differs from a fresh start.
    let final_h0: Vec<f32> = exec.state_tensor(0).unwrap().as_f32().unwrap().to_vec();
    assert!(final_h0.iter().any(|&v| v.abs() > 1e-3), "{preset}: state stayed at zero");
    println!("{preset}: max relative error over {FRAMES} frames: disparity {:.3e}, pose {:.3e}, state {:.3e}", worst.disparity, worst.pose, worst.state);
    worst
}

fn aligned_arena(bytes: usize) -> Vec<dsn_core::Block64> {
    vec![dsn_core::Block64::default(); dsn_core::blocks_for(bytes)]
}

#[test]
fn tiny_matches_tract_over_20_frames() {
    check("tiny");
}

#[test]
fn edge_matches_tract_over_20_frames() {
    check("edge");
}
