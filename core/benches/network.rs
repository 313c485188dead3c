//! Whole-network step time of the core on the committed blobs (and `tests/data/paper.dsn` when
//! `reference/make_paper.sh` has made it): median over repeated steps after a warm-up, one thread.
//!
//!     cargo bench -p dsn-core --bench network [-- FRAMES]

use std::path::PathBuf;
use std::time::Instant;

use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Executor, Model};

/// Reads a file into 64-byte aligned blocks; returns them with the file's length.
fn read_aligned(path: &std::path::Path) -> std::io::Result<(Vec<Block64>, usize)> {
    let bytes = std::fs::read(path)?;
    let mut blocks = vec![Block64::default(); blocks_for(bytes.len())];
    as_bytes_mut(&mut blocks)[..bytes.len()].copy_from_slice(&bytes);
    Ok((blocks, bytes.len()))
}

/// A uniform value in [0, 1) from a xorshift state.
fn unit(state: &mut u64) -> f32 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

fn main() {
    let frames: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(10);
    println!("{:<8} {:>10} {:>12} {:>12} {:>10}", "preset", "GMAC", "median ms", "min ms", "GMAC/s");
    for preset in ["tiny", "edge", "paper"] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../tests/data/{preset}.dsn"));
        let Ok((blob, len)) = read_aligned(&path) else {
            println!("{preset:<8} (no {}; see reference/make_paper.sh)", path.display());
            continue;
        };
        let model = Model::parse(&as_bytes(&blob)[..len]).expect("valid blob");
        let mut arena = vec![Block64::default(); blocks_for(model.arena_len())];
        let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
        let mut rng = 7u64;
        for v in exec.input_f32_mut().unwrap() {
            *v = unit(&mut rng);
        }
        exec.run().unwrap(); // warm-up
        let mut times: Vec<f64> = (0..frames)
            .map(|_| {
                let t = Instant::now();
                exec.run().unwrap();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        times.sort_by(f64::total_cmp);
        let gmac = model.macs() as f64 / 1e9;
        let median = times[times.len() / 2];
        println!("{preset:<8} {gmac:>10.3} {median:>12.1} {:>12.1} {:>10.2}", times[0], gmac / (median / 1e3));
    }
}
