//! [`WorkerPool`]: worker threads, started once, that run the parts of the core's int8 layers
//! ([`Parallel`]). Hosted targets only (the `std` feature; `dsn_runtime` re-exports this module as
//! `dsn_runtime::pool` under its own `std` feature).
//!
//! ```
//! use dsn_core::pool::WorkerPool;
//! use dsn_core::Parallel;
//!
//! let pool = WorkerPool::new(2); // the calling thread and one worker, "dsn-worker-1"
//! let mut sums = [0u64; 2];
//! let (a, b) = sums.split_at_mut(1);
//! let mut t0 = || a[0] = (0..100).sum();
//! let mut t1 = || b[0] = (100..200).sum();
//! pool.run(&mut [&mut t0, &mut t1]);
//! assert_eq!(sums, [4950, 14950]);
//! ```
//!
//! With an executor: `exec.run_with(&pool)`; with a `dsn_runtime::Pipeline`:
//! `pipeline.process_with(&frame, &pool)`. The outputs are the same bits as without the pool for
//! any number of parts.
//!
//! # Why one `unsafe` block
//!
//! `Parallel::run` receives tasks that borrow the caller's stack frame (the bands of a layer's
//! output, its weights, the results array): `&mut [&mut (dyn FnMut() + Send)]` with a short,
//! anonymous lifetime. Safe Rust hands borrowed data to other threads only through
//! `std::thread::scope`, and a scope spawns its threads and joins them before it returns: one
//! spawn and join per thread per layer, dozens of layers per frame, each spawn allocating the
//! thread's name, its `Thread` handle and its result packet, and costing tens of microseconds.
//! Threads that outlive the call (started once, in [`WorkerPool::new`]) can only be given the
//! borrowed slice with its lifetime erased. The pool does that in exactly one place, and upholds
//! the borrow by protocol instead of by the type system: `run` publishes the slice, every index is
//! claimed exactly once under the pool's mutex, and `run` does not return (not even by unwinding:
//! a task's panic is caught and raised again only at the end) until every claimed task has
//! finished. Nothing refers to the slice after that.
//!
//! # Cost per run
//!
//! No heap allocation: the tasks are published as an address and a length under a `std` mutex
//! (futex based on Linux); workers sleep on a condition variable between runs. The calling thread
//! works too, so a pool of `n` parts uses `n` threads: itself and `n - 1` workers, and when the
//! workers are slow to wake the caller simply takes more of the tasks.

use std::any::Any;
use std::boxed::Box;
use std::format;
use std::io;
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError, TryLockError};
use std::thread::{self, JoinHandle};
use std::vec::Vec;

use crate::parallel::MAX_PARTS;
use crate::Parallel;

/// One task as `Parallel::run` receives it.
type Task<'a> = &'a mut (dyn FnMut() + Send + 'a);

/// The published run, guarded by [`Shared::job`].
struct Job {
    /// Address of the first element of the caller's `&mut [Task]` (its provenance exposed), valid
    /// while `n > 0`; 0 between runs.
    tasks: usize,
    /// Tasks published.
    n: usize,
    /// The next task index to claim.
    next: usize,
    /// Tasks finished (returned or panicked).
    done: usize,
    /// Incremented by every run, to wake the workers.
    generation: u64,
    /// Set by `Drop`: the workers return.
    quit: bool,
    /// The first panic of a task in this run, raised again by `run` once all tasks have finished.
    panic: Option<Box<dyn Any + Send + 'static>>,
}

/// Polls of an atomic (each followed by a `spin_loop` hint) a thread makes before it sleeps on a
/// condition variable. Layers follow each other within microseconds and waking a sleeping thread
/// costs more than that: with sleeping hand-overs only, edge int8 at 2 threads was no faster than
/// at 1 (about 10 ms on the AMX tier); with them spinning first, 6.8 ms (docs/benchmarks.md). 2,000
/// polls gave 6.9 to 8.8 ms. Between frames the threads spin this long, then sleep.
const SPINS: u32 = 20_000;

/// Polls `ready` up to [`SPINS`] times; whether it became true.
fn spin_until(ready: impl Fn() -> bool) -> bool {
    for _ in 0..SPINS {
        if ready() {
            return true;
        }
        std::hint::spin_loop();
    }
    ready()
}

struct Shared {
    /// `Job::generation`, readable without the lock (for spinning workers).
    generation: AtomicU64,
    /// `Job::done`, readable without the lock (for the spinning caller).
    done: AtomicUsize,
    job: Mutex<Job>,
    /// Workers wait here for a new generation (or `quit`).
    start: Condvar,
    /// The caller waits here for `done == n`.
    finished: Condvar,
}

impl Shared {
    /// Locks the job. The lock is never held while a task runs and no code holding it panics,
    /// so a poisoned lock (impossible in practice) is taken over as it is.
    fn lock(&self) -> MutexGuard<'_, Job> {
        self.job.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Worker threads started once that run the parts of a layer; implements [`Parallel`].
///
/// [`WorkerPool::new`]`(n)` starts `n - 1` threads named `dsn-worker-1` .. `dsn-worker-{n-1}`;
/// [`Parallel::run`] runs the tasks on them and on the calling thread, without allocating, and
/// returns when every task has finished. Dropping the pool stops and joins the threads.
///
/// Panics: if a task panics, the other tasks still run, `run` waits for all of them and then
/// resumes the first panic on the calling thread; the pool stays usable. (With `panic = "abort"`,
/// as in this workspace's release profile, a panic ends the process instead.)
///
/// One run at a time: a `run` that finds the pool busy (another thread's run in progress, or a
/// task of this pool calling `run` again) runs its tasks on its own thread, one after the other,
/// with the same results. Give each pipeline thread its own pool to run them side by side.
pub struct WorkerPool {
    shared: Arc<Shared>,
    /// Held for the whole of a run that uses the workers.
    busy: Mutex<()>,
    workers: Vec<JoinHandle<()>>,
    parts: usize,
}

impl WorkerPool {
    /// A pool that splits layers into `parts` parts (clamped to 1 ..= [`MAX_PARTS`]),
    /// with `parts - 1` worker threads. `WorkerPool::new(1)` starts no thread and runs everything
    /// on the caller, like [`crate::Sequential`].
    ///
    /// Panics if the operating system refuses to start a thread; see [`WorkerPool::try_new`].
    pub fn new(parts: usize) -> WorkerPool {
        match Self::try_new(parts) {
            Ok(p) => p,
            Err(e) => panic!("cannot start a dsn worker thread: {e}"),
        }
    }

    /// Like [`WorkerPool::new`], but returns the error when a thread cannot be started (the
    /// threads already started are stopped and joined).
    pub fn try_new(parts: usize) -> io::Result<WorkerPool> {
        let parts = parts.clamp(1, MAX_PARTS);
        let shared = Arc::new(Shared {
            generation: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            job: Mutex::new(Job {
                tasks: 0,
                n: 0,
                next: 0,
                done: 0,
                generation: 0,
                quit: false,
                panic: None,
            }),
            start: Condvar::new(),
            finished: Condvar::new(),
        });
        let mut pool = WorkerPool {
            shared,
            busy: Mutex::new(()),
            workers: Vec::with_capacity(parts - 1),
            parts,
        };
        for k in 1..parts {
            let shared = Arc::clone(&pool.shared);
            let handle = thread::Builder::new()
                .name(format!("dsn-worker-{k}"))
                .spawn(move || worker(&shared))?;
            pool.workers.push(handle);
        }
        Ok(pool)
    }

    /// Worker threads started (`parts - 1`).
    pub fn workers(&self) -> usize {
        self.workers.len()
    }
}

/// Claims and runs tasks of the published run until none is left to claim; returns the lock.
fn drain<'s>(shared: &'s Shared, mut job: MutexGuard<'s, Job>) -> MutexGuard<'s, Job> {
    while job.next < job.n {
        let i = job.next;
        job.next += 1;
        let base = std::ptr::with_exposed_provenance_mut::<Task<'_>>(job.tasks);
        drop(job);
        // SAFETY: `run` published `tasks` as the start of its live `&mut [Task]` of length `n`
        // (exposing its provenance), and does not return, normally or by unwinding, before
        // `done == n`: this task is counted in `done` only below, after it has run. Index `i < n`
        // was claimed once, under the lock, so this is the only reference to element `i` while
        // the task runs. The elements are `Send`, so using them on this thread is allowed.
        #[allow(unsafe_code)]
        let task = unsafe { &mut *base.add(i) };
        let result = panic::catch_unwind(AssertUnwindSafe(task));
        job = shared.lock();
        if let Err(payload) = result {
            if job.panic.is_none() {
                job.panic = Some(payload);
            }
        }
        job.done += 1;
        shared.done.store(job.done, Ordering::Release);
        if job.done == job.n {
            shared.finished.notify_all();
        }
    }
    job
}

fn worker(shared: &Shared) {
    let mut seen = 0u64;
    loop {
        // Spin first (without the lock): the next layer's run usually comes within microseconds.
        spin_until(|| shared.generation.load(Ordering::Acquire) != seen);
        let mut job = shared.lock();
        while job.generation == seen && !job.quit {
            job = shared.start.wait(job).unwrap_or_else(PoisonError::into_inner);
        }
        if job.quit {
            return;
        }
        seen = job.generation;
        drop(drain(shared, job));
    }
}

/// Runs every task on the calling thread, one after the other.
fn run_here(tasks: &mut [&mut (dyn FnMut() + Send)]) {
    for t in tasks {
        t();
    }
}

impl Parallel for WorkerPool {
    fn parts(&self) -> usize {
        self.parts
    }

    fn run(&self, tasks: &mut [&mut (dyn FnMut() + Send)]) {
        if tasks.len() <= 1 || self.workers.is_empty() {
            return run_here(tasks);
        }
        let busy = match self.busy.try_lock() {
            Ok(g) => g,
            Err(TryLockError::Poisoned(e)) => e.into_inner(),
            Err(TryLockError::WouldBlock) => return run_here(tasks),
        };
        let shared = &*self.shared;
        let mut job = shared.lock();
        job.tasks = tasks.as_mut_ptr().expose_provenance();
        job.n = tasks.len();
        job.next = 0;
        job.done = 0;
        shared.done.store(0, Ordering::Release);
        job.generation = job.generation.wrapping_add(1);
        shared.generation.store(job.generation, Ordering::Release);
        shared.start.notify_all();
        job = drain(shared, job);
        if job.done < job.n {
            // The workers are finishing their last tasks: spin for them before sleeping.
            let n = job.n;
            drop(job);
            spin_until(|| shared.done.load(Ordering::Acquire) >= n);
            job = shared.lock();
        }
        while job.done < job.n {
            job = shared.finished.wait(job).unwrap_or_else(PoisonError::into_inner);
        }
        // Every task has finished; nothing refers to `tasks` any more.
        job.tasks = 0;
        job.n = 0;
        job.next = 0;
        let panicked = job.panic.take();
        drop(job);
        drop(busy);
        if let Some(payload) = panicked {
            panic::resume_unwind(payload);
        }
    }
}

impl Drop for WorkerPool {
    fn drop(&mut self) {
        self.shared.lock().quit = true;
        self.shared.start.notify_all();
        for w in self.workers.drain(..) {
            // A worker catches its tasks' panics, so it returns normally.
            let _ = w.join();
        }
    }
}

impl core::fmt::Debug for WorkerPool {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("WorkerPool")
            .field("parts", &self.parts)
            .field("workers", &self.workers.len())
            .finish()
    }
}
