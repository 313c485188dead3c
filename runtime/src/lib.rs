//! The frame pipeline around [`dsn_core`]: camera pixels in, depth in millimetres and a camera
//! trajectory out. `#![no_std]`; the `std` feature adds conveniences.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#[cfg(feature = "std")]
extern crate std;

pub mod color;
pub mod error;
pub mod fov;
pub mod frame;
pub mod metrics;
#[cfg(feature = "std")]
pub mod owned;
pub mod pipeline;
pub mod policy;
pub mod resize;
pub mod se3;
pub mod timing;
pub mod trajectory;

pub use color::YuvRange;
pub use error::RuntimeError;
pub use fov::{DetectConfig, FovConfig, FovDetector, FovEllipse, FovMask};
pub use frame::{Frame, PixelFormat};
pub use pipeline::{model_intrinsics, ArenaLayout, Config, DepthMap, Output, Pipeline};
pub use policy::{PolicyConfig, ResetReason, StatePolicy, Thumbnail};
pub use resize::{CropResize, Intrinsics};
pub use se3::Pose;
#[cfg(feature = "std")]
pub use timing::StdClock;
pub use timing::{Clock, NoClock, StageTimings};
pub use trajectory::{PoseHistory, PoseRecord, Trajectory};
