//! Whole-network step time of the core on the committed blobs (and `tests/data/paper.dsn` when
//! `reference/make_paper.sh` has made it): median over repeated steps after a warm-up, one thread.
//!
//!     cargo bench -p dsn-tests --bench network [-- FRAMES]

use std::time::Instant;

use dsn_core::{as_bytes_mut, blocks_for, Block64, Executor, Model};
use dsn_quantize::AlignedBlob;

fn main() {
    let frames: usize = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(10);
    println!("{:<8} {:>10} {:>12} {:>12} {:>10}", "preset", "GMAC", "median ms", "min ms", "GMAC/s");
    for preset in ["tiny", "edge", "paper"] {
        let path = dsn_tests::data_dir().join(format!("{preset}.dsn"));
        let Ok(blob) = AlignedBlob::read(&path) else {
            println!("{preset:<8} (no {}; see reference/make_paper.sh)", path.display());
            continue;
        };
        let model = Model::parse(blob.bytes()).expect("valid blob");
        let mut arena = vec![Block64::default(); blocks_for(model.arena_len())];
        let mut exec = Executor::new(&model, as_bytes_mut(&mut arena)).unwrap();
        let mut rng = dsn_tests::Rng::new(7);
        for v in exec.input_f32_mut().unwrap() {
            *v = rng.unit();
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
