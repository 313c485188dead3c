//! What the core's integration tests share: the committed blobs, a seeded multi-frame run that
//! returns every frame's output and state bytes, and the host's CPU flags.
#![allow(dead_code)] // each test binary uses its own part

pub mod calls;

use dsn_blob::Rng;
use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Executor, Model, Tier};

/// A file of `tests/data`.
pub fn data(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(name)
}

/// A committed blob in 64-byte aligned blocks, with its length in bytes.
pub fn load(name: &str) -> (Vec<Block64>, usize) {
    let bytes = std::fs::read(data(name)).unwrap_or_else(|e| panic!("tests/data/{name}: {e}"));
    let mut blocks = vec![Block64::default(); blocks_for(bytes.len())];
    as_bytes_mut(&mut blocks)[..bytes.len()].copy_from_slice(&bytes);
    (blocks, bytes.len())
}

/// The bytes a step leaves for the caller: disparity, pose, then the state snapshot.
pub fn outputs(exec: &Executor<'_, '_>) -> Vec<u8> {
    let meta = *exec.model().meta();
    let mut out = exec.tensor_bytes(meta.disparity_tensor as usize).unwrap().to_vec();
    assert!(!out.is_empty());
    out.extend_from_slice(exec.tensor_bytes(meta.pose_tensor as usize).unwrap());
    let mut state = vec![0u8; exec.state_len()];
    exec.snapshot_state(&mut state).unwrap();
    out.extend_from_slice(&state);
    out
}

/// [`outputs`] after each of `frames` steps of `blob` on `tier`, from a reset state, on seeded
/// RGB8 input: a gradient moving 3 pixels a frame plus noise (structure for the network, different
/// every frame).
pub fn run_frames(blob: &str, frames: usize, tier: Tier) -> Vec<Vec<u8>> {
    run_frames_with(blob, frames, tier, &dsn_core::Sequential)
}

/// [`run_frames`] with the layers split through `par` (`Executor::run_with`).
#[allow(dead_code)]
pub fn run_frames_with(blob: &str, frames: usize, tier: Tier, par: &dyn dsn_core::Parallel) -> Vec<Vec<u8>> {
    let (blocks, len) = load(blob);
    let model = Model::parse(&as_bytes(&blocks)[..len]).expect("valid blob");
    let mut arena = vec![Block64::default(); blocks_for(model.arena_len_for(par.parts()))];
    let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
    exec.set_tier(tier).unwrap();
    let (h, w) = (model.meta().input_height as usize, model.meta().input_width as usize);
    let mut rng = Rng::xorshift(0x9e37_79b9_7f4a_7c15);
    let mut row = vec![0u8; 3 * w];
    let mut out = vec![];
    for t in 0..frames {
        for y in 0..h {
            for (x, px) in row.chunks_exact_mut(3).enumerate() {
                let state = rng.next_u64();
                let base = ((x + 3 * t) * 255 / w) as u8 / 2 + (y * 255 / h) as u8 / 3;
                for (c, v) in px.iter_mut().enumerate() {
                    *v = base.wrapping_add((state >> (8 * c)) as u8 & 31);
                }
            }
            exec.write_input_row(y, &row).unwrap();
        }
        exec.run_with(par).unwrap();
        out.push(outputs(&exec));
    }
    out
}

/// The `flags` of `/proc/cpuinfo` on x86-64 (empty elsewhere or when unreadable).
pub fn cpuinfo_flags() -> Vec<String> {
    if !cfg!(target_arch = "x86_64") {
        return vec![];
    }
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("flags")).map(|l| l.split_whitespace().map(str::to_owned).collect()))
        .unwrap_or_default()
}
