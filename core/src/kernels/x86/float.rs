//! Float convolutions (f32 and f16 storage) for AVX-512 F with F16C, and for AVX2 with F16C,
//! bit-identical to [`crate::kernels::conv`].
//!
//! docs/kernels.md ("Float kernels") describes the method; in short:
//!
//! - Lanes are output channels: up to four zmm registers (64 channels) per pixel, and up to [`NP`]
//!   output pixels share every weight load (AVX2: two ymm registers, 16 channels, by [`NP`]). Each output element's sum runs in the reference's
//!   order: the bias, then the taps `(ky, kx)` that read input (skipped taps are not visited, so no
//!   `+0.0` is ever added), then the input channels over the sources in order, each step a separate
//!   `vmulps` and `vaddps` (never a fused multiply-add), so every lane rounds as the scalar code does.
//! - f16 weights are widened with `vcvtph2ps` (exact, as `f16::to_f32`); f16 activations are widened
//!   one at a time with F16C and broadcast.
//! - Pixels share a tile only when every one of them reads the same taps at input pixels one step
//!   apart (checked per tile, not assumed); otherwise a pixel runs alone. Transposed convs tile the
//!   output pixels of one parity class (`ox = r, r + s, ...`), which read consecutive input pixels.
//! - The output step is the reference's own code per element: `T::narrow(apply_f32(act, acc))`.
//!
//! Limits (beyond them the scalar reference runs): at most [`ft::MAX_SRCS`](crate::kernels::float_tiles::MAX_SRCS) sources and [`ft::MAX_TAPS`](crate::kernels::float_tiles::MAX_TAPS)
//! taps; without AVX-512 F/BW/VL and F16C the reference runs too, so the entry points are safe to
//! call anywhere.
#![allow(unsafe_code)]

use core::arch::x86_64::*;

use super::cpu;
use crate::kernels::conv::{ConvGeometry, Source};
use crate::kernels::float_tiles::{self as ft, Acc, Elem, FloatMicro, Tile};
use crate::kernels::{ensure, f16, ShapeError};

/// Output pixels sharing one weight load.
pub const NP: usize = 6;
/// Output channels of one tile (four zmm registers).
const CO_BLOCK: usize = 64;

/// Whether this CPU runs the kernels here.
fn usable() -> bool {
    cpu().avx512_f16c
}

/// Loads 16 weights (lanes past `mask` are zero and not read).
///
/// # Safety
/// AVX-512 F/BW/VL and F16C are present; every lane of `mask` reads inside one allocation.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,f16c")]
unsafe fn load_w<T: Elem>(p: *const T, mask: __mmask16) -> __m512 {
    // SAFETY: the caller guarantees the features and that the unmasked lanes are readable; masked
    // lanes are not accessed (AVX-512 masked loads suppress faults on them).
    unsafe {
        if T::HALF {
            _mm512_cvtph_ps(_mm256_maskz_loadu_epi16(mask, p as *const i16))
        } else {
            _mm512_maskz_loadu_ps(mask, p as *const f32)
        }
    }
}

/// One activation, widened to f32 and broadcast to 16 lanes.
///
/// # Safety
/// AVX-512 F and F16C are present; `p` points at one readable element.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,f16c")]
unsafe fn bcast<T: Elem>(p: *const T) -> __m512 {
    // SAFETY: the caller guarantees the features and that `p` is readable; `T` is f16 (two bytes)
    // or f32 (four bytes), the type read.
    unsafe {
        if T::HALF {
            let bits = core::ptr::read_unaligned(p as *const u16);
            _mm512_set1_ps(_mm_cvtss_f32(_mm_cvtph_ps(_mm_cvtsi32_si128(bits as i32))))
        } else {
            _mm512_set1_ps(core::ptr::read_unaligned(p as *const f32))
        }
    }
}

/// The sums of one tile into `acc[p][0..n]`: `bias + sum_{taps, ci} x * w`, in the reference's order,
/// `vmulps` then `vaddps`.
///
/// # Safety
/// AVX-512 F/BW/VL and F16C are present; `t.valid()`, `t.np == NP_`, `16 * (NV - 1) < t.n <= 16 * NV`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,f16c")]
unsafe fn micro<T: Elem, const NV: usize, const NP_: usize>(t: &Tile<'_, T>, acc: &mut Acc) {
    let last = t.n - 16 * (NV - 1);
    let last_mask: __mmask16 = if last >= 16 { 0xFFFF } else { (1u16 << last) - 1 };
    let mask = |v: usize| if v == NV - 1 { last_mask } else { 0xFFFF };
    // SAFETY: `t.valid()`: bias holds channels `co0 .. co0 + n`; lanes beyond `n` are masked off.
    let mut a: [[__m512; NV]; NP_] = unsafe {
        let mut b = [_mm512_setzero_ps(); NV];
        for (v, bv) in b.iter_mut().enumerate() {
            *bv = _mm512_maskz_loadu_ps(mask(v), t.bias.as_ptr().add(t.co0 + 16 * v));
        }
        [b; NP_]
    };
    for &(wt, pix0) in t.taps {
        let mut ci = 0;
        for s in t.srcs {
            let ch = s.channels;
            for c in 0..ch {
                // SAFETY: `t.valid()`: `wt + (ci + c) * cout + co0 + j` for `j < n` lies inside the
                // weights (tap offset plus `cin * cout` fits, `ci + c < cin`, `co0 + n <= cout`); the
                // input pixels `pix0 + p * istep` for `p < NP_` are below `pixels` and the source
                // holds `pixels * ch` elements, `c < ch`.
                unsafe {
                    let wp = t.w.as_ptr().add(wt + (ci + c) * t.cout + t.co0);
                    let mut wv = [_mm512_setzero_ps(); NV];
                    for (v, w) in wv.iter_mut().enumerate() {
                        *w = load_w(wp.add(16 * v), mask(v));
                    }
                    for (p, ap) in a.iter_mut().enumerate() {
                        let x = bcast(s.data.as_ptr().add((pix0 + p * t.istep) * ch + c));
                        for v in 0..NV {
                            ap[v] = _mm512_add_ps(ap[v], _mm512_mul_ps(x, wv[v]));
                        }
                    }
                }
            }
            ci += ch;
        }
    }
    for (p, ap) in a.iter().enumerate() {
        for (v, &av) in ap.iter().enumerate() {
            // SAFETY: `16 * v + 16 <= 16 * NV <= CO_BLOCK` floats of `acc[p]` are written.
            unsafe { _mm512_storeu_ps(acc[p].as_mut_ptr().add(16 * v), av) };
        }
    }
}

/// Runs [`micro`] for `t` (validated here), choosing the instance by `t.n` and `t.np`.
fn run_tile<T: Elem>(t: &Tile<'_, T>, acc: &mut Acc) -> Result<(), ShapeError> {
    ensure(usable() && t.valid() && t.n <= CO_BLOCK && (t.np == 1 || t.np == NP))?;
    let nv = t.n.div_ceil(16);
    // SAFETY: the features are present (`usable`), `t.valid()`, `np` is the instance's and
    // `16 * (nv - 1) < n <= 16 * nv`.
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

/// The AVX-512 F + F16C micro-kernel (64 output channels by [`NP`] pixels).
pub struct Avx512Float;

impl FloatMicro for Avx512Float {
    const CO: usize = CO_BLOCK;
    const NP: usize = NP;
    fn usable() -> bool {
        usable()
    }
    fn run_tile<T: Elem>(t: &Tile<'_, T>, acc: &mut Acc) -> Result<(), ShapeError> {
        run_tile(t, acc)
    }
}

/// [`crate::kernels::conv::conv2d_rows`] (same contract and bits) on AVX-512 F with F16C; the reference
/// where the fast path does not apply.
pub fn conv2d_avx512<T: Elem>(srcs: &[Source<'_, T>], g: &ConvGeometry, weights: &[T], bias: &[f32], y0: usize, out: &mut [T]) -> Result<(), ShapeError> {
    ft::conv2d_with::<Avx512Float, T>(srcs, g, weights, bias, y0, out)
}

/// [`crate::kernels::conv::conv_transpose2d_rows`] (same contract and bits) on AVX-512 F with F16C; the
/// reference where the fast path does not apply.
pub fn conv_transpose2d_avx512<T: Elem>(src: Source<'_, T>, g: &ConvGeometry, weights: &[T], bias: &[f32], y0: usize, out: &mut [T]) -> Result<(), ShapeError> {
    ft::conv_transpose2d_with::<Avx512Float, T>(src, g, weights, bias, y0, out)
}

/// [`conv2d_avx512`] on f32 (a table entry).
pub fn conv2d_f32_avx512(srcs: &[Source<'_, f32>], g: &ConvGeometry, weights: &[f32], bias: &[f32], y0: usize, out: &mut [f32]) -> Result<(), ShapeError> {
    conv2d_avx512(srcs, g, weights, bias, y0, out)
}

/// [`conv2d_avx512`] on f16 (a table entry).
pub fn conv2d_f16_avx512(srcs: &[Source<'_, f16>], g: &ConvGeometry, weights: &[f16], bias: &[f32], y0: usize, out: &mut [f16]) -> Result<(), ShapeError> {
    conv2d_avx512(srcs, g, weights, bias, y0, out)
}

/// [`conv_transpose2d_avx512`] on f32 (a table entry).
pub fn conv_transpose2d_f32_avx512(src: Source<'_, f32>, g: &ConvGeometry, weights: &[f32], bias: &[f32], y0: usize, out: &mut [f32]) -> Result<(), ShapeError> {
    conv_transpose2d_avx512(src, g, weights, bias, y0, out)
}

/// [`conv_transpose2d_avx512`] on f16 (a table entry).
pub fn conv_transpose2d_f16_avx512(src: Source<'_, f16>, g: &ConvGeometry, weights: &[f16], bias: &[f32], y0: usize, out: &mut [f16]) -> Result<(), ShapeError> {
    conv_transpose2d_avx512(src, g, weights, bias, y0, out)
}

// ---------------------------------------------------------------------------------------------
// AVX2 + F16C: the same method on 8-lane ymm registers, 16 output channels by NP pixels.

/// Output channels of one AVX2 tile (two ymm registers).
const CO_BLOCK_AVX2: usize = 16;

/// Whether this CPU runs the AVX2 kernels here.
fn usable_avx2() -> bool {
    cpu().avx2_f16c
}

/// Elements `off .. off + 8` of `v` widened to f32: one load where all 8 exist, else the ones that
/// do and zeros. Lanes past a tile's channels hold the next channels' values; their sums land in
/// lanes the driver never reads.
///
/// # Safety
/// AVX2 and F16C are present.
#[inline]
#[target_feature(enable = "avx2,f16c")]
unsafe fn load8<T: Elem>(v: &[T], off: usize) -> __m256 {
    if let Some(b) = v.get(off..off + 8) {
        // SAFETY: `b` holds 8 elements of `T` (f16: 16 bytes, f32: 32 bytes); unaligned loads.
        unsafe {
            if T::HALF {
                _mm256_cvtph_ps(_mm_loadu_si128(b.as_ptr().cast()))
            } else {
                _mm256_loadu_ps(b.as_ptr().cast())
            }
        }
    } else {
        let mut r = [0f32; 8];
        for (o, x) in r.iter_mut().zip(v.get(off..).unwrap_or(&[])) {
            *o = x.widen();
        }
        // SAFETY: `r` holds 8 f32; unaligned load.
        unsafe { _mm256_loadu_ps(r.as_ptr()) }
    }
}

/// One activation, widened to f32 and broadcast to 8 lanes.
///
/// # Safety
/// AVX2 and F16C are present; `p` points at one readable element.
#[inline]
#[target_feature(enable = "avx2,f16c")]
unsafe fn bcast8<T: Elem>(p: *const T) -> __m256 {
    // SAFETY: the caller guarantees the features and that `p` is readable; `T` is f16 (two bytes)
    // or f32 (four bytes), the type read.
    unsafe {
        if T::HALF {
            let bits = core::ptr::read_unaligned(p as *const u16);
            _mm256_set1_ps(_mm_cvtss_f32(_mm_cvtph_ps(_mm_cvtsi32_si128(bits as i32))))
        } else {
            _mm256_set1_ps(core::ptr::read_unaligned(p as *const f32))
        }
    }
}

/// [`micro`] on AVX2: the sums of one tile into `acc[p][0..n]`, `bias + sum_{taps, ci} x * w` in
/// the reference's order, `vmulps` then `vaddps`.
///
/// # Safety
/// AVX2 and F16C are present; `t.valid()`, `t.np == NP_`, `8 * (NV - 1) < t.n <= 8 * NV`, `NV <= 2`.
#[target_feature(enable = "avx2,f16c")]
unsafe fn micro_avx2<T: Elem, const NV: usize, const NP_: usize>(t: &Tile<'_, T>, acc: &mut Acc) {
    // SAFETY: the features are present (the caller's guarantee).
    let mut a: [[__m256; NV]; NP_] = unsafe {
        let mut b = [_mm256_setzero_ps(); NV];
        for (v, bv) in b.iter_mut().enumerate() {
            *bv = load8(t.bias, t.co0 + 8 * v);
        }
        [b; NP_]
    };
    for &(wt, pix0) in t.taps {
        let mut ci = 0;
        for s in t.srcs {
            let ch = s.channels;
            for c in 0..ch {
                // SAFETY: the features are present; `t.valid()`: the input pixels `pix0 + p * istep`
                // for `p < NP_` are below `pixels` and the source holds `pixels * ch` elements,
                // `c < ch`; the weight loads check their own bounds.
                unsafe {
                    let wo = wt + (ci + c) * t.cout + t.co0;
                    let mut wv = [_mm256_setzero_ps(); NV];
                    for (v, w) in wv.iter_mut().enumerate() {
                        *w = load8(t.w, wo + 8 * v);
                    }
                    for (p, ap) in a.iter_mut().enumerate() {
                        let x = bcast8(s.data.as_ptr().add((pix0 + p * t.istep) * ch + c));
                        for v in 0..NV {
                            ap[v] = _mm256_add_ps(ap[v], _mm256_mul_ps(x, wv[v]));
                        }
                    }
                }
            }
            ci += ch;
        }
    }
    for (p, ap) in a.iter().enumerate() {
        for (v, &av) in ap.iter().enumerate() {
            // SAFETY: `8 * v + 8 <= 8 * NV <= CO_BLOCK_AVX2 <= MAX_CO` floats of `acc[p]` are written.
            unsafe { _mm256_storeu_ps(acc[p].as_mut_ptr().add(8 * v), av) };
        }
    }
}

/// Runs [`micro_avx2`] for `t` (validated here), choosing the instance by `t.n` and `t.np`.
fn run_tile_avx2<T: Elem>(t: &Tile<'_, T>, acc: &mut Acc) -> Result<(), ShapeError> {
    ensure(usable_avx2() && t.valid() && t.n <= CO_BLOCK_AVX2 && (t.np == 1 || t.np == NP))?;
    // SAFETY: the features are present (`usable_avx2`), `t.valid()`, `np` is the instance's and
    // `8 * (nv - 1) < n <= 8 * nv` with `nv = n.div_ceil(8)` in 1..=2.
    unsafe {
        match (t.n.div_ceil(8), t.np) {
            (1, 1) => micro_avx2::<T, 1, 1>(t, acc),
            (_, 1) => micro_avx2::<T, 2, 1>(t, acc),
            (1, _) => micro_avx2::<T, 1, NP>(t, acc),
            _ => micro_avx2::<T, 2, NP>(t, acc),
        }
    }
    Ok(())
}

/// The AVX2 + F16C micro-kernel (16 output channels by [`NP`] pixels).
pub struct Avx2Float;

impl FloatMicro for Avx2Float {
    const CO: usize = CO_BLOCK_AVX2;
    const NP: usize = NP;
    fn usable() -> bool {
        usable_avx2()
    }
    fn run_tile<T: Elem>(t: &Tile<'_, T>, acc: &mut Acc) -> Result<(), ShapeError> {
        run_tile_avx2(t, acc)
    }
}

/// [`crate::kernels::conv::conv2d_rows`] on f32 (same contract and bits) on AVX2 with F16C; the
/// reference where the fast path does not apply (a table entry).
pub fn conv2d_f32_avx2(srcs: &[Source<'_, f32>], g: &ConvGeometry, weights: &[f32], bias: &[f32], y0: usize, out: &mut [f32]) -> Result<(), ShapeError> {
    ft::conv2d_with::<Avx2Float, f32>(srcs, g, weights, bias, y0, out)
}

/// [`crate::kernels::conv::conv2d_rows`] on f16 storage on AVX2 with F16C (a table entry).
pub fn conv2d_f16_avx2(srcs: &[Source<'_, f16>], g: &ConvGeometry, weights: &[f16], bias: &[f32], y0: usize, out: &mut [f16]) -> Result<(), ShapeError> {
    ft::conv2d_with::<Avx2Float, f16>(srcs, g, weights, bias, y0, out)
}

/// [`crate::kernels::conv::conv_transpose2d_rows`] on f32 on AVX2 with F16C (a table entry).
pub fn conv_transpose2d_f32_avx2(src: Source<'_, f32>, g: &ConvGeometry, weights: &[f32], bias: &[f32], y0: usize, out: &mut [f32]) -> Result<(), ShapeError> {
    ft::conv_transpose2d_with::<Avx2Float, f32>(src, g, weights, bias, y0, out)
}

/// [`crate::kernels::conv::conv_transpose2d_rows`] on f16 storage on AVX2 with F16C (a table entry).
pub fn conv_transpose2d_f16_avx2(src: Source<'_, f16>, g: &ConvGeometry, weights: &[f16], bias: &[f32], y0: usize, out: &mut [f16]) -> Result<(), ShapeError> {
    ft::conv_transpose2d_with::<Avx2Float, f16>(src, g, weights, bias, y0, out)
}
