//! The capture thread: owns the [`FrameSource`], fills the writer's slot of the frame mailbox
//! and publishes the frames the decimation stride passes on.

use super::stopping;
use crate::capture::{FrameSource, Next};
use crate::decimation::Decimator;
use crate::frame::FrameBuf;
use crate::mailbox::Writer;
use crate::stats::{Counters, SourceState};
use crate::telemetry::{Event, Telemetry};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering::Relaxed};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// What the capture thread shares with the others.
pub(super) struct CaptureLink {
    /// Set to stop the run.
    pub stop: Arc<AtomicBool>,
    /// The run's counters (captured, decimated, source state).
    pub counters: Arc<Counters>,
    /// Where `source_failed` goes.
    pub telemetry: Telemetry,
    /// Set when the source failed (the run then stops with reason `error`).
    pub failed: Arc<AtomicBool>,
    /// The decimation stride in force (the inference thread may change it).
    pub stride: Arc<AtomicU32>,
    /// Wait until inference took the previous frame before capturing the next.
    pub lockstep: bool,
}

/// Starts the capture thread. It ends when the source ends or fails or the run stops, and
/// closes the mailbox (and the source) as it ends.
pub(super) fn spawn(
    link: CaptureLink,
    source: Box<dyn FrameSource>,
    frames: Writer<FrameBuf>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name("capture".into())
        .spawn(move || capture(link, source, frames))
}

fn capture(link: CaptureLink, mut source: Box<dyn FrameSource>, mut frames: Writer<FrameBuf>) {
    let mut decimator = Decimator::default();
    while !stopping(&link.stop) {
        if link.lockstep && !frames.wait_done(Duration::from_millis(100)) {
            continue;
        }
        let r = {
            let mut slot = frames.slot();
            source.next_frame(&mut slot)
        };
        match r {
            Ok(Next::Frame) => pass_on(&link, &mut decimator, &mut frames),
            Ok(Next::Idle) => {}
            Ok(Next::Ended) => break,
            Err(e) => {
                let text = e.to_string();
                link.telemetry.emit(&Event::SourceFailed {
                    source: source.name(),
                    reason: &text,
                });
                link.failed.store(true, Relaxed);
                break;
            }
        }
    }
    if !stopping(&link.stop) {
        link.counters.set_state(SourceState::Ended);
    }
    // Dropping the writer closes the mailbox; the source is closed here too.
    drop(frames);
    drop(source);
}

/// Counts a captured frame and publishes it if the decimation stride passes it on (with the
/// stride and the frames lost since the last one passed written into its metadata).
fn pass_on(link: &CaptureLink, decimator: &mut Decimator, frames: &mut Writer<FrameBuf>) {
    let counters = &link.counters;
    counters.captured.fetch_add(1, Relaxed);
    if counters.state() != SourceState::Streaming {
        counters.set_state(SourceState::Streaming);
    }
    let n = link.stride.load(Relaxed).max(1);
    let mut slot = frames.slot();
    let m = slot.meta;
    match decimator.pass(m.epoch, m.sequence, m.dropped_before, n) {
        Some(lost) => {
            slot.meta.decimation = n;
            slot.meta.dropped_before = lost;
            drop(slot);
            frames.publish();
        }
        None => {
            counters.decimated.fetch_add(1, Relaxed);
        }
    }
}
