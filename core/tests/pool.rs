//! `pool::WorkerPool`: its tasks really run on its named workers, a panicking task neither hangs
//! the caller nor breaks the pool, a busy pool (a nested or concurrent run) still runs every task
//! once, and part counts are clamped. (A pipeline through the pool: runtime/tests/pool.rs.)

use dsn_core::pool::WorkerPool;
use dsn_core::Parallel;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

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
