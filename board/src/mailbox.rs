//! A one-slot mailbox where the newest item wins, built as a triple buffer.
//!
//! Three slots are allocated once. The writer owns one, the reader owns one, and the third is
//! the mailbox itself. Publishing swaps the writer's slot with the mailbox; taking swaps the
//! reader's slot with the mailbox if it holds something new. An item the reader never took is
//! overwritten by the next one (and counted), so the reader always gets the newest, and neither
//! side ever waits for the other to finish with a slot. Nothing is allocated after creation.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

struct State {
    /// Index of the slot that is the mailbox.
    middle: usize,
    /// The mailbox holds an item the reader has not taken.
    fresh: bool,
    /// The writer is gone; nothing new will come.
    closed: bool,
    published: u64,
    overwritten: u64,
    /// Items the reader has finished with.
    done: u64,
    /// The reader is gone; nobody will mark anything done.
    reader_gone: bool,
}

struct Shared<T> {
    slots: [Mutex<T>; 3],
    state: Mutex<State>,
    ready: Condvar,
    done_cv: Condvar,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicking holder cannot leave a slot half-swapped (swaps happen under the state lock
    // without user code), so a poisoned lock is still consistent.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The writing end of a mailbox.
pub struct Writer<T> {
    shared: Arc<Shared<T>>,
    idx: usize,
}

/// The reading end of a mailbox.
pub struct Reader<T> {
    shared: Arc<Shared<T>>,
    idx: usize,
}

/// Creates a mailbox whose three slots are made by `make`.
pub fn mailbox<T: Send>(mut make: impl FnMut() -> T) -> (Writer<T>, Reader<T>) {
    let shared = Arc::new(Shared {
        slots: [Mutex::new(make()), Mutex::new(make()), Mutex::new(make())],
        state: Mutex::new(State {
            middle: 1,
            fresh: false,
            closed: false,
            published: 0,
            overwritten: 0,
            done: 0,
            reader_gone: false,
        }),
        ready: Condvar::new(),
        done_cv: Condvar::new(),
    });
    (
        Writer {
            shared: shared.clone(),
            idx: 0,
        },
        Reader { shared, idx: 2 },
    )
}

impl<T> Writer<T> {
    /// The writer's own slot, to fill before [`Writer::publish`].
    pub fn slot(&mut self) -> MutexGuard<'_, T> {
        lock(&self.shared.slots[self.idx])
    }

    /// Hands the filled slot to the reader. Returns true when this overwrote an item the
    /// reader had not taken.
    pub fn publish(&mut self) -> bool {
        let mut st = lock(&self.shared.state);
        std::mem::swap(&mut st.middle, &mut self.idx);
        let overwrote = st.fresh;
        st.fresh = true;
        st.published += 1;
        if overwrote {
            st.overwritten += 1;
        }
        drop(st);
        self.shared.ready.notify_one();
        overwrote
    }

    /// Items published so far, and how many of them were overwritten before being taken.
    pub fn counts(&self) -> (u64, u64) {
        let st = lock(&self.shared.state);
        (st.published, st.overwritten)
    }

    /// Waits up to `timeout` until the reader has marked every published item done (see
    /// [`Reader::mark_done`]), for a source that must not run ahead of its consumer. Returns true
    /// when it has.
    pub fn wait_done(&self, timeout: Duration) -> bool {
        let st = lock(&self.shared.state);
        let (st, _) = self
            .shared
            .done_cv
            .wait_timeout_while(st, timeout, |s| {
                s.done + s.overwritten < s.published && !s.reader_gone
            })
            .unwrap_or_else(|e| e.into_inner());
        st.done + st.overwritten >= st.published || st.reader_gone
    }

    /// Marks the mailbox closed: the reader drains what is there, then sees
    /// [`Take::Closed`]. Dropping the writer does the same.
    pub fn close(&self) {
        lock(&self.shared.state).closed = true;
        self.shared.ready.notify_all();
    }
}

impl<T> Drop for Writer<T> {
    fn drop(&mut self) {
        self.close();
    }
}

impl<T> Drop for Reader<T> {
    fn drop(&mut self) {
        lock(&self.shared.state).reader_gone = true;
        self.shared.done_cv.notify_all();
    }
}

/// What [`Reader::take`] found.
pub enum Take<'a, T> {
    /// A new item, held in the reader's slot until the guard is dropped.
    Item(MutexGuard<'a, T>),
    /// Nothing new within the timeout.
    Empty,
    /// The writer closed the mailbox and nothing new is left.
    Closed,
}

impl<T> Reader<T> {
    /// Waits up to `timeout` for a new item and takes it.
    pub fn take(&mut self, timeout: Duration) -> Take<'_, T> {
        let st = lock(&self.shared.state);
        let (mut st, _) = self
            .shared
            .ready
            .wait_timeout_while(st, timeout, |s| !s.fresh && !s.closed)
            .unwrap_or_else(|e| e.into_inner());
        if st.fresh {
            std::mem::swap(&mut st.middle, &mut self.idx);
            st.fresh = false;
            drop(st);
            Take::Item(lock(&self.shared.slots[self.idx]))
        } else if st.closed {
            Take::Closed
        } else {
            Take::Empty
        }
    }

    /// Tells a writer waiting in [`Writer::wait_done`] that the item last taken is finished.
    pub fn mark_done(&self) {
        lock(&self.shared.state).done += 1;
        self.shared.done_cv.notify_all();
    }

    /// The item last taken (the reader's own slot), to look at it again.
    pub fn last(&self) -> MutexGuard<'_, T> {
        lock(&self.shared.slots[self.idx])
    }

    /// Items published so far, and how many of them were overwritten before being taken.
    pub fn counts(&self) -> (u64, u64) {
        let st = lock(&self.shared.state);
        (st.published, st.overwritten)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newest_wins_and_overwrites_are_counted() {
        let (mut w, mut r) = mailbox(|| 0u32);
        assert!(matches!(r.take(Duration::ZERO), Take::Empty));
        for v in 1..=3 {
            *w.slot() = v;
            let overwrote = w.publish();
            assert_eq!(overwrote, v > 1);
        }
        match r.take(Duration::ZERO) {
            Take::Item(g) => assert_eq!(*g, 3),
            _ => panic!("expected an item"),
        }
        assert!(matches!(r.take(Duration::ZERO), Take::Empty));
        assert_eq!(r.counts(), (3, 2));
        assert_eq!(*r.last(), 3);
    }

    #[test]
    fn writer_never_touches_the_slot_the_reader_holds() {
        let (mut w, mut r) = mailbox(|| 0u32);
        *w.slot() = 1;
        w.publish();
        let held = match r.take(Duration::ZERO) {
            Take::Item(g) => g,
            _ => panic!("expected an item"),
        };
        // While the reader holds item 1, the writer cycles through the other two slots.
        for v in 2..10 {
            *w.slot() = v;
            w.publish();
        }
        assert_eq!(*held, 1);
        drop(held);
        let got = match r.take(Duration::ZERO) {
            Take::Item(g) => *g,
            _ => panic!("expected an item"),
        };
        assert_eq!(got, 9);
    }

    #[test]
    fn writer_can_wait_until_the_reader_is_done() {
        let (mut w, mut r) = mailbox(|| 0u32);
        assert!(w.wait_done(Duration::ZERO), "nothing published yet");
        *w.slot() = 1;
        w.publish();
        assert!(!w.wait_done(Duration::from_millis(1)));
        assert!(matches!(r.take(Duration::ZERO), Take::Item(_)));
        assert!(!w.wait_done(Duration::from_millis(1)), "taken is not done");
        let t = std::thread::spawn(move || {
            r.mark_done();
            r
        });
        assert!(w.wait_done(Duration::from_secs(10)));
        let r = t.join().unwrap();
        drop(r);
        *w.slot() = 2;
        w.publish();
        assert!(
            w.wait_done(Duration::ZERO),
            "a reader that is gone never blocks the writer"
        );
    }

    #[test]
    fn close_drains_then_reports_closed() {
        let (mut w, mut r) = mailbox(|| 0u32);
        *w.slot() = 5;
        w.publish();
        drop(w);
        assert!(matches!(r.take(Duration::from_secs(5)), Take::Item(_)));
        assert!(matches!(r.take(Duration::from_secs(5)), Take::Closed));
    }

    #[test]
    fn items_cross_threads_in_order_of_publication() {
        let (mut w, mut r) = mailbox(|| 0u64);
        let t = std::thread::spawn(move || {
            for v in 1..=10_000u64 {
                *w.slot() = v;
                w.publish();
            }
        });
        let mut last = 0;
        loop {
            match r.take(Duration::from_secs(10)) {
                Take::Item(g) => {
                    assert!(*g > last, "{} after {}", *g, last);
                    last = *g;
                }
                Take::Closed => break,
                Take::Empty => panic!("writer stalled"),
            }
        }
        t.join().unwrap();
        assert_eq!(last, 10_000);
    }
}
