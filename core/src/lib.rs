//! dsn-core: the `no_std`, no-alloc inference core of dsn, an edge implementation of DenseSLAMNet
//! (a DispNet-style U-Net with ConvLSTM cells that predicts disparity and camera motion per frame).
//!
//! - [`Model::parse`] validates a blob (format v1, docs/blob-format.md) in place from `&[u8]`;
//!   every way the bytes can be wrong is a [`BlobError`], never a panic.
//! - [`Executor`] runs one time step over a caller-provided arena: a persistent region holds the
//!   ConvLSTM state across frames (reset, snapshot and restore are explicit), a scratch region the
//!   activations.
//! - [`kernels`] holds the scalar reference kernels (f32, f16, int8) and, per ISA, optimized int8
//!   kernels that return the same bits, chosen once by CPU feature ([`Tier`], [`Int8Kernels`]).
//!
//! `unsafe` is denied crate-wide and allowed only in the SIMD modules (`kernels::x86`,
//! `kernels::aarch64`) and in one block of [`pool`] (the `std` feature), where every block states
//! why it is sound.
//!
//! The `std` feature (off by default; the crate stays `no_std` without it) adds [`pool`]: worker
//! threads that run a layer's parts on a hosted target ([`pool::WorkerPool`]).
//!
//! Layouts are `[H, W, C]`; units: disparity in 1/mm, rotations in radians, translations in mm.
#![no_std]
#[cfg(feature = "std")]
extern crate std;

#[cfg(target_endian = "big")]
compile_error!("dsn blobs are little endian and are read in place; big-endian targets are not supported");

pub mod arena;
pub mod blob;
pub mod crc32;
pub mod error;
pub mod exec;
pub mod kernels;
pub mod layer;
pub mod parallel;
#[cfg(feature = "std")]
pub mod pool;
pub mod tensor;
mod validate;

pub use arena::{as_bytes, as_bytes_mut, blocks_for, AlignedBytes, Block64};
pub use blob::{Header, Intrinsics, Meta, Model};
pub use error::{BlobError, ExecError};
pub use exec::Executor;
pub use kernels::tier::{FloatKernels, Int8Kernels, Tier, TierUnavailable};
pub use parallel::{Parallel, Sequential};
pub use layer::{Activation, LayerDesc, Op, Precision, NO_TENSOR};
pub use tensor::{DType, Region, TensorDesc, TensorView};
