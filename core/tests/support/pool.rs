//! A small thread pool implementing `dsn_core::Parallel` for std hosts: worker threads started once,
//! no allocation per run. The calling thread takes part, so `Pool::new(n)` runs `n` parts on `n`
//! threads (itself and `n - 1` workers).

use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;

use dsn_core::Parallel;

type Task<'a> = &'a mut (dyn FnMut() + Send);

struct State {
    /// The published task slice (`*mut Task`, as an address), valid while `run` waits.
    tasks: usize,
    n: usize,
    next: usize,
    done: usize,
    generation: u64,
    quit: bool,
}

struct Shared {
    state: Mutex<State>,
    start: Condvar,
    finished: Condvar,
}

/// Worker threads that run the parts of a layer.
pub struct Pool {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    parts: usize,
}

impl Pool {
    /// A pool that splits layers into `parts` parts (at least 1), with `parts - 1` worker threads.
    pub fn new(parts: usize) -> Pool {
        let parts = parts.max(1);
        let shared = Arc::new(Shared {
            state: Mutex::new(State { tasks: 0, n: 0, next: 0, done: 0, generation: 0, quit: false }),
            start: Condvar::new(),
            finished: Condvar::new(),
        });
        let workers = (1..parts)
            .map(|_| {
                let shared = Arc::clone(&shared);
                std::thread::spawn(move || worker(&shared))
            })
            .collect();
        Pool { shared, workers, parts }
    }
}

/// Claims and runs tasks of the current generation until none is left.
fn drain(shared: &Shared) {
    loop {
        let (base, i) = {
            let mut s = shared.state.lock().unwrap();
            if s.next >= s.n {
                return;
            }
            s.next += 1;
            (s.tasks as *mut Task<'static>, s.next - 1)
        };
        // SAFETY: `run` published a live `&mut [Task]` of length `n` and does not return before
        // `done == n`; index `i < n` was claimed exactly once under the lock, so this is the only
        // reference to element `i` while the task runs.
        let task = unsafe { &mut *base.add(i) };
        task();
        let mut s = shared.state.lock().unwrap();
        s.done += 1;
        if s.done == s.n {
            shared.finished.notify_all();
        }
    }
}

fn worker(shared: &Shared) {
    let mut seen = 0u64;
    loop {
        {
            let mut s = shared.state.lock().unwrap();
            while s.generation == seen && !s.quit {
                s = shared.start.wait(s).unwrap();
            }
            if s.quit {
                return;
            }
            seen = s.generation;
        }
        drain(shared);
    }
}

impl Parallel for Pool {
    fn parts(&self) -> usize {
        self.parts
    }

    fn run(&self, tasks: &mut [&mut (dyn FnMut() + Send)]) {
        if tasks.is_empty() {
            return;
        }
        {
            let mut s = self.shared.state.lock().unwrap();
            s.tasks = tasks.as_mut_ptr() as usize;
            s.n = tasks.len();
            s.next = 0;
            s.done = 0;
            s.generation += 1;
            self.shared.start.notify_all();
        }
        drain(&self.shared);
        let mut s = self.shared.state.lock().unwrap();
        while s.done < s.n {
            s = self.shared.finished.wait(s).unwrap();
        }
        s.n = 0;
        s.tasks = 0;
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.shared.state.lock().unwrap().quit = true;
        self.shared.start.notify_all();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}
