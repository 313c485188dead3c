//! Counters shared by the board's threads, a fixed-size latency histogram and the run summary.

use serde::Serialize;
use std::sync::atomic::{AtomicU32, AtomicU64, AtomicU8, Ordering::Relaxed};

/// What the camera side is doing, for the HUD and telemetry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceState {
    /// Not started yet.
    Starting,
    /// Waiting for the camera to appear (missing at start or gone mid-stream).
    Waiting,
    /// Frames are flowing.
    Streaming,
    /// The source has no more frames (end of a file or a frame limit).
    Ended,
}

impl SourceState {
    fn from_u8(v: u8) -> Self {
        match v {
            1 => SourceState::Waiting,
            2 => SourceState::Streaming,
            3 => SourceState::Ended,
            _ => SourceState::Starting,
        }
    }

    /// A short label for the HUD.
    pub fn label(self) -> &'static str {
        match self {
            SourceState::Starting => "STARTING",
            SourceState::Waiting => "NO CAMERA - WAITING",
            SourceState::Streaming => "LIVE",
            SourceState::Ended => "ENDED",
        }
    }
}

/// Counters updated by the capture, inference and display threads (all relaxed atomics: each
/// is a monotonic count read for reports, never used to order memory).
#[derive(Debug, Default)]
pub struct Counters {
    /// Frames received from the source and handed to the mailbox.
    pub captured: AtomicU64,
    /// Frames the source lost, counted from sequence-number gaps.
    pub dropped: AtomicU64,
    /// Buffers the driver flagged with `V4L2_BUF_FLAG_ERROR` (skipped).
    pub error_buffers: AtomicU64,
    /// Buffers too short for the negotiated format (skipped).
    pub short_buffers: AtomicU64,
    /// Times streaming was restarted after a fatal streaming error (EIO).
    pub stream_restarts: AtomicU32,
    /// Times the camera disappeared mid-stream (ENODEV).
    pub disconnects: AtomicU32,
    /// Times the camera was opened again after it had been lost.
    pub reconnects: AtomicU32,
    /// Sequence-number wraps seen.
    pub seq_wraps: AtomicU32,
    /// Frames the inference stage processed.
    pub processed: AtomicU64,
    /// Frames the inference stage failed on (skipped).
    pub process_errors: AtomicU64,
    /// Frames the display stage drew.
    pub displayed: AtomicU64,
    /// Times the recurrent state was reset.
    pub state_resets: AtomicU32,
    /// Writes a sink failed.
    pub sink_errors: AtomicU64,
    /// Camera frames not passed to the network on purpose (decimation).
    pub decimated: AtomicU64,
    state: AtomicU8,
}

impl Counters {
    /// Sets the source state.
    pub fn set_state(&self, s: SourceState) {
        self.state.store(s as u8, Relaxed);
    }

    /// The source state.
    pub fn state(&self) -> SourceState {
        SourceState::from_u8(self.state.load(Relaxed))
    }
}

/// Latencies in whole milliseconds, 0 to [`LatencyHistogram::MAX_MS`] (larger ones land in
/// the last bucket). Fixed size: recording never allocates.
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    buckets: [u32; Self::MAX_MS as usize + 1],
    count: u64,
    sum_us: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram {
            buckets: [0; Self::MAX_MS as usize + 1],
            count: 0,
            sum_us: 0,
        }
    }
}

impl LatencyHistogram {
    /// The largest latency with its own bucket, in milliseconds.
    pub const MAX_MS: u32 = 2000;

    /// Records one latency in microseconds.
    pub fn record_us(&mut self, us: u64) {
        let ms = (us / 1000).min(Self::MAX_MS as u64) as usize;
        self.buckets[ms] = self.buckets[ms].saturating_add(1);
        self.count += 1;
        self.sum_us += us;
    }

    /// Number of latencies recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Mean latency in milliseconds (0 when empty).
    pub fn mean_ms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_us as f64 / self.count as f64 / 1000.0
        }
    }

    /// The `q` quantile (0..=1) in milliseconds, to bucket precision (1 ms); 0 when empty.
    pub fn quantile_ms(&self, q: f64) -> u32 {
        if self.count == 0 {
            return 0;
        }
        let target = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (ms, &n) in self.buckets.iter().enumerate() {
            seen += n as u64;
            if seen >= target {
                return ms as u32;
            }
        }
        Self::MAX_MS
    }

    /// Forgets everything recorded.
    pub fn clear(&mut self) {
        *self = LatencyHistogram::default();
    }
}

/// What a run did, printed and written to telemetry when it stops.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// Why the run stopped (`signal`, `frame_limit`, `source_ended`, `error`).
    pub reason: &'static str,
    /// Seconds from start to stop.
    pub seconds: f64,
    /// Frames received from the source.
    pub captured: u64,
    /// Frames lost by the source (sequence gaps).
    pub dropped: u64,
    /// Frames received but overwritten in the mailbox before inference took them.
    pub superseded: u64,
    /// Buffers flagged as errors by the driver.
    pub error_buffers: u64,
    /// Buffers shorter than the format needs.
    pub short_buffers: u64,
    /// Frames processed by the inference stage.
    pub processed: u64,
    /// Frames the inference stage failed on.
    pub process_errors: u64,
    /// Frames drawn.
    pub displayed: u64,
    /// Streaming restarts after fatal errors.
    pub stream_restarts: u32,
    /// Camera disappearances.
    pub disconnects: u32,
    /// Camera reopenings after a loss.
    pub reconnects: u32,
    /// Sequence wraps seen.
    pub seq_wraps: u32,
    /// Recurrent state resets.
    pub state_resets: u32,
    /// Failed sink writes.
    pub sink_errors: u64,
    /// Camera frames not passed to the network on purpose (decimation; not losses).
    pub decimated: u64,
    /// The decimation stride in force at the end (1: every frame).
    pub decimation_stride: u32,
    /// Frames drawn per second over the whole run.
    pub display_fps: f64,
    /// Frames processed per second over the whole run.
    pub process_fps: f64,
    /// Mean latency from frame receipt to display, in ms.
    pub latency_ms_mean: f64,
    /// Median latency, in ms.
    pub latency_ms_p50: u32,
    /// 95th percentile latency, in ms.
    pub latency_ms_p95: u32,
    /// Mean time the processor took per frame, in ms.
    pub process_ms_mean: f64,
    /// Depth abs-rel against the simulator's truth (per-frame mean), when known.
    pub depth_abs_rel: Option<f64>,
    /// Depth RMSE against the simulator's truth in mm (per-frame mean), when known.
    pub depth_rmse_mm: Option<f64>,
    /// Scale-invariant log error against the truth (per-frame mean), when known.
    pub depth_sc_inv: Option<f64>,
    /// Frames compared against truth.
    pub depth_frames_compared: u64,
    /// Absolute trajectory error (RMSE, mm) against the simulator's poses over the last
    /// segment (since the last state reset), rigidly aligned; when known.
    pub ate_rigid_mm: Option<f64>,
    /// The same with a similarity (scale) alignment.
    pub ate_sim3_mm: Option<f64>,
    /// Poses in that segment.
    pub ate_frames: u64,
    /// Threads the processor ran the network on.
    pub threads: u32,
    /// The network's int8 kernel tier, if it ran one.
    pub tier: Option<&'static str>,
    /// With `--record`: frames written to the recording.
    pub recorded: Option<u64>,
    /// With `--record`: frames not recorded because the disk fell behind (the queue was full).
    pub record_dropped: Option<u64>,
    /// With `--record`: frames whose files could not be written.
    pub record_write_errors: Option<u64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_quantiles() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_ms(0.5), 0);
        for ms in 1..=100u64 {
            h.record_us(ms * 1000 + 500);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile_ms(0.5), 50);
        assert_eq!(h.quantile_ms(0.95), 95);
        assert!((h.mean_ms() - 51.0).abs() < 1e-9);
        h.record_us(10_000_000);
        assert_eq!(h.quantile_ms(1.0), LatencyHistogram::MAX_MS);
    }

    #[test]
    fn state_round_trip() {
        let c = Counters::default();
        assert_eq!(c.state(), SourceState::Starting);
        for s in [
            SourceState::Waiting,
            SourceState::Streaming,
            SourceState::Ended,
        ] {
            c.set_state(s);
            assert_eq!(c.state(), s);
        }
    }
}
