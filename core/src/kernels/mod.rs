//! Kernels. Each family has a plain scalar reference here; optimized twins live under per-ISA
//! folders with the same file names and must return the same bits.
//!
//! Layouts: activations `[H, W, C]`, conv weights `[K, K, Cin, Cout]`, biases `[Cout]`.
//! Every kernel checks its slice lengths first and returns [`ShapeError`] instead of panicking.
//!
//! The float kernels are generic over [`FloatElem`], the storage type of a float precision: f32 (the
//! reference) or [`half::f16`]. Both accumulate in f32 in the same order; docs/numerics.md states the
//! f16 contract. The int8 kernels live in [`int8`].
//!
//! Optimized int8 kernels live in per-ISA folders (`x86/` for AVX2 and AVX-512 VNNI, `aarch64/` for
//! NEON with the dot-product extension) and are reached through a [`tier::Int8Kernels`] table chosen
//! once by CPU feature ([`tier::Tier`]); they return the references' bits (docs/kernels.md). The
//! float convs have an AVX-512 twin (`x86/float.rs`) reached the same way ([`tier::FloatKernels`]).

pub mod activation;
pub mod concat;
pub mod float_tiles;
pub mod conv;
pub mod heads;
pub mod int8;
pub(crate) mod int8_tiles;
pub mod lstm;
pub mod math;
pub mod packed;
mod portable;
pub mod tier;
#[cfg(target_arch = "aarch64")]
pub mod aarch64;
#[cfg(target_arch = "x86_64")]
pub mod x86;

pub use half::f16;

/// A kernel was called with slices whose lengths disagree with the shape it was given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShapeError;

/// Returns `Err(ShapeError)` unless `cond` holds.
pub(crate) fn ensure(cond: bool) -> Result<(), ShapeError> {
    if cond {
        Ok(())
    } else {
        Err(ShapeError)
    }
}

/// The storage type of a float precision and that precision's transcendentals. Arithmetic is f32
/// for both: values are widened on load and narrowed once on store.
pub trait FloatElem: Copy + bytemuck::Pod + Default + Send + Sync {
    /// The value as f32 (exact for f32 and f16).
    fn widen(self) -> f32;
    /// An f32 rounded to this type (identity for f32; round to nearest, ties to even, for f16).
    fn narrow(v: f32) -> Self;
    /// The logistic function of this precision, evaluated in f32.
    fn sigmoid(x: f32) -> f32;
    /// tanh of this precision, evaluated in f32.
    fn tanh(x: f32) -> f32;
    /// This precision's conv in a tier's float table.
    fn conv2d_of(k: &tier::FloatKernels) -> tier::Conv2dF<Self>;
    /// This precision's transposed conv in a tier's float table.
    fn conv_transpose2d_of(k: &tier::FloatKernels) -> tier::ConvTranspose2dF<Self>;
}

impl FloatElem for f32 {
    #[inline]
    fn widen(self) -> f32 {
        self
    }
    #[inline]
    fn narrow(v: f32) -> f32 {
        v
    }
    /// `libm`'s `expf`: the float reference, close to tract, not a bit-exact contract.
    #[inline]
    fn sigmoid(x: f32) -> f32 {
        activation::sigmoid_f32(x)
    }
    #[inline]
    fn tanh(x: f32) -> f32 {
        activation::tanh_f32(x)
    }
    fn conv2d_of(k: &tier::FloatKernels) -> tier::Conv2dF<f32> {
        k.conv2d_f32
    }
    fn conv_transpose2d_of(k: &tier::FloatKernels) -> tier::ConvTranspose2dF<f32> {
        k.conv_transpose2d_f32
    }
}

impl FloatElem for f16 {
    #[inline]
    fn widen(self) -> f32 {
        self.to_f32()
    }
    #[inline]
    fn narrow(v: f32) -> f16 {
        f16::from_f32(v)
    }
    /// [`math::sigmoid`]: basic f32 operations only, so every target and numpy agree bit for bit.
    #[inline]
    fn sigmoid(x: f32) -> f32 {
        math::sigmoid(x)
    }
    #[inline]
    fn tanh(x: f32) -> f32 {
        math::tanh(x)
    }
    fn conv2d_of(k: &tier::FloatKernels) -> tier::Conv2dF<f16> {
        k.conv2d_f16
    }
    fn conv_transpose2d_of(k: &tier::FloatKernels) -> tier::ConvTranspose2dF<f16> {
        k.conv_transpose2d_f16
    }
}
