//! The display stage (on the calling thread): takes the newest view, draws it with the HUD,
//! hands the canvas to each sink and writes `stats` telemetry every period.

use super::{stopping, FrameProbe};
use crate::display::{Display, HudInfo};
use crate::mailbox::{Reader, Take};
use crate::processor::ProcessedView;
use crate::signals;
use crate::sinks::Sink;
use crate::stats::{Counters, LatencyHistogram, SourceState};
use crate::telemetry::{Event, Telemetry};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What the display stage shares with the other stages, and its settings.
pub(super) struct DisplayLink {
    /// Set to stop the run (the stage sets it at the frame limit).
    pub stop: Arc<AtomicBool>,
    /// The run's counters (displayed, sink errors; read for the HUD and `stats`).
    pub counters: Arc<Counters>,
    /// Where `sink_error` and `stats` go.
    pub telemetry: Telemetry,
    /// Set by the capture thread when the source failed.
    pub source_failed: Arc<AtomicBool>,
    /// Stop after this many drawn frames.
    pub max_frames: Option<u64>,
    /// Period of `stats` telemetry.
    pub stats_every: Duration,
    /// Observes each drawn frame.
    pub probe: Option<FrameProbe>,
    /// The processor's name, for the HUD.
    pub processor: &'static str,
    /// Whether the processor runs the network, for the HUD.
    pub inference: bool,
}

/// One `stats` period's sums.
#[derive(Clone, Copy)]
struct Period {
    start: Instant,
    frames: u64,
    latency_us: u64,
    process_us: u64,
}

impl Period {
    fn new() -> Self {
        Period {
            start: Instant::now(),
            frames: 0,
            latency_us: 0,
            process_us: 0,
        }
    }

    /// Mean of `sum_us` per frame in ms (0 without frames).
    fn mean_ms(&self, sum_us: u64) -> f64 {
        if self.frames > 0 {
            sum_us as f64 / self.frames as f64 / 1000.0
        } else {
            0.0
        }
    }
}

/// The display, its sinks and what the stage measures.
pub(super) struct DisplayStage {
    link: DisplayLink,
    display: Display,
    sinks: Vec<Box<dyn Sink>>,
    /// Receipt-to-display latency of every drawn frame.
    pub hist: LatencyHistogram,
    sink_failed: [bool; 8],
    period: Period,
    hud_fps: f64,
    hud_lat: f64,
    last_idle_draw: Instant,
    last_seq: (u32, u32),
    centre: Option<f32>,
}

impl DisplayStage {
    /// A stage drawing on `display` for `sinks`.
    pub fn new(link: DisplayLink, display: Display, sinks: Vec<Box<dyn Sink>>) -> Self {
        DisplayStage {
            link,
            display,
            sinks,
            hist: LatencyHistogram::default(),
            sink_failed: [false; 8],
            period: Period::new(),
            hud_fps: 0.0,
            hud_lat: 0.0,
            last_idle_draw: Instant::now(),
            last_seq: (0, 0),
            centre: None,
        }
    }

    /// Draws views until the run stops; returns why it stopped (`signal`, `frame_limit`,
    /// `error`, `source_ended`).
    pub fn run(&mut self, views: &mut Reader<ProcessedView>) -> &'static str {
        let c = self.link.counters.clone();
        loop {
            if stopping(&self.link.stop) {
                let limit = self.link.max_frames.is_some_and(|m| c.displayed.load(Relaxed) >= m);
                return if limit { "frame_limit" } else { "signal" };
            }
            let hud = HudInfo {
                fps: self.hud_fps,
                latency_ms: self.hud_lat,
                dropped: c.dropped.load(Relaxed),
                errors: c.error_buffers.load(Relaxed),
                state: c.state(),
                processor: self.link.processor,
                inference: self.link.inference,
                recoveries: c.stream_restarts.load(Relaxed) + c.reconnects.load(Relaxed),
            };
            match views.take(Duration::from_millis(100)) {
                Take::Item(view) => {
                    let latency_us = self.draw(&view, &hud);
                    drop(view);
                    if self.write_sinks(latency_us) {
                        self.link.stop.store(true, Relaxed);
                        return "frame_limit";
                    }
                }
                Take::Empty => self.idle(&hud),
                // The mailbox also closes when a signal stopped the capture thread first: the
                // signal is the reason then, not the source.
                Take::Closed => {
                    return if signals::stop_requested() {
                        "signal"
                    } else if self.link.source_failed.load(Relaxed) {
                        "error"
                    } else {
                        "source_ended"
                    };
                }
            }
            self.stats_if_due(views);
        }
    }

    /// Draws one view; returns its receipt-to-display latency in microseconds.
    fn draw(&mut self, view: &ProcessedView, hud: &HudInfo<'_>) -> u64 {
        let latency_us = view.meta.received_at.elapsed().as_micros() as u64;
        self.display.render(Some(view), hud);
        self.centre = if view.has_depth { view.depth.centre_mm() } else { None };
        self.last_seq = (view.meta.sequence, view.meta.epoch);
        self.period.process_us += view.process_us as u64;
        latency_us
    }

    /// Writes the drawn canvas to every sink and counts the frame as displayed; true when the
    /// frame limit is reached.
    fn write_sinks(&mut self, latency_us: u64) -> bool {
        let c = self.link.counters.clone();
        let index = c.displayed.load(Relaxed);
        for (i, s) in self.sinks.iter_mut().enumerate() {
            if let Err(e) = s.write(self.display.canvas(), index) {
                c.sink_errors.fetch_add(1, Relaxed);
                if !self.sink_failed.get(i).copied().unwrap_or(true) {
                    self.sink_failed[i] = true;
                    let text = e.to_string();
                    self.link.telemetry.emit(&Event::SinkError {
                        sink: s.name(),
                        reason: &text,
                    });
                }
            }
        }
        self.hist.record_us(latency_us);
        self.period.frames += 1;
        self.period.latency_us += latency_us;
        let shown = c.displayed.fetch_add(1, Relaxed) + 1;
        if let Some(p) = self.link.probe.as_mut() {
            p(shown);
        }
        self.link.max_frames.is_some_and(|m| shown >= m)
    }

    /// No new frame: while the camera is away, keep the screen saying so.
    fn idle(&mut self, hud: &HudInfo<'_>) {
        let c = &self.link.counters;
        if c.state() == SourceState::Streaming || self.last_idle_draw.elapsed() < Duration::from_millis(250) {
            return;
        }
        self.last_idle_draw = Instant::now();
        self.display.render(None, hud);
        for s in self.sinks.iter_mut().filter(|s| s.wants_idle_frames()) {
            let _ = s.write(self.display.canvas(), c.displayed.load(Relaxed));
        }
    }

    /// At the end of a period: the HUD's rates and a `stats` line.
    fn stats_if_due(&mut self, views: &Reader<ProcessedView>) {
        let el = self.period.start.elapsed();
        if el < self.link.stats_every {
            return;
        }
        let p = self.period;
        self.hud_fps = p.frames as f64 / el.as_secs_f64();
        self.hud_lat = p.mean_ms(p.latency_us);
        let c = &self.link.counters;
        self.link.telemetry.emit(&Event::Stats {
            state: c.state(),
            captured: c.captured.load(Relaxed),
            processed: c.processed.load(Relaxed),
            displayed: c.displayed.load(Relaxed),
            dropped: c.dropped.load(Relaxed),
            error_buffers: c.error_buffers.load(Relaxed),
            superseded: views.counts().1,
            fps: self.hud_fps,
            latency_ms: self.hud_lat,
            process_ms: p.mean_ms(p.process_us),
            centre_depth_mm: self.centre,
            sequence: self.last_seq.0,
            epoch: self.last_seq.1,
        });
        self.period = Period::new();
    }

    /// Lets every sink finish with the last canvas (a failure is counted and reported), then
    /// closes them.
    pub fn finish(&mut self) {
        let c = &self.link.counters;
        for s in self.sinks.iter_mut() {
            if let Err(e) = s.finish(self.display.canvas()) {
                c.sink_errors.fetch_add(1, Relaxed);
                let text = e.to_string();
                self.link.telemetry.emit(&Event::SinkError {
                    sink: s.name(),
                    reason: &text,
                });
            }
        }
        self.sinks.clear();
    }
}
