//! Whole-network int8 on every kernel tier: the tiny model converted to int8 (calibrated on seeded
//! frames) runs 6 frames with its state carried, on every tier this CPU runs and split into 1 to 3
//! parts on the runtime's worker pool; disparity, pose and every state tensor must be the same
//! bytes as the scalar tier's on every frame, and the count of saturated cell elements the same; so
//! do the committed trained tiny and edge int8 blobs over 30 frames. Prints the tiers that ran.

use dsn_core::{Executor, Model, Parallel, Sequential, Tier};
use dsn_quantize::AlignedBlob;
use dsn_runtime::pool::WorkerPool;
use dsn_tests::{onnx, Rng};

fn frames(seed: u64, h: usize, w: usize, n: usize) -> Vec<Vec<u8>> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|t| {
            (0..h * w * 3)
                .map(|i| {
                    let (y, x) = (i / (3 * w), (i / 3) % w);
                    (((x + 3 * t) * 255 / w) as u8 / 2).wrapping_add((y * 255 / h) as u8 / 2) ^ (rng.byte() & 15)
                })
                .collect()
        })
        .collect()
}

/// Every output and state byte of every frame.
fn run(model: &Model<'_>, tier: Tier, par: &dyn Parallel, frames: &[Vec<u8>]) -> Vec<Vec<u8>> {
    let meta = *model.meta();
    let w = meta.input_width as usize;
    let mut arena = vec![dsn_core::Block64::default(); dsn_core::blocks_for(model.arena_len_for(par.parts()))];
    let mut exec = Executor::new(model, dsn_core::as_bytes_mut(&mut arena)).unwrap();
    exec.set_tier(tier).unwrap();
    assert_eq!(exec.tier(), tier);
    let mut out = Vec::new();
    for f in frames {
        for (y, row) in f.chunks_exact(3 * w).enumerate() {
            exec.write_input_row(y, row).unwrap();
        }
        exec.run_with(par).unwrap();
        let mut bytes = exec.tensor_bytes(meta.disparity_tensor as usize).unwrap().to_vec();
        bytes.extend_from_slice(exec.tensor_bytes(meta.pose_tensor as usize).unwrap());
        let mut state = vec![0u8; exec.state_len()];
        exec.snapshot_state(&mut state).unwrap();
        bytes.extend_from_slice(&state);
        // The cell saturations so far: summed over the update's bands, the same count as one part's.
        bytes.extend_from_slice(&exec.cell_saturations().to_le_bytes());
        out.push(bytes);
    }
    out
}

#[test]
fn int8_tiny_is_the_same_bytes_on_every_tier_and_part_count() {
    let path = onnx("tiny");
    let (h, w) = (192, 256);
    let calib: Vec<Vec<Vec<u8>>> = (0..2).map(|k| frames(300 + k, h, w, 4)).collect();
    let blob = dsn_quantize::convert_int8(&path, None, &calib).unwrap();
    let blob = AlignedBlob::from_bytes(&blob);
    let model = Model::parse(blob.bytes()).unwrap();
    assert_eq!((model.meta().input_height as usize, model.meta().input_width as usize), (h, w));
    let fr = frames(5, h, w, 6);
    let want = run(&model, Tier::Scalar, &Sequential, &fr);
    let pools = [WorkerPool::new(2), WorkerPool::new(3)];
    let tiers: Vec<Tier> = Tier::ALL.into_iter().filter(|t| t.available()).collect();
    println!("tiers: {:?}", tiers.iter().map(|t| t.name()).collect::<Vec<_>>());
    for &t in &tiers {
        let pars: [&dyn Parallel; 3] = [&Sequential, &pools[0], &pools[1]];
        for (k, par) in pars.into_iter().enumerate() {
            if t == Tier::Scalar && k > 0 {
                continue; // the scalar reference in bands is covered by the core's band tests
            }
            let got = run(&model, t, par, &fr);
            for (frame, (a, b)) in got.iter().zip(&want).enumerate() {
                assert!(a == b, "tier {t}, {} parts: frame {frame} differs from scalar", par.parts());
            }
        }
    }
}

/// The shipped trained int8 blobs (tiny and edge), 30 frames each with the state carried: every tier
/// and 1 or 2 parts give the scalar tier's bytes on every frame.
#[test]
fn committed_int8_blobs_are_the_same_bytes_on_every_tier_over_30_frames() {
    let pool = WorkerPool::new(2);
    let tiers: Vec<Tier> = Tier::ALL.into_iter().filter(|t| t.available()).collect();
    for preset in ["tiny", "edge"] {
        let blob = AlignedBlob::read(&dsn_tests::data_dir().join(format!("{preset}-int8.dsn"))).unwrap();
        let model = Model::parse(blob.bytes()).unwrap();
        let (h, w) = (model.meta().input_height as usize, model.meta().input_width as usize);
        let fr = frames(31, h, w, 30);
        let want = run(&model, Tier::Scalar, &Sequential, &fr);
        for &t in &tiers[1..] {
            let pars: [&dyn Parallel; 2] = [&Sequential, &pool];
            for par in pars {
                let got = run(&model, t, par, &fr);
                for (frame, (a, b)) in got.iter().zip(&want).enumerate() {
                    assert!(a == b, "{preset}: tier {t}, {} parts: frame {frame} differs from scalar", par.parts());
                }
            }
        }
        println!("{preset}-int8: 30 frames equal on tiers {:?} with 1 and 2 parts", tiers.iter().map(|t| t.name()).collect::<Vec<_>>());
    }
}
