//! Frame sources: a V4L2 camera, a Y4M file, a synthetic test pattern, and the simulator.
//!
//! A source fills a reusable [`FrameBuf`] and says whether it did. It waits at most a short,
//! bounded time per call, so the capture thread can notice a stop request between calls.

pub mod color;
pub mod dataset;
pub mod formats;
pub mod pattern;
pub mod sim;
pub mod v4l2;
pub mod y4m;

use crate::frame::FrameBuf;

/// What a call to [`FrameSource::next_frame`] produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Next {
    /// `dst` holds a new frame.
    Frame,
    /// Nothing this time (a timeout, a skipped buffer, waiting for the camera): call again.
    Idle,
    /// The source has no more frames.
    Ended,
}

/// An error that stops a source for good (a camera never stops for good: it waits).
#[derive(Debug)]
pub enum SourceError {
    /// Reading a file failed.
    Io(std::io::Error),
    /// A file is not in a format the source reads.
    Format(String),
    /// The configuration cannot work (for example a device path with a NUL byte).
    Config(String),
}

impl core::fmt::Display for SourceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SourceError::Io(e) => write!(f, "read failed: {e}"),
            SourceError::Format(s) => write!(f, "bad input: {s}"),
            SourceError::Config(s) => write!(f, "bad configuration: {s}"),
        }
    }
}

impl std::error::Error for SourceError {}

impl From<std::io::Error> for SourceError {
    fn from(e: std::io::Error) -> Self {
        SourceError::Io(e)
    }
}

/// Something that delivers camera frames.
pub trait FrameSource: Send {
    /// Short name for telemetry (`v4l2`, `y4m`, `pattern`, `sim`).
    fn name(&self) -> &'static str;

    /// Fills `dst` with the next frame, waiting a bounded time (at most a few hundred ms).
    /// `dst.meta.received_at` is set to when the frame was received.
    fn next_frame(&mut self, dst: &mut FrameBuf) -> Result<Next, SourceError>;
}

/// Paces a source to a frame rate by sleeping until each frame is due.
#[derive(Debug)]
pub struct Pacer {
    period: Option<std::time::Duration>,
    next: Option<std::time::Instant>,
}

impl Pacer {
    /// A pacer for `fps` frames per second; 0 means as fast as possible.
    pub fn new(fps: f64) -> Self {
        let period = (fps > 0.0).then(|| std::time::Duration::from_secs_f64(1.0 / fps));
        Pacer { period, next: None }
    }

    /// Sleeps until the next frame is due (never more than one period; a late frame is not
    /// made up for by bursts).
    pub fn wait(&mut self) {
        let Some(p) = self.period else { return };
        let now = std::time::Instant::now();
        if let Some(next) = self.next {
            if next > now {
                std::thread::sleep(next - now);
            }
        }
        let base = self.next.map_or(now, |n| n.max(now - p));
        self.next = Some(base + p);
    }
}
