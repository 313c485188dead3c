//! Convolution and transposed convolution, float references (f32 and f16 storage).
//!
//! For every output element the sum is taken in one fixed order: the bias, then kernel row `ky`,
//! kernel column `kx`, then input channel (over the sources in order). Blocks of up to
//! [`COUT_BLOCK`] output channels are accumulated side by side, which changes nothing in that order.
//! The accumulator is f32 for both float precisions; an f16 kernel widens every input and weight to
//! f32 (exactly), so each product of two f16 values is exact in f32, and rounds once, at the output
//! (docs/numerics.md, "f16").

use super::activation::apply_f32;
use super::{ensure, FloatElem, ShapeError};
use crate::layer::Activation;

/// Output channels accumulated together in one pass.
pub const COUT_BLOCK: usize = 64;

/// One input of a convolution that reads the channel concat of its sources (`[H, W, channels]`).
#[derive(Clone, Copy, Debug)]
pub struct Source<'a, T = f32> {
    /// The elements, `[H, W, channels]`.
    pub data: &'a [T],
    /// Channels of this source.
    pub channels: usize,
}

/// Geometry of a convolution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConvGeometry {
    /// Input height and width, pixels.
    pub in_hw: (usize, usize),
    /// Output height and width, pixels.
    pub out_hw: (usize, usize),
    /// Kernel size (square).
    pub kernel: usize,
    /// Stride.
    pub stride: usize,
    /// Padding on the top and left, pixels.
    pub pad: usize,
    /// Output channels.
    pub cout: usize,
    /// Fused activation.
    pub act: Activation,
}

pub(crate) fn check<T>(srcs: &[Source<'_, T>], g: &ConvGeometry, weights: &[T], bias: &[f32], out_len: usize) -> Result<usize, ShapeError> {
    let (ho, wo) = g.out_hw;
    ensure(ho.checked_mul(wo).and_then(|v| v.checked_mul(g.cout)) == Some(out_len))?;
    check_rows(srcs, g, weights, bias, 0, out_len).map(|(cin, _)| cin)
}

/// The checks of [`check`] for a band of output rows: `out_len` is a whole number of output rows
/// (`Wo * Cout` elements each) starting at row `y0`, all inside the output. Returns the input
/// channels and the number of rows.
pub(crate) fn check_rows<T>(srcs: &[Source<'_, T>], g: &ConvGeometry, weights: &[T], bias: &[f32], y0: usize, out_len: usize) -> Result<(usize, usize), ShapeError> {
    let (h, w) = g.in_hw;
    let (ho, wo) = g.out_hw;
    let cin = srcs.iter().try_fold(0usize, |a, s| a.checked_add(s.channels)).ok_or(ShapeError)?;
    let pixels = h.checked_mul(w).ok_or(ShapeError)?;
    for s in srcs {
        ensure(pixels.checked_mul(s.channels) == Some(s.data.len()))?;
    }
    ensure(g.stride > 0 && g.kernel > 0)?;
    let wlen = g.kernel.checked_mul(g.kernel).and_then(|v| v.checked_mul(cin)).and_then(|v| v.checked_mul(g.cout));
    ensure(wlen == Some(weights.len()) && bias.len() == g.cout)?;
    let row = wo.checked_mul(g.cout).ok_or(ShapeError)?;
    let rows = if row == 0 {
        ensure(out_len == 0)?;
        0
    } else {
        ensure(out_len.is_multiple_of(row))?;
        out_len / row
    };
    ensure(y0.checked_add(rows).is_some_and(|e| e <= ho))?;
    Ok((cin, rows))
}

/// Accumulates one input pixel (all sources) into `acc` for output channels `co0 .. co0 + acc.len()`.
#[inline]
fn accumulate_pixel<T: FloatElem>(acc: &mut [f32], srcs: &[Source<'_, T>], pixel: usize, wtap: &[T], cout: usize, co0: usize) {
    let n = acc.len();
    let mut ci = 0;
    for s in srcs {
        let px = &s.data[pixel * s.channels..(pixel + 1) * s.channels];
        for &xv in px {
            let xv = xv.widen();
            let wrow = &wtap[ci * cout + co0..ci * cout + co0 + n];
            for (a, &wv) in acc.iter_mut().zip(wrow) {
                *a += xv * wv.widen();
            }
            ci += 1;
        }
    }
}

/// The accumulation of [`conv2d_rows`] without its output step: calls `emit(index, acc)` once per
/// output element of rows `y0 ..` (`out_len` a whole number of output rows, `Wo * Cout` elements
/// each), `index` counting from the band's first element, `acc` the f32 sum `bias + sum_{ky, kx, ci}
/// x * w` before any activation or rounding. Used by the heads, which transform the sum before
/// storing it.
pub fn conv2d_rows_with<T: FloatElem>(
    srcs: &[Source<'_, T>],
    g: &ConvGeometry,
    weights: &[T],
    bias: &[f32],
    y0: usize,
    out_len: usize,
    mut emit: impl FnMut(usize, f32),
) -> Result<(), ShapeError> {
    let (cin, rows) = check_rows(srcs, g, weights, bias, y0, out_len)?;
    let (h, w) = g.in_hw;
    let wo = g.out_hw.1;
    let (k, s, p, cout) = (g.kernel, g.stride, g.pad, g.cout);
    let mut acc = [0f32; COUT_BLOCK];
    for oy in y0..y0 + rows {
        for ox in 0..wo {
            let obase = ((oy - y0) * wo + ox) * cout;
            let mut co0 = 0;
            while co0 < cout {
                let n = COUT_BLOCK.min(cout - co0);
                let acc = &mut acc[..n];
                acc.copy_from_slice(&bias[co0..co0 + n]);
                for ky in 0..k {
                    let Some(iy) = (oy * s + ky).checked_sub(p).filter(|&v| v < h) else { continue };
                    for kx in 0..k {
                        let Some(ix) = (ox * s + kx).checked_sub(p).filter(|&v| v < w) else { continue };
                        let tap = (ky * k + kx) * cin * cout;
                        accumulate_pixel(acc, srcs, iy * w + ix, &weights[tap..tap + cin * cout], cout, co0);
                    }
                }
                for (j, &a) in acc.iter().enumerate() {
                    emit(obase + co0 + j, a);
                }
                co0 += n;
            }
        }
    }
    Ok(())
}

/// 2-D convolution over the channel concat of `srcs`: `out[oy, ox, co] = act(bias[co] +
/// sum_{ky, kx, ci} in[oy*s + ky - pad, ox*s + kx - pad, ci] * w[ky, kx, ci, co])`, zero outside the
/// input (taps outside are skipped, not added as zeros). `weights` is `[K, K, Cin, Cout]` with Cin
/// the sum of the sources' channels; the sum and the activation are f32, stored as `T` (one rounding
/// for f16).
pub fn conv2d<T: FloatElem>(srcs: &[Source<'_, T>], g: &ConvGeometry, weights: &[T], bias: &[f32], out: &mut [T]) -> Result<(), ShapeError> {
    check(srcs, g, weights, bias, out.len())?;
    conv2d_rows(srcs, g, weights, bias, 0, out)
}

/// Output rows `y0 ..` of [`conv2d`] (the same bits): `out` holds a whole number of output rows
/// (`Wo * Cout` elements each), the band's first row being output row `y0`. Bands of one layer can
/// be computed apart and in any order (the float table entries, `tier::Conv2dF`).
pub fn conv2d_rows<T: FloatElem>(srcs: &[Source<'_, T>], g: &ConvGeometry, weights: &[T], bias: &[f32], y0: usize, out: &mut [T]) -> Result<(), ShapeError> {
    let act = g.act;
    let n = out.len();
    conv2d_rows_with(srcs, g, weights, bias, y0, n, |i, a| out[i] = T::narrow(apply_f32(act, a)))
}

/// [`conv2d`] on f32 tensors (the float reference).
pub fn conv2d_f32(srcs: &[Source<'_>], g: &ConvGeometry, weights: &[f32], bias: &[f32], out: &mut [f32]) -> Result<(), ShapeError> {
    conv2d(srcs, g, weights, bias, out)
}

/// Transposed convolution (the gradient of a strided conv), gathered per output pixel and cropped to
/// `out_hw`: `out[oy, ox, co] = act(bias[co] + sum over ky, kx with (oy + pad - ky) = iy * s and
/// (ox + pad - kx) = ix * s, (iy, ix) inside the input, of sum_ci in[iy, ix, ci] * w[ky, kx, ci, co])`.
/// This equals PyTorch's `ConvTranspose2d(k, stride=s, padding=pad)` whose weight `[Cin, Cout, K, K]`
/// was stored as `[K, K, Cin, Cout]`, followed by a crop to the top-left `out_hw`. Summation order and
/// rounding as in [`conv2d`].
pub fn conv_transpose2d<T: FloatElem>(src: Source<'_, T>, g: &ConvGeometry, weights: &[T], bias: &[f32], out: &mut [T]) -> Result<(), ShapeError> {
    check(&[src], g, weights, bias, out.len())?;
    conv_transpose2d_rows(src, g, weights, bias, 0, out)
}

/// Output rows `y0 ..` of [`conv_transpose2d`] (the same bits), `out` a whole number of output rows
/// as for [`conv2d_rows`].
pub fn conv_transpose2d_rows<T: FloatElem>(src: Source<'_, T>, g: &ConvGeometry, weights: &[T], bias: &[f32], y0: usize, out: &mut [T]) -> Result<(), ShapeError> {
    let srcs = [src];
    let (cin, rows) = check_rows(&srcs, g, weights, bias, y0, out.len())?;
    let (h, w) = g.in_hw;
    let wo = g.out_hw.1;
    let (k, s, p, cout) = (g.kernel, g.stride, g.pad, g.cout);
    let tap_of = |o: usize, kk: usize, n: usize| -> Option<usize> {
        let t = (o + p).checked_sub(kk)?;
        (t % s == 0 && t / s < n).then_some(t / s)
    };
    let mut acc = [0f32; COUT_BLOCK];
    for oy in y0..y0 + rows {
        for ox in 0..wo {
            let obase = ((oy - y0) * wo + ox) * cout;
            let mut co0 = 0;
            while co0 < cout {
                let n = COUT_BLOCK.min(cout - co0);
                let acc = &mut acc[..n];
                acc.copy_from_slice(&bias[co0..co0 + n]);
                for ky in 0..k {
                    let Some(iy) = tap_of(oy, ky, h) else { continue };
                    for kx in 0..k {
                        let Some(ix) = tap_of(ox, kx, w) else { continue };
                        let tap = (ky * k + kx) * cin * cout;
                        accumulate_pixel(acc, &srcs, iy * w + ix, &weights[tap..tap + cin * cout], cout, co0);
                    }
                }
                for (o, &a) in out[obase + co0..obase + co0 + n].iter_mut().zip(acc.iter()) {
                    *o = T::narrow(apply_f32(g.act, a));
                }
                co0 += n;
            }
        }
    }
    Ok(())
}

/// [`conv_transpose2d`] on f32 tensors (the float reference).
pub fn conv_transpose2d_f32(src: Source<'_>, g: &ConvGeometry, weights: &[f32], bias: &[f32], out: &mut [f32]) -> Result<(), ShapeError> {
    conv_transpose2d(src, g, weights, bias, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny deterministic generator for test values.
    fn values(n: usize, seed: u32) -> [f32; 512] {
        let mut v = [0f32; 512];
        let mut x = seed.wrapping_mul(2654435761).wrapping_add(1);
        for e in v.iter_mut().take(n) {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            *e = (x % 2001) as f32 / 1000.0 - 1.0;
        }
        v
    }

    /// Naive conv in NCHW index arithmetic, independent of the kernel's loop structure.
    #[allow(clippy::too_many_arguments)]
    fn naive(inp: &[f32], h: usize, w: usize, cin: usize, wt: &[f32], b: &[f32], g: &ConvGeometry, out: &mut [f32]) {
        let (ho, wo) = g.out_hw;
        for co in 0..g.cout {
            for oy in 0..ho {
                for ox in 0..wo {
                    let mut acc = b[co] as f64;
                    for ky in 0..g.kernel {
                        for kx in 0..g.kernel {
                            let iy = (oy * g.stride + ky) as isize - g.pad as isize;
                            let ix = (ox * g.stride + kx) as isize - g.pad as isize;
                            if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                continue;
                            }
                            for ci in 0..cin {
                                let xv = inp[(iy as usize * w + ix as usize) * cin + ci] as f64;
                                acc += xv * wt[((ky * g.kernel + kx) * cin + ci) * g.cout + co] as f64;
                            }
                        }
                    }
                    out[(oy * wo + ox) * g.cout + co] = apply_f32(g.act, acc as f32);
                }
            }
        }
    }

    #[test]
    fn conv_matches_naive_on_odd_shapes() {
        for &(h, w, cin, cout, k, s) in &[(5, 7, 3, 2, 3, 1), (6, 5, 2, 3, 3, 2), (7, 4, 1, 5, 5, 2), (3, 3, 2, 2, 7, 1), (4, 5, 3, 4, 1, 1)] {
            let inp = values(h * w * cin, 1);
            let wt = values(k * k * cin * cout, 2);
            let b = values(cout, 3);
            let p = k / 2;
            let g = ConvGeometry {
                in_hw: (h, w),
                out_hw: ((h + 2 * p - k) / s + 1, (w + 2 * p - k) / s + 1),
                kernel: k,
                stride: s,
                pad: p,
                cout,
                act: Activation::LeakyRelu(0.1),
            };
            let n_out = g.out_hw.0 * g.out_hw.1 * cout;
            let mut got = [0f32; 512];
            let mut want = [0f32; 512];
            let src = [Source { data: &inp[..h * w * cin], channels: cin }];
            conv2d_f32(&src, &g, &wt[..k * k * cin * cout], &b[..cout], &mut got[..n_out]).unwrap();
            naive(&inp, h, w, cin, &wt, &b, &g, &mut want[..n_out]);
            for i in 0..n_out {
                assert!((got[i] - want[i]).abs() < 1e-5, "shape {h}x{w}x{cin}->{cout} k{k} s{s} at {i}");
            }
        }
    }

    #[test]
    fn two_sources_equal_their_concat() {
        let (h, w, ca, cb, cout) = (4, 3, 2, 3, 4);
        let a = values(h * w * ca, 4);
        let b = values(h * w * cb, 5);
        let mut cat = [0f32; 512];
        super::super::concat::concat_f32(&a[..h * w * ca], ca, &b[..h * w * cb], cb, h * w, &mut cat[..h * w * (ca + cb)]).unwrap();
        let wt = values(9 * (ca + cb) * cout, 6);
        let bias = values(cout, 7);
        let g = ConvGeometry { in_hw: (h, w), out_hw: (h, w), kernel: 3, stride: 1, pad: 1, cout, act: Activation::None };
        let mut o1 = [0f32; 64];
        let mut o2 = [0f32; 64];
        let n = h * w * cout;
        let wt = &wt[..9 * (ca + cb) * cout];
        conv2d_f32(&[Source { data: &a[..h * w * ca], channels: ca }, Source { data: &b[..h * w * cb], channels: cb }], &g, wt, &bias[..cout], &mut o1[..n]).unwrap();
        conv2d_f32(&[Source { data: &cat[..h * w * (ca + cb)], channels: ca + cb }], &g, wt, &bias[..cout], &mut o2[..n]).unwrap();
        assert_eq!(o1[..n], o2[..n]);
    }

    #[test]
    fn transposed_conv_scatter_equivalence() {
        // Scatter form: out[iy*s - p + ky] += in[iy] * w[ky]; gather form must agree.
        let (h, w, cin, cout, k, s, p) = (3, 2, 2, 3, 3, 2, 1);
        let (fh, fw) = ((h - 1) * s + k + s - 1 - 2 * p, (w - 1) * s + k + s - 1 - 2 * p);
        let inp = values(h * w * cin, 8);
        let wt = values(k * k * cin * cout, 9);
        let b = values(cout, 10);
        let mut want = [0f64; 512];
        for oy in 0..fh {
            for ox in 0..fw {
                for co in 0..cout {
                    want[(oy * fw + ox) * cout + co] = b[co] as f64;
                }
            }
        }
        for iy in 0..h {
            for ix in 0..w {
                for ky in 0..k {
                    for kx in 0..k {
                        let oy = (iy * s + ky) as isize - p as isize;
                        let ox = (ix * s + kx) as isize - p as isize;
                        if oy < 0 || ox < 0 || oy >= fh as isize || ox >= fw as isize {
                            continue;
                        }
                        for ci in 0..cin {
                            for co in 0..cout {
                                want[(oy as usize * fw + ox as usize) * cout + co] += inp[(iy * w + ix) * cin + ci] as f64
                                    * wt[((ky * k + kx) * cin + ci) * cout + co] as f64;
                            }
                        }
                    }
                }
            }
        }
        // Crop to one row and one column less than the full output.
        let (ho, wo) = (fh - 1, fw - 1);
        let g = ConvGeometry { in_hw: (h, w), out_hw: (ho, wo), kernel: k, stride: s, pad: p, cout, act: Activation::None };
        let mut got = [0f32; 512];
        conv_transpose2d_f32(Source { data: &inp[..h * w * cin], channels: cin }, &g, &wt[..k * k * cin * cout], &b[..cout], &mut got[..ho * wo * cout]).unwrap();
        for oy in 0..ho {
            for ox in 0..wo {
                for co in 0..cout {
                    let a = got[(oy * wo + ox) * cout + co] as f64;
                    assert!((a - want[(oy * fw + ox) * cout + co]).abs() < 1e-5);
                }
            }
        }
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let g = ConvGeometry { in_hw: (2, 2), out_hw: (2, 2), kernel: 3, stride: 1, pad: 1, cout: 1, act: Activation::None };
        let x = [0f32; 4];
        let mut out = [0f32; 4];
        assert_eq!(conv2d_f32(&[Source { data: &x[..3], channels: 1 }], &g, &[0.0; 9], &[0.0], &mut out), Err(ShapeError));
        assert_eq!(conv2d_f32(&[Source { data: &x, channels: 1 }], &g, &[0.0; 8], &[0.0], &mut out), Err(ShapeError));
        assert!(conv2d_f32(&[Source { data: &x, channels: 1 }], &g, &[0.0; 9], &[0.0], &mut out).is_ok());
    }
}
