//! Where the drawn display goes: the Linux framebuffer, PNG snapshots, a Y4M recording, or
//! nowhere.

pub mod fbdev;
pub mod png;
pub mod y4m;

use crate::display::Canvas;

/// Why a sink failed.
#[derive(Debug)]
pub enum SinkError {
    /// An I/O call failed; the text says which.
    Io(&'static str, std::io::Error),
    /// The device or file cannot be used; the text says why.
    Unusable(String),
}

impl core::fmt::Display for SinkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SinkError::Io(what, e) => write!(f, "{what}: {e}"),
            SinkError::Unusable(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for SinkError {}

/// A consumer of drawn frames.
pub trait Sink: Send {
    /// Short name for telemetry (`fbdev`, `png`, `y4m`).
    fn name(&self) -> &'static str;

    /// Takes the frame just drawn; `index` counts drawn frames from 0.
    fn write(&mut self, canvas: &Canvas, index: u64) -> Result<(), SinkError>;

    /// True when the sink also wants the frames drawn while no camera frame arrives (the
    /// "no camera" screen); recordings say no.
    fn wants_idle_frames(&self) -> bool {
        false
    }

    /// Called once when the run stops, with the last drawn frame.
    fn finish(&mut self, _canvas: &Canvas) -> Result<(), SinkError> {
        Ok(())
    }
}
