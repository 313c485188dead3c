//! `WorkerPool::run` and `Pipeline::process_with` allocate nothing after warm-up: a counting
//! global allocator (this binary's own, and this file's only test, so nothing else runs while it
//! counts) watches every thread, the pool's workers included, over several frames. Dropping the
//! pools joins their threads.
#![cfg(feature = "std")]

mod common;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;

use common::arena;
use dsn_core::{as_bytes, as_bytes_mut, Model};
use dsn_runtime::pool::WorkerPool;
use dsn_runtime::{Config, Frame, Intrinsics, Parallel, Pipeline, PixelFormat, StdClock};
use dsn_sim::{SimConfig, Simulator, Size};
use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};


/// Names of this process's threads that are pool workers.
fn worker_threads() -> Vec<String> {
    std::fs::read_dir("/proc/self/task")
        .map(|d| {
            d.filter_map(|e| std::fs::read_to_string(e.ok()?.path().join("comm")).ok())
                .map(|s| s.trim().to_owned())
                .filter(|s| s.starts_with("dsn-worker-"))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn pool_runs_and_pipeline_frames_allocate_nothing_after_warm_up() {
    const WARMUP: usize = 2;
    const MEASURED: usize = 6;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/tiny-int8.dsn");
    let bytes = std::fs::read(path).unwrap();
    let mut storage = arena(bytes.len());
    as_bytes_mut(&mut storage)[..bytes.len()].copy_from_slice(&bytes);
    let model = Model::parse(&as_bytes(&storage)[..bytes.len()]).unwrap();
    let (fw, fh) = (320usize, 240usize);
    let sc = SimConfig::new(3, Size::new(fh as u32, fw as u32));
    let k = sc.intrinsics;
    let camera = Intrinsics {
        fx: k.fx as f32,
        fy: k.fy as f32,
        cx: k.cx as f32,
        cy: k.cy as f32,
    };
    let cfg = Config::new(camera, fw as u32, fh as u32);
    // The frames are rendered before counting (the simulator allocates).
    let mut sim = Simulator::new(sc).unwrap();
    let mut depth = vec![0f32; fw * fh];
    let frames: Vec<Vec<u8>> = (0..WARMUP + MEASURED)
        .map(|_| {
            let mut rgb = vec![0u8; 3 * fw * fh];
            sim.render_next(&mut rgb, &mut depth).unwrap();
            rgb
        })
        .collect();
    let clock = StdClock::default();
    assert!(counting_alloc::allocations() > 0, "the counting allocator is not in use");

    for parts in [2usize, 3] {
        let pool = WorkerPool::new(parts);
        let cfg = dsn_runtime::Config { parts, ..cfg };
        let mut mem = arena(Pipeline::arena_len(&model, &cfg).unwrap());
        let mut p = Pipeline::new(&model, cfg, as_bytes_mut(&mut mem)).unwrap();
        let hits = AtomicUsize::new(0);
        let mut before = 0;
        let mut valid = 0;
        for (i, rgb) in frames.iter().enumerate() {
            if i == WARMUP {
                before = counting_alloc::allocations();
            }
            let f = Frame::new(PixelFormat::Rgb24, fw as u32, fh as u32, 3 * fw, rgb)
                .unwrap()
                .with_sequence(i as u32);
            let out = if i % 2 == 0 {
                p.process_with(&f, &pool).unwrap()
            } else {
                p.process_timed_with(&f, &clock, &pool).unwrap()
            };
            valid += out.depth.valid_count();
            // A bare run of the pool, with more tasks than threads.
            let mut t: [_; 7] = std::array::from_fn(|_| {
                let hits = &hits;
                move || {
                    hits.fetch_add(1, SeqCst);
                }
            });
            let mut refs = t.each_mut().map(|f| f as &mut (dyn FnMut() + Send));
            pool.run(&mut refs);
        }
        let counted = counting_alloc::allocations() - before;
        assert_eq!(
            counted, 0,
            "{parts} parts: {counted} allocations in {MEASURED} frames and pool runs"
        );
        assert_eq!(hits.load(SeqCst), 7 * frames.len());
        assert!(valid > 0, "no valid depth");
        assert_eq!(p.frames() as usize, frames.len());
        assert_eq!(worker_threads().len(), parts - 1, "{:?}", worker_threads());
    }
    // Both pools are dropped: their threads have been joined. (A joined thread may linger in
    // /proc for a moment while the kernel finishes its exit.)
    let t0 = std::time::Instant::now();
    while !worker_threads().is_empty() && t0.elapsed() < std::time::Duration::from_secs(2) {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(worker_threads().is_empty(), "{:?}", worker_threads());
}
