//! Showing the network every N-th camera frame: the capture side's pass/skip decision
//! ([`Decimator`]) and the automatic choice of N from the measured rates ([`AutoStride`]).

use std::time::{Duration, Instant};

/// How many camera frames the network is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decimation {
    /// Every `n`-th camera frame (1: every frame).
    Fixed(u32),
    /// The smallest stride at which the network keeps up with the camera, measured as it runs
    /// (processing time against the camera's frame interval), changed only after it held for
    /// [`DECIMATION_HOLD`] frames, or for two frames and [`DECIMATION_HOLD_TIME`] (a network
    /// that takes seconds a frame).
    Auto,
}

/// Frames a new automatic stride must be wanted for before it is used.
pub const DECIMATION_HOLD: u32 = 10;
/// ... or this long, over at least two frames.
pub const DECIMATION_HOLD_TIME: Duration = Duration::from_secs(1);
/// The largest decimation stride.
pub const MAX_DECIMATION: u32 = 16;

/// The capture side: which camera frames are passed on at a stride.
#[derive(Clone, Copy, Debug, Default)]
pub struct Decimator {
    /// The last frame passed on: (epoch, sequence).
    last_passed: Option<(u32, u32)>,
    /// Frames the camera lost since then (carried to the next frame passed on).
    lost_since: u32,
}

impl Decimator {
    /// Whether the frame (`epoch`, `seq`, with `dropped_before` camera losses just before it)
    /// is passed on at `stride`: once the stride has passed since the last one (so a lost frame
    /// shifts the pattern, it does not cost a whole stride); the first frame of an epoch always
    /// is. `Some(lost)`: pass it, `lost` being the camera's losses since the last frame passed;
    /// `None`: skip it.
    pub fn pass(&mut self, epoch: u32, seq: u32, dropped_before: u32, stride: u32) -> Option<u32> {
        let pass = match self.last_passed {
            Some((e, s)) if e == epoch && stride > 1 => seq.wrapping_sub(s) >= stride,
            _ => true,
        };
        let lost = self.lost_since.saturating_add(dropped_before);
        if pass {
            self.last_passed = Some((epoch, seq));
            self.lost_since = 0;
            Some(lost)
        } else {
            self.lost_since = lost;
            None
        }
    }
}

/// The inference side of [`Decimation::Auto`]: means of the processing time and of the camera's
/// frame interval, and the stride they call for.
#[derive(Clone, Copy, Debug)]
pub struct AutoStride {
    process_us: f64,
    interval_us: f64,
    last: Option<(u32, u32, Instant)>,
    wanted: u32,
    wanted_for: u32,
    wanted_since: Instant,
}

/// Weight of a new sample in the running means.
const MEAN_WEIGHT: f64 = 0.2;

impl Default for AutoStride {
    fn default() -> Self {
        AutoStride {
            process_us: 0.0,
            interval_us: 0.0,
            last: None,
            wanted: 1,
            wanted_for: 0,
            wanted_since: Instant::now(),
        }
    }
}

fn mean(m: f64, v: f64) -> f64 {
    if m == 0.0 {
        v
    } else {
        m + MEAN_WEIGHT * (v - m)
    }
}

impl AutoStride {
    /// Takes one processed frame (`process_us` of network time; its `epoch`, `sequence` and
    /// arrival time) and returns the new stride when one other than `current` has held long
    /// enough. The camera's interval comes from when its frames arrived (a source's own
    /// timestamps may be in another clock, or nominal).
    pub fn observe(&mut self, process_us: u32, epoch: u32, sequence: u32, received_at: Instant, current: u32) -> Option<u32> {
        self.process_us = mean(self.process_us, f64::from(process_us));
        if let Some((e, s, t)) = self.last {
            let steps = sequence.wrapping_sub(s);
            let dt = received_at.saturating_duration_since(t).as_micros() as f64;
            if e == epoch && steps > 0 && steps < 1000 && dt > 0.0 {
                self.interval_us = mean(self.interval_us, dt / f64::from(steps));
            }
        }
        self.last = Some((epoch, sequence, received_at));
        if self.interval_us <= 0.0 {
            return None;
        }
        // 5 % headroom, so a network right at the camera's rate is not always a frame behind.
        let want = ((self.process_us * 1.05 / self.interval_us).ceil() as u32).clamp(1, MAX_DECIMATION);
        if want == self.wanted {
            self.wanted_for += 1;
        } else {
            (self.wanted, self.wanted_for, self.wanted_since) = (want, 1, Instant::now());
        }
        let held = self.wanted_for >= DECIMATION_HOLD
            || (self.wanted_for >= 2 && self.wanted_since.elapsed() >= DECIMATION_HOLD_TIME);
        (self.wanted != current && held).then_some(self.wanted)
    }

    /// The camera's mean frame interval, ms.
    pub fn camera_interval_ms(&self) -> f64 {
        self.interval_us / 1000.0
    }

    /// The network's mean time per frame, ms.
    pub fn process_ms(&self) -> f64 {
        self.process_us / 1000.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_pass_at_the_stride_and_losses_carry_over() {
        let mut d = Decimator::default();
        let passed: Vec<u32> = (0..12).filter(|&s| d.pass(0, s, 0, 3).is_some()).collect();
        assert_eq!(passed, [0, 3, 6, 9]);
        // A lost frame shifts the pattern; its loss is reported with the next frame passed.
        let mut d = Decimator::default();
        assert_eq!(d.pass(0, 0, 0, 3), Some(0));
        assert_eq!(d.pass(0, 2, 1, 3), None);
        assert_eq!(d.pass(0, 4, 0, 3), Some(1));
        // A new epoch passes at once.
        assert_eq!(d.pass(1, 5, 0, 3), Some(0));
    }

    #[test]
    fn a_slow_network_gets_the_stride_it_keeps_up_at() {
        let mut a = AutoStride::default();
        let t0 = Instant::now();
        let mut chosen = None;
        // A 10 ms camera, a 45 ms network: five camera frames pass per network frame.
        for k in 0..20u32 {
            let seq = 5 * k;
            if let Some(s) = a.observe(45_000, 0, seq, t0 + Duration::from_millis(u64::from(seq) * 10), 1) {
                chosen = Some((k, s));
                break;
            }
        }
        let (k, s) = chosen.expect("a stride");
        assert_eq!(s, 5);
        assert!(k >= DECIMATION_HOLD - 1, "after {k} frames");
        assert!((a.camera_interval_ms() - 10.0).abs() < 0.01 && (a.process_ms() - 45.0).abs() < 0.01);
    }
}
