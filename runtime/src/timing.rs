//! Per-stage timings through a caller-supplied clock (no_std has none of its own).

/// A monotonic clock in microseconds. The board implements it over `CLOCK_MONOTONIC`; firmware over
/// a cycle counter. Only differences are used, so the epoch is free.
pub trait Clock {
    /// Microseconds since an arbitrary, fixed origin; never decreasing.
    fn now_us(&self) -> u64;
}

/// A clock that always reads 0: every timing is 0. For callers that do not measure.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoClock;

impl Clock for NoClock {
    fn now_us(&self) -> u64 {
        0
    }
}

/// `std::time::Instant` as a [`Clock`], measured from the clock's creation.
#[cfg(feature = "std")]
#[derive(Clone, Copy, Debug)]
pub struct StdClock {
    origin: std::time::Instant,
}

#[cfg(feature = "std")]
impl Default for StdClock {
    fn default() -> Self {
        StdClock {
            origin: std::time::Instant::now(),
        }
    }
}

#[cfg(feature = "std")]
impl Clock for StdClock {
    fn now_us(&self) -> u64 {
        self.origin.elapsed().as_micros() as u64
    }
}

/// How long each stage of one [`crate::Pipeline::process`] call took, microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StageTimings {
    /// Pixel-format conversion, crop and resize into the model's input size.
    pub resize_us: u64,
    /// Field-of-view mask detection and application, thumbnail and reset decision.
    pub mask_us: u64,
    /// Writing (quantising) the input rows into the core's input tensor.
    pub quantize_us: u64,
    /// The network's time step in the core.
    pub infer_us: u64,
    /// Disparity to depth in mm, validity mask, pose integration.
    pub post_us: u64,
    /// The whole call.
    pub total_us: u64,
}

/// Marks stage boundaries on a clock.
pub(crate) struct Stopwatch<'c, C: Clock + ?Sized> {
    clock: &'c C,
    start: u64,
    last: u64,
}

impl<'c, C: Clock + ?Sized> Stopwatch<'c, C> {
    pub(crate) fn start(clock: &'c C) -> Self {
        let t = clock.now_us();
        Stopwatch {
            clock,
            start: t,
            last: t,
        }
    }

    /// Microseconds since the previous lap (or the start).
    pub(crate) fn lap(&mut self) -> u64 {
        let t = self.clock.now_us();
        let d = t.saturating_sub(self.last);
        self.last = t;
        d
    }

    pub(crate) fn total(&self) -> u64 {
        self.last.saturating_sub(self.start)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::cell::Cell;

    struct Fake(Cell<u64>);
    impl Clock for Fake {
        fn now_us(&self) -> u64 {
            let v = self.0.get();
            self.0.set(v + 10);
            v
        }
    }

    #[test]
    fn laps_are_differences() {
        let c = Fake(Cell::new(100));
        let mut s = Stopwatch::start(&c);
        assert_eq!(s.lap(), 10);
        assert_eq!(s.lap(), 10);
        assert_eq!(s.total(), 20);
        let n = NoClock;
        let mut s = Stopwatch::start(&n);
        assert_eq!(s.lap(), 0);
    }
}
