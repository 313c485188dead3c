//! Float convolutions (f32 and f16 storage) for AVX-512 F with F16C, bit-identical to
//! [`crate::kernels::conv`].
//!
//! docs/kernels.md ("Float kernels") describes the method; in short:
//!
//! - Lanes are output channels: up to four zmm registers (64 channels) per pixel, and up to [`NP`]
//!   output pixels share every weight load. Each output element's sum runs in the reference's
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
//! Limits (beyond them the scalar reference runs): at most [`MAX_SRCS`] sources and [`MAX_TAPS`]
//! taps; without AVX-512 F/BW/VL and F16C the reference runs too, so the entry points are safe to
//! call anywhere.
#![allow(unsafe_code)]

use core::arch::x86_64::*;

use super::cpu;
use crate::kernels::activation::apply_f32;
use crate::kernels::conv::{self, ConvGeometry, Source};
use crate::kernels::{ensure, f16, FloatElem, ShapeError};

/// Most sources of one conv on the fast path (the ConvLSTM gate conv has two).
pub const MAX_SRCS: usize = 2;
/// Most taps (7 x 7) on the fast path.
pub const MAX_TAPS: usize = 49;
/// Output pixels sharing one weight load.
pub const NP: usize = 6;
/// Output channels of one tile (four zmm registers).
const CO_BLOCK: usize = 64;

/// The two storage types the kernels read. Sealed: only f32 and f16.
pub trait Elem: FloatElem + private::Sealed {
    /// Whether the storage is f16 (else f32).
    const HALF: bool;
}
impl Elem for f32 {
    const HALF: bool = false;
}
impl Elem for f16 {
    const HALF: bool = true;
}
mod private {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for super::f16 {}
}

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

/// One tile: `np` output pixels by `n` output channels starting at `co0`. Validated by
/// [`Tile::valid`] before [`micro`] reads memory through it.
struct Tile<'a, T> {
    srcs: &'a [Source<'a, T>],
    /// Input pixels (`H * W`).
    pixels: usize,
    w: &'a [T],
    bias: &'a [f32],
    cin: usize,
    cout: usize,
    co0: usize,
    n: usize,
    /// Per tap: (weight offset of `[ky, kx, 0, 0]`, input pixel index of the tile's pixel 0).
    taps: &'a [(usize, usize)],
    /// Input pixels from one tile pixel to the next.
    istep: usize,
    np: usize,
}

impl<T> Tile<'_, T> {
    /// Every read [`micro`] makes is in bounds: each source has `pixels` pixels, every tap's last
    /// pixel is inside, every tap's weights `[cin, cout]` and the bias channels exist.
    fn valid(&self) -> bool {
        let Some(cc) = self.cin.checked_mul(self.cout) else { return false };
        let srcs_ok = self.srcs.iter().all(|s| self.pixels.checked_mul(s.channels) == Some(s.data.len()))
            && self.srcs.iter().map(|s| s.channels).sum::<usize>() == self.cin;
        let taps_ok = self.taps.iter().all(|&(wt, pix)| {
            let last = (self.np - 1).checked_mul(self.istep).and_then(|d| d.checked_add(pix));
            matches!(last, Some(l) if l < self.pixels) && wt.checked_add(cc).is_some_and(|e| e <= self.w.len())
        });
        srcs_ok
            && taps_ok
            && self.np >= 1
            && self.n >= 1
            && self.co0.checked_add(self.n).is_some_and(|e| e <= self.cout && e <= self.bias.len())
    }
}

/// The sums of one tile into `acc[p][0..n]`: `bias + sum_{taps, ci} x * w`, in the reference's order,
/// `vmulps` then `vaddps`.
///
/// # Safety
/// AVX-512 F/BW/VL and F16C are present; `t.valid()`, `t.np == NP_`, `16 * (NV - 1) < t.n <= 16 * NV`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,f16c")]
unsafe fn micro<T: Elem, const NV: usize, const NP_: usize>(t: &Tile<'_, T>, acc: &mut [[f32; CO_BLOCK]; NP]) {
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
fn run_tile<T: Elem>(t: &Tile<'_, T>, acc: &mut [[f32; CO_BLOCK]; NP]) -> Result<(), ShapeError> {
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

/// The shared driver of conv and transposed conv. `axis(o, kk, n)` is the input index output index
/// `o` reads at kernel index `kk` (`None` for a skipped tap); `ostep` is the output step between a
/// tile's pixels and `istep` the input step (conv: 1 and `s`; transposed: `s` and 1).
#[allow(clippy::too_many_arguments)]
fn drive<T: Elem>(
    srcs: &[Source<'_, T>],
    g: &ConvGeometry,
    cin: usize,
    weights: &[T],
    bias: &[f32],
    out: &mut [T],
    axis: impl Fn(usize, usize, usize) -> Option<usize>,
    ostep: usize,
    istep: usize,
) -> Result<(), ShapeError> {
    let (h, w) = g.in_hw;
    let (ho, wo) = g.out_hw;
    let (k, cout) = (g.kernel, g.cout);
    let pixels = h.checked_mul(w).ok_or(ShapeError)?;
    let cc = cin.checked_mul(cout).ok_or(ShapeError)?;
    // The checked sizes bound every index below (the products cannot wrap).
    ensure(ho.checked_mul(wo).and_then(|v| v.checked_mul(cout)) == Some(out.len()))?;
    ensure(k.checked_mul(k).and_then(|v| v.checked_mul(cc)) == Some(weights.len()))?;
    ensure(ostep >= 1)?;
    let mut taps = [(0usize, 0usize); MAX_TAPS];
    let mut acc = [[0f32; CO_BLOCK]; NP];
    for oy in 0..ho {
        for r in 0..ostep.min(wo) {
            let mut ox = r;
            while ox < wo {
                // A full tile when its NP pixels exist and read the same taps at consecutive steps.
                let np_full = ox.checked_add((NP - 1) * ostep).is_some_and(|e| e < wo)
                    && (0..k).all(|kx| {
                        let i0 = axis(ox, kx, w);
                        (1..NP).all(|j| axis(ox + j * ostep, kx, w) == i0.map(|i| i + j * istep))
                    });
                let np = if np_full { NP } else { 1 };
                let mut nt = 0;
                for ky in 0..k {
                    let Some(iy) = axis(oy, ky, h) else { continue };
                    for kx in 0..k {
                        let Some(ix) = axis(ox, kx, w) else { continue };
                        let slot = taps.get_mut(nt).ok_or(ShapeError)?;
                        *slot = ((ky * k + kx) * cc, iy * w + ix);
                        nt += 1;
                    }
                }
                let mut co0 = 0;
                while co0 < cout {
                    let n = CO_BLOCK.min(cout - co0);
                    let tile = Tile { srcs, pixels, w: weights, bias, cin, cout, co0, n, taps: &taps[..nt], istep, np };
                    run_tile(&tile, &mut acc)?;
                    for (p, ap) in acc.iter().take(np).enumerate() {
                        let o = (oy * wo + ox + p * ostep) * cout + co0;
                        let dst = out.get_mut(o..o + n).ok_or(ShapeError)?;
                        for (d, &a) in dst.iter_mut().zip(&ap[..n]) {
                            *d = T::narrow(apply_f32(g.act, a));
                        }
                    }
                    co0 += n;
                }
                ox += np * ostep;
            }
        }
    }
    Ok(())
}

/// Whether the fast path takes a conv with these sources and geometry.
fn fast_ok<T>(srcs: &[Source<'_, T>], g: &ConvGeometry) -> bool {
    usable() && srcs.len() <= MAX_SRCS && g.kernel.checked_mul(g.kernel).is_some_and(|t| t <= MAX_TAPS)
}

/// [`conv::conv2d`] (same contract and bits) on AVX-512 F with F16C; the reference where the fast
/// path does not apply.
pub fn conv2d_avx512<T: Elem>(srcs: &[Source<'_, T>], g: &ConvGeometry, weights: &[T], bias: &[f32], out: &mut [T]) -> Result<(), ShapeError> {
    if !fast_ok(srcs, g) {
        return conv::conv2d(srcs, g, weights, bias, out);
    }
    let cin = conv::check(srcs, g, weights, bias, out.len())?;
    let (s, p) = (g.stride, g.pad);
    let axis = move |o: usize, kk: usize, n: usize| o.checked_mul(s)?.checked_add(kk)?.checked_sub(p).filter(|&v| v < n);
    drive(srcs, g, cin, weights, bias, out, axis, 1, s)
}

/// [`conv::conv_transpose2d`] (same contract and bits) on AVX-512 F with F16C; the reference where
/// the fast path does not apply.
pub fn conv_transpose2d_avx512<T: Elem>(src: Source<'_, T>, g: &ConvGeometry, weights: &[T], bias: &[f32], out: &mut [T]) -> Result<(), ShapeError> {
    let srcs = [src];
    if !fast_ok(&srcs, g) {
        return conv::conv_transpose2d(src, g, weights, bias, out);
    }
    let cin = conv::check(&srcs, g, weights, bias, out.len())?;
    let (s, p) = (g.stride, g.pad);
    let axis = move |o: usize, kk: usize, n: usize| {
        let t = o.checked_add(p)?.checked_sub(kk)?;
        (t % s == 0 && t / s < n).then_some(t / s)
    };
    drive(&srcs, g, cin, weights, bias, out, axis, s, 1)
}

/// [`conv2d_avx512`] on f32 (a table entry).
pub fn conv2d_f32_avx512(srcs: &[Source<'_, f32>], g: &ConvGeometry, weights: &[f32], bias: &[f32], out: &mut [f32]) -> Result<(), ShapeError> {
    conv2d_avx512(srcs, g, weights, bias, out)
}

/// [`conv2d_avx512`] on f16 (a table entry).
pub fn conv2d_f16_avx512(srcs: &[Source<'_, f16>], g: &ConvGeometry, weights: &[f16], bias: &[f32], out: &mut [f16]) -> Result<(), ShapeError> {
    conv2d_avx512(srcs, g, weights, bias, out)
}

/// [`conv_transpose2d_avx512`] on f32 (a table entry).
pub fn conv_transpose2d_f32_avx512(src: Source<'_, f32>, g: &ConvGeometry, weights: &[f32], bias: &[f32], out: &mut [f32]) -> Result<(), ShapeError> {
    conv_transpose2d_avx512(src, g, weights, bias, out)
}

/// [`conv_transpose2d_avx512`] on f16 (a table entry).
pub fn conv_transpose2d_f16_avx512(src: Source<'_, f16>, g: &ConvGeometry, weights: &[f16], bias: &[f32], out: &mut [f16]) -> Result<(), ShapeError> {
    conv_transpose2d_avx512(src, g, weights, bias, out)
}
