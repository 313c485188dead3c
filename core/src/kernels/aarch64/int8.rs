//! int8 convolutions for aarch64 NEON with the dot-product extension (`sdot`), bit-identical to
//! [`crate::kernels::int8`] (docs/kernels.md, "aarch64: NEON with `sdot`").
//!
//! The driver is the shared one of `kernels/int8_tiles.rs` (window buffer, tiles, parity
//! classes, per-channel constants, output step); this file has the micro-kernels:
//!
//! - `sdot` multiplies i8 by i8, so the activations are stored as they are (no offset, no
//!   correction; `Micro::OFFSET` is 0), channels padded with zeros to a multiple of 4.
//! - A tile is 16 output channels by 4 output pixels (16 `int32x4` accumulators; for the last 8 or
//!   fewer channels 8 by 8, [`sdot_narrow_tile`]). Per tap and group
//!   of 4 input channels it loads the 4 weight rows (16 output channels each) of the blob's
//!   `[K, K, Cin, Cout]` and interleaves them with `zip1`/`zip2` into 4 vectors holding, per
//!   output-channel lane, its 4 input channels; or, for a layer with packed weights
//!   ([`crate::kernels::packed`]), loads those 4 vectors as they are from one 64-byte packed row.
//!   Each pixel's 4 channels are broadcast to all lanes and `sdot` adds the 4 products into each.
//! - Overflow: `sdot` wraps modulo 2^32, exact whenever the sum fits an i32, which the driver's
//!   bound (`128 * 128 * K * K * Cin_source < 2^31`) guarantees; layers beyond run the reference.
#![allow(unsafe_code)]

use core::arch::aarch64::*;
use core::arch::asm;

use super::cpu;
use crate::kernels::int8_tiles::{validate, Band, Engine, LayerShape, Micro, Sums, Tile};
use crate::kernels::packed::{PackShape, TILE_BYTES};
use crate::kernels::{ensure, ShapeError};

/// Output channels of one tile.
const CO_BLOCK: usize = 16;
/// Output pixels of one tile.
const NP: usize = 4;
/// Input channels per `sdot` group.
const GROUP: usize = 4;
/// Most taps (7 x 7).
const MAX_TAPS: usize = 49;

/// Proof that the CPU runs the dot-product extension (only [`Dot::new`] makes one): the engine of
/// [`crate::kernels::tier::Tier::NeonDot`].
#[derive(Clone, Copy)]
pub(crate) struct Dot(());

impl Dot {
    pub(crate) fn new() -> Option<Dot> {
        cpu().dotprod.then_some(Dot(()))
    }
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
            // SAFETY: `row` holds 64 i32; lanes `4v .. 4v + 4` with v < 4 are inside it; NEON is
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
/// The CPU runs the dot-product extension and `validate(t, 4, 16, NP)` returned `Ok`; with `FULL`,
/// `co0 + 16 <= cout`.
#[target_feature(enable = "neon,dotprod")]
unsafe fn sdot_tile<const FULL: bool>(t: &Tile<'_, i8>, out: &mut Sums) {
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

/// Output pixels of one narrow tile ([`sdot_narrow_tile`]).
const NARROW_NP: usize = 8;

/// The narrow tile, for the last (or only) at most 8 output channels of a layer: 2 vectors of 4
/// channels by up to [`NARROW_NP`] pixels, where the 16-channel tile would fill a quarter to a half
/// of its 4 vectors and run 4 pixels at a time. Weight rows are read 8 bytes at a time: lanes past
/// `nco` then hold the next channels' (or the next row's) weights, whose sums land in lanes the
/// driver never reads; a row nearer than 8 bytes to the end of `w` is copied into a zeroed array.
///
/// # Safety
/// The CPU runs the dot-product extension and `validate(t, 4, 8, NARROW_NP)` returned `Ok`.
#[target_feature(enable = "neon,dotprod")]
unsafe fn sdot_narrow_tile(t: &Tile<'_, i8>, out: &mut Sums) {
    let mut acc = [[vdupq_n_s32(0); 2]; NARROW_NP];
    let (bp, cout) = (t.buf.as_ptr(), t.cout);
    // The 8 weight bytes from `off` (`off + nco <= w.len()`, which `validate` checked for every row
    // a tile reads), zero past the end of `w`.
    let load = |off: usize| -> int8x8_t {
        if let Some(b) = t.w.get(off..off + 8) {
            // SAFETY: `b` is 8 readable bytes.
            unsafe { vld1_s8(b.as_ptr()) }
        } else {
            let mut r = [0i8; 8];
            let tail = &t.w[off.min(t.w.len())..];
            let n = tail.len().min(8);
            r[..n].copy_from_slice(&tail[..n]);
            // SAFETY: `r` is 8 bytes.
            unsafe { vld1_s8(r.as_ptr()) }
        }
    };
    for &(wr, bo) in t.taps {
        let wrow = wr * cout + t.co0;
        // SAFETY: `validate` checked `bo + pix0 + (np - 1) * pstep + 4 * groups <= buf.len()`, so
        // every pixel pointer (pixels past `np` repeat pixel 0) and each 4-byte read at group
        // `g < groups` stays inside `buf`; the weight loads check their own bounds. The CPU runs
        // the dot-product extension (this function's contract).
        unsafe {
            let px: [*const i8; NARROW_NP] = core::array::from_fn(|j| bp.add(bo + t.pix0 + if j < t.np { j * t.pstep } else { 0 }));
            for g in 0..t.groups {
                let nrows = (t.cin - GROUP * g).min(GROUP);
                let mut r = [vdup_n_s8(0); 4];
                for (q, v) in r.iter_mut().enumerate().take(nrows) {
                    *v = load(wrow + (GROUP * g + q) * cout);
                }
                // Rows r0..r3 (input channels 4g .. 4g + 3, 8 output channels each) into lanes of
                // (r0[c], r1[c], r2[c], r3[c]) for output channel c: vector v holds c = 4v .. 4v + 3.
                let t0 = vreinterpretq_s16_s8(vcombine_s8(vzip1_s8(r[0], r[1]), vzip2_s8(r[0], r[1])));
                let t2 = vreinterpretq_s16_s8(vcombine_s8(vzip1_s8(r[2], r[3]), vzip2_s8(r[2], r[3])));
                let wv = [vreinterpretq_s8_s16(vzip1q_s16(t0, t2)), vreinterpretq_s8_s16(vzip2q_s16(t0, t2))];
                for (a, &p) in acc.iter_mut().zip(&px) {
                    let b = vreinterpretq_s8_s32(vdupq_n_s32(p.add(GROUP * g).cast::<i32>().read_unaligned()));
                    a[0] = sdot(a[0], wv[0], b);
                    a[1] = sdot(a[1], wv[1], b);
                }
            }
        }
    }
    for (row, a) in out.iter_mut().zip(&acc).take(t.np) {
        for (v, &x) in a.iter().enumerate() {
            // SAFETY: `row` holds 64 i32; lanes `4v .. 4v + 4` with v < 2 are inside it.
            unsafe { vst1q_s32(row.as_mut_ptr().add(4 * v), x) };
        }
    }
}

/// A layer's packed weights (`crate::kernels::packed`) with their shape.
#[derive(Clone, Copy)]
struct Packed<'a> {
    shape: PackShape,
    data: &'a [i8],
}

impl<'a> Packed<'a> {
    /// `data` as the packed weights of a layer of `shape`; `None` when the length does not match
    /// (the plain weights are used).
    fn new(shape: PackShape, data: &'a [i8]) -> Option<Packed<'a>> {
        (shape.bytes() == Some(data.len())).then_some(Packed { shape, data })
    }

    /// Each tap's first byte (output block `co0 / 16`, group 0) for tile `t`, every read of
    /// `sdot_packed_tile` checked.
    fn check(&self, t: &Tile<'_, i8>, first: &mut [usize; MAX_TAPS]) -> Result<(), ShapeError> {
        validate(t, GROUP, CO_BLOCK, NP)?;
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
unsafe fn sdot_packed_tile(t: &Tile<'_, i8>, packed: &[i8], first: &[usize], out: &mut Sums) {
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

/// The `sdot` micro-kernel: the weights from the plain `[K, K, Cin, Cout]` tensor, or from the
/// layer's packed weights when it has them.
#[derive(Clone, Copy)]
struct Sdot<'a> {
    _d: Dot,
    packed: Option<Packed<'a>>,
}

impl Micro for Sdot<'_> {
    type E = i8;
    const GROUP: usize = GROUP;
    const OFFSET: i64 = 0;
    #[inline]
    fn enc(x: i8) -> i8 {
        x
    }
    fn shape(remaining: usize) -> (usize, usize) {
        if remaining <= 8 {
            (8, NARROW_NP)
        } else {
            (CO_BLOCK, NP)
        }
    }
    fn tile(self, t: &Tile<'_, i8>, out: &mut Sums) -> Result<(), ShapeError> {
        if t.nco <= 8 && t.np <= NARROW_NP {
            // The plain weights, also in a layer with packed ones (the same integers).
            validate(t, GROUP, 8, NARROW_NP)?;
            // SAFETY: `_d` proves the dot-product extension; `validate` just checked every buffer
            // access and the weight loads check their own bounds.
            unsafe { sdot_narrow_tile(t, out) };
            return Ok(());
        }
        if let Some(p) = &self.packed {
            let mut first = [0usize; MAX_TAPS];
            p.check(t, &mut first)?;
            // SAFETY: `_d` proves the dot-product extension; `check` just verified every access.
            unsafe { sdot_packed_tile(t, p.data, &first[..t.taps.len()], out) };
            return Ok(());
        }
        validate(t, GROUP, CO_BLOCK, NP)?;
        // SAFETY: `_d` proves the dot-product extension (made only by `Dot::new` after detection);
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

impl Engine for Dot {
    fn new() -> Option<Dot> {
        Dot::new()
    }
    /// One pass of [`Sdot`], on the blob's packed weights when they match the layer.
    fn run(self, layer: &LayerShape<'_>, _weights: &[i8], packed: Option<&[i8]>, scratch: &mut [u8], band: &mut impl Band) -> Result<bool, ShapeError> {
        let packed = packed.zip(layer.pack_shape()).and_then(|(p, shape)| Packed::new(shape, p));
        band.pass(Sdot { _d: self, packed }, scratch)
    }
}
