//! The board's threads: capture -> mailbox (newest wins) -> inference -> mailbox -> display
//! and sinks, with telemetry throughout.
//!
//! - The capture thread (`capture`) owns the [`FrameSource`] and copies each frame into the
//!   writer's slot of the frame mailbox.
//! - The inference thread (`inference`) takes the newest frame, resets the processor's state
//!   when the stream epoch changes or a gap is too long, and writes a [`ProcessedView`] into the
//!   view mailbox. (The processor may run its layers on its own worker threads.) Accuracy
//!   against the source's truth is kept by [`scoring`].
//! - The display stage (`display`, on the calling thread) takes the newest view, draws it with
//!   the HUD and hands the canvas to each sink; it writes `stats` telemetry every period.
//!
//! All buffers are allocated before the first frame; with stable frame sizes the steady state
//! allocates nothing (see the counting-allocator test).

mod capture;
mod display;
mod inference;
pub mod scoring;

use crate::capture::FrameSource;
use crate::display::Display;
use crate::frame::{FrameBuf, FrameMeta, PixelFormat};
use crate::mailbox::mailbox;
use crate::processor::{FrameProcessor, ProcessedView};
use crate::signals;
use crate::sinks::Sink;
use crate::stats::{Counters, LatencyHistogram, Summary};
use crate::telemetry::{Event, Telemetry};
use inference::InferenceReport;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub use crate::decimation::{Decimation, DECIMATION_HOLD, DECIMATION_HOLD_TIME, MAX_DECIMATION};

/// Called after each drawn frame with the count of frames drawn so far.
pub type FrameProbe = Box<dyn FnMut(u64) + Send>;

/// How to run.
pub struct RunOptions {
    /// `run`, `sim`, `replay` or `pattern` (for telemetry).
    pub mode: &'static str,
    /// Stop after this many drawn frames.
    pub max_frames: Option<u64>,
    /// Period of `stats` telemetry.
    pub stats_every: Duration,
    /// Display size in pixels.
    pub display: (u32, u32),
    /// Depth colour range in mm.
    pub depth_range_mm: (f32, f32),
    /// Bytes to reserve in each frame buffer up front (0 = grow on the first frame).
    pub frame_capacity: usize,
    /// Set to stop the run (signals also stop it).
    pub stop: Arc<AtomicBool>,
    /// Observes each drawn frame (tests use it to measure the steady state).
    pub probe: Option<FrameProbe>,
    /// Print a human-readable summary at the end (to stdout, or to stderr when
    /// `summary_on_stderr`, e.g. because telemetry goes to stdout).
    pub print_summary: bool,
    /// See `print_summary`.
    pub summary_on_stderr: bool,
    /// Lockstep: the capture thread waits until inference took the previous frame, so no frame
    /// is superseded (for a simulated or recorded source, to measure every frame; a camera
    /// runs free).
    pub lockstep: bool,
    /// Record what the network saw and computed (`--record DIR`), written by its own thread.
    pub recorder: Option<crate::record::Recorder>,
    /// How many camera frames the network is shown.
    pub decimation: Decimation,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            mode: "run",
            max_frames: None,
            stats_every: Duration::from_secs(1),
            display: (960, 540),
            depth_range_mm: (5.0, 120.0),
            frame_capacity: 0,
            stop: Arc::new(AtomicBool::new(false)),
            probe: None,
            print_summary: false,
            summary_on_stderr: false,
            lockstep: false,
            recorder: None,
            decimation: Decimation::Fixed(1),
        }
    }
}

fn stopping(stop: &AtomicBool) -> bool {
    stop.load(Relaxed) || signals::stop_requested()
}

/// The processor's facts the telemetry and the summary carry (it moves to its thread).
#[derive(Clone, Copy)]
struct ProcessorFacts {
    name: &'static str,
    inference: bool,
    threads: u32,
    tier: Option<&'static str>,
}

impl ProcessorFacts {
    fn of(p: &dyn FrameProcessor) -> Self {
        ProcessorFacts {
            name: p.name(),
            inference: p.is_inference(),
            threads: p.threads() as u32,
            tier: p.tier(),
        }
    }

    /// The `start` event.
    fn announce(&self, telemetry: &Telemetry, mode: &'static str, (dw, dh): (u32, u32)) {
        telemetry.emit(&Event::Start {
            mode,
            processor: self.name,
            inference: self.inference,
            threads: self.threads,
            tier: self.tier,
            version: env!("CARGO_PKG_VERSION"),
            display: [dw, dh],
        });
    }
}

/// Runs the board until the source ends, the frame limit is reached, `stop` is set or a
/// signal arrives. Never panics on anything a source, processor or sink does.
pub fn run(
    source: Box<dyn FrameSource>,
    processor: Box<dyn FrameProcessor>,
    sinks: Vec<Box<dyn Sink>>,
    telemetry: Telemetry,
    counters: Arc<Counters>,
    mut opts: RunOptions,
) -> Summary {
    let start = Instant::now();
    let facts = ProcessorFacts::of(processor.as_ref());
    let (dw, dh) = opts.display;
    facts.announce(&telemetry, opts.mode, opts.display);
    let stop = opts.stop.clone();
    let cap = opts.frame_capacity;
    let (frame_w, frame_r) = mailbox(|| FrameBuf::with_capacity(cap));
    let blank = FrameMeta::new(PixelFormat::Grey, 1, 1);
    let (view_w, mut view_r) = mailbox(|| ProcessedView::new(blank));
    let source_failed = Arc::new(AtomicBool::new(false));
    let stride = Arc::new(AtomicU32::new(initial_stride(&opts, processor.trained_max_stride(), &telemetry)));
    let capture = capture::spawn(
        capture::CaptureLink {
            stop: stop.clone(),
            counters: counters.clone(),
            telemetry: telemetry.clone(),
            failed: source_failed.clone(),
            stride: stride.clone(),
            lockstep: opts.lockstep,
        },
        source,
        frame_w,
    );
    let inference = inference::spawn(
        inference::InferenceLink {
            stop: stop.clone(),
            counters: counters.clone(),
            telemetry: telemetry.clone(),
            stride: stride.clone(),
            auto_stride: opts.decimation == Decimation::Auto,
            recorder: opts.recorder.take(),
        },
        processor,
        frame_r,
        view_w,
    );
    let link = display::DisplayLink {
        stop: stop.clone(),
        counters: counters.clone(),
        telemetry: telemetry.clone(),
        source_failed,
        max_frames: opts.max_frames,
        stats_every: opts.stats_every,
        probe: opts.probe.take(),
        processor: facts.name,
        inference: facts.inference,
    };
    let (near, far) = opts.depth_range_mm;
    let mut stage = display::DisplayStage::new(link, Display::new(dw, dh, near, far), sinks);
    let reason = stage.run(&mut view_r);
    stop.store(true, Relaxed);
    let _ = capture.map(|h| h.join());
    let report = match inference.map(|h| h.join()) {
        Ok(Ok(r)) => r,
        _ => InferenceReport::default(),
    };
    stage.finish();
    let seconds = start.elapsed().as_secs_f64();
    let summary = summarize(reason, seconds, &counters, &stage.hist, &report, facts, stride.load(Relaxed));
    telemetry.emit(&Event::Stop { summary: &summary });
    if opts.print_summary {
        print_summary(&summary, opts.summary_on_stderr);
    }
    summary
}

/// Writes the summary for a person to stdout, or to stderr.
fn print_summary(summary: &Summary, on_stderr: bool) {
    let _ = if on_stderr {
        write_summary(&mut std::io::stderr(), summary)
    } else {
        write_summary(&mut std::io::stdout(), summary)
    };
}

/// The decimation stride to start with (a fixed one, said in a `decimation` event when above
/// 1; automatic decimation starts at 1).
fn initial_stride(opts: &RunOptions, trained_max_stride: u32, telemetry: &Telemetry) -> u32 {
    let n = match opts.decimation {
        Decimation::Fixed(n) => n.clamp(1, MAX_DECIMATION),
        Decimation::Auto => return 1,
    };
    if matches!(opts.decimation, Decimation::Fixed(f) if f > 1) {
        telemetry.emit(&Event::Decimation {
            stride: n,
            camera_interval_ms: 0.0,
            process_ms: 0.0,
            trained_max_stride,
            beyond_training: n > trained_max_stride,
        });
    }
    n
}

/// The run's summary from the counters and what the stages measured.
fn summarize(
    reason: &'static str,
    seconds: f64,
    c: &Counters,
    hist: &LatencyHistogram,
    report: &InferenceReport,
    facts: ProcessorFacts,
    decimation_stride: u32,
) -> Summary {
    let processed = c.processed.load(Relaxed);
    let displayed = c.displayed.load(Relaxed);
    let record = report.record;
    Summary {
        reason,
        seconds,
        captured: c.captured.load(Relaxed),
        dropped: c.dropped.load(Relaxed),
        superseded: report.superseded,
        error_buffers: c.error_buffers.load(Relaxed),
        short_buffers: c.short_buffers.load(Relaxed),
        processed,
        process_errors: c.process_errors.load(Relaxed),
        displayed,
        stream_restarts: c.stream_restarts.load(Relaxed),
        disconnects: c.disconnects.load(Relaxed),
        reconnects: c.reconnects.load(Relaxed),
        seq_wraps: c.seq_wraps.load(Relaxed),
        state_resets: c.state_resets.load(Relaxed),
        sink_errors: c.sink_errors.load(Relaxed),
        decimated: c.decimated.load(Relaxed),
        decimation_stride,
        display_fps: displayed as f64 / seconds.max(1e-9),
        process_fps: processed as f64 / seconds.max(1e-9),
        latency_ms_mean: hist.mean_ms(),
        latency_ms_p50: hist.quantile_ms(0.5),
        latency_ms_p95: hist.quantile_ms(0.95),
        process_ms_mean: if processed > 0 {
            report.process_us_sum as f64 / processed as f64 / 1000.0
        } else {
            0.0
        },
        depth_abs_rel: report.depth.map(|m| m.abs_rel),
        depth_rmse_mm: report.depth.map(|m| m.rmse),
        depth_sc_inv: report.depth.map(|m| m.sc_inv),
        depth_frames_compared: report.depth_frames,
        ate_rigid_mm: report.track.ate_rigid_mm,
        ate_sim3_mm: report.track.ate_sim3_mm,
        ate_frames: report.track.frames,
        threads: facts.threads,
        tier: facts.tier,
        recorded: record.map(|r| r.recorded),
        record_dropped: record.map(|r| r.dropped),
        record_write_errors: record.map(|r| r.write_errors),
    }
}

/// Writes the summary for a person.
pub fn write_summary(out: &mut dyn std::io::Write, s: &Summary) -> std::io::Result<()> {
    writeln!(
        out,
        "dsn-board stopped ({}) after {:.1} s",
        s.reason, s.seconds
    )?;
    writeln!(
        out,
        "  frames: {} captured, {} processed, {} displayed; {} dropped by the camera, {} superseded in the mailbox",
        s.captured, s.processed, s.displayed, s.dropped, s.superseded
    )?;
    writeln!(
        out,
        "  speed: {:.1} fps displayed, {:.1} fps processed, {:.2} ms per frame in the processor ({} {}{}{})",
        s.display_fps,
        s.process_fps,
        s.process_ms_mean,
        s.threads,
        if s.threads == 1 { "thread" } else { "threads" },
        if s.tier.is_some() { ", tier " } else { "" },
        s.tier.unwrap_or("")
    )?;
    writeln!(
        out,
        "  latency (frame received -> drawn): mean {:.1} ms, p50 {} ms, p95 {} ms",
        s.latency_ms_mean, s.latency_ms_p50, s.latency_ms_p95
    )?;
    writeln!(
        out,
        "  faults: {} error buffers, {} short buffers, {} stream restarts, {} disconnects, {} reconnects, {} sequence wraps, {} state resets",
        s.error_buffers, s.short_buffers, s.stream_restarts, s.disconnects, s.reconnects, s.seq_wraps, s.state_resets
    )?;
    match (s.depth_abs_rel, s.depth_rmse_mm, s.depth_sc_inv) {
        (Some(a), Some(r), Some(sc)) => writeln!(
            out,
            "  depth accuracy against the simulator's truth (mean over {} frames): abs-rel {:.4}, RMSE {:.2} mm, sc-inv {:.4}",
            s.depth_frames_compared, a, r, sc
        )?,
        _ => writeln!(out, "  depth accuracy: not measured (no depth or no truth)")?,
    }
    if let (Some(r), Some(m)) = (s.ate_rigid_mm, s.ate_sim3_mm) {
        writeln!(
            out,
            "  trajectory against the simulator's poses ({} poses since the last reset): ATE {:.2} mm rigid, {:.2} mm with scale",
            s.ate_frames, r, m
        )?;
    }
    if let (Some(r), Some(d), Some(e)) = (s.recorded, s.record_dropped, s.record_write_errors) {
        writeln!(
            out,
            "  recording: {r} frames written, {d} dropped (the disk fell behind), {e} write errors"
        )?;
    }
    Ok(())
}
