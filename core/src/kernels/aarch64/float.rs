//! Float convolutions (f32 and f16 storage) on NEON, bit-identical to [`crate::kernels::conv`].
//!
//! The driver is the shared one of [`crate::kernels::float_tiles`]; the micro-kernel here keeps
//! 16 output channels (4 vectors of 4 lanes) by [`NP`] output pixels of accumulators. Each step is
//! `fmul` then `fadd` (`vmulq_f32`, `vaddq_f32`; never `fmla`), so every lane rounds as the scalar
//! reference's `acc + x * w`. f16 weights are widened with `fcvtl` (exact, as `f16::to_f32`), f16
//! activations with `half`'s exact conversion, then broadcast. A tile of fewer than 16 channels
//! copies its weights into a zero-padded array first, so no load reads past a weight row.
//!
//! NEON is part of every aarch64 CPU; the kernels are offered with the `neondot` tier (the int8
//! tier of this architecture) and checked bit for bit under qemu-user (`core/tests/float_tiers.rs`).
//! f16 arithmetic of the FP16 extension is not used: the contract accumulates in f32
//! (docs/numerics.md), which FP16 arithmetic would break.
#![allow(unsafe_code)]

use core::arch::aarch64::*;
use core::arch::asm;

use crate::kernels::conv::{ConvGeometry, Source};
use crate::kernels::float_tiles::{self as ft, Acc, Elem, FloatMicro, Tile};
use crate::kernels::{ensure, f16, ShapeError};

/// Output pixels sharing one weight load.
pub const NP: usize = 4;
/// Output channels of one tile (four vectors of 4 lanes).
const CO_BLOCK: usize = 16;

/// Widens 4 f16 (as bits) to f32 with `fcvtl`.
///
/// # Safety
/// The CPU runs NEON (every aarch64 CPU).
#[inline]
#[target_feature(enable = "neon")]
unsafe fn widen4(h: uint16x4_t) -> float32x4_t {
    let out: float32x4_t;
    // SAFETY: `fcvtl` only reads and writes these vector registers.
    unsafe { asm!("fcvtl {o:v}.4s, {i:v}.4h", o = out(vreg) out, i = in(vreg) h, options(pure, nomem, nostack, preserves_flags)) };
    out
}

/// Loads 4 weights at `p` as f32.
///
/// # Safety
/// NEON; 4 elements at `p` are readable.
#[inline]
#[target_feature(enable = "neon")]
unsafe fn load4<T: Elem>(p: *const T) -> float32x4_t {
    // SAFETY: the caller guarantees 4 readable elements of `T` (2 or 4 bytes each) at `p`.
    unsafe {
        if T::HALF {
            widen4(vld1_u16(p as *const u16))
        } else {
            vld1q_f32(p as *const f32)
        }
    }
}

/// The sums of one tile into `acc[p][0..n]`: `bias + sum_{taps, ci} x * w`, in the reference's
/// order, `fmul` then `fadd`.
///
/// # Safety
/// NEON; `t.valid()`, `t.np == NP_`, `4 * (NV - 1) < t.n <= 4 * NV`.
#[target_feature(enable = "neon")]
unsafe fn micro<T: Elem, const NV: usize, const NP_: usize>(t: &Tile<'_, T>, acc: &mut Acc) {
    let full = t.n == 4 * NV;
    let mut bias = [0f32; CO_BLOCK];
    bias[..t.n].copy_from_slice(&t.bias[t.co0..t.co0 + t.n]);
    // SAFETY: `bias` holds 16 floats and `4 * NV <= 16`.
    let b: [float32x4_t; NV] = core::array::from_fn(|v| unsafe { vld1q_f32(bias.as_ptr().add(4 * v)) });
    let mut a: [[float32x4_t; NV]; NP_] = [b; NP_];
    let mut pad = [0f32; CO_BLOCK];
    for &(wt, pix0) in t.taps {
        let mut ci = 0;
        for s in t.srcs {
            let ch = s.channels;
            for c in 0..ch {
                let row = wt + (ci + c) * t.cout + t.co0;
                // SAFETY: `t.valid()`: `row + j` for `j < n` lies inside the weights (tap offset plus
                // `cin * cout` fits, `ci + c < cin`, `co0 + n <= cout`); a full tile reads exactly
                // `n = 4 * NV` of them, a partial one reads `pad`. The input pixels `pix0 + p *
                // istep` for `p < NP_` are below `pixels` and the source holds `pixels * ch`
                // elements, `c < ch`.
                unsafe {
                    let wv: [float32x4_t; NV] = if full {
                        let wp = t.w.as_ptr().add(row);
                        core::array::from_fn(|v| load4(wp.add(4 * v)))
                    } else {
                        for (d, x) in pad.iter_mut().zip(&t.w[row..row + t.n]) {
                            *d = x.widen();
                        }
                        core::array::from_fn(|v| vld1q_f32(pad.as_ptr().add(4 * v)))
                    };
                    for (p, ap) in a.iter_mut().enumerate() {
                        let x = vdupq_n_f32(s.data[(pix0 + p * t.istep) * ch + c].widen());
                        for v in 0..NV {
                            ap[v] = vaddq_f32(ap[v], vmulq_f32(x, wv[v]));
                        }
                    }
                }
            }
            ci += ch;
        }
    }
    for (p, ap) in a.iter().enumerate() {
        for (v, &av) in ap.iter().enumerate() {
            // SAFETY: `4 * v + 4 <= 16 <= MAX_CO` floats of `acc[p]` are written.
            unsafe { vst1q_f32(acc[p].as_mut_ptr().add(4 * v), av) };
        }
    }
}

/// The NEON micro-kernel (16 output channels by [`NP`] pixels).
pub struct NeonFloat;

impl FloatMicro for NeonFloat {
    const CO: usize = CO_BLOCK;
    const NP: usize = NP;
    fn usable() -> bool {
        true
    }
    fn run_tile<T: Elem>(t: &Tile<'_, T>, acc: &mut Acc) -> Result<(), ShapeError> {
        ensure(t.valid() && t.n <= CO_BLOCK && (t.np == 1 || t.np == NP))?;
        let nv = t.n.div_ceil(4);
        // SAFETY: NEON is part of aarch64; `t.valid()`, `np` is the instance's and
        // `4 * (nv - 1) < n <= 4 * nv`.
        unsafe {
            match (nv, t.np) {
                (1, 1) => micro::<T, 1, 1>(t, acc),
                (2, 1) => micro::<T, 2, 1>(t, acc),
                (3, 1) => micro::<T, 3, 1>(t, acc),
                (4, 1) => micro::<T, 4, 1>(t, acc),
                (1, _) => micro::<T, 1, NP>(t, acc),
                (2, _) => micro::<T, 2, NP>(t, acc),
                (3, _) => micro::<T, 3, NP>(t, acc),
                _ => micro::<T, 4, NP>(t, acc),
            }
        }
        Ok(())
    }
}

/// [`crate::kernels::conv::conv2d_rows`] on NEON, f32 (a table entry).
pub fn conv2d_f32_neon(srcs: &[Source<'_, f32>], g: &ConvGeometry, weights: &[f32], bias: &[f32], y0: usize, out: &mut [f32]) -> Result<(), ShapeError> {
    ft::conv2d_with::<NeonFloat, f32>(srcs, g, weights, bias, y0, out)
}

/// [`crate::kernels::conv::conv2d_rows`] on NEON, f16 storage (a table entry).
pub fn conv2d_f16_neon(srcs: &[Source<'_, f16>], g: &ConvGeometry, weights: &[f16], bias: &[f32], y0: usize, out: &mut [f16]) -> Result<(), ShapeError> {
    ft::conv2d_with::<NeonFloat, f16>(srcs, g, weights, bias, y0, out)
}

/// [`crate::kernels::conv::conv_transpose2d_rows`] on NEON, f32 (a table entry).
pub fn conv_transpose2d_f32_neon(src: Source<'_, f32>, g: &ConvGeometry, weights: &[f32], bias: &[f32], y0: usize, out: &mut [f32]) -> Result<(), ShapeError> {
    ft::conv_transpose2d_with::<NeonFloat, f32>(src, g, weights, bias, y0, out)
}

/// [`crate::kernels::conv::conv_transpose2d_rows`] on NEON, f16 storage (a table entry).
pub fn conv_transpose2d_f16_neon(src: Source<'_, f16>, g: &ConvGeometry, weights: &[f16], bias: &[f32], y0: usize, out: &mut [f16]) -> Result<(), ShapeError> {
    ft::conv_transpose2d_with::<NeonFloat, f16>(src, g, weights, bias, y0, out)
}
