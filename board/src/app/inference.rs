//! The inference thread: takes the newest frame, resets the processor's state when the stream
//! epoch changes or a gap is too long, runs the processor into the view mailbox, adapts the
//! decimation stride, scores against the source's truth and feeds the recorder.

use super::scoring::{Scoring, TrackScore};
use super::stopping;
use crate::decimation::AutoStride;
use crate::frame::{FrameBuf, FrameMeta, FrameRef};
use crate::mailbox::{Reader, Take, Writer};
use crate::processor::{DepthMap, FrameProcessor, ProcessError, ProcessedView};
use crate::record::{RecordReport, Recorder};
use crate::stats::Counters;
use crate::telemetry::{Event, Telemetry};
use core::fmt::Write as _;
use dsn_runtime::metrics::DepthMetrics;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering::Relaxed};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the inference thread measured, for the summary.
#[derive(Debug, Default)]
pub(super) struct InferenceReport {
    /// Mean depth metrics over the compared frames, if any.
    pub depth: Option<DepthMetrics>,
    /// Frames whose depth was compared with the truth.
    pub depth_frames: u64,
    /// Trajectory error of the last segment.
    pub track: TrackScore,
    /// Microseconds the processor spent on the frames it processed without error.
    pub process_us_sum: u64,
    /// The recorder's report, when recording.
    pub record: Option<RecordReport>,
    /// Frames overwritten in the frame mailbox before inference took them.
    pub superseded: u64,
}

/// What the inference thread shares with the others.
pub(super) struct InferenceLink {
    /// Set to stop the run.
    pub stop: Arc<AtomicBool>,
    /// The run's counters (processed, process errors, state resets).
    pub counters: Arc<Counters>,
    /// Where `state_reset`, `process_error`, `fov` and `decimation` go.
    pub telemetry: Telemetry,
    /// The decimation stride in force; set here in automatic mode.
    pub stride: Arc<AtomicU32>,
    /// Choose the stride automatically from the processing time.
    pub auto_stride: bool,
    /// Records what the network saw and computed, when set.
    pub recorder: Option<Recorder>,
}

/// Starts the inference thread; it ends when the frame mailbox closes or the run stops, and
/// returns what it measured.
pub(super) fn spawn(
    link: InferenceLink,
    processor: Box<dyn FrameProcessor>,
    frames: Reader<FrameBuf>,
    views: Writer<ProcessedView>,
) -> std::io::Result<JoinHandle<InferenceReport>> {
    std::thread::Builder::new()
        .name("inference".into())
        .spawn(move || Inference::new(link, processor).run(frames, views))
}

struct Inference {
    link: InferenceLink,
    processor: Box<dyn FrameProcessor>,
    trained_max_stride: u32,
    scoring: Scoring,
    process_us_sum: u64,
    last_epoch: Option<u32>,
    truth: DepthMap,
    reason: heapless::String<96>,
    auto: AutoStride,
    last_fov: Option<dsn_runtime::FovMask>,
}

impl Inference {
    fn new(link: InferenceLink, processor: Box<dyn FrameProcessor>) -> Self {
        Inference {
            trained_max_stride: processor.trained_max_stride(),
            link,
            processor,
            scoring: Scoring::default(),
            process_us_sum: 0,
            last_epoch: None,
            truth: DepthMap::default(),
            reason: heapless::String::new(),
            auto: AutoStride::default(),
            last_fov: None,
        }
    }

    fn run(mut self, mut frames: Reader<FrameBuf>, mut views: Writer<ProcessedView>) -> InferenceReport {
        while !stopping(&self.link.stop) {
            let frame = match frames.take(Duration::from_millis(100)) {
                Take::Item(f) => f,
                Take::Empty => continue,
                Take::Closed => break,
            };
            let meta = frame.meta;
            let segment_start = self.start_segment_if_needed(&meta);
            let f = match frame.as_frame() {
                Ok(f) => f,
                Err(e) => {
                    drop(frame);
                    frames.mark_done();
                    self.link.counters.process_errors.fetch_add(1, Relaxed);
                    self.report_error(meta.sequence, e);
                    continue;
                }
            };
            let mut view = views.slot();
            let res = self.process(&f, &frame, &mut view, segment_start);
            let us = view.process_us;
            drop(view);
            drop(frame);
            frames.mark_done();
            match res {
                Ok(()) => {
                    self.process_us_sum += us as u64;
                    self.link.counters.processed.fetch_add(1, Relaxed);
                    views.publish();
                }
                Err(e) => {
                    self.link.counters.process_errors.fetch_add(1, Relaxed);
                    self.report_error(meta.sequence, e);
                }
            }
        }
        drop(views);
        InferenceReport {
            depth: self.scoring.depth_mean(),
            depth_frames: self.scoring.depth_frames(),
            track: self.scoring.track(),
            process_us_sum: self.process_us_sum,
            record: self.link.recorder.take().map(|r| r.finish()),
            superseded: frames.counts().1,
        }
    }

    /// Resets the processor at the first frame, a new stream epoch or a gap beyond what it
    /// bridges; true when a new segment starts here.
    fn start_segment_if_needed(&mut self, meta: &FrameMeta) -> bool {
        let why = match self.last_epoch {
            None => Some("start"),
            Some(e) if e != meta.epoch => Some("epoch"),
            _ if meta.dropped_before > self.processor.max_gap() => Some("gap"),
            _ => None,
        };
        if let Some(why) = why {
            self.scoring.restart_track();
            self.processor.reset();
            self.state_reset(why, meta);
        }
        self.last_epoch = Some(meta.epoch);
        why.is_some()
    }

    /// Runs the processor on `f` (the checked view of `frame`) into `view`, then does
    /// everything that follows from its result except publishing.
    fn process(
        &mut self,
        f: &FrameRef<'_>,
        frame: &FrameBuf,
        view: &mut ProcessedView,
        mut segment_start: bool,
    ) -> Result<(), ProcessError> {
        let meta = frame.meta;
        view.meta = meta;
        let t0 = Instant::now();
        let res = self.processor.process(f, view);
        let us = t0.elapsed().as_micros().min(u32::MAX as u128) as u32;
        view.process_us = us;
        if self.link.auto_stride {
            self.adapt_stride(us, &meta);
        }
        view.abs_rel = None;
        let truth_ok = res.is_ok() && view.has_depth && frame.truth.present && self.score_depth(frame, view);
        res?;
        if let Some(f) = view.fov {
            self.report_fov(f, view.fov_why, meta.sequence);
        }
        if view.reset.is_some() {
            self.scoring.restart_track();
            segment_start = true;
        }
        if view.has_depth {
            self.record(frame, view, segment_start, truth_ok);
        }
        if let (Some(w), Some(g)) = (view.world, frame.truth.pose) {
            self.scoring.add_pose(w, g);
        }
        if let Some(why) = view.reset {
            self.state_reset(why, &meta);
        }
        Ok(())
    }

    /// Automatic decimation: lets the stride follow the processing time.
    fn adapt_stride(&mut self, us: u32, meta: &FrameMeta) {
        let current = self.link.stride.load(Relaxed);
        if let Some(n) = self.auto.observe(us, meta.epoch, meta.sequence, meta.received_at, current) {
            self.link.stride.store(n, Relaxed);
            self.link.telemetry.emit(&Event::Decimation {
                stride: n,
                camera_interval_ms: self.auto.camera_interval_ms(),
                process_ms: self.auto.process_ms(),
                trained_max_stride: self.trained_max_stride,
                beyond_training: n > self.trained_max_stride,
            });
        }
    }

    /// Compares the view's depth with the frame's truth at the network's resolution; true when
    /// the truth could be resampled to it (it is then in `self.truth`).
    fn score_depth(&mut self, frame: &FrameBuf, view: &mut ProcessedView) -> bool {
        let (dw, dh) = (view.depth.width, view.depth.height);
        if !self.processor.resample_truth(&frame.truth, &mut self.truth)
            || (self.truth.width, self.truth.height) != (dw, dh)
        {
            return false;
        }
        if let Some(a) = self.scoring.add_depth(view.depth.values(), self.truth.values()) {
            view.abs_rel = Some(a);
        }
        true
    }

    /// A `fov` event when the field of view the processor found changes.
    fn report_fov(&mut self, f: dsn_runtime::FovMask, why: &'static str, sequence: u32) {
        if self.last_fov == Some(f) {
            return;
        }
        self.last_fov = Some(f);
        self.link.telemetry.emit(&Event::Fov {
            region: match f {
                None => "full",
                Some(e) if e.rect => "rectangle",
                Some(_) => "ellipse",
            },
            ellipse: f.map(|e| [e.cx, e.cy, e.rx, e.ry]),
            why,
            sequence,
        });
    }

    /// Hands what the network saw and computed for this frame to the recorder, if recording
    /// and it has a free frame (otherwise the recorder counts the frame as dropped).
    fn record(&self, frame: &FrameBuf, view: &ProcessedView, segment_start: bool, truth_ok: bool) {
        let Some(rec) = self.link.recorder.as_ref() else {
            return;
        };
        let Some(mut rf) = rec.take() else {
            return;
        };
        let (w, h) = (view.depth.width, view.depth.height);
        rf.set_size(w, h);
        let n = w as usize * h as usize;
        if !self.processor.network_view(&mut rf.rgb[..3 * n]) {
            rec.give_back(rf);
            return;
        }
        rf.timestamp_s = frame.meta.timestamp_us as f64 * 1e-6;
        rf.sequence = frame.meta.sequence;
        rf.depth_mm[..n].copy_from_slice(view.depth.values());
        rf.pose = view.world;
        rf.reset = segment_start;
        rf.has_truth_depth = truth_ok;
        if truth_ok {
            rf.truth_depth_mm[..n].copy_from_slice(self.truth.values());
        }
        rf.truth_pose = frame.truth.pose;
        rec.submit(rf);
    }

    fn state_reset(&self, reason: &'static str, meta: &FrameMeta) {
        self.link.counters.state_resets.fetch_add(1, Relaxed);
        self.link.telemetry.emit(&Event::StateReset {
            reason,
            epoch: meta.epoch,
            sequence: meta.sequence,
            gap: meta.dropped_before,
        });
    }

    fn report_error(&mut self, sequence: u32, e: impl core::fmt::Display) {
        self.reason.clear();
        let _ = write!(self.reason, "{e}");
        self.link.telemetry.emit(&Event::ProcessError {
            sequence,
            reason: &self.reason,
        });
    }
}
