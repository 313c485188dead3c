//! The one error type of the crate.

use core::fmt;

use crate::frame::PixelFormat;

/// Everything the runtime can refuse. Every fallible call returns this; none panics.
///
/// When [`crate::Pipeline::process`] returns an error, the pipeline's state (LSTM state, trajectory,
/// pose history, reset policy) is exactly what it was before the call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RuntimeError {
    /// Frame width or height is zero, or above [`crate::frame::MAX_FRAME_DIM`] pixels.
    FrameSize {
        /// Frame width in pixels.
        width: u32,
        /// Frame height in pixels.
        height: u32,
    },
    /// The format needs an even width (YUYV, UYVY, NV12) or an even height (NV12).
    OddDimension {
        /// The frame's format.
        format: PixelFormat,
        /// Frame width in pixels.
        width: u32,
        /// Frame height in pixels.
        height: u32,
    },
    /// A row stride (bytes) is shorter than one row of pixels in this format.
    StrideTooSmall {
        /// The stride given, in bytes.
        stride: usize,
        /// The smallest stride this format and width allow, in bytes.
        min: usize,
    },
    /// A plane holds fewer bytes than its format, size and stride need.
    BufferTooShort {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// The frame's size is not the one the pipeline (its camera intrinsics) was configured for.
    FrameGeometry {
        /// Configured width, pixels.
        expected_width: u32,
        /// Configured height, pixels.
        expected_height: u32,
        /// The frame's width, pixels.
        width: u32,
        /// The frame's height, pixels.
        height: u32,
    },
    /// A camera intrinsic is not finite, or a focal length is not positive.
    BadIntrinsics,
    /// The camera's field of view, at these intrinsics, does not cover the model's: the crop that maps
    /// the camera onto the model's intrinsics would need pixels outside the frame.
    CannotCover,
    /// The model's input is one the pipeline cannot serve (smaller than the 32 x 24 thumbnail grid,
    /// above [`crate::pipeline::MAX_INPUT_DIM`] pixels, not 3 channels), or its training intrinsics
    /// are unusable.
    UnsupportedModel,
    /// The configuration is inconsistent (a threshold out of range, an empty depth range, ...).
    BadConfig,
    /// The arena is shorter than [`crate::Pipeline::arena_len`] bytes.
    ArenaTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// The arena does not start on a 64-byte boundary.
    ArenaMisaligned,
    /// A snapshot buffer is too short, or a snapshot's header, length or checksum is wrong.
    BadSnapshot,
    /// The output buffer for a snapshot is shorter than [`crate::Pipeline::snapshot_len`] bytes.
    SnapshotBufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// A metric was asked of inputs of different lengths, or of no valid samples.
    MetricInput,
    /// The inference core refused; see [`crate::Pipeline::process_timed_with`] for what is left changed.
    Core(dsn_core::ExecError),
}

impl fmt::Display for RuntimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            RuntimeError::FrameSize { width, height } => {
                write!(f, "frame size {width}x{height} is out of range")
            }
            RuntimeError::OddDimension {
                format,
                width,
                height,
            } => write!(f, "{format:?} needs even dimensions, got {width}x{height}"),
            RuntimeError::StrideTooSmall { stride, min } => {
                write!(f, "stride {stride} bytes is below the row size {min}")
            }
            RuntimeError::BufferTooShort { needed, got } => {
                write!(f, "frame buffer holds {got} bytes, needs {needed}")
            }
            RuntimeError::FrameGeometry {
                expected_width,
                expected_height,
                width,
                height,
            } => write!(
                f,
                "frame is {width}x{height}, configured for {expected_width}x{expected_height}"
            ),
            RuntimeError::BadIntrinsics => write!(f, "camera intrinsics are not usable"),
            RuntimeError::CannotCover => {
                write!(f, "the camera cannot cover the model's field of view")
            }
            RuntimeError::UnsupportedModel => {
                write!(f, "the model's input size or intrinsics cannot be served")
            }
            RuntimeError::BadConfig => write!(f, "inconsistent configuration"),
            RuntimeError::ArenaTooSmall { needed, got } => {
                write!(f, "arena holds {got} bytes, needs {needed}")
            }
            RuntimeError::ArenaMisaligned => write!(f, "arena is not 64-byte aligned"),
            RuntimeError::BadSnapshot => write!(f, "snapshot is malformed"),
            RuntimeError::SnapshotBufferTooSmall { needed, got } => {
                write!(f, "snapshot buffer holds {got} bytes, needs {needed}")
            }
            RuntimeError::MetricInput => write!(f, "metric inputs are empty or mismatched"),
            RuntimeError::Core(e) => write!(f, "the inference core refused: {e}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for RuntimeError {}
