//! Kernels. Each family has a plain scalar reference here; optimized twins live under per-ISA
//! folders with the same file names and must return the same bits.
//!
//! Layouts: activations `[H, W, C]`, conv weights `[K, K, Cin, Cout]`, biases `[Cout]`.
//! Every kernel checks its slice lengths first and returns [`ShapeError`] instead of panicking.

pub mod activation;
pub mod concat;
pub mod conv;
pub mod heads;
pub mod lstm;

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
