//! The frame pipeline around [`dsn_core`]: camera pixels in, depth in millimetres and a camera
//! trajectory out. `#![no_std]`; the `std` feature adds conveniences.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
#[cfg(feature = "std")]
extern crate std;

pub mod color;
pub mod error;
pub mod frame;
pub mod resize;

pub use color::YuvRange;
pub use error::RuntimeError;
pub use frame::{Frame, PixelFormat};
pub use resize::{CropResize, Intrinsics};
