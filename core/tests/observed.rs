//! `Executor::run_observed` calls back once per layer, in order, and computes the bits of `run`.

use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Executor, Model, Sequential};

fn load(name: &str) -> (Vec<Block64>, usize) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(name);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut blocks = vec![Block64::default(); blocks_for(bytes.len())];
    as_bytes_mut(&mut blocks)[..bytes.len()].copy_from_slice(&bytes);
    (blocks, bytes.len())
}

fn outputs(exec: &Executor<'_, '_>) -> Vec<u8> {
    let meta = *exec.model().meta();
    let mut out = exec.tensor_bytes(meta.disparity_tensor as usize).unwrap().to_vec();
    out.extend_from_slice(exec.tensor_bytes(meta.pose_tensor as usize).unwrap());
    let mut state = vec![0u8; exec.state_len()];
    exec.snapshot_state(&mut state).unwrap();
    out.extend_from_slice(&state);
    out
}

#[test]
fn observed_run_calls_back_per_layer_and_matches_run() {
    for name in ["tiny-int8.dsn", "tiny-f16.dsn"] {
        let (blob, len) = load(name);
        let model = Model::parse(&as_bytes(&blob)[..len]).unwrap();
        let mut arena_a = vec![Block64::default(); blocks_for(model.arena_len())];
        let mut arena_b = vec![Block64::default(); blocks_for(model.arena_len())];
        let mut a = Executor::new(&model, as_bytes_mut(&mut arena_a)).unwrap();
        let mut b = Executor::new(&model, as_bytes_mut(&mut arena_b)).unwrap();
        let meta = *model.meta();
        for frame in 0..3u8 {
            for y in 0..meta.input_height as usize {
                let row: Vec<u8> = (0..3 * meta.input_width as usize).map(|x| (x as u8).wrapping_mul(31) ^ (y as u8) ^ frame).collect();
                a.write_input_row(y, &row).unwrap();
                b.write_input_row(y, &row).unwrap();
            }
            a.run().unwrap();
            let mut seen = Vec::new();
            b.run_observed(&Sequential, &mut |i| seen.push(i)).unwrap();
            assert_eq!(seen, (0..model.layer_count()).collect::<Vec<_>>(), "{name}: one callback per layer, in order");
            assert!(outputs(&a) == outputs(&b), "{name}: frame {frame}: run_observed left other bytes than run");
        }
    }
}
