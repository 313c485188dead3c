//! The board's threads: capture -> mailbox (newest wins) -> inference -> mailbox -> display
//! and sinks, with telemetry throughout.
//!
//! - The capture thread owns the [`FrameSource`] and copies each frame into the writer's slot
//!   of the frame mailbox.
//! - The inference thread takes the newest frame, resets the processor's state when the
//!   stream epoch changes or a gap is too long, and writes a [`ProcessedView`] into the view
//!   mailbox. (The processor may run its layers on its own worker threads.)
//! - The display stage (the calling thread) takes the newest view, draws it with the HUD and
//!   hands the canvas to each sink; it writes `stats` telemetry every period.
//!
//! All buffers are allocated before the first frame; with stable frame sizes the steady state
//! allocates nothing (see the counting-allocator test).

use crate::capture::{FrameSource, Next};
use crate::display::{Display, HudInfo};
use crate::frame::{FrameBuf, FrameMeta, PixelFormat};
use crate::mailbox::{mailbox, Take};
use crate::processor::{DepthMap, FrameProcessor, ProcessedView};
use crate::decimation::{AutoStride, Decimator};
use crate::signals;
use crate::sinks::Sink;
use crate::stats::{Counters, LatencyHistogram, SourceState, Summary};
use crate::telemetry::{Event, Telemetry};
use core::fmt::Write as _;
use dsn_runtime::metrics::{ate, depth_metrics, Alignment, DepthMetricsMean};
use dsn_runtime::Pose;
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

struct InferenceReport {
    depth: DepthMetricsMean,
    ate_rigid_mm: Option<f64>,
    ate_sim3_mm: Option<f64>,
    ate_frames: u64,
    process_us_sum: u64,
    record: Option<crate::record::RecordReport>,
}

impl InferenceReport {
    fn empty() -> Self {
        InferenceReport {
            depth: DepthMetricsMean::default(),
            ate_rigid_mm: None,
            ate_sim3_mm: None,
            ate_frames: 0,
            process_us_sum: 0,
            record: None,
        }
    }
}

/// Poses kept for the trajectory error (allocated once; later poses are not compared).
const MAX_TRACK: usize = 100_000;

/// Runs the board until the source ends, the frame limit is reached, `stop` is set or a
/// signal arrives. Never panics on anything a source, processor or sink does.
pub fn run(
    mut source: Box<dyn FrameSource>,
    mut processor: Box<dyn FrameProcessor>,
    mut sinks: Vec<Box<dyn Sink>>,
    telemetry: Telemetry,
    counters: Arc<Counters>,
    mut opts: RunOptions,
) -> Summary {
    let start = Instant::now();
    let (dw, dh) = opts.display;
    let (proc_threads, proc_tier) = (processor.threads() as u32, processor.tier());
    telemetry.emit(&Event::Start {
        mode: opts.mode,
        processor: processor.name(),
        inference: processor.is_inference(),
        threads: proc_threads,
        tier: proc_tier,
        version: env!("CARGO_PKG_VERSION"),
        display: [dw, dh],
    });
    let stop = opts.stop.clone();
    let cap = opts.frame_capacity;
    let (proc_name, proc_inference) = (processor.name(), processor.is_inference());
    let (mut frame_w, mut frame_r) = mailbox(|| FrameBuf::with_capacity(cap));
    let blank = FrameMeta::new(PixelFormat::Grey, 1, 1);
    let (mut view_w, mut view_r) = mailbox(|| ProcessedView::new(blank));
    let source_failed = Arc::new(AtomicBool::new(false));
    let lockstep = opts.lockstep;
    let recorder = opts.recorder.take();
    // The decimation stride in force: the capture thread reads it, the inference thread sets it
    // in automatic mode.
    let stride = Arc::new(AtomicU32::new(match opts.decimation {
        Decimation::Fixed(n) => n.clamp(1, MAX_DECIMATION),
        Decimation::Auto => 1,
    }));
    let auto_stride = opts.decimation == Decimation::Auto;
    let trained_max_stride = processor.trained_max_stride();
    if let Decimation::Fixed(n) = opts.decimation {
        if n > 1 {
            telemetry.emit(&Event::Decimation {
                stride: stride.load(Relaxed),
                camera_interval_ms: 0.0,
                process_ms: 0.0,
                trained_max_stride,
                beyond_training: stride.load(Relaxed) > trained_max_stride,
            });
        }
    }

    // Capture.
    let capture = {
        let (stop, counters, telemetry, failed, stride) = (
            stop.clone(),
            counters.clone(),
            telemetry.clone(),
            source_failed.clone(),
            stride.clone(),
        );
        std::thread::Builder::new()
            .name("capture".into())
            .spawn(move || {
                let mut decimator = Decimator::default();
                while !stopping(&stop) {
                    if lockstep && !frame_w.wait_done(Duration::from_millis(100)) {
                        continue;
                    }
                    let r = {
                        let mut slot = frame_w.slot();
                        source.next_frame(&mut slot)
                    };
                    match r {
                        Ok(Next::Frame) => {
                            counters.captured.fetch_add(1, Relaxed);
                            if counters.state() != SourceState::Streaming {
                                counters.set_state(SourceState::Streaming);
                            }
                            let n = stride.load(Relaxed).max(1);
                            let mut slot = frame_w.slot();
                            let m = slot.meta;
                            match decimator.pass(m.epoch, m.sequence, m.dropped_before, n) {
                                Some(lost) => {
                                    slot.meta.decimation = n;
                                    slot.meta.dropped_before = lost;
                                    drop(slot);
                                    frame_w.publish();
                                }
                                None => {
                                    counters.decimated.fetch_add(1, Relaxed);
                                }
                            }
                        }
                        Ok(Next::Idle) => {}
                        Ok(Next::Ended) => break,
                        Err(e) => {
                            let text = e.to_string();
                            telemetry.emit(&Event::SourceFailed {
                                source: source.name(),
                                reason: &text,
                            });
                            failed.store(true, Relaxed);
                            break;
                        }
                    }
                }
                if !stopping(&stop) {
                    counters.set_state(SourceState::Ended);
                }
                // Dropping the writer closes the mailbox; the source is closed here too.
                drop(frame_w);
                drop(source);
            })
    };

    // Inference.
    let inference = {
        let (stop, counters, telemetry) = (stop.clone(), counters.clone(), telemetry.clone());
        let stride = stride.clone();
        std::thread::Builder::new()
            .name("inference".into())
            .spawn(move || {
                let mut report = InferenceReport::empty();
                let mut est: Vec<Pose> = Vec::with_capacity(MAX_TRACK);
                let mut gt: Vec<Pose> = Vec::with_capacity(MAX_TRACK);
                let mut last_epoch: Option<u32> = None;
                let mut truth = DepthMap::default();
                let mut reason: heapless::String<96> = heapless::String::new();
                let recorder = recorder;
                let mut auto = AutoStride::default();
                let mut last_fov: Option<dsn_runtime::FovMask> = None;
                while !stopping(&stop) {
                    let frame = match frame_r.take(Duration::from_millis(100)) {
                        Take::Item(f) => f,
                        Take::Empty => continue,
                        Take::Closed => break,
                    };
                    let meta = frame.meta;
                    let why = match last_epoch {
                        None => Some("start"),
                        Some(e) if e != meta.epoch => Some("epoch"),
                        _ if meta.dropped_before > processor.max_gap() => Some("gap"),
                        _ => None,
                    };
                    let mut segment_start = why.is_some();
                    if let Some(why) = why {
                        est.clear();
                        gt.clear();
                        processor.reset();
                        counters.state_resets.fetch_add(1, Relaxed);
                        telemetry.emit(&Event::StateReset {
                            reason: why,
                            epoch: meta.epoch,
                            sequence: meta.sequence,
                            gap: meta.dropped_before,
                        });
                    }
                    last_epoch = Some(meta.epoch);
                    let f = match frame.as_frame() {
                        Ok(f) => f,
                        Err(e) => {
                            drop(frame);
                            frame_r.mark_done();
                            counters.process_errors.fetch_add(1, Relaxed);
                            reason.clear();
                            let _ = write!(reason, "{e}");
                            telemetry.emit(&Event::ProcessError {
                                sequence: meta.sequence,
                                reason: &reason,
                            });
                            continue;
                        }
                    };
                    let mut view = view_w.slot();
                    view.meta = meta;
                    let t0 = Instant::now();
                    let res = processor.process(&f, &mut view);
                    let us = t0.elapsed().as_micros().min(u32::MAX as u128) as u32;
                    view.process_us = us;
                    if auto_stride {
                        let current = stride.load(Relaxed);
                        if let Some(n) = auto.observe(us, meta.epoch, meta.sequence, meta.received_at, current) {
                            stride.store(n, Relaxed);
                            telemetry.emit(&Event::Decimation {
                                stride: n,
                                camera_interval_ms: auto.camera_interval_ms(),
                                process_ms: auto.process_ms(),
                                trained_max_stride,
                                beyond_training: n > trained_max_stride,
                            });
                        }
                    }
                    view.abs_rel = None;
                    let mut truth_ok = false;
                    if res.is_ok() && view.has_depth && frame.truth.present {
                        let (dw, dh) = (view.depth.width, view.depth.height);
                        if processor.resample_truth(&frame.truth, &mut truth)
                            && (truth.width, truth.height) == (dw, dh)
                        {
                            truth_ok = true;
                            if let Ok(m) = depth_metrics(view.depth.values(), truth.values(), None)
                            {
                                report.depth.add(&m);
                                view.abs_rel = Some(m.abs_rel as f32);
                            }
                        }
                    }
                    if let (Ok(()), Some(f)) = (&res, view.fov) {
                        if last_fov != Some(f) {
                            last_fov = Some(f);
                            telemetry.emit(&Event::Fov {
                                region: match f {
                                    None => "full",
                                    Some(e) if e.rect => "rectangle",
                                    Some(_) => "ellipse",
                                },
                                ellipse: f.map(|e| [e.cx, e.cy, e.rx, e.ry]),
                                why: view.fov_why,
                                sequence: meta.sequence,
                            });
                        }
                    }
                    if res.is_ok() && view.reset.is_some() {
                        est.clear();
                        gt.clear();
                        segment_start = true;
                    }
                    if let (Ok(()), true, Some(rec)) = (&res, view.has_depth, recorder.as_ref()) {
                        if let Some(mut rf) = rec.take() {
                            let (w, h) = (view.depth.width, view.depth.height);
                            rf.set_size(w, h);
                            let n = w as usize * h as usize;
                            if processor.network_view(&mut rf.rgb[..3 * n]) {
                                rf.timestamp_s = meta.timestamp_us as f64 * 1e-6;
                                rf.sequence = meta.sequence;
                                rf.depth_mm[..n].copy_from_slice(view.depth.values());
                                rf.pose = view.world;
                                rf.reset = segment_start;
                                rf.has_truth_depth = truth_ok;
                                if truth_ok {
                                    rf.truth_depth_mm[..n].copy_from_slice(truth.values());
                                }
                                rf.truth_pose = frame.truth.pose;
                                rec.submit(rf);
                            } else {
                                rec.give_back(rf);
                            }
                        }
                    }
                    if let (Ok(()), Some(w), Some(g)) = (&res, view.world, frame.truth.pose) {
                        if est.len() < MAX_TRACK {
                            est.push(w);
                            gt.push(g);
                        }
                    }
                    if let (Ok(()), Some(why)) = (&res, view.reset) {
                        counters.state_resets.fetch_add(1, Relaxed);
                        telemetry.emit(&Event::StateReset {
                            reason: why,
                            epoch: meta.epoch,
                            sequence: meta.sequence,
                            gap: meta.dropped_before,
                        });
                    }
                    drop(view);
                    drop(frame);
                    frame_r.mark_done();
                    match res {
                        Ok(()) => {
                            report.process_us_sum += us as u64;
                            counters.processed.fetch_add(1, Relaxed);
                            view_w.publish();
                        }
                        Err(e) => {
                            counters.process_errors.fetch_add(1, Relaxed);
                            reason.clear();
                            let _ = write!(reason, "{e}");
                            telemetry.emit(&Event::ProcessError {
                                sequence: meta.sequence,
                                reason: &reason,
                            });
                        }
                    }
                }
                drop(view_w);
                report.record = recorder.map(|r| r.finish());
                if est.len() >= 3 {
                    report.ate_frames = est.len() as u64;
                    report.ate_rigid_mm = ate(&est, &gt, Alignment::Rigid).ok().map(|a| a.rmse_mm);
                    report.ate_sim3_mm = ate(&est, &gt, Alignment::Similarity)
                        .ok()
                        .map(|a| a.rmse_mm);
                }
                let superseded = frame_r.counts().1;
                (report, superseded)
            })
    };

    // Display and sinks, on this thread.
    let mut display = Display::new(dw, dh, opts.depth_range_mm.0, opts.depth_range_mm.1);
    let mut hist = LatencyHistogram::default();
    let mut sink_failed = [false; 8];
    let mut period_start = Instant::now();
    let (mut period_frames, mut period_lat_us, mut period_proc_us) = (0u64, 0u64, 0u64);
    let (mut hud_fps, mut hud_lat) = (0.0f64, 0.0f64);
    let mut last_idle_draw = Instant::now();
    let mut last_seq = (0u32, 0u32);
    let mut centre: Option<f32> = None;
    let mut reason = "signal";
    loop {
        if stopping(&stop) {
            if opts
                .max_frames
                .is_some_and(|m| counters.displayed.load(Relaxed) >= m)
            {
                reason = "frame_limit";
            }
            break;
        }
        let hud_base = HudInfo {
            fps: hud_fps,
            latency_ms: hud_lat,
            dropped: counters.dropped.load(Relaxed),
            errors: counters.error_buffers.load(Relaxed),
            state: counters.state(),
            processor: "",
            inference: false,
            recoveries: counters.stream_restarts.load(Relaxed) + counters.reconnects.load(Relaxed),
        };
        match view_r.take(Duration::from_millis(100)) {
            Take::Item(view) => {
                let latency_us = view.meta.received_at.elapsed().as_micros() as u64;
                let hud = HudInfo {
                    processor: proc_name,
                    inference: proc_inference,
                    ..hud_base
                };
                display.render(Some(&view), &hud);
                centre = if view.has_depth {
                    view.depth.centre_mm()
                } else {
                    None
                };
                last_seq = (view.meta.sequence, view.meta.epoch);
                period_proc_us += view.process_us as u64;
                drop(view);
                let index = counters.displayed.load(Relaxed);
                for (i, s) in sinks.iter_mut().enumerate() {
                    if let Err(e) = s.write(display.canvas(), index) {
                        counters.sink_errors.fetch_add(1, Relaxed);
                        if !sink_failed.get(i).copied().unwrap_or(true) {
                            sink_failed[i] = true;
                            let text = e.to_string();
                            telemetry.emit(&Event::SinkError {
                                sink: s.name(),
                                reason: &text,
                            });
                        }
                    }
                }
                let total_latency = latency_us;
                hist.record_us(total_latency);
                period_frames += 1;
                period_lat_us += total_latency;
                let shown = counters.displayed.fetch_add(1, Relaxed) + 1;
                if let Some(p) = opts.probe.as_mut() {
                    p(shown);
                }
                if opts.max_frames.is_some_and(|m| shown >= m) {
                    reason = "frame_limit";
                    stop.store(true, Relaxed);
                    break;
                }
            }
            Take::Empty => {
                // No new frame: while the camera is away, keep the screen saying so.
                if counters.state() != SourceState::Streaming
                    && last_idle_draw.elapsed() >= Duration::from_millis(250)
                {
                    last_idle_draw = Instant::now();
                    let hud = HudInfo {
                        processor: proc_name,
                        inference: proc_inference,
                        ..hud_base
                    };
                    display.render(None, &hud);
                    for s in sinks.iter_mut().filter(|s| s.wants_idle_frames()) {
                        let _ = s.write(display.canvas(), counters.displayed.load(Relaxed));
                    }
                }
            }
            Take::Closed => {
                // The mailbox also closes when a signal stopped the capture thread first: the
                // signal is the reason then, not the source.
                reason = if signals::stop_requested() {
                    "signal"
                } else if source_failed.load(Relaxed) {
                    "error"
                } else {
                    "source_ended"
                };
                break;
            }
        }
        let el = period_start.elapsed();
        if el >= opts.stats_every {
            let secs = el.as_secs_f64();
            hud_fps = period_frames as f64 / secs;
            hud_lat = if period_frames > 0 {
                period_lat_us as f64 / period_frames as f64 / 1000.0
            } else {
                0.0
            };
            let proc_ms = if period_frames > 0 {
                period_proc_us as f64 / period_frames as f64 / 1000.0
            } else {
                0.0
            };
            telemetry.emit(&Event::Stats {
                state: counters.state(),
                captured: counters.captured.load(Relaxed),
                processed: counters.processed.load(Relaxed),
                displayed: counters.displayed.load(Relaxed),
                dropped: counters.dropped.load(Relaxed),
                error_buffers: counters.error_buffers.load(Relaxed),
                superseded: view_r.counts().1,
                fps: hud_fps,
                latency_ms: hud_lat,
                process_ms: proc_ms,
                centre_depth_mm: centre,
                sequence: last_seq.0,
                epoch: last_seq.1,
            });
            period_start = Instant::now();
            period_frames = 0;
            period_lat_us = 0;
            period_proc_us = 0;
        }
    }
    stop.store(true, Relaxed);
    let _ = capture.map(|h| h.join());
    let (report, superseded) = match inference.map(|h| h.join()) {
        Ok(Ok(r)) => r,
        _ => (InferenceReport::empty(), 0),
    };
    for s in sinks.iter_mut() {
        if let Err(e) = s.finish(display.canvas()) {
            counters.sink_errors.fetch_add(1, Relaxed);
            let text = e.to_string();
            telemetry.emit(&Event::SinkError {
                sink: s.name(),
                reason: &text,
            });
        }
    }
    drop(sinks);
    let seconds = start.elapsed().as_secs_f64();
    let c = &counters;
    let processed = c.processed.load(Relaxed);
    let displayed = c.displayed.load(Relaxed);
    let summary = Summary {
        reason,
        seconds,
        captured: c.captured.load(Relaxed),
        dropped: c.dropped.load(Relaxed),
        superseded,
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
        decimation_stride: stride.load(Relaxed),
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
        depth_abs_rel: report.depth.mean().map(|m| m.abs_rel),
        depth_rmse_mm: report.depth.mean().map(|m| m.rmse),
        depth_sc_inv: report.depth.mean().map(|m| m.sc_inv),
        depth_frames_compared: report.depth.frames() as u64,
        ate_rigid_mm: report.ate_rigid_mm,
        ate_sim3_mm: report.ate_sim3_mm,
        ate_frames: report.ate_frames,
        threads: proc_threads,
        tier: proc_tier,
        recorded: report.record.map(|r| r.recorded),
        record_dropped: report.record.map(|r| r.dropped),
        record_write_errors: report.record.map(|r| r.write_errors),
    };
    telemetry.emit(&Event::Stop { summary: &summary });
    if opts.print_summary {
        if opts.summary_on_stderr {
            let _ = write_summary(&mut std::io::stderr(), &summary);
        } else {
            let _ = write_summary(&mut std::io::stdout(), &summary);
        }
    }
    summary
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
