//! int8 convolutions for aarch64 NEON with the dot-product extension (`sdot`), bit-identical to
//! [`crate::kernels::int8`] (docs/kernels.md, "The NEON dot-product tier").
//!
//! - As on x86, only the per-source integer sums `sum_{taps, ci} x' * w` are computed here; the
//!   output step is the reference's own code ([`int8::conv_output`], [`int8::lstm_gate`],
//!   [`int8::disparity_output`]), so equal sums give equal bits.
//! - For each output row (and, for a transposed conv, each column parity class) the input pixels a
//!   strip of output pixels reads are copied into a stack buffer, already padded: the zero point
//!   where a tap falls outside the input, channels padded with zeros to a multiple of 4. `sdot`
//!   multiplies i8 by i8, so the activations are stored as they are (no offset, no correction).
//! - The micro-kernel is a tile of 16 output channels by 4 output pixels (16 `int32x4` accumulators).
//!   Per tap and group of 4 input channels it loads the 4 weight rows (16 output channels each) of
//!   the blob's `[K, K, Cin, Cout]` and interleaves them with `zip1`/`zip2` into 4 vectors holding,
//!   per output-channel lane, its 4 input channels; each pixel's 4 channels are broadcast to all
//!   lanes and `sdot` adds the 4 products into each lane.
//! - Transposed convs: within a parity class `(oy mod s, ox mod s)` the taps that can read an input
//!   pixel are fixed; only they run, and the others' contribution `zp * sum w` is a per-class,
//!   per-channel constant computed once per call.
//! - Overflow: `sdot` and the constants wrap modulo 2^32, exact whenever the sum fits an i32, which
//!   holds when `128 * 128 * K * K * Cin_source < 2^31`; layers beyond run the scalar reference.
//!
//! Limits (beyond them the scalar reference runs): K at most 7, zero points in int8, the window of
//! one output pixel within [`BUF_BYTES`], the transposed constants within [`MAX_EXTRA`].
#![allow(unsafe_code)]

use core::arch::aarch64::*;
use core::arch::asm;

use super::cpu;
use crate::kernels::conv::ConvGeometry;
use crate::kernels::int8::{self, LstmStats, QSource, CONV_PARAMS, LSTM_PARAMS};
use crate::kernels::packed::{PackShape, TILE_BYTES};
use crate::kernels::{ensure, ShapeError};
use crate::layer::Activation;

/// Bytes of the stack buffer that holds the padded input window of one output row strip.
pub const BUF_BYTES: usize = 32 * 1024;
/// Entries of the per-class, per-channel constant table of a transposed conv (sources x classes x
/// Cout).
pub const MAX_EXTRA: usize = 4096;
/// Output channels of one tile.
const CO_BLOCK: usize = 16;
/// Output pixels of one tile.
const NP: usize = 4;
/// Input channels per `sdot` group.
const GROUP: usize = 4;
/// Most taps (7 x 7).
const MAX_TAPS: usize = 49;

type Sums = [[i32; CO_BLOCK]; NP];

/// Proof that the CPU runs the dot-product extension (only [`Dot::new`] makes one).
#[derive(Clone, Copy)]
struct Dot(());

impl Dot {
    fn new() -> Option<Dot> {
        cpu().dotprod.then_some(Dot(()))
    }
}

/// One tile of work: `np` output pixels by `nco` output channels over one source. Every offset is
/// checked by [`validate`] before the micro-kernel touches memory.
struct Tile<'a> {
    /// The padded input window.
    buf: &'a [i8],
    /// Per tap: (weight row of this source's channel 0 at that tap, buffer offset of pixel 0).
    taps: &'a [(usize, usize)],
    /// Added to every tap's buffer offset (the tile's first pixel within the strip).
    pix0: usize,
    /// Buffer bytes from one pixel of the tile to the next.
    pstep: usize,
    /// Channel groups per buffer pixel (`ceil(cin / 4)`).
    groups: usize,
    /// Channels of this source.
    cin: usize,
    /// The whole weight tensor `[K, K, Cin_total, Cout]`.
    w: &'a [i8],
    cout: usize,
    co0: usize,
    nco: usize,
    np: usize,
}

/// Checks every memory access the micro-kernel makes for `t`: buffer reads `[off, off + 4 *
/// groups)` for each tap and pixel, weight rows `wr .. wr + cin` at bytes `co0 .. co0 + nco`.
fn validate(t: &Tile<'_>) -> Result<(), ShapeError> {
    ensure(t.np >= 1 && t.np <= NP && t.nco >= 1 && t.nco <= CO_BLOCK)?;
    ensure(t.cin >= 1 && t.groups == t.cin.div_ceil(GROUP) && t.co0.saturating_add(t.nco) <= t.cout)?;
    let span = t.pix0.saturating_add((t.np - 1).saturating_mul(t.pstep)).saturating_add(t.groups.saturating_mul(GROUP));
    for &(wr, bo) in t.taps {
        ensure(bo.saturating_add(span) <= t.buf.len())?;
        ensure(wr.saturating_add(t.cin).saturating_mul(t.cout) <= t.w.len())?;
    }
    Ok(())
}

/// `acc + sdot(w, x)`: each i32 lane adds the 4 products of its 4 i8 lanes of `w` and `x`.
///
/// # Safety
/// The CPU runs the dot-product extension.
#[inline]
#[target_feature(enable = "neon,dotprod")]
unsafe fn sdot(acc: int32x4_t, w: int8x16_t, x: int8x16_t) -> int32x4_t {
    let mut a = acc;
    // SAFETY: `sdot` only reads and writes these vector registers; the caller guarantees the CPU
    // runs the dot-product extension.
    unsafe {
        asm!(
            "sdot {a:v}.4s, {w:v}.16b, {x:v}.16b",
            a = inout(vreg) a,
            w = in(vreg) w,
            x = in(vreg) x,
            options(pure, nomem, nostack, preserves_flags)
        )
    };
    a
}

/// Adds one group of 4 input channels into every pixel's accumulators: pixel `j`'s 4 channels at
/// `px[j] + 4 g` broadcast, times the 4 weight vectors `wv` (vector `v`: output channels `4v ..
/// 4v + 4`).
///
/// # Safety
/// The CPU runs the dot-product extension; 4 bytes at `px[j] + 4 g` are readable for every `j`.
#[inline]
#[target_feature(enable = "neon,dotprod")]
unsafe fn dot_group(acc: &mut [[int32x4_t; 4]; NP], px: &[*const i8; NP], g: usize, wv: &[int8x16_t; 4]) {
    for (a, &p) in acc.iter_mut().zip(px) {
        // SAFETY: the 4 bytes at `p + 4 g` are readable (the contract).
        let b = unsafe { vreinterpretq_s8_s32(vdupq_n_s32(p.add(GROUP * g).cast::<i32>().read_unaligned())) };
        for (av, &w) in a.iter_mut().zip(wv) {
            // SAFETY: the dot-product extension is present (the contract).
            *av = unsafe { sdot(*av, w, b) };
        }
    }
}

/// Stores the accumulators of pixels `0 .. np` into `out` (lane `c` of vector `v` is channel
/// `4v + c`).
fn store_sums(acc: &[[int32x4_t; 4]; NP], np: usize, out: &mut Sums) {
    for (row, a) in out.iter_mut().zip(acc).take(np) {
        for (v, &x) in a.iter().enumerate() {
            // SAFETY: `row` holds 16 i32; lanes `4v .. 4v + 4` with v < 4 are inside it; NEON is
            // part of every aarch64 CPU.
            unsafe { vst1q_s32(row.as_mut_ptr().add(4 * v), x) };
        }
    }
}

/// The tile: 4 vectors of 4 channels by [`NP`] pixels of accumulators. `FULL`: all 16 channels
/// exist (`co0 + 16 <= cout`), so 16-byte weight loads stay inside each row; otherwise each row's
/// `nco` bytes are copied into a zero-padded array first.
///
/// # Safety
/// The CPU runs the dot-product extension and `validate(t)` returned `Ok`; with `FULL`,
/// `co0 + 16 <= cout`.
#[target_feature(enable = "neon,dotprod")]
unsafe fn sdot_tile<const FULL: bool>(t: &Tile<'_>, out: &mut Sums) {
    let mut acc = [[vdupq_n_s32(0); 4]; NP];
    let (bp, wp, cout) = (t.buf.as_ptr(), t.w.as_ptr(), t.cout);
    let z = vdupq_n_s8(0);
    for &(wr, bo) in t.taps {
        // SAFETY: `validate` checked `bo + pix0 + (np - 1) * pstep + 4 * groups <= buf.len()`, so
        // every pixel pointer (pixels past `np` repeat pixel 0) and each 4-byte read at group
        // `g < groups` stays inside `buf`; weight rows `wr .. wr + cin` at bytes `co0 .. co0 + nco`
        // are inside `w` (rows `wr + 4g + q` are read only for `4g + q < cin`). With `FULL` the
        // 16-byte loads at `co0` end at `co0 + 16 <= cout`, inside the row. The CPU runs the
        // dot-product extension (this function's contract).
        unsafe {
            let px: [*const i8; NP] = core::array::from_fn(|j| bp.add(bo + t.pix0 + if j < t.np { j * t.pstep } else { 0 }));
            let wrow = wp.add(wr * cout + t.co0);
            for g in 0..t.groups {
                let nrows = (t.cin - GROUP * g).min(GROUP);
                let mut r = [z; 4];
                for (q, v) in r.iter_mut().enumerate().take(nrows) {
                    let p = wrow.add((GROUP * g + q) * cout);
                    *v = if FULL {
                        vld1q_s8(p)
                    } else {
                        let mut a = [0i8; 16];
                        core::ptr::copy_nonoverlapping(p, a.as_mut_ptr(), t.nco);
                        vld1q_s8(a.as_ptr())
                    };
                }
                // Rows r0..r3 (input channels 4g .. 4g + 3, 16 output channels each) into lanes of
                // (r0[c], r1[c], r2[c], r3[c]) for output channel c: vector v holds c = 4v .. 4v + 3.
                let t0 = vreinterpretq_s16_s8(vzip1q_s8(r[0], r[1]));
                let t1 = vreinterpretq_s16_s8(vzip2q_s8(r[0], r[1]));
                let t2 = vreinterpretq_s16_s8(vzip1q_s8(r[2], r[3]));
                let t3 = vreinterpretq_s16_s8(vzip2q_s8(r[2], r[3]));
                let wv = [
                    vreinterpretq_s8_s16(vzip1q_s16(t0, t2)),
                    vreinterpretq_s8_s16(vzip2q_s16(t0, t2)),
                    vreinterpretq_s8_s16(vzip1q_s16(t1, t3)),
                    vreinterpretq_s8_s16(vzip2q_s16(t1, t3)),
                ];
                dot_group(&mut acc, &px, g, &wv);
            }
        }
    }
    store_sums(&acc, t.np, out);
}

/// A layer's packed weights (`crate::kernels::packed`) with their shape.
#[derive(Clone, Copy)]
struct Packed<'a> {
    shape: PackShape,
    data: &'a [i8],
}

impl<'a> Packed<'a> {
    /// `data` as the packed weights of a layer with `kernel`, `cout` and sources of `channels`;
    /// `None` when the length does not match (the plain weights are used).
    fn new(kernel: usize, cout: usize, channels: &[usize], data: &'a [i8]) -> Option<Packed<'a>> {
        let shape = PackShape::new(kernel, cout, channels)?;
        (shape.bytes() == Some(data.len())).then_some(Packed { shape, data })
    }

    /// Each tap's first byte (output block `co0 / 16`, group 0) for tile `t`, every read of
    /// `sdot_packed_tile` checked.
    fn check(&self, t: &Tile<'_>, first: &mut [usize; MAX_TAPS]) -> Result<(), ShapeError> {
        validate(t)?;
        let sh = &self.shape;
        ensure(t.taps.len() <= MAX_TAPS && t.cout == sh.cout && t.co0.is_multiple_of(CO_BLOCK))?;
        for (&(wr, _), f) in t.taps.iter().zip(first.iter_mut()) {
            let (s, q) = sh.locate(wr, t.cin).ok_or(ShapeError)?;
            ensure(t.groups <= 16 * sh.cin_blocks(s))?;
            *f = sh.tile(s, t.co0 / CO_BLOCK, q, 0) * TILE_BYTES;
            ensure(*f + 64 * t.groups <= self.data.len())?;
        }
        Ok(())
    }
}

/// The tile on packed weights: as [`sdot_tile`], but each group's 4 weight vectors are the 64
/// bytes of one packed row (vector `v` = output channels `4v .. 4v + 4`, 4 input channels each),
/// loaded as they are: no copies, no `zip`s. `first[i]`: tap `i`'s byte of group 0.
///
/// # Safety
/// The CPU runs the dot-product extension and `Packed::check` returned `first` for `t`.
#[target_feature(enable = "neon,dotprod")]
unsafe fn sdot_packed_tile(t: &Tile<'_>, packed: &[i8], first: &[usize], out: &mut Sums) {
    let mut acc = [[vdupq_n_s32(0); 4]; NP];
    let (bp, wp) = (t.buf.as_ptr(), packed.as_ptr());
    for (&(_, bo), &f) in t.taps.iter().zip(first) {
        // SAFETY: `validate` (inside `check`) bounds every pixel read as in `sdot_tile`; `check`
        // verified `f + 64 * groups <= packed.len()`, so each group's 64 bytes are inside `packed`.
        unsafe {
            let px: [*const i8; NP] = core::array::from_fn(|j| bp.add(bo + t.pix0 + if j < t.np { j * t.pstep } else { 0 }));
            for g in 0..t.groups {
                let row = wp.add(f + 64 * g);
                let wv = [vld1q_s8(row), vld1q_s8(row.add(16)), vld1q_s8(row.add(32)), vld1q_s8(row.add(48))];
                dot_group(&mut acc, &px, g, &wv);
            }
        }
    }
    store_sums(&acc, t.np, out);
}

impl Dot {
    /// [`Dot::tile`] reading the weights from `p`.
    fn tile_packed(self, t: &Tile<'_>, p: &Packed<'_>, out: &mut Sums) -> Result<(), ShapeError> {
        let mut first = [0usize; MAX_TAPS];
        p.check(t, &mut first)?;
        // SAFETY: `self` proves the dot-product extension; `check` just verified every access.
        unsafe { sdot_packed_tile(t, p.data, &first[..t.taps.len()], out) };
        Ok(())
    }

    /// Writes `out[j][c]` (`j < np`, `c < nco`) = `sum over taps and ci of x * w` modulo 2^32.
    fn tile(self, t: &Tile<'_>, out: &mut Sums) -> Result<(), ShapeError> {
        validate(t)?;
        // SAFETY: `self` proves the dot-product extension (made only by `Dot::new` after detection);
        // `validate` just checked every access; `FULL` is chosen only when `co0 + 16 <= cout`.
        unsafe {
            if t.co0 + CO_BLOCK <= t.cout {
                sdot_tile::<true>(t, out)
            } else {
                sdot_tile::<false>(t, out)
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// The driver (safe code).

/// Whether output index `o` (row or column) reads input at tap `kk` ("listed"), and at which input
/// index: conv: always, `o * s + kk - p`; transposed: when `s` divides `o + p - kk`, `(o + p - kk) / s`.
#[inline]
fn tap_index(transposed: bool, o: usize, kk: usize, s: usize, p: usize) -> Option<isize> {
    let (o, kk, s, p) = (o as isize, kk as isize, s as isize, p as isize);
    if transposed {
        let t = o + p - kk;
        (t.rem_euclid(s) == 0).then_some(t.div_euclid(s))
    } else {
        Some(o * s + kk - p)
    }
}

/// Computes the per-source sums of an int8 conv (`transposed` false) or gathered transposed conv
/// over `srcs` (at most 2) for the band of output rows `y0 .. y0 + out_len / (Wo * Cout)` and calls
/// `emit(obase, co0, nco, sums_0, sums_1)` for every output pixel of the band and block of channels,
/// `obase = ((oy - y0) * Wo + ox) * Cout`, `sums_s[c]` the exact sum of source `s` for channel
/// `co0 + c` (as the reference defines it, without bias). Returns `Ok(false)`, having emitted
/// nothing, when the layer is outside this engine's limits (the caller then runs the reference).
#[allow(clippy::too_many_arguments)]
fn conv_sums(
    d: Dot,
    packed: Option<Packed<'_>>,
    srcs: &[QSource<'_>],
    g: &ConvGeometry,
    transposed: bool,
    weights: &[i8],
    y0: usize,
    out_len: usize,
    buf: &mut [i8; BUF_BYTES],
    ext: &mut [i32; MAX_EXTRA],
    mut emit: impl FnMut(usize, usize, usize, &[i32; CO_BLOCK], &[i32; CO_BLOCK]),
) -> Result<bool, ShapeError> {
    let (cin_total, rows) = int8::check_rows(srcs, g, weights, y0, out_len)?;
    let (h, w) = g.in_hw;
    let wo = g.out_hw.1;
    let (k, s, p, cout) = (g.kernel, g.stride, g.pad, g.cout);
    let nsrc = srcs.len();
    if nsrc == 0 || out_len == 0 || k > 7 || srcs.iter().any(|x| x.channels == 0 || !(-128..=127).contains(&x.zero_point)) {
        return Ok(false);
    }
    // Exact i32 sums: |x'| <= 128 and |w| <= 128.
    if srcs.iter().any(|x| (128 * 128 * (k * k) as u64).saturating_mul(x.channels as u64) >= 1 << 31) {
        return Ok(false);
    }
    let ncls = if transposed { s } else { 1 };
    if transposed && nsrc * ncls * ncls * cout > MAX_EXTRA {
        return Ok(false);
    }
    let cpad: [usize; 2] = core::array::from_fn(|i| srcs.get(i).map_or(0, |x| x.channels.div_ceil(GROUP) * GROUP));
    let cpad_sum = cpad[0] + cpad[1];
    // Buffer columns from one output pixel to the next, and the most tap rows and columns one
    // output pixel reads.
    let cstep = if transposed { 1 } else { s };
    let span = if transposed { k.div_ceil(s) } else { k };
    if span * span * cpad_sum > BUF_BYTES {
        return Ok(false);
    }

    // Transposed convs: per source, class (cy, cx) and channel, `zp * sum w` over the taps the
    // class does not list (they read the zero point). Convs list every tap: no constants.
    if transposed {
        ext[..nsrc * ncls * ncls * cout].fill(0);
        let mut ci_off = 0;
        for (si, x) in srcs.iter().enumerate() {
            let zp = x.zero_point;
            for cy in 0..ncls {
                for cx in 0..ncls {
                    let e = &mut ext[((si * ncls + cy) * ncls + cx) * cout..][..cout];
                    for ky in 0..k {
                        for kx in 0..k {
                            let listed = tap_index(true, cy, ky, s, p).is_some() && tap_index(true, cx, kx, s, p).is_some();
                            if listed || zp == 0 {
                                continue;
                            }
                            let row0 = (ky * k + kx) * cin_total + ci_off;
                            for r in weights[row0 * cout..(row0 + x.channels) * cout].chunks_exact(cout) {
                                for (a, &wv) in e.iter_mut().zip(r) {
                                    *a = a.wrapping_add(zp.wrapping_mul(wv as i32));
                                }
                            }
                        }
                    }
                }
            }
            ci_off += x.channels;
        }
    }

    let mut sums: [Sums; 2] = [[[0; CO_BLOCK]; NP]; 2];
    let mut taps = [[(0usize, 0usize); MAX_TAPS]; 2];
    let zeros = [0i32; CO_BLOCK];
    let dox = if transposed { s } else { 1 };
    for oy in y0..y0 + rows {
        let cy = if transposed { oy % s } else { 0 };
        // Listed kernel rows and the input row each reads (None: outside the input).
        let mut kys = [(0usize, None::<usize>); 7];
        let mut nky = 0;
        for ky in 0..k {
            if let Some(iy) = tap_index(transposed, oy, ky, s, p) {
                kys[nky] = (ky, usize::try_from(iy).ok().filter(|&v| v < h));
                nky += 1;
            }
        }
        for cx in 0..ncls.min(wo) {
            // Output columns of this class: ox = cx + dox * j.
            let npx = (wo - cx).div_ceil(dox);
            // Listed kernel columns and the input column of pixel j = 0 (pixel j adds j * cstep).
            let mut kxs = [(0usize, 0isize); 7];
            let mut nkx = 0;
            for kx in 0..k {
                if let Some(ix) = tap_index(transposed, cx, kx, s, p) {
                    kxs[nkx] = (kx, ix);
                    nkx += 1;
                }
            }
            let ix_min = kxs[..nkx].iter().map(|&(_, ix)| ix).min().unwrap_or(0);
            let ix_max = kxs[..nkx].iter().map(|&(_, ix)| ix).max().unwrap_or(0);
            let kspan = (ix_max - ix_min) as usize + 1;
            // Pixels per strip: nky * (kspan + (nj - 1) * cstep) * cpad_sum <= BUF_BYTES.
            let cols = BUF_BYTES / (nky.max(1) * cpad_sum);
            if cols < kspan {
                return Err(ShapeError); // excluded by the size check above
            }
            let nj_max = ((cols - kspan) / cstep + 1).min(npx);
            let mut j0 = 0;
            while j0 < npx {
                let nj = nj_max.min(npx - j0);
                let ncols = kspan + (nj - 1) * cstep;
                let col0 = ix_min + (j0 * cstep) as isize; // input column of buffer column 0
                // Fill the window of every source: [source][tap row][column][cpad].
                let mut base = 0;
                let mut ntaps = [0usize; 2];
                let mut ci_off = 0;
                for (si, x) in srcs.iter().enumerate() {
                    let (cp, ch) = (cpad[si], x.channels);
                    let zp = x.zero_point as i8; // in range: checked above
                    for (r, &(ky, iy)) in kys[..nky].iter().enumerate() {
                        let row = &mut buf[base + r * ncols * cp..][..ncols * cp];
                        // Buffer columns inside the input: [c_lo, c_hi).
                        let c_lo = (-col0).clamp(0, ncols as isize) as usize;
                        let c_hi = (w as isize - col0).clamp(c_lo as isize, ncols as isize) as usize;
                        let (c_lo, c_hi) = if iy.is_some() { (c_lo, c_hi) } else { (0, 0) };
                        for (c, dst) in row.chunks_exact_mut(cp).enumerate() {
                            if c < c_lo || c >= c_hi {
                                dst[..ch].fill(zp);
                            }
                            dst[ch..].fill(0);
                        }
                        if let (Some(iy), true) = (iy, c_hi > c_lo) {
                            let ix0 = (col0 + c_lo as isize) as usize;
                            let src = &x.data[(iy * w + ix0) * ch..(iy * w + ix0 + (c_hi - c_lo)) * ch];
                            let dst = &mut row[c_lo * cp..c_hi * cp];
                            if cp == ch {
                                dst.copy_from_slice(src);
                            } else {
                                for (dp, sp) in dst.chunks_exact_mut(cp).zip(src.chunks_exact(ch)) {
                                    dp[..ch].copy_from_slice(sp);
                                }
                            }
                        }
                        for (t, &(kx, ix0)) in kxs[..nkx].iter().enumerate() {
                            let col = (ix0 - ix_min) as usize;
                            taps[si][r * nkx + t] = ((ky * k + kx) * cin_total + ci_off, base + (r * ncols + col) * cp);
                        }
                    }
                    ntaps[si] = nky * nkx;
                    base += nky * ncols * cp;
                    ci_off += ch;
                }
                let buf: &[i8] = &buf[..base];
                let mut co0 = 0;
                while co0 < cout {
                    let nco = CO_BLOCK.min(cout - co0);
                    let mut jt = 0;
                    while jt < nj {
                        let npt = NP.min(nj - jt);
                        for (si, x) in srcs.iter().enumerate() {
                            let sm = &mut sums[si];
                            if ntaps[si] > 0 {
                                let t = Tile {
                                    buf,
                                    taps: &taps[si][..ntaps[si]],
                                    pix0: jt * cstep * cpad[si],
                                    pstep: cstep * cpad[si],
                                    groups: cpad[si] / GROUP,
                                    cin: x.channels,
                                    w: weights,
                                    cout,
                                    co0,
                                    nco,
                                    np: npt,
                                };
                                match &packed {
                                    Some(p) => d.tile_packed(&t, p, sm)?,
                                    None => d.tile(&t, sm)?,
                                }
                            } else {
                                for row in sm.iter_mut().take(npt) {
                                    row[..nco].fill(0);
                                }
                            }
                            if transposed {
                                let e = &ext[((si * ncls + cy) * ncls + cx) * cout + co0..][..nco];
                                for row in sm.iter_mut().take(npt) {
                                    for (a, &b) in row[..nco].iter_mut().zip(e) {
                                        *a = a.wrapping_add(b);
                                    }
                                }
                            }
                        }
                        let [s0, s1] = &sums;
                        for (jj, (r0, r1)) in s0.iter().zip(s1).take(npt).enumerate() {
                            let ox = cx + (j0 + jt + jj) * dox;
                            emit(((oy - y0) * wo + ox) * cout, co0, nco, r0, if nsrc > 1 { r1 } else { &zeros });
                        }
                        jt += npt;
                    }
                    co0 += nco;
                }
                j0 += nj;
            }
        }
    }
    Ok(true)
}

#[allow(clippy::too_many_arguments)]
fn conv2d_dot(d: Dot, packed: Option<Packed<'_>>, src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    ensure(params.len() == g.cout * CONV_PARAMS)?;
    ensure(!matches!(g.act, Activation::Sigmoid | Activation::Tanh))?;
    let (mut buf, mut ext) = ([0i8; BUF_BYTES], [0i32; MAX_EXTRA]);
    let n = out.len();
    let act = g.act;
    let done = conv_sums(d, packed, &[src], g, transposed, weights, y0, n, &mut buf, &mut ext, |obase, co0, nco, s0, _| {
        let o = &mut out[obase + co0..obase + co0 + nco];
        let rows = params[co0 * CONV_PARAMS..(co0 + nco) * CONV_PARAMS].chunks_exact(CONV_PARAMS);
        for ((y, &sv), row) in o.iter_mut().zip(s0).zip(rows) {
            *y = int8::conv_output(row[0] as i64 + sv as i64, row, act, zp_out);
        }
    })?;
    if done {
        Ok(())
    } else {
        int8::conv2d_i8_rows(src, g, transposed, weights, params, zp_out, y0, out)
    }
}

#[allow(clippy::too_many_arguments)]
fn lstm_gates_dot(d: Dot, packed: Option<Packed<'_>>, x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    let channels = h.channels;
    ensure(channels > 0 && params.len() == (4 * channels + 1) * LSTM_PARAMS)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 4 * channels, act: Activation::None };
    let (mut buf, mut ext) = ([0i8; BUF_BYTES], [0i32; MAX_EXTRA]);
    let n = gates.len();
    let done = conv_sums(d, packed, &[x, h], &g, false, weights, y0, n, &mut buf, &mut ext, |obase, co0, nco, s0, s1| {
        let o = &mut gates[obase + co0..obase + co0 + nco];
        let rows = params[co0 * LSTM_PARAMS..(co0 + nco) * LSTM_PARAMS].chunks_exact(LSTM_PARAMS);
        for (((y, &a), &b), row) in o.iter_mut().zip(s0).zip(s1).zip(rows) {
            *y = int8::lstm_gate(row, a as i64, b as i64);
        }
    })?;
    if done {
        Ok(())
    } else {
        int8::lstm_gates_i8_rows(x, h, hw, kernel, weights, params, y0, gates)
    }
}

#[allow(clippy::too_many_arguments)]
fn disparity_head_dot(d: Dot, x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, out: &mut [i16]) -> Result<(), ShapeError> {
    ensure(params.len() == 3)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 1, act: Activation::None };
    let (mut buf, mut ext) = ([0i8; BUF_BYTES], [0i32; MAX_EXTRA]);
    let n = out.len();
    let done = conv_sums(d, None, &[x], &g, false, weights, y0, n, &mut buf, &mut ext, |obase, _, _, s0, _| {
        out[obase] = int8::disparity_output(params, s0[0] as i64);
    })?;
    if done {
        Ok(())
    } else {
        int8::disparity_head_i8_rows(x, hw, kernel, weights, params, y0, out)
    }
}

/// [`int8::conv2d_i8`] on NEON with `sdot`.
pub fn conv2d_neondot(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, out: &mut [i8]) -> Result<(), ShapeError> {
    int8::check(&[src], g, weights, out.len())?;
    conv2d_rows_neondot(src, g, transposed, weights, params, zp_out, 0, out)
}

/// [`int8::conv2d_i8_rows`] on NEON with `sdot` (the reference where the CPU lacks the extension,
/// never the case for a table built by [`crate::kernels::tier::Int8Kernels::for_tier`]).
#[allow(clippy::too_many_arguments)]
pub fn conv2d_rows_neondot(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    match Dot::new() {
        Some(d) => conv2d_dot(d, None, src, g, transposed, weights, params, zp_out, y0, out),
        None => int8::conv2d_i8_rows(src, g, transposed, weights, params, zp_out, y0, out),
    }
}

/// [`int8::conv_lstm_i8`] with the gate conv on NEON with `sdot`.
#[allow(clippy::too_many_arguments)]
pub fn conv_lstm_neondot(
    x: QSource<'_>,
    h: &mut [i8],
    zp_h: i32,
    c: &mut [i16],
    channels: usize,
    hw: (usize, usize),
    kernel: usize,
    weights: &[i8],
    params: &[i32],
    gates: &mut [i16],
) -> Result<LstmStats, ShapeError> {
    int8::conv_lstm_i8_using(x, h, zp_h, c, channels, hw, params, gates, |x, h, gates| {
        lstm_gates_rows_neondot(x, h, hw, kernel, weights, params, 0, gates)
    })
}

/// [`int8::lstm_gates_i8_rows`] on NEON with `sdot`.
#[allow(clippy::too_many_arguments)]
pub fn lstm_gates_rows_neondot(x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    match Dot::new() {
        Some(d) => lstm_gates_dot(d, None, x, h, hw, kernel, weights, params, y0, gates),
        None => int8::lstm_gates_i8_rows(x, h, hw, kernel, weights, params, y0, gates),
    }
}

/// [`int8::conv2d_i8_rows_packed`] on NEON with `sdot`: each group's weight vectors are loaded
/// from `packed` as they are (the plain weights when `packed` does not fit the layer).
#[allow(clippy::too_many_arguments)]
pub fn conv2d_rows_packed_neondot(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], packed: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    match Dot::new() {
        Some(d) => conv2d_dot(d, Packed::new(g.kernel, g.cout, &[src.channels], packed), src, g, transposed, weights, params, zp_out, y0, out),
        None => int8::conv2d_i8_rows(src, g, transposed, weights, params, zp_out, y0, out),
    }
}

/// [`int8::lstm_gates_i8_rows_packed`] on NEON with `sdot` (as [`conv2d_rows_packed_neondot`]).
#[allow(clippy::too_many_arguments)]
pub fn lstm_gates_rows_packed_neondot(x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], packed: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    match Dot::new() {
        Some(d) => lstm_gates_dot(d, Packed::new(kernel, 4 * h.channels, &[x.channels, h.channels], packed), x, h, hw, kernel, weights, params, y0, gates),
        None => int8::lstm_gates_i8_rows(x, h, hw, kernel, weights, params, y0, gates),
    }
}

/// [`int8::disparity_head_i8`] with the conv on NEON with `sdot`.
pub fn disparity_head_neondot(x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], out: &mut [i16]) -> Result<(), ShapeError> {
    ensure(out.len() == hw.0 * hw.1)?;
    disparity_head_rows_neondot(x, hw, kernel, weights, params, 0, out)
}

/// [`int8::disparity_head_i8_rows`] on NEON with `sdot`.
pub fn disparity_head_rows_neondot(x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, out: &mut [i16]) -> Result<(), ShapeError> {
    match Dot::new() {
        Some(d) => disparity_head_dot(d, x, hw, kernel, weights, params, y0, out),
        None => int8::disparity_head_i8_rows(x, hw, kernel, weights, params, y0, out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs [`conv_sums`] and returns (whether the fast engine ran, elements emitted, the first
    /// source's sum at output element `probe`).
    fn sums_of(srcs: &[QSource<'_>], g: &ConvGeometry, transposed: bool, weights: &[i8], probe: usize) -> Option<(bool, usize, i32)> {
        let d = Dot::new()?;
        let (mut buf, mut ext) = ([0i8; BUF_BYTES], [0i32; MAX_EXTRA]);
        let (mut n, mut at) = (0, 0);
        let len = g.out_hw.0 * g.out_hw.1 * g.cout;
        let ok = conv_sums(d, None, srcs, g, transposed, weights, 0, len, &mut buf, &mut ext, |obase, co0, nco, s0, _| {
            n += nco;
            if (obase + co0..obase + co0 + nco).contains(&probe) {
                at = s0[probe - obase - co0];
            }
        })
        .unwrap();
        Some((ok, n, at))
    }

    /// The network's kinds of layers take the `sdot` engine (not the fallback), and a sum computed
    /// by hand comes out.
    #[test]
    fn representative_layers_take_the_fast_path() {
        let geom = |hw: (usize, usize), out_hw, kernel, stride, pad, cout| ConvGeometry { in_hw: hw, out_hw, kernel, stride, pad, cout, act: Activation::None };
        let x = [3i8; 8 * 8 * 32];
        let wt = [1i8; 9 * 32 * 40];
        let src = QSource { data: &x, channels: 32, zero_point: -5 };
        // 3x3 conv, 32 -> 40 channels: the corner pixel (0, 0) reads 4 input pixels and 5 padding.
        let g = geom((8, 8), (8, 8), 3, 1, 1, 40);
        let Some(r) = sums_of(&[src], &g, false, &wt, 7) else { return };
        assert_eq!(r, (true, 8 * 8 * 40, 32 * (4 * 3 - 5 * 5)));
        // Stride 2.
        let g = geom((8, 8), (4, 4), 3, 2, 1, 40);
        assert!(sums_of(&[src], &g, false, &wt, 0).is_some_and(|r| r.0 && r.1 == 4 * 4 * 40));
        // Transposed, stride 2, pad 1: output (1, 1) reads all four input pixels (0..2, 0..2) at
        // its odd taps and the zero point at the other five.
        let g = geom((8, 8), (16, 16), 3, 2, 1, 40);
        let r = sums_of(&[src], &g, true, &wt, (16 + 1) * 40).unwrap();
        assert_eq!(r, (true, 16 * 16 * 40, 32 * (4 * 3 - 5 * 5)));
        // A ConvLSTM gate conv: two sources.
        let hs = [0i8; 8 * 8 * 8];
        let wl = [1i8; 9 * 40 * 32];
        let g = geom((8, 8), (8, 8), 3, 1, 1, 32);
        assert!(sums_of(&[src, QSource { data: &hs, channels: 8, zero_point: 0 }], &g, false, &wl, 0).is_some_and(|r| r.0));
        // Past the engine's limits: the caller runs the reference.
        let g = geom((8, 8), (8, 8), 9, 1, 4, 1);
        assert!(sums_of(&[src], &g, false, &[0; 81 * 32], 0).is_some_and(|r| !r.0 && r.1 == 0));
    }
}
