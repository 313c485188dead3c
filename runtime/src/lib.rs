//! The frame pipeline around [`dsn_core`]: camera pixels in, depth in millimetres and a camera
//! trajectory out. `#![no_std]`, no allocation, no `unsafe`; the `std` feature adds a clock
//! ([`StdClock`]), owned aligned buffers ([`owned::AlignedBuf`]) and [`pool::WorkerPool`], worker
//! threads for the core's layer parts (dsn-core's `pool` module, re-exported).
//!
//! The per-frame work is one type, [`Pipeline`]:
//!
//! ```
//! use dsn_core::Model;
//! use dsn_runtime::{Config, Frame, Intrinsics, PixelFormat, Pipeline, RuntimeError};
//!
//! /// `blob` and `arena` must start on a 64-byte boundary (see `dsn_core::Block64`).
//! fn run(blob: &[u8], arena: &mut [u8], yuyv: &[u8], seq: u32) -> Result<(), RuntimeError> {
//!     let model = Model::parse(blob).map_err(|_| RuntimeError::UnsupportedModel)?;
//!     // The board's calibration, OpenCV convention, at the capture size.
//!     let camera = Intrinsics { fx: 520.0, fy: 520.0, cx: 639.5, cy: 359.5 };
//!     let config = Config::new(camera, 1280, 720);
//!     assert!(arena.len() >= Pipeline::arena_len(&model, &config)?);
//!     let mut pipeline = Pipeline::new(&model, config, arena)?;
//!     let frame = Frame::new(PixelFormat::Yuyv, 1280, 720, 2560, yuyv)?.with_sequence(seq);
//!     let out = pipeline.process(&frame)?;
//!     let _centre_mm = out.depth.get(out.depth.width() / 2, out.depth.height() / 2);
//!     let _position_mm = out.world.t;
//!     Ok(())
//! }
//! ```
//!
//! Conventions, everywhere in this crate:
//! - Lengths in millimetres, angles in radians, times in microseconds, disparity in 1/mm.
//! - Camera axes are OpenCV's: x right, y down, z forward; depth is z (not the ray length).
//! - Poses `T_a_b` map points of frame b into frame a ([`Pose`]); the network gives `T_prev_cur`,
//!   the trajectory is `T_world_cur = T_world_prev * T_prev_cur`, re-orthonormalised every step.
//! - Pixel coordinates put pixel centres at integers (OpenCV), for camera intrinsics, the model's
//!   intrinsics as returned by [`model_intrinsics`], and field-of-view ellipses. The blob itself
//!   states its principal point from the first pixel's edge; [`model_intrinsics`] converts.
//! - Images are row-major `[H, W, C]`, RGB8 order; depth and validity maps are `[H, W]` at the
//!   model's input size.
//! - Colour is decoded as the frame's [`ColorEncoding`] says: YUV formats (YUYV, UYVY, NV12) in
//!   BT.601, BT.709 or BT.2020, limited range by default; RGB and grey full range by default,
//!   limited range expanded; converted in integers ([`color`]); 4:2:2 and 4:2:0 chroma is used as sampled, without interpolation.
//!   Colour conversion happens per source pixel, before the bilinear resize.
//! - Errors are [`RuntimeError`]; no call panics on any input, and a refused frame leaves every
//!   piece of state as it was.
#![no_std]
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
#[cfg(feature = "std")]
pub use dsn_core::pool;
pub mod resize;
pub mod se3;
pub mod timing;
pub mod trajectory;

pub use color::{ColorEncoding, Quantization, YcbcrMatrix, YuvRange};
pub use error::RuntimeError;
pub use fov::{DetectConfig, FovConfig, FovDetector, FovEllipse, FovMask, Observation};
pub use frame::{Frame, PixelFormat};
pub use pipeline::{model_intrinsics, ArenaLayout, Config, DepthMap, Output, Pipeline};
pub use dsn_core::{Parallel, Sequential};
pub use policy::{PolicyConfig, ResetReason, StatePolicy, Thumbnail};
pub use resize::{CropResize, Intrinsics};
pub use se3::{Pose, Rigid64};
#[cfg(feature = "std")]
pub use timing::StdClock;
pub use timing::{Clock, NoClock, StageTimings};
pub use trajectory::{PoseHistory, PoseRecord, Trajectory};
