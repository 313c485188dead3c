//! `pool::WorkerPool`: a pipeline run through it gives the same bits as on one thread, its tasks
//! really run on its named workers, a panicking task neither hangs the caller nor breaks the pool,
//! and a busy pool (a nested or concurrent run) still runs every task once.
#![cfg(feature = "std")]

mod common;

use common::arena;
use dsn_core::{as_bytes, as_bytes_mut, Block64, Model};
use dsn_runtime::pool::WorkerPool;
use dsn_runtime::{
    Config, FovConfig, Frame, Intrinsics, Parallel, Pipeline, PixelFormat, Sequential, StdClock,
};
use dsn_sim::{SimConfig, Simulator, Size};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data");

/// Runs `f` on its own thread and fails the test if it takes longer than `limit` (a hang).
fn within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)));
    });
    match rx.recv_timeout(limit) {
        Ok(Ok(v)) => v,
        Ok(Err(p)) => std::panic::resume_unwind(p),
        Err(_) => panic!("did not finish within {limit:?}: the pool hangs"),
    }
}

fn load(name: &str) -> (Vec<Block64>, usize) {
    let path = format!("{DATA}/{name}");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut b = arena(bytes.len());
    as_bytes_mut(&mut b)[..bytes.len()].copy_from_slice(&bytes);
    (b, bytes.len())
}

/// Everything a frame leaves for the caller, as bits: depth, validity, the network's disparity,
/// the relative and world poses, the reset decision.
fn frame_bits(p: &mut Pipeline<'_, '_>, f: &Frame<'_>, par: Option<&dyn Parallel>) -> Vec<u32> {
    let clock = StdClock::default();
    let out = match par {
        None => p.process(f),
        Some(par) => p.process_timed_with(f, &clock, par),
    }
    .unwrap();
    let mut v: Vec<u32> = out.depth.depth_mm().iter().map(|d| d.to_bits()).collect();
    v.extend(out.depth.valid().iter().map(|&b| u32::from(b)));
    for pose in [out.relative, out.world] {
        v.extend(pose.r.iter().flatten().chain(pose.t.iter()).map(|x| x.to_bits()));
    }
    v.push(u32::from(out.reset.is_some()));
    v.push(out.segment);
    let disp = p.executor().disparity().unwrap();
    v.extend((0..disp.len()).map(|i| disp.get(i).unwrap().to_bits()));
    v
}

#[test]
fn pipeline_through_worker_pools_gives_the_sequential_bits() {
    let (storage, len) = load("tiny-int8.dsn");
    let model = Model::parse(&as_bytes(&storage)[..len]).unwrap();
    let (fw, fh) = (320usize, 240usize);
    let mut sc = SimConfig::new(5, Size::new(fh as u32, fw as u32));
    sc.noise = 1.0;
    let k = sc.intrinsics;
    let camera = Intrinsics {
        fx: k.fx as f32,
        fy: k.fy as f32,
        cx: k.cx as f32,
        cy: k.cy as f32,
    };
    let mut cfg = Config::new(camera, fw as u32, fh as u32);
    cfg.fov = FovConfig::default();
    let n = Pipeline::arena_len(&model, &cfg).unwrap();
    let mut mems = [arena(n), arena(n), arena(n), arena(n)];
    let [m0, m1, m2, m3] = &mut mems;
    let mut seq = Pipeline::new(&model, cfg, as_bytes_mut(m0)).unwrap();
    let mut one = Pipeline::new(&model, cfg, as_bytes_mut(m1)).unwrap();
    let mut two = Pipeline::new(&model, cfg, as_bytes_mut(m2)).unwrap();
    let mut three = Pipeline::new(&model, cfg, as_bytes_mut(m3)).unwrap();
    let (pool2, pool3) = (WorkerPool::new(2), WorkerPool::new(3));
    assert_eq!((pool2.parts(), pool2.workers()), (2, 1));
    assert_eq!((pool3.parts(), pool3.workers()), (3, 2));
    let mut sim = Simulator::new(sc).unwrap();
    let mut rgb = vec![0u8; 3 * fw * fh];
    let mut depth = vec![0f32; fw * fh];
    for i in 0..5u32 {
        sim.render_next(&mut rgb, &mut depth).unwrap();
        let f = Frame::new(PixelFormat::Rgb24, fw as u32, fh as u32, 3 * fw, &rgb)
            .unwrap()
            .with_sequence(i);
        let want = frame_bits(&mut seq, &f, None);
        assert!(want.len() > 3 * 192 * 256, "frame {i}: {} values", want.len());
        assert_eq!(frame_bits(&mut one, &f, Some(&Sequential)), want, "Sequential, frame {i}");
        assert_eq!(frame_bits(&mut two, &f, Some(&pool2)), want, "2 parts, frame {i}");
        assert_eq!(frame_bits(&mut three, &f, Some(&pool3)), want, "3 parts, frame {i}");
    }
    // The world pose moved: the comparison covered a carried state, not five resets.
    assert_eq!(three.frames(), 5);
    assert_eq!(three.trajectory().steps(), seq.trajectory().steps());
    assert!(seq.trajectory().steps() >= 3);
}

#[test]
fn tasks_run_on_the_named_workers_at_the_same_time() {
    within(Duration::from_secs(60), || {
        let pool = WorkerPool::new(3);
        let started = AtomicUsize::new(0);
        let names = Mutex::new(Vec::new());
        // Each task waits until all three are running: only possible if the caller and both
        // workers run one each, at the same time.
        let task = || {
            started.fetch_add(1, Ordering::SeqCst);
            let t0 = Instant::now();
            while started.load(Ordering::SeqCst) < 3 {
                assert!(t0.elapsed() < Duration::from_secs(20), "tasks did not run concurrently");
                std::thread::yield_now();
            }
            let name = std::thread::current().name().unwrap_or("").to_owned();
            names.lock().unwrap().push(name);
        };
        let (mut a, mut b, mut c) = (task, task, task);
        pool.run(&mut [&mut a, &mut b, &mut c]);
        let mut names = names.into_inner().unwrap();
        names.sort();
        assert_eq!(names.len(), 3);
        assert_eq!(&names[1..], ["dsn-worker-1", "dsn-worker-2"], "{names:?}");
        assert_ne!(names[0], "dsn-worker-1");
    });
}

#[test]
fn a_panicking_task_is_raised_after_all_tasks_and_the_pool_goes_on() {
    within(Duration::from_secs(60), || {
        let pool = WorkerPool::new(3);
        for round in 0..20 {
            let ran = AtomicUsize::new(0);
            let mut tasks: Vec<Box<dyn FnMut() + Send + '_>> = (0..8)
                .map(|i| {
                    let ran = &ran;
                    Box::new(move || {
                        std::thread::sleep(Duration::from_millis(1));
                        ran.fetch_add(1, Ordering::SeqCst);
                        if i % 3 == round % 3 {
                            panic!("task {i} failed");
                        }
                    }) as Box<dyn FnMut() + Send + '_>
                })
                .collect();
            let mut refs: Vec<&mut (dyn FnMut() + Send)> =
                tasks.iter_mut().map(|t| &mut **t as &mut (dyn FnMut() + Send)).collect();
            let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| pool.run(&mut refs)));
            let payload = caught.expect_err("the task's panic reaches the caller");
            let msg = payload.downcast_ref::<String>().cloned().unwrap_or_default();
            assert!(msg.starts_with("task ") && msg.ends_with(" failed"), "{msg:?}");
            // Every task ran to its end (or its panic) before `run` returned.
            assert_eq!(ran.load(Ordering::SeqCst), 8, "round {round}");
            // The pool still runs every task of the next run.
            let sum = AtomicUsize::new(0);
            let mut t: [_; 5] = std::array::from_fn(|i| {
                let sum = &sum;
                move || {
                    sum.fetch_add(i + 1, Ordering::SeqCst);
                }
            });
            let mut refs = t.each_mut().map(|f| f as &mut (dyn FnMut() + Send));
            pool.run(&mut refs);
            assert_eq!(sum.load(Ordering::SeqCst), 15);
        }
    });
}

#[test]
fn a_nested_or_concurrent_run_runs_every_task_once() {
    within(Duration::from_secs(60), || {
        let pool = Arc::new(WorkerPool::new(2));
        // Nested: a task calls `run` on its own pool.
        let count = AtomicUsize::new(0);
        let inner = |pool: &WorkerPool| {
            let mut x = || {
                count.fetch_add(1, Ordering::SeqCst);
            };
            let mut y = || {
                count.fetch_add(10, Ordering::SeqCst);
            };
            pool.run(&mut [&mut x, &mut y]);
        };
        let (p1, p2) = (&*pool, &*pool);
        let mut a = || inner(p1);
        let mut b = || inner(p2);
        pool.run(&mut [&mut a, &mut b]);
        assert_eq!(count.load(Ordering::SeqCst), 22);
        // Concurrent: four threads share one pool.
        let total = Arc::new(AtomicUsize::new(0));
        let threads: Vec<_> = (0..4)
            .map(|_| {
                let (pool, total) = (pool.clone(), total.clone());
                std::thread::spawn(move || {
                    for _ in 0..200 {
                        let mut x = || {
                            total.fetch_add(1, Ordering::SeqCst);
                        };
                        let mut y = || {
                            total.fetch_add(1000, Ordering::SeqCst);
                        };
                        pool.run(&mut [&mut x, &mut y]);
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
        assert_eq!(total.load(Ordering::SeqCst), 4 * 200 * 1001);
    });
}

#[test]
fn part_counts_are_clamped_and_one_part_starts_no_thread() {
    let one = WorkerPool::new(0);
    assert_eq!((one.parts(), one.workers()), (1, 0));
    let mut hit = 0;
    let mut t = || hit += 1;
    one.run(&mut [&mut t]);
    assert_eq!(hit, 1);
    let many = WorkerPool::try_new(1000).unwrap();
    assert_eq!(many.parts(), dsn_core::parallel::MAX_PARTS);
    assert_eq!(many.workers(), dsn_core::parallel::MAX_PARTS - 1);
    many.run(&mut []);
}
