//! The float convolution driver shared by the per-ISA float kernels (`x86/float.rs`,
//! `aarch64/float.rs`), safe code: it walks the output in tiles of pixels and channels, lists each
//! tile's taps, validates every read, hands the tile to an ISA's micro-kernel ([`FloatMicro`]) and
//! runs the reference's own output step on the sums. docs/kernels.md section 9 has the method:
//! lanes are output channels, pixels of a tile share every weight load, each sum runs in the
//! reference's order (bias, then the taps that read input, then the channels of the sources in
//! order, each step a multiply then an add, never fused), so every lane rounds as the scalar code.

use crate::kernels::activation::apply_f32;
use crate::kernels::conv::{self, ConvGeometry, Source};
use crate::kernels::{ensure, f16, FloatElem, ShapeError};

/// Most sources of one conv on the fast path (the ConvLSTM gate conv has two).
pub const MAX_SRCS: usize = 2;
/// Most taps (7 x 7) on the fast path.
pub const MAX_TAPS: usize = 49;
/// Most output channels of one tile (any micro-kernel).
pub const MAX_CO: usize = 64;
/// Most output pixels of one tile (any micro-kernel).
pub const MAX_NP: usize = 6;

/// A tile's sums: `acc[p][c]` for pixel `p` and channel `co0 + c`.
pub type Acc = [[f32; MAX_CO]; MAX_NP];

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
pub(crate) mod private {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for super::f16 {}
}

/// One ISA's float micro-kernel.
pub trait FloatMicro {
    /// Output channels of a tile (at most [`MAX_CO`]).
    const CO: usize;
    /// Output pixels of a full tile (at most [`MAX_NP`]); a tile has 1 or `NP` pixels.
    const NP: usize;
    /// Whether this CPU runs the micro-kernel.
    fn usable() -> bool;
    /// Writes `acc[p][0..t.n]` = `bias + sum over taps and ci of x * w` in the reference's order for
    /// each of the tile's `t.np` pixels, or fails (having read nothing) when the tile is not valid.
    fn run_tile<T: Elem>(t: &Tile<'_, T>, acc: &mut Acc) -> Result<(), ShapeError>;
}

/// One tile: `np` output pixels by `n` output channels starting at `co0`. Validated by
/// [`Tile::valid`] before the micro-kernel reads memory through it.
pub struct Tile<'a, T> {
    /// The conv's sources (channels concatenated in order).
    pub srcs: &'a [Source<'a, T>],
    /// Input pixels (`H * W`).
    pub pixels: usize,
    /// The whole weight tensor `[K, K, Cin, Cout]`.
    pub w: &'a [T],
    /// The biases `[Cout]`.
    pub bias: &'a [f32],
    /// Input channels over all sources.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// The tile's first output channel.
    pub co0: usize,
    /// The tile's output channels.
    pub n: usize,
    /// Per tap: (weight offset of `[ky, kx, 0, 0]`, input pixel index of the tile's pixel 0).
    pub taps: &'a [(usize, usize)],
    /// Input pixels from one tile pixel to the next.
    pub istep: usize,
    /// The tile's output pixels (1 or the micro-kernel's `NP`).
    pub np: usize,
}

impl<T> Tile<'_, T> {
    /// Every read the micro-kernel makes is in bounds: each source has `pixels` pixels, every tap's last
    /// pixel is inside, every tap's weights `[cin, cout]` and the bias channels exist.
    pub fn valid(&self) -> bool {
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

/// The shared driver of conv and transposed conv. `axis(o, kk, n)` is the input index output index
/// `o` reads at kernel index `kk` (`None` for a skipped tap); `ostep` is the output step between a
/// tile's pixels and `istep` the input step (conv: 1 and `s`; transposed: `s` and 1).
#[allow(clippy::too_many_arguments)]
fn drive<M: FloatMicro, T: Elem>(
    srcs: &[Source<'_, T>],
    g: &ConvGeometry,
    cin: usize,
    weights: &[T],
    bias: &[f32],
    y0: usize,
    rows: usize,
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
    ensure(rows.checked_mul(wo).and_then(|v| v.checked_mul(cout)) == Some(out.len()))?;
    ensure(y0.checked_add(rows).is_some_and(|e| e <= ho))?;
    ensure(k.checked_mul(k).and_then(|v| v.checked_mul(cc)) == Some(weights.len()))?;
    ensure(ostep >= 1)?;
    let mut taps = [(0usize, 0usize); MAX_TAPS];
    let mut acc: Acc = [[0f32; MAX_CO]; MAX_NP];
    ensure(M::NP >= 1 && M::NP <= MAX_NP && M::CO >= 1 && M::CO <= MAX_CO)?;
    for oy in y0..y0 + rows {
        for r in 0..ostep.min(wo) {
            let mut ox = r;
            while ox < wo {
                // A full tile when its NP pixels exist and read the same taps at consecutive steps.
                let np_full = ox.checked_add((M::NP - 1) * ostep).is_some_and(|e| e < wo)
                    && (0..k).all(|kx| {
                        let i0 = axis(ox, kx, w);
                        (1..M::NP).all(|j| axis(ox + j * ostep, kx, w) == i0.map(|i| i + j * istep))
                    });
                let np = if np_full { M::NP } else { 1 };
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
                    let n = M::CO.min(cout - co0);
                    let tile = Tile { srcs, pixels, w: weights, bias, cin, cout, co0, n, taps: &taps[..nt], istep, np };
                    M::run_tile(&tile, &mut acc)?;
                    for (p, ap) in acc.iter().take(np).enumerate() {
                        let o = ((oy - y0) * wo + ox + p * ostep) * cout + co0;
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

/// Whether the fast path takes a conv with these sources and geometry on `M`.
fn fast_ok<M: FloatMicro, T>(srcs: &[Source<'_, T>], g: &ConvGeometry) -> bool {
    M::usable() && srcs.len() <= MAX_SRCS && g.kernel.checked_mul(g.kernel).is_some_and(|t| t <= MAX_TAPS)
}

/// [`conv::conv2d_rows`] (same contract and bits) on micro-kernel `M`; the reference where the fast
/// path does not apply.
pub fn conv2d_with<M: FloatMicro, T: Elem>(srcs: &[Source<'_, T>], g: &ConvGeometry, weights: &[T], bias: &[f32], y0: usize, out: &mut [T]) -> Result<(), ShapeError> {
    if !fast_ok::<M, T>(srcs, g) {
        return conv::conv2d_rows(srcs, g, weights, bias, y0, out);
    }
    let (cin, rows) = conv::check_rows(srcs, g, weights, bias, y0, out.len())?;
    let (s, p) = (g.stride, g.pad);
    let axis = move |o: usize, kk: usize, n: usize| o.checked_mul(s)?.checked_add(kk)?.checked_sub(p).filter(|&v| v < n);
    drive::<M, T>(srcs, g, cin, weights, bias, y0, rows, out, axis, 1, s)
}

/// [`conv::conv_transpose2d_rows`] (same contract and bits) on micro-kernel `M`; the reference where
/// the fast path does not apply.
pub fn conv_transpose2d_with<M: FloatMicro, T: Elem>(src: Source<'_, T>, g: &ConvGeometry, weights: &[T], bias: &[f32], y0: usize, out: &mut [T]) -> Result<(), ShapeError> {
    let srcs = [src];
    if !fast_ok::<M, T>(&srcs, g) {
        return conv::conv_transpose2d_rows(src, g, weights, bias, y0, out);
    }
    let (cin, rows) = conv::check_rows(&srcs, g, weights, bias, y0, out.len())?;
    let (s, p) = (g.stride, g.pad);
    let axis = move |o: usize, kk: usize, n: usize| {
        let t = o.checked_add(p)?.checked_sub(kk)?;
        (t % s == 0 && t / s < n).then_some(t / s)
    };
    drive::<M, T>(&srcs, g, cin, weights, bias, y0, rows, out, axis, s, 1)
}
