//! Frame sequence numbers: counting lost frames and noticing wrap-around.
//!
//! V4L2 sequence numbers are `u32` and wrap from `0xFFFF_FFFF` to `0`; drivers may also start
//! near the top (vivid's "Wrap Sequence Number" starts at `0xFFFF_FF80`). Gaps are computed in
//! wrapping arithmetic, so a wrap is not mistaken for four billion lost frames.

/// What one sequence number said about the stream.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeqStep {
    /// Frames missing between the previous number and this one.
    pub dropped: u32,
    /// The number wrapped past `u32::MAX` since the previous one.
    pub wrapped: bool,
    /// The number went backwards or repeated (the count restarts from here; nothing is
    /// counted as dropped).
    pub discontinuity: bool,
}

/// Follows one stream's sequence numbers.
#[derive(Clone, Copy, Debug, Default)]
pub struct SequenceTracker {
    last: Option<u32>,
    dropped_total: u64,
    wraps: u32,
    discontinuities: u32,
}

/// A forward step larger than this is taken as the counter going backwards.
const MAX_FORWARD: u32 = 1 << 31;

impl SequenceTracker {
    /// A tracker that has seen nothing.
    pub const fn new() -> Self {
        SequenceTracker {
            last: None,
            dropped_total: 0,
            wraps: 0,
            discontinuities: 0,
        }
    }

    /// Forgets the previous number (a new stream starts); totals are kept.
    pub fn restart(&mut self) {
        self.last = None;
    }

    /// Takes the next number from the stream.
    pub fn observe(&mut self, seq: u32) -> SeqStep {
        let step = match self.last {
            None => SeqStep::default(),
            Some(last) => {
                let d = seq.wrapping_sub(last);
                if d == 0 || d >= MAX_FORWARD {
                    SeqStep {
                        dropped: 0,
                        wrapped: false,
                        discontinuity: true,
                    }
                } else {
                    SeqStep {
                        dropped: d - 1,
                        wrapped: seq < last,
                        discontinuity: false,
                    }
                }
            }
        };
        self.last = Some(seq);
        self.dropped_total += step.dropped as u64;
        self.wraps += step.wrapped as u32;
        self.discontinuities += step.discontinuity as u32;
        step
    }

    /// The previous number seen, if any since the last restart.
    pub fn last(&self) -> Option<u32> {
        self.last
    }

    /// Frames counted as dropped since creation.
    pub fn dropped_total(&self) -> u64 {
        self.dropped_total
    }

    /// Wraps seen since creation.
    pub fn wraps(&self) -> u32 {
        self.wraps
    }

    /// Backward or repeated numbers seen since creation.
    pub fn discontinuities(&self) -> u32 {
        self.discontinuities
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_gaps() {
        let mut t = SequenceTracker::new();
        assert_eq!(t.observe(10), SeqStep::default());
        assert_eq!(t.observe(11).dropped, 0);
        assert_eq!(t.observe(15).dropped, 3);
        assert_eq!(t.dropped_total(), 3);
    }

    #[test]
    fn wrap_is_not_a_loss() {
        let mut t = SequenceTracker::new();
        t.observe(0xFFFF_FFFE);
        let s = t.observe(0xFFFF_FFFF);
        assert_eq!(
            s,
            SeqStep {
                dropped: 0,
                wrapped: false,
                discontinuity: false
            }
        );
        let s = t.observe(0);
        assert_eq!(
            s,
            SeqStep {
                dropped: 0,
                wrapped: true,
                discontinuity: false
            }
        );
        let s = t.observe(3);
        assert_eq!(s.dropped, 2);
        // A gap that spans the wrap.
        let mut t = SequenceTracker::new();
        t.observe(0xFFFF_FFF0);
        let s = t.observe(5);
        assert_eq!(
            s,
            SeqStep {
                dropped: 20,
                wrapped: true,
                discontinuity: false
            }
        );
        assert_eq!(t.wraps(), 1);
    }

    #[test]
    fn backwards_and_repeats_are_discontinuities() {
        let mut t = SequenceTracker::new();
        t.observe(100);
        assert!(t.observe(100).discontinuity);
        assert!(t.observe(50).discontinuity);
        assert_eq!(t.observe(51).dropped, 0);
        assert_eq!(t.dropped_total(), 0);
        assert_eq!(t.discontinuities(), 2);
    }

    #[test]
    fn restart_forgets_the_previous_number() {
        let mut t = SequenceTracker::new();
        t.observe(1000);
        t.restart();
        assert_eq!(t.observe(0), SeqStep::default());
        assert_eq!(t.last(), Some(0));
    }
}
