//! The frame pipeline around [`dsn_core`]: camera pixels in, depth in millimetres and a camera
//! trajectory out. `#![no_std]`; the `std` feature adds conveniences.
#![no_std]
#[cfg(feature = "std")]
extern crate std;
