//! int8 convolutions for AVX2 and AVX-512 VNNI, bit-identical to [`crate::kernels::int8`].
//!
//! docs/kernels.md describes the method; in short:
//!
//! - Integer sums are exact, so an engine returns the reference's bits when it computes the same
//!   per-source sums `sum_{taps, ci} x' * w` and then runs the reference's own requantization code
//!   ([`int8::conv_output`], [`int8::lstm_gate`], [`int8::disparity_output`]) on them. Only the sums
//!   are computed here.
//! - For each output row, the input pixels that row reads are copied into a small buffer on the
//!   stack, already padded (the zero point where a tap falls outside the input), encoded for the ISA
//!   (VNNI: `x + 128` as u8; AVX2: `x` as i16) and with the channels padded to a whole dot-product
//!   group. The inner loops then have no bounds tests and no tails in x.
//! - VNNI: `vpdpbusd` multiplies u8 by i8 and adds groups of 4 into i32. Activations are the u8
//!   operand (`x + 128`, broadcast 4 channels at a time); weights are interleaved in registers from
//!   the blob's `[K, K, Cin, Cout]` into groups of 4 channels per output lane. The offset adds
//!   `128 * sum w` over the taps the tile reads; that constant per output channel is subtracted.
//! - AVX2: `vpmaddwd` on sign-extended 16-bit values (`vpmaddubsw` saturates, so it is not used).
//! - Transposed convs are tiled by output parity class, so a tile only runs the taps that read input;
//!   the skipped taps contribute `zp_x * sum w`, another per-channel constant.
//! - Overflow: the sums are computed modulo 2^32 (`vpdpbusd`, `vpmaddwd` and `vpaddd` wrap) and equal
//!   the exact sum whenever that fits an i32. It does when `128 * 127 * K * K * Cin_source < 2^31`
//!   (every `|x'| <= 128`, `|w| <= 128`); layers beyond that run the scalar reference.
//!
//! The driver here also runs the AMX-INT8 micro-kernel of [`super::amx`] (`Micro::SLACK`,
//! `Micro::co_range` and the `*_pass` functions exist for it).
//!
//! Limits (beyond them the scalar reference runs): a source's channels and the taps of one output
//! row must fit the stack buffer ([`BUF_BYTES`]); the per-class constants must fit [`MAX_EXTRA`].
#![allow(unsafe_code)]

use core::arch::x86_64::*;

use super::cpu;
use crate::kernels::conv::ConvGeometry;
use crate::kernels::int8::{self, LstmStats, QSource, CONV_PARAMS, LSTM_PARAMS};
use crate::kernels::packed::{PackShape, TILE_BYTES};
use crate::kernels::{ensure, ShapeError};
use crate::layer::Activation;

/// Bytes of the stack buffer that holds the encoded input window of one output row strip.
pub const BUF_BYTES: usize = 32 * 1024;
/// Entries of the per-class, per-channel constant table (sources x classes x Cout).
pub const MAX_EXTRA: usize = 4096;
/// Most output channels of a layer on the fast path (the per-tap column sums).
const MAX_TS: usize = 2048;
/// Output channels of one tile's sums.
pub(super) const CO_BLOCK: usize = 64;
/// Most output pixels in one tile.
pub(super) const MAX_NP: usize = 16;
/// Most taps (7 x 7).
const MAX_TAPS: usize = 49;

pub(super) type Sums = [[i32; CO_BLOCK]; MAX_NP];

#[repr(C, align(64))]
struct Buf([u8; BUF_BYTES]);

/// One tile of work for a micro-kernel: `np` output pixels by `nco` output channels over one
/// source. Every offset is validated by [`validate`] before a micro-kernel touches memory.
pub(super) struct Tile<'a, E> {
    /// The encoded input window.
    pub(super) buf: &'a [E],
    /// Per tap: (weight row of this source's channel 0 at that tap, buffer offset of pixel 0).
    pub(super) taps: &'a [(usize, usize)],
    /// Added to every tap's buffer offset (the tile's first pixel within the strip).
    pub(super) pix0: usize,
    /// Buffer elements from one pixel of the tile to the next.
    pub(super) pstep: usize,
    /// Channel groups per buffer pixel (`groups * GROUP >= cin`).
    pub(super) groups: usize,
    /// Channels of this source.
    pub(super) cin: usize,
    /// The whole weight tensor `[K, K, Cin_total, Cout]`.
    pub(super) w: &'a [i8],
    pub(super) cout: usize,
    pub(super) co0: usize,
    pub(super) nco: usize,
    pub(super) np: usize,
}

/// Checks every memory access a micro-kernel makes for `t`: buffer reads `[off, off + groups *
/// group)` for each tap and pixel, weight rows `wr .. wr + cin` bytes `co0 .. co0 + nco`.
pub(super) fn validate<E>(t: &Tile<'_, E>, group: usize, width: usize, max_np: usize) -> Result<(), ShapeError> {
    ensure(t.np >= 1 && t.np <= max_np && t.np <= MAX_NP && t.nco >= 1 && t.nco <= width && width <= CO_BLOCK)?;
    ensure(t.cin >= 1 && t.groups.saturating_mul(group) >= t.cin && t.co0.saturating_add(t.nco) <= t.cout)?;
    let span = t.pix0.saturating_add((t.np - 1).saturating_mul(t.pstep)).saturating_add(t.groups.saturating_mul(group));
    for &(wr, bo) in t.taps {
        ensure(bo.saturating_add(span) <= t.buf.len())?;
        ensure(wr.saturating_add(t.cin).saturating_mul(t.cout) <= t.w.len())?;
    }
    Ok(())
}

/// A micro-kernel family: the buffer encoding and the tile computation of one ISA.
pub(super) trait Micro: Copy {
    /// Buffer element.
    type E: bytemuck::Pod + Default;
    /// Channels per dot-product group.
    const GROUP: usize;
    /// What the encoding adds to every activation (the sums include `OFFSET * sum w`).
    const OFFSET: i64;
    /// Buffer elements past the last window a micro-kernel may read (and multiply by zero weights).
    const SLACK: usize = 0;
    /// The output channels `lo .. hi` the driver computes (and emits) in this pass: all of them
    /// unless the micro-kernel works on a part of the channels at a time.
    fn co_range(self, cout: usize) -> (usize, usize) {
        (0, cout)
    }
    /// Writes `ts[c] = sum over ci of w[q, ci, co_lo + c]` for source `src` (its channels), tap `q`
    /// and the pass's channels `co_lo .. co_lo + ts.len()` from the micro-kernel's own weight store,
    /// or returns `false` (the driver then sums the plain weights, the same integers).
    fn tap_sums(self, _src: usize, _q: usize, _ts: &mut [i32]) -> bool {
        false
    }
    /// Encodes one activation.
    fn enc(x: i8) -> Self::E;
    /// (channels, pixels) of a tile when `remaining` output channels are left.
    fn shape(remaining: usize) -> (usize, usize);
    /// Writes `out[j][c]` (`j < np`, `c < nco`) = `sum over taps and ci of enc(x) * w` modulo 2^32.
    fn tile(self, t: &Tile<'_, Self::E>, out: &mut Sums) -> Result<(), ShapeError>;
    /// The conv output step for the loaded channel block (`out.len()` channels) of one pixel from its sums
    /// (without bias): the bits of [`int8::conv_output`]. `false` (with `out` partly written) when an
    /// accumulator is outside i32; the caller then runs the reference on the block.
    fn conv_out(self, rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
        conv_out_scalar(rq, sums, out)
    }
    /// The ConvLSTM gate step for the loaded channel block of one pixel: the bits of
    /// [`int8::lstm_gate`]; `false` as for [`Micro::conv_out`].
    fn gate_out(self, rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
        gate_out_scalar(rq, sx, sh, out)
    }
}

// ---------------------------------------------------------------------------------------------
// Requantization (docs/numerics.md 4.3) in i64 instead of the reference's i128.
//
// With |acc| < 2^31 and 0 <= M < 2^31, |acc * M| < 2^62 and the rounding term is at most 2^61, so
// `(acc * M + 2^(r - 1)) >> r` (r = 31 - shift in [1, 62]) is exact in i64 and equals the
// reference's i128 value. An accumulator outside i32 (possible only outside the quantizer's overflow
// proof) sends the block to the reference. Tables are built only when every multiplier is valid
// (the reference maps an invalid one to 0; a block with one runs the reference's output step).

/// Per channel of one block of [`CO_BLOCK`] output channels: a bias, a multiplier M and the right
/// shift `r = 31 - shift`.
struct RqTable {
    bias: [i32; CO_BLOCK],
    m: [i32; CO_BLOCK],
    r: [i32; CO_BLOCK],
}

impl RqTable {
    const fn new() -> RqTable {
        RqTable { bias: [0; CO_BLOCK], m: [0; CO_BLOCK], r: [1; CO_BLOCK] }
    }

    /// Reads rows `co0 .. co0 + n` of a table of `stride` columns: the bias at column `bcol`, (M,
    /// shift) at `mcol`, `mcol + 1`. `false` when `n > CO_BLOCK`, the table is short, or a
    /// multiplier is invalid.
    fn fill(&mut self, params: &[i32], stride: usize, bcol: usize, mcol: usize, co0: usize, n: usize) -> bool {
        let Some(rows) = params.get(co0 * stride..(co0 + n) * stride) else { return false };
        if n > CO_BLOCK || bcol >= stride || mcol + 1 >= stride {
            return false;
        }
        for (c, row) in rows.chunks_exact(stride).enumerate() {
            let mul = int8::Multiplier::from_pair(row[mcol], row[mcol + 1]);
            if !mul.is_valid() {
                return false;
            }
            (self.bias[c], self.m[c], self.r[c]) = (row[bcol], mul.m, 31 - mul.shift);
        }
        true
    }
}

/// The conv output step's parameters for one channel block: positive and negative (LeakyReLU)
/// multipliers, the clamp. Loaded per block as the driver reaches it.
pub(super) struct ConvRq {
    pos: RqTable,
    neg: RqTable,
    leaky: bool,
    zp: i32,
    lo: i32,
    /// The block loaded (`usize::MAX`: none) and whether its multipliers are all valid.
    co0: usize,
    ok: bool,
}

impl ConvRq {
    fn new(act: Activation, zp_out: i32) -> ConvRq {
        let lo = if act == Activation::Relu { zp_out.max(-128) } else { -128 };
        ConvRq { pos: RqTable::new(), neg: RqTable::new(), leaky: matches!(act, Activation::LeakyRelu(_)), zp: zp_out, lo, co0: usize::MAX, ok: false }
    }

    /// Loads block `co0 .. co0 + n` unless it is the one loaded; returns whether it is usable.
    fn load(&mut self, params: &[i32], co0: usize, n: usize) -> bool {
        if self.co0 != co0 {
            self.ok = self.pos.fill(params, CONV_PARAMS, 0, 1, co0, n) && self.neg.fill(params, CONV_PARAMS, 0, 3, co0, n);
            self.co0 = co0;
        }
        self.ok
    }
}

/// The ConvLSTM gate step's parameters for one channel block: the x part and the h part.
pub(super) struct GateRq {
    x: RqTable,
    h: RqTable,
    co0: usize,
    ok: bool,
}

impl GateRq {
    fn new() -> GateRq {
        GateRq { x: RqTable::new(), h: RqTable::new(), co0: usize::MAX, ok: false }
    }

    /// As [`ConvRq::load`].
    fn load(&mut self, params: &[i32], co0: usize, n: usize) -> bool {
        if self.co0 != co0 {
            self.ok = self.x.fill(params, LSTM_PARAMS, 0, 1, co0, n) && self.h.fill(params, LSTM_PARAMS, 3, 4, co0, n);
            self.co0 = co0;
        }
        self.ok
    }
}

#[inline]
fn rq64(acc: i64, m: i32, r: i32) -> i64 {
    (acc * m as i64 + (1i64 << (r - 1))) >> r
}

#[inline]
fn in_i32(v: i64) -> bool {
    v == v as i32 as i64
}

pub(super) fn conv_out_scalar(rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
    for (co, (y, &s)) in out.iter_mut().zip(sums).enumerate() {
        let acc = rq.pos.bias[co] as i64 + s as i64;
        if !in_i32(acc) {
            return false;
        }
        let t = if rq.leaky && acc < 0 { &rq.neg } else { &rq.pos };
        *y = (rq.zp as i64 + rq64(acc, t.m[co], t.r[co])).clamp(rq.lo as i64, 127) as i8;
    }
    true
}

/// `(acc * m + 2^(r - 1)) >> r` on 4 i64 lanes with AVX2 (`acc` in i32 range, `r` in [1, 62]): the
/// arithmetic shift (AVX2 has only the logical `vpsrlvq`) is `srl(p ^ s, r) ^ s` with `s` the sign
/// mask of `p`, which is exact for every `p`.
///
/// # Safety
/// The CPU runs AVX2.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn rq_lanes_avx2(acc: __m256i, m: __m256i, r: __m256i) -> __m256i {
    let one = _mm256_set1_epi64x(1);
    let p = _mm256_add_epi64(_mm256_mul_epi32(acc, m), _mm256_sllv_epi64(one, _mm256_sub_epi64(r, one)));
    let sign = _mm256_cmpgt_epi64(_mm256_setzero_si256(), p);
    _mm256_xor_si256(_mm256_srlv_epi64(_mm256_xor_si256(p, sign), r), sign)
}

/// [`conv_out_scalar`] with AVX2, 4 channels at a time (the last `nco % 4` scalar).
///
/// # Safety
/// The CPU runs AVX2; `out.len() <= CO_BLOCK`.
#[target_feature(enable = "avx2")]
unsafe fn conv_out_avx2(rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
    let nco = out.len();
    let (imin, imax) = (_mm256_set1_epi64x(i32::MIN as i64), _mm256_set1_epi64x(i32::MAX as i64));
    let (lo, hi, zp, zero) = (_mm256_set1_epi64x(rq.lo as i64), _mm256_set1_epi64x(127), _mm256_set1_epi64x(rq.zp as i64), _mm256_setzero_si256());
    let ld = |a: &[i32; CO_BLOCK], c: usize| -> __m256i {
        // SAFETY: `c + 4 <= nco <= CO_BLOCK`, so the 16 bytes read are inside the array.
        unsafe { _mm256_cvtepi32_epi64(_mm_loadu_si128(a.as_ptr().add(c).cast())) }
    };
    let mut c = 0;
    while c + 4 <= nco {
        let acc = _mm256_add_epi64(ld(sums, c), ld(&rq.pos.bias, c));
        if _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_or_si256(_mm256_cmpgt_epi64(acc, imax), _mm256_cmpgt_epi64(imin, acc)))) != 0 {
            return false;
        }
        let (mut m, mut r) = (ld(&rq.pos.m, c), ld(&rq.pos.r, c));
        if rq.leaky {
            let neg = _mm256_cmpgt_epi64(zero, acc);
            m = _mm256_blendv_epi8(m, ld(&rq.neg.m, c), neg);
            r = _mm256_blendv_epi8(r, ld(&rq.neg.r, c), neg);
        }
        // SAFETY: the lanes' multipliers and shifts come from a table of valid multipliers
        // (`r` in [1, 62]) and the CPU runs AVX2 (this function's contract).
        let v = _mm256_add_epi64(unsafe { rq_lanes_avx2(acc, m, r) }, zp);
        let v = _mm256_blendv_epi8(v, lo, _mm256_cmpgt_epi64(lo, v));
        let v = _mm256_blendv_epi8(v, hi, _mm256_cmpgt_epi64(v, hi));
        let mut lanes = [0i64; 4];
        // SAFETY: `lanes` holds 4 i64 (32 bytes); unaligned store.
        unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), v) };
        for (o, &l) in out[c..c + 4].iter_mut().zip(&lanes) {
            *o = l as i8; // clamped to [-128, 127] above
        }
        c += 4;
    }
    for co in c..nco {
        let acc = rq.pos.bias[co] as i64 + sums[co] as i64;
        if !in_i32(acc) {
            return false;
        }
        let t = if rq.leaky && acc < 0 { &rq.neg } else { &rq.pos };
        out[co] = (rq.zp as i64 + rq64(acc, t.m[co], t.r[co])).clamp(rq.lo as i64, 127) as i8;
    }
    true
}

pub(super) fn gate_out_scalar(rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
    for (co, ((y, &a), &b)) in out.iter_mut().zip(sx).zip(sh).enumerate() {
        let (ax, ah) = (rq.x.bias[co] as i64 + a as i64, rq.h.bias[co] as i64 + b as i64);
        if !in_i32(ax) || !in_i32(ah) {
            return false;
        }
        let gx = rq64(ax, rq.x.m[co], rq.x.r[co]).clamp(-32768, 32767);
        let gh = rq64(ah, rq.h.m[co], rq.h.r[co]).clamp(-32768, 32767);
        *y = (gx + gh).clamp(-32768, 32767) as i16;
    }
    true
}

/// `(acc * m + 2^(r - 1)) >> r` on 8 i64 lanes (`acc` in i32 range, `m` and `r` zero- or
/// sign-extended i32 in each lane).
///
/// # Safety
/// The CPU runs AVX-512 F.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn rq_lanes(acc: __m512i, m: __m512i, r: __m512i) -> __m512i {
    let one = _mm512_set1_epi64(1);
    let round = _mm512_sllv_epi64(one, _mm512_sub_epi64(r, one));
    _mm512_srav_epi64(_mm512_add_epi64(_mm512_mul_epi32(acc, m), round), r)
}

/// Loads `RqTable` entries `co .. co + 8` (masked to `mask`) as 8 sign-extended i64 lanes.
///
/// # Safety
/// The CPU runs AVX-512 F and VL; `co + 8 <= CO_BLOCK`.
#[inline]
#[target_feature(enable = "avx512f,avx512vl")]
unsafe fn ld8(a: &[i32; CO_BLOCK], co: usize, mask: u8) -> __m512i {
    // SAFETY: the caller keeps the masked lanes inside the array; masked-off lanes are not read.
    unsafe { _mm512_cvtepi32_epi64(_mm256_maskz_loadu_epi32(mask, a.as_ptr().add(co))) }
}

/// [`conv_out_scalar`] on AVX-512, 8 channels at a time.
///
/// # Safety
/// The CPU runs AVX-512 F and VL; `out.len() <= CO_BLOCK`.
#[target_feature(enable = "avx512f,avx512vl")]
pub(super) unsafe fn conv_out_avx512(rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
    let nco = out.len();
    let (lo, hi, zp) = (_mm512_set1_epi64(rq.lo as i64), _mm512_set1_epi64(127), _mm512_set1_epi64(rq.zp as i64));
    let (imin, imax) = (_mm512_set1_epi64(i32::MIN as i64), _mm512_set1_epi64(i32::MAX as i64));
    let mut c = 0;
    while c < nco {
        let mask = if nco - c >= 8 { 0xFF } else { (1u8 << (nco - c)) - 1 };
        let co = c;
        // SAFETY: `c + 8 <= CO_BLOCK` (c is a multiple of 8 below nco <= 64) for the sums and the
        // tables; the masked store writes only the selected bytes `c .. min(c + 8, nco)` of `out`.
        unsafe {
            let s = _mm512_cvtepi32_epi64(_mm256_maskz_loadu_epi32(mask, sums.as_ptr().add(c)));
            let acc = _mm512_add_epi64(s, ld8(&rq.pos.bias, co, mask));
            if (_mm512_cmpgt_epi64_mask(acc, imax) | _mm512_cmplt_epi64_mask(acc, imin)) & mask != 0 {
                return false;
            }
            let (mut m, mut r) = (ld8(&rq.pos.m, co, mask), ld8(&rq.pos.r, co, mask));
            if rq.leaky {
                let neg = _mm512_cmplt_epi64_mask(acc, _mm512_setzero_si512());
                m = _mm512_mask_blend_epi64(neg, m, ld8(&rq.neg.m, co, mask));
                r = _mm512_mask_blend_epi64(neg, r, ld8(&rq.neg.r, co, mask));
            }
            // Masked-off lanes have r = 0 from the zeroing loads; give them r = 1 (their result is
            // never stored) so every shift count stays in range.
            let r = _mm512_mask_blend_epi64(mask, _mm512_set1_epi64(1), r);
            let v = _mm512_min_epi64(_mm512_max_epi64(_mm512_add_epi64(rq_lanes(acc, m, r), zp), lo), hi);
            _mm512_mask_cvtepi64_storeu_epi8(out.as_mut_ptr().add(c).cast(), mask, v);
        }
        c += 8;
    }
    true
}

/// [`gate_out_scalar`] on AVX-512, 8 channels at a time.
///
/// # Safety
/// As [`conv_out_avx512`].
#[target_feature(enable = "avx512f,avx512vl")]
pub(super) unsafe fn gate_out_avx512(rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
    let nco = out.len();
    let (lo, hi) = (_mm512_set1_epi64(-32768), _mm512_set1_epi64(32767));
    let (imin, imax) = (_mm512_set1_epi64(i32::MIN as i64), _mm512_set1_epi64(i32::MAX as i64));
    let mut c = 0;
    while c < nco {
        let mask = if nco - c >= 8 { 0xFF } else { (1u8 << (nco - c)) - 1 };
        let co = c;
        // SAFETY: as in `conv_out_avx512`: masked loads inside the sums and tables, the masked store
        // inside `out`.
        unsafe {
            let ax = _mm512_add_epi64(_mm512_cvtepi32_epi64(_mm256_maskz_loadu_epi32(mask, sx.as_ptr().add(c))), ld8(&rq.x.bias, co, mask));
            let ah = _mm512_add_epi64(_mm512_cvtepi32_epi64(_mm256_maskz_loadu_epi32(mask, sh.as_ptr().add(c))), ld8(&rq.h.bias, co, mask));
            let bad = _mm512_cmpgt_epi64_mask(ax, imax) | _mm512_cmplt_epi64_mask(ax, imin) | _mm512_cmpgt_epi64_mask(ah, imax) | _mm512_cmplt_epi64_mask(ah, imin);
            if bad & mask != 0 {
                return false;
            }
            let one = _mm512_set1_epi64(1);
            let rx = _mm512_mask_blend_epi64(mask, one, ld8(&rq.x.r, co, mask));
            let rh = _mm512_mask_blend_epi64(mask, one, ld8(&rq.h.r, co, mask));
            let gx = _mm512_min_epi64(_mm512_max_epi64(rq_lanes(ax, ld8(&rq.x.m, co, mask), rx), lo), hi);
            let gh = _mm512_min_epi64(_mm512_max_epi64(rq_lanes(ah, ld8(&rq.h.m, co, mask), rh), lo), hi);
            let g = _mm512_min_epi64(_mm512_max_epi64(_mm512_add_epi64(gx, gh), lo), hi);
            _mm512_mask_cvtepi64_storeu_epi16(out.as_mut_ptr().add(c).cast(), mask, g);
        }
        c += 8;
    }
    true
}

/// Proof that the CPU runs AVX-512 F, BW, VL, VBMI and VNNI (only [`Vnni::new`] makes one).
#[derive(Clone, Copy)]
struct Vnni(());

impl Vnni {
    fn new() -> Option<Vnni> {
        cpu().avx512vnni.then_some(Vnni(()))
    }
}

/// Proof that the CPU runs AVX2 (only [`Avx2::new`] makes one).
#[derive(Clone, Copy)]
struct Avx2(());

impl Avx2 {
    fn new() -> Option<Avx2> {
        cpu().avx2.then_some(Avx2(()))
    }
}

// ---------------------------------------------------------------------------------------------
// AVX-512 VNNI

const fn idx_nv2(half: usize) -> [u8; 64] {
    let mut a = [0u8; 64];
    let mut c = 0;
    while c < 16 {
        let cc = (c + 16 * half) as u8;
        a[4 * c] = cc;
        a[4 * c + 1] = 32 + cc;
        a[4 * c + 2] = 64 + cc;
        a[4 * c + 3] = 96 + cc;
        c += 1;
    }
    a
}

const fn idx_nv1() -> [u8; 64] {
    let mut a = [0u8; 64];
    let mut c = 0;
    while c < 16 {
        let cc = c as u8;
        a[4 * c] = cc;
        a[4 * c + 1] = 16 + cc;
        a[4 * c + 2] = 64 + cc;
        a[4 * c + 3] = 80 + cc;
        c += 1;
    }
    a
}

static IDX_NV2: [[u8; 64]; 2] = [idx_nv2(0), idx_nv2(1)];
pub(super) static IDX_NV1: [u8; 64] = idx_nv1();

/// Loads rows `q < nrows` of 4 consecutive weight rows (`p + q * cout`, `nco` bytes each, masked)
/// and interleaves them into `NV` vectors of dword lanes `(w[4g], w[4g+1], w[4g+2], w[4g+3])` per
/// output channel. Lane order: NV 4: vector v lane 4L + d is channel 16L + 4v + d; NV 1, 2: vector
/// v lane c is channel 16v + c.
///
/// # Safety
/// The CPU runs the enabled features; bytes `[p + q * cout, + nco)` are readable for `q < nrows`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vbmi")]
pub(super) unsafe fn vnni_weights<const NV: usize>(p: *const i8, cout: usize, nrows: usize, mask: u64, idx: &[__m512i; 2]) -> [__m512i; NV] {
    let mut out = [_mm512_setzero_si512(); NV];
    // SAFETY (all loads below): masked loads read only the `nco` bytes the mask selects, which the
    // caller guarantees readable for every row `q < nrows`; other rows are not loaded.
    if NV == 4 {
        let mut r = [_mm512_setzero_si512(); 4];
        for (q, v) in r.iter_mut().enumerate().take(nrows) {
            // SAFETY: row q < nrows is readable at the `nco` bytes the mask selects (the caller's contract).
            *v = unsafe { _mm512_maskz_loadu_epi8(mask, p.add(q * cout)) };
        }
        let lo01 = _mm512_unpacklo_epi8(r[0], r[1]);
        let hi01 = _mm512_unpackhi_epi8(r[0], r[1]);
        let lo23 = _mm512_unpacklo_epi8(r[2], r[3]);
        let hi23 = _mm512_unpackhi_epi8(r[2], r[3]);
        out[0] = _mm512_unpacklo_epi16(lo01, lo23);
        out[1] = _mm512_unpackhi_epi16(lo01, lo23);
        out[2] = _mm512_unpacklo_epi16(hi01, hi23);
        out[3] = _mm512_unpackhi_epi16(hi01, hi23);
    } else if NV == 2 {
        let mut r = [_mm256_setzero_si256(); 4];
        for (q, v) in r.iter_mut().enumerate().take(nrows) {
            // SAFETY: row q < nrows is readable at the `nco` bytes the mask selects (the caller's contract).
            *v = unsafe { _mm256_maskz_loadu_epi8(mask as u32, p.add(q * cout)) };
        }
        let r01 = _mm512_inserti64x4::<1>(_mm512_zextsi256_si512(r[0]), r[1]);
        let r23 = _mm512_inserti64x4::<1>(_mm512_zextsi256_si512(r[2]), r[3]);
        out[0] = _mm512_permutex2var_epi8(r01, idx[0], r23);
        out[1] = _mm512_permutex2var_epi8(r01, idx[1], r23);
    } else {
        let mut r = [_mm_setzero_si128(); 4];
        for (q, v) in r.iter_mut().enumerate().take(nrows) {
            // SAFETY: row q < nrows is readable at the `nco` bytes the mask selects (the caller's contract).
            *v = unsafe { _mm_maskz_loadu_epi8(mask as u16, p.add(q * cout)) };
        }
        let a = _mm256_inserti128_si256::<1>(_mm256_zextsi128_si256(r[0]), r[1]);
        let b = _mm256_inserti128_si256::<1>(_mm256_zextsi128_si256(r[2]), r[3]);
        out[0] = _mm512_permutex2var_epi8(_mm512_zextsi256_si512(a), idx[0], _mm512_zextsi256_si512(b));
    }
    out
}

/// The VNNI tile: `NV` vectors of 16 channels by `NP` pixels of accumulators.
///
/// # Safety
/// The CPU runs the enabled features and `validate(t, 4, 16 * NV, NP)` returned `Ok`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vbmi,avx512vnni")]
unsafe fn vnni_tile<const NV: usize, const NP: usize>(t: &Tile<'_, u8>, out: &mut Sums) {
    let mut acc = [[_mm512_setzero_si512(); NV]; NP];
    let mask: u64 = if t.nco >= 64 { !0 } else { (1u64 << t.nco) - 1 };
    // SAFETY: the index tables are 64 bytes each; unaligned loads.
    let idx = unsafe {
        if NV == 2 {
            [_mm512_loadu_si512(IDX_NV2[0].as_ptr().cast()), _mm512_loadu_si512(IDX_NV2[1].as_ptr().cast())]
        } else {
            let v = _mm512_loadu_si512(IDX_NV1.as_ptr().cast());
            [v, v]
        }
    };
    let (full, rem) = (t.cin / 4, t.cin % 4);
    let (bp, wp, cout) = (t.buf.as_ptr(), t.w.as_ptr(), t.cout);
    for &(wr, bo) in t.taps {
        // SAFETY: `validate` checked `bo + pix0 + (np - 1) * pstep + 4 * groups <= buf.len()`, so every
        // pixel pointer (pixels past `np` repeat pixel 0) and each 4-byte read below, at group
        // `g < groups`, stays inside `buf`; weight rows `wr .. wr + cin` at `co0 .. co0 + nco` are
        // inside `w`.
        unsafe {
            let px: [*const u8; NP] = core::array::from_fn(|j| bp.add(bo + t.pix0 + if j < t.np { j * t.pstep } else { 0 }));
            let wrow = wp.add(wr * cout + t.co0);
            macro_rules! step {
                ($g:expr, $nrows:expr) => {{
                    let g = $g;
                    let wv = vnni_weights::<NV>(wrow.add(4 * g * cout), cout, $nrows, mask, &idx);
                    for j in 0..NP {
                        let b = _mm512_set1_epi32(px[j].add(4 * g).cast::<i32>().read_unaligned());
                        for v in 0..NV {
                            acc[j][v] = _mm512_dpbusd_epi32(acc[j][v], b, wv[v]);
                        }
                    }
                }};
            }
            for g in 0..full {
                step!(g, 4);
            }
            if rem > 0 {
                step!(full, rem);
            }
        }
    }
    let mut tmp = [0i32; 16];
    for (j, row) in acc.iter().enumerate().take(t.np) {
        for (v, &a) in row.iter().enumerate() {
            // SAFETY: `tmp` holds 16 i32 (64 bytes); unaligned store.
            unsafe { _mm512_storeu_si512(tmp.as_mut_ptr().cast(), a) };
            if NV == 4 {
                for l in 0..4 {
                    out[j][16 * l + 4 * v..16 * l + 4 * v + 4].copy_from_slice(&tmp[4 * l..4 * l + 4]);
                }
            } else {
                out[j][16 * v..16 * v + 16].copy_from_slice(&tmp);
            }
        }
    }
}

impl Micro for Vnni {
    type E = u8;
    const GROUP: usize = 4;
    const OFFSET: i64 = 128;
    #[inline]
    fn enc(x: i8) -> u8 {
        (x as u8) ^ 0x80
    }
    fn shape(remaining: usize) -> (usize, usize) {
        if remaining > 32 {
            (64, 6)
        } else if remaining > 16 {
            (32, 12)
        } else {
            (16, 16)
        }
    }
    fn tile(self, t: &Tile<'_, u8>, out: &mut Sums) -> Result<(), ShapeError> {
        let (width, np) = Self::shape(t.nco);
        validate(t, 4, width, np)?;
        // SAFETY: `self` proves the CPU features (made only by `Vnni::new` after detection) and
        // `validate` just checked every access the tile makes.
        unsafe {
            match width {
                64 => vnni_tile::<4, 6>(t, out),
                32 => vnni_tile::<2, 12>(t, out),
                _ => vnni_tile::<1, 16>(t, out),
            }
        }
        Ok(())
    }
    fn conv_out(self, rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
        if out.len() > CO_BLOCK {
            return conv_out_scalar(rq, sums, out);
        }
        // SAFETY: `self` proves AVX-512 F and VL; the length was checked just above.
        unsafe { conv_out_avx512(rq, sums, out) }
    }
    fn gate_out(self, rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
        if out.len() > CO_BLOCK {
            return gate_out_scalar(rq, sx, sh, out);
        }
        // SAFETY: `self` proves AVX-512 F and VL; the length was checked just above.
        unsafe { gate_out_avx512(rq, sx, sh, out) }
    }
}

// ---------------------------------------------------------------------------------------------
// AVX2

/// The AVX2 tile: 2 vectors of 8 channels by 4 pixels. `FULL`: all 16 channels exist, so 8-byte
/// weight loads stay inside each row; otherwise the rows are copied to a zero-padded array first.
///
/// # Safety
/// The CPU runs AVX2 and `validate(t, 2, 16, 4)` returned `Ok`; with `FULL`, `co0 + 16 <= cout`.
#[target_feature(enable = "avx2")]
unsafe fn avx2_tile<const FULL: bool>(t: &Tile<'_, i16>, out: &mut Sums) {
    const NP: usize = 4;
    let mut acc = [[_mm256_setzero_si256(); 2]; NP];
    let (full, rem) = (t.cin / 2, t.cin % 2);
    let (bp, wp, cout) = (t.buf.as_ptr(), t.w.as_ptr(), t.cout);
    let zero = _mm_setzero_si128();
    for &(wr, bo) in t.taps {
        // SAFETY: `validate` checked that every pixel pointer plus `2 * groups` elements stays inside
        // `buf` (each read below takes elements `2g, 2g + 1` with `g < groups`) and that weight rows
        // `wr .. wr + cin` at channels `co0 .. co0 + nco` are inside `w`. With `FULL`, the 8-byte
        // loads at `co0 + 8v` end at `co0 + 16 <= cout`, inside the row.
        unsafe {
            let px: [*const i16; NP] = core::array::from_fn(|j| bp.add(bo + t.pix0 + if j < t.np { j * t.pstep } else { 0 }));
            let wrow = wp.add(wr * cout + t.co0);
            macro_rules! load_row {
                ($p:expr) => {{
                    let p: *const i8 = $p;
                    if FULL {
                        [_mm_loadl_epi64(p.cast()), _mm_loadl_epi64(p.add(8).cast())]
                    } else {
                        let mut r = [0i8; 16];
                        core::ptr::copy_nonoverlapping(p, r.as_mut_ptr(), t.nco);
                        [_mm_loadl_epi64(r.as_ptr().cast()), _mm_loadl_epi64(r.as_ptr().add(8).cast())]
                    }
                }};
            }
            macro_rules! step {
                ($g:expr, $two:expr) => {{
                    let g = $g;
                    let r0 = load_row!(wrow.add(2 * g * cout));
                    let r1 = if $two { load_row!(wrow.add((2 * g + 1) * cout)) } else { [zero, zero] };
                    let wv = [_mm256_cvtepi8_epi16(_mm_unpacklo_epi8(r0[0], r1[0])), _mm256_cvtepi8_epi16(_mm_unpacklo_epi8(r0[1], r1[1]))];
                    for j in 0..NP {
                        let b = _mm256_set1_epi32(px[j].add(2 * g).cast::<i32>().read_unaligned());
                        for v in 0..2 {
                            acc[j][v] = _mm256_add_epi32(acc[j][v], _mm256_madd_epi16(b, wv[v]));
                        }
                    }
                }};
            }
            for g in 0..full {
                step!(g, true);
            }
            if rem > 0 {
                step!(full, false);
            }
        }
    }
    let mut tmp = [0i32; 8];
    for (j, row) in acc.iter().enumerate().take(t.np) {
        for (v, &a) in row.iter().enumerate() {
            // SAFETY: `tmp` holds 8 i32 (32 bytes); unaligned store.
            unsafe { _mm256_storeu_si256(tmp.as_mut_ptr().cast(), a) };
            out[j][8 * v..8 * v + 8].copy_from_slice(&tmp);
        }
    }
}

impl Micro for Avx2 {
    type E = i16;
    const GROUP: usize = 2;
    const OFFSET: i64 = 0;
    #[inline]
    fn enc(x: i8) -> i16 {
        x as i16
    }
    fn shape(_remaining: usize) -> (usize, usize) {
        (16, 4)
    }
    fn tile(self, t: &Tile<'_, i16>, out: &mut Sums) -> Result<(), ShapeError> {
        validate(t, 2, 16, 4)?;
        // SAFETY: `self` proves AVX2 (made only by `Avx2::new` after detection); `validate` checked
        // every access; `FULL` is chosen only when `co0 + 16 <= cout`.
        unsafe {
            if t.co0 + 16 <= t.cout {
                avx2_tile::<true>(t, out)
            } else {
                avx2_tile::<false>(t, out)
            }
        }
        Ok(())
    }
    fn conv_out(self, rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
        if out.len() > CO_BLOCK {
            return conv_out_scalar(rq, sums, out);
        }
        // SAFETY: `self` proves AVX2; the length was checked just above.
        unsafe { conv_out_avx2(rq, sums, out) }
    }
}

// ---------------------------------------------------------------------------------------------
// The driver, shared by both ISAs (safe code).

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
/// `obase = ((oy - y0) * Wo + ox) * Cout`, `sums_s[c]` the exact sum of source `s`
/// for channel `co0 + c` (as the reference defines it, without bias). Returns `Ok(false)`, having
/// emitted nothing, when the layer is outside this engine's limits (the caller then runs the
/// reference).
#[allow(clippy::too_many_arguments)]
fn conv_sums<M: Micro>(
    m: M,
    srcs: &[QSource<'_>],
    g: &ConvGeometry,
    transposed: bool,
    weights: &[i8],
    y0: usize,
    out_len: usize,
    raw: &mut Buf,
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
    // Exact i32 sums: |x'| <= 128 and |w| <= 128 (the contract's weights are within 127; any i8 is
    // covered), so the reference's sum of a source is below 128 * 128 * K * K * Cin_source.
    if srcs.iter().any(|x| 128u64 * 128 * (k * k) as u64 * x.channels as u64 >= 1 << 31) {
        return Ok(false);
    }
    let (co_lo, co_hi) = m.co_range(cout);
    let co_hi = co_hi.min(cout);
    let co_lo = co_lo.min(co_hi);
    let ncls = if transposed { s } else { 1 };
    if nsrc * ncls * ncls * cout > MAX_EXTRA {
        return Ok(false);
    }
    let Ok(buf) = bytemuck::try_cast_slice_mut::<u8, M::E>(&mut raw.0) else { return Ok(false) };
    let cap = buf.len().saturating_sub(M::SLACK);
    let cpad: [usize; 2] = core::array::from_fn(|i| srcs.get(i).map_or(0, |x| x.channels.div_ceil(M::GROUP) * M::GROUP));
    let cpad_sum = cpad[0] + cpad[1];
    // Pixel step in the buffer's columns and the span of columns one pixel's taps read.
    let cstep = if transposed { 1 } else { s };
    let span = if transposed { (k - 1) / s + 1 } else { k };
    let rows_max = if transposed { (k - 1) / s + 1 } else { k };
    if rows_max * span * cpad_sum > cap {
        return Ok(false);
    }

    // Per source, class (cy, cx) and channel: OFFSET * -(sum w over the listed taps) + zp * (sum w
    // over the others), the part of the reference's sum the tiles do not compute.
    // Each tap's column sums `ts[co] = sum_ci w[tap, ci, co]` once, then added into every class with
    // that class's coefficient.
    if cout > MAX_TS {
        return Ok(false);
    }
    ext[..nsrc * ncls * ncls * cout].fill(0);
    let mut ts = [0i32; MAX_TS];
    let mut ci_off = 0;
    for (si, x) in srcs.iter().enumerate() {
        for ky in 0..k {
            for kx in 0..k {
                let coef = |cy: usize, cx: usize| {
                    let listed = tap_index(transposed, cy, ky, s, p).is_some() && tap_index(transposed, cx, kx, s, p).is_some();
                    if listed { -(M::OFFSET as i32) } else { x.zero_point }
                };
                if (0..ncls).all(|cy| (0..ncls).all(|cx| coef(cy, cx) == 0)) {
                    continue; // this tap adds nothing to any class
                }
                // Only the pass's channels: a pass reads no other.
                let ts = &mut ts[co_lo..co_hi];
                if !m.tap_sums(si, ky * k + kx, ts) {
                    ts.fill(0);
                    let row0 = (ky * k + kx) * cin_total + ci_off;
                    for r in weights[row0 * cout..(row0 + x.channels) * cout].chunks_exact(cout) {
                        for (a, &wv) in ts.iter_mut().zip(&r[co_lo..co_hi]) {
                            *a += wv as i32; // |sum| <= 128 * Cin: no overflow
                        }
                    }
                }
                for cy in 0..ncls {
                    for cx in 0..ncls {
                        let coef = coef(cy, cx);
                        if coef == 0 {
                            continue;
                        }
                        let e = &mut ext[((si * ncls + cy) * ncls + cx) * cout + co_lo..][..co_hi - co_lo];
                        for (a, &t) in e.iter_mut().zip(ts.iter()) {
                            *a = a.wrapping_add(coef.wrapping_mul(t));
                        }
                    }
                }
            }
        }
        ci_off += x.channels;
    }

    let mut sums: [Sums; 2] = [[[0; CO_BLOCK]; MAX_NP]; 2];
    let mut taps = [[(0usize, 0usize); MAX_TAPS]; 2];
    let zeros = [0i32; CO_BLOCK];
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
        for cx in 0..ncls {
            if cx >= wo {
                break;
            }
            // Output columns of this class: ox = cx + dox * j.
            let dox = if transposed { s } else { 1 };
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
            let (ix_min, ix_max) = if nkx == 0 { (0, 0) } else { kxs[..nkx].iter().fold((isize::MAX, isize::MIN), |(a, b), &(_, ix)| (a.min(ix), b.max(ix))) };
            let kspan = (ix_max - ix_min) as usize + 1;
            // Pixels per strip: nky * (kspan + (nj - 1) * cstep) * cpad_sum <= cap.
            let per_col = nky.max(1) * cpad_sum;
            let cols = cap / per_col;
            if cols < kspan {
                return Err(ShapeError); // excluded by the size check above
            }
            let nj_max = ((cols - kspan) / cstep + 1).min(npx);
            let mut j0 = 0;
            while j0 < npx {
                let nj = nj_max.min(npx - j0);
                let ncols = kspan + (nj - 1) * cstep;
                let col0 = ix_min + (j0 * cstep) as isize; // input column of buffer column 0
                // Fill the window of every source: [source][row][column][cpad].
                let mut base = 0;
                let mut ntaps = [0usize; 2];
                let mut ci_off = 0;
                for (si, x) in srcs.iter().enumerate() {
                    let cp = cpad[si];
                    let zp = M::enc(x.zero_point as i8); // in range: checked above
                    let ch = x.channels;
                    for (r, &(ky, iy)) in kys[..nky].iter().enumerate() {
                        let row = &mut buf[base + r * ncols * cp..][..ncols * cp];
                        // Buffer columns inside the input: [c_lo, c_hi).
                        let c_lo = (-col0).clamp(0, ncols as isize) as usize;
                        let c_hi = (w as isize - col0).clamp(c_lo as isize, ncols as isize) as usize;
                        let (c_lo, c_hi) = if iy.is_some() { (c_lo, c_hi) } else { (0, 0) };
                        if cp != ch {
                            row.fill(M::E::default()); // the padding channels, once per row
                        }
                        for (c, dst) in row.chunks_exact_mut(cp).enumerate() {
                            if c < c_lo || c >= c_hi {
                                for d in &mut dst[..ch] {
                                    *d = zp;
                                }
                            }
                        }
                        if let (Some(iy), true) = (iy, c_hi > c_lo) {
                            let ix0 = (col0 + c_lo as isize) as usize;
                            let src = &x.data[(iy * w + ix0) * ch..(iy * w + ix0 + (c_hi - c_lo)) * ch];
                            let dst = &mut row[c_lo * cp..c_hi * cp];
                            if cp == ch {
                                for (d, &v) in dst.iter_mut().zip(src) {
                                    *d = M::enc(v);
                                }
                            } else {
                                for (d, px) in dst.chunks_exact_mut(cp).zip(src.chunks_exact(ch)) {
                                    for (d, &v) in d.iter_mut().zip(px) {
                                        *d = M::enc(v);
                                    }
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
                    ci_off += x.channels;
                }
                let mut co0 = co_lo;
                while co0 < co_hi {
                    let (width, np) = M::shape(co_hi - co0);
                    let nco = width.min(co_hi - co0);
                    let mut jt = 0;
                    while jt < nj {
                        let npt = np.min(nj - jt);
                        for (si, x) in srcs.iter().enumerate() {
                            let e = &ext[((si * ncls + cy) * ncls + cx) * cout + co0..][..nco];
                            let sm = &mut sums[si];
                            if ntaps[si] > 0 {
                                let t = Tile {
                                    buf,
                                    taps: &taps[si][..ntaps[si]],
                                    pix0: jt * cstep * cpad[si],
                                    pstep: cstep * cpad[si],
                                    groups: cpad[si] / M::GROUP,
                                    cin: x.channels,
                                    w: weights,
                                    cout,
                                    co0,
                                    nco,
                                    np: npt,
                                };
                                m.tile(&t, sm)?;
                            } else {
                                for row in sm.iter_mut().take(npt) {
                                    row[..nco].fill(0);
                                }
                            }
                            for row in sm.iter_mut().take(npt) {
                                for (a, &b) in row[..nco].iter_mut().zip(e) {
                                    *a = a.wrapping_add(b);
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
fn conv2d_with<M: Micro>(m: M, src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    if conv2d_pass(m, src, g, transposed, weights, params, zp_out, y0, out)? {
        Ok(())
    } else {
        int8::conv2d_i8_rows(src, g, transposed, weights, params, zp_out, y0, out)
    }
}

/// One pass of the driver over the channels `m.co_range(Cout)` of a conv band; `Ok(false)`, having
/// written nothing, when the layer is outside the engine's limits (the caller runs the reference).
#[allow(clippy::too_many_arguments)]
pub(super) fn conv2d_pass<M: Micro>(m: M, src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<bool, ShapeError> {
    ensure(params.len() == g.cout * CONV_PARAMS)?;
    ensure(!matches!(g.act, Activation::Sigmoid | Activation::Tanh))?;
    let (mut raw, mut ext) = (Buf([0; BUF_BYTES]), [0i32; MAX_EXTRA]);
    let n = out.len();
    let act = g.act;
    let mut rq = ConvRq::new(act, zp_out);
    let done = conv_sums(m, &[src], g, transposed, weights, y0, n, &mut raw, &mut ext, |obase, co0, nco, s0, _| {
        let o = &mut out[obase + co0..obase + co0 + nco];
        if rq.load(params, co0, nco) && m.conv_out(&rq, s0, o) {
            return;
        }
        for (c, (y, &sv)) in o.iter_mut().zip(s0).enumerate() {
            let row = &params[(co0 + c) * CONV_PARAMS..(co0 + c + 1) * CONV_PARAMS];
            *y = int8::conv_output(row[0] as i64 + sv as i64, row, act, zp_out);
        }
    })?;
    Ok(done)
}

#[allow(clippy::too_many_arguments)]
fn lstm_gates_with<M: Micro>(m: M, x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    if lstm_gates_pass(m, x, h, hw, kernel, weights, params, y0, gates)? {
        Ok(())
    } else {
        int8::lstm_gates_i8_rows(x, h, hw, kernel, weights, params, y0, gates)
    }
}

/// As [`conv2d_pass`], for a band of a ConvLSTM's gate conv.
#[allow(clippy::too_many_arguments)]
pub(super) fn lstm_gates_pass<M: Micro>(m: M, x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<bool, ShapeError> {
    let channels = h.channels;
    ensure(channels > 0 && params.len() == (4 * channels + 1) * LSTM_PARAMS)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 4 * channels, act: Activation::None };
    let (mut raw, mut ext) = (Buf([0; BUF_BYTES]), [0i32; MAX_EXTRA]);
    let n = gates.len();
    let mut rq = GateRq::new();
    let done = conv_sums(m, &[x, h], &g, false, weights, y0, n, &mut raw, &mut ext, |obase, co0, nco, s0, s1| {
        let o = &mut gates[obase + co0..obase + co0 + nco];
        if rq.load(params, co0, nco) && m.gate_out(&rq, s0, s1, o) {
            return;
        }
        for (cc, ((y, &a), &b)) in o.iter_mut().zip(s0).zip(s1).enumerate() {
            let co = co0 + cc;
            *y = int8::lstm_gate(&params[co * LSTM_PARAMS..(co + 1) * LSTM_PARAMS], a as i64, b as i64);
        }
    })?;
    Ok(done)
}

#[allow(clippy::too_many_arguments)]
fn conv_lstm_with<M: Micro>(
    m: M,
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
        lstm_gates_with(m, x, h, hw, kernel, weights, params, 0, gates)
    })
}

#[allow(clippy::too_many_arguments)]
fn disparity_head_with<M: Micro>(m: M, x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, out: &mut [i16]) -> Result<(), ShapeError> {
    ensure(params.len() == 3)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 1, act: Activation::None };
    let (mut raw, mut ext) = (Buf([0; BUF_BYTES]), [0i32; MAX_EXTRA]);
    let n = out.len();
    let done = conv_sums(m, &[x], &g, false, weights, y0, n, &mut raw, &mut ext, |obase, _, _, s0, _| {
        out[obase] = int8::disparity_output(params, s0[0] as i64);
    })?;
    if done {
        Ok(())
    } else {
        int8::disparity_head_i8_rows(x, hw, kernel, weights, params, y0, out)
    }
}

/// [`int8::concat_i8`] through two 256-entry tables: an int8 input has only 256 values, so each
/// input's requantization `sat8(zp_out + requant(x - zp_x, M_x))` is tabulated once per call with
/// the reference's own functions and then looked up per byte. Same contract, same bits.
pub fn concat_i8_table(a: QSource<'_>, b: QSource<'_>, pixels: usize, params: &[i32], zp_out: i32, out: &mut [i8]) -> Result<(), ShapeError> {
    let (ca, cb) = (a.channels, b.channels);
    ensure(a.data.len() == pixels * ca && b.data.len() == pixels * cb && out.len() == pixels * (ca + cb) && params.len() == 4)?;
    let table = |src: &QSource<'_>, m: i32, shift: i32| -> [i8; 256] {
        let mul = int8::Multiplier::from_pair(m, shift);
        core::array::from_fn(|i| int8::sat8(zp_out as i64 + int8::requant((i as i64 - 128) - src.zero_point as i64, mul)))
    };
    if ca == 0 || cb == 0 {
        return int8::concat_i8(a, b, pixels, params, zp_out, out);
    }
    let (ta, tb) = (table(&a, params[0], params[1]), table(&b, params[2], params[3]));
    for ((row, xa), xb) in out.chunks_exact_mut(ca + cb).zip(a.data.chunks_exact(ca)).zip(b.data.chunks_exact(cb)) {
        let (ra, rb) = row.split_at_mut(ca);
        for (o, &x) in ra.iter_mut().zip(xa) {
            *o = ta[(x as i32 + 128) as usize];
        }
        for (o, &x) in rb.iter_mut().zip(xb) {
            *o = tb[(x as i32 + 128) as usize];
        }
    }
    Ok(())
}

/// Defines the public entry points of one ISA: the reference's contract and bits, falling back to
/// the reference where the CPU lacks the ISA (never the case for a table built by
/// [`crate::kernels::tier::Int8Kernels::for_tier`]) or a layer is outside this engine's limits.
macro_rules! entry_points {
    ($isa:ident, $name:literal, $conv:ident, $conv_rows:ident, $lstm:ident, $gates_rows:ident, $disp:ident, $disp_rows:ident) => {
        #[doc = concat!("[`int8::conv2d_i8`] on ", $name, ".")]
        pub fn $conv(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, out: &mut [i8]) -> Result<(), ShapeError> {
            int8::check(&[src], g, weights, out.len())?;
            $conv_rows(src, g, transposed, weights, params, zp_out, 0, out)
        }

        #[doc = concat!("[`int8::conv2d_i8_rows`] on ", $name, ".")]
        #[allow(clippy::too_many_arguments)]
        pub fn $conv_rows(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
            match $isa::new() {
                Some(m) => conv2d_with(m, src, g, transposed, weights, params, zp_out, y0, out),
                None => int8::conv2d_i8_rows(src, g, transposed, weights, params, zp_out, y0, out),
            }
        }

        #[doc = concat!("[`int8::conv_lstm_i8`] with the gate conv on ", $name, ".")]
        #[allow(clippy::too_many_arguments)]
        pub fn $lstm(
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
            match $isa::new() {
                Some(m) => conv_lstm_with(m, x, h, zp_h, c, channels, hw, kernel, weights, params, gates),
                None => int8::conv_lstm_i8(x, h, zp_h, c, channels, hw, kernel, weights, params, gates),
            }
        }

        #[doc = concat!("[`int8::lstm_gates_i8_rows`] on ", $name, ".")]
        #[allow(clippy::too_many_arguments)]
        pub fn $gates_rows(x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
            match $isa::new() {
                Some(m) => lstm_gates_with(m, x, h, hw, kernel, weights, params, y0, gates),
                None => int8::lstm_gates_i8_rows(x, h, hw, kernel, weights, params, y0, gates),
            }
        }

        #[doc = concat!("[`int8::disparity_head_i8`] with the conv on ", $name, ".")]
        pub fn $disp(x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], out: &mut [i16]) -> Result<(), ShapeError> {
            ensure(out.len() == hw.0 * hw.1)?;
            $disp_rows(x, hw, kernel, weights, params, 0, out)
        }

        #[doc = concat!("[`int8::disparity_head_i8_rows`] on ", $name, ".")]
        pub fn $disp_rows(x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, out: &mut [i16]) -> Result<(), ShapeError> {
            match $isa::new() {
                Some(m) => disparity_head_with(m, x, hw, kernel, weights, params, y0, out),
                None => int8::disparity_head_i8_rows(x, hw, kernel, weights, params, y0, out),
            }
        }
    };
}

entry_points!(Vnni, "AVX-512 VNNI", conv2d_avx512vnni, conv2d_rows_avx512vnni, conv_lstm_avx512vnni, lstm_gates_rows_avx512vnni, disparity_head_avx512vnni, disparity_head_rows_avx512vnni);
entry_points!(Avx2, "AVX2", conv2d_avx2, conv2d_rows_avx2, conv_lstm_avx2, lstm_gates_rows_avx2, disparity_head_avx2, disparity_head_rows_avx2);

/// [`int8::conv2d_i8_rows_packed`] on AVX2 (reads the plain weights: its `vpmaddwd` operands are
/// pairs of i16, not the packed groups of 4 bytes).
#[allow(clippy::too_many_arguments)]
pub fn conv2d_rows_packed_avx2(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], _packed: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    conv2d_rows_avx2(src, g, transposed, weights, params, zp_out, y0, out)
}

/// [`int8::lstm_gates_i8_rows_packed`] on AVX2 (reads the plain weights, as
/// [`conv2d_rows_packed_avx2`]).
#[allow(clippy::too_many_arguments)]
pub fn lstm_gates_rows_packed_avx2(x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], _packed: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    lstm_gates_rows_avx2(x, h, hw, kernel, weights, params, y0, gates)
}

/// [`int8::conv2d_i8_rows_packed`] on AVX-512 VNNI: the weight operands are loaded from `packed`
/// as they are, in passes over groups of output channels (`packed_passes`); without matching
/// packed weights, [`conv2d_rows_avx512vnni`].
#[allow(clippy::too_many_arguments)]
pub fn conv2d_rows_packed_avx512vnni(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], packed: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    if let (Some(v), Some(shape)) = (Vnni::new(), PackShape::new(g.kernel, g.cout, &[src.channels])) {
        if packed_passes(v, &shape, packed, |m| conv2d_pass(m, src, g, transposed, weights, params, zp_out, y0, out))? {
            return Ok(());
        }
    }
    conv2d_rows_avx512vnni(src, g, transposed, weights, params, zp_out, y0, out)
}

/// [`int8::lstm_gates_i8_rows_packed`] on AVX-512 VNNI (as [`conv2d_rows_packed_avx512vnni`]).
#[allow(clippy::too_many_arguments)]
pub fn lstm_gates_rows_packed_avx512vnni(x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], packed: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    if let (Some(v), Some(shape)) = (Vnni::new(), PackShape::new(kernel, 4 * h.channels, &[x.channels, h.channels])) {
        if packed_passes(v, &shape, packed, |m| lstm_gates_pass(m, x, h, hw, kernel, weights, params, y0, gates))? {
            return Ok(());
        }
    }
    lstm_gates_rows_avx512vnni(x, h, hw, kernel, weights, params, y0, gates)
}

/// Most packed tiles (1 KiB each) of one pass of the packed VNNI micro-kernel: 512 KiB, so a pass's weights stay
/// in L2 while the driver runs over every output row of the band.
pub const VNNI_PACKED_PASS_TILES: usize = 512;

/// Runs `pass` once per group of output channels (multiples of 64 where at least 64 fit
/// [`VNNI_PACKED_PASS_TILES`]); `Ok(false)` (nothing written) when `packed` does not have the
/// shape's length or a pass found the layer outside the driver's limits.
fn packed_passes(v: Vnni, shape: &PackShape, packed: &[i8], mut pass: impl FnMut(VnniPacked<'_>) -> Result<bool, ShapeError>) -> Result<bool, ShapeError> {
    if shape.bytes() != Some(packed.len()) {
        return Ok(false);
    }
    let per_block: usize = (0..shape.sources).map(|i| shape.kernel * shape.kernel * shape.cin_blocks(i)).sum();
    let n = (VNNI_PACKED_PASS_TILES / per_block.max(1)).clamp(1, shape.cout_blocks());
    let per_pass = 16 * if n >= 4 { n - n % 4 } else { n };
    let mut lo = 0;
    while lo < shape.cout {
        let hi = shape.cout.min(lo + per_pass);
        if !pass(VnniPacked { _v: v, shape: *shape, packed, lo, hi })? {
            return Ok(false);
        }
        lo = hi;
    }
    Ok(true)
}

/// The VNNI micro-kernel reading the blob's packed weights (`crate::kernels::packed`) for the output
/// channels `lo .. hi` of one pass: each 64-byte row of a tile is one `vpdpbusd` weight operand (16
/// output channels x 4 input channels), so no interleave runs. Buffer, encoding and output steps
/// are [`Vnni`]'s.
#[derive(Clone, Copy)]
struct VnniPacked<'a> {
    _v: Vnni,
    shape: PackShape,
    packed: &'a [i8],
    lo: usize,
    hi: usize,
}

impl VnniPacked<'_> {
    /// Checks every access of `vnni_packed_tile` for `t` with `NV` vectors and returns each tap's
    /// first packed byte (output block `co0 / 16`, input group 0) and the bytes from one output block
    /// to the next.
    fn check(&self, t: &Tile<'_, u8>, nv: usize, np: usize, first: &mut [usize; MAX_TAPS]) -> Result<usize, ShapeError> {
        validate(t, 4, 16 * nv, np)?;
        let sh = &self.shape;
        let kk = sh.kernel * sh.kernel;
        ensure(t.taps.len() <= MAX_TAPS && t.cout == sh.cout && t.co0.is_multiple_of(16) && t.nco.div_ceil(16) == nv)?;
        let b0 = t.co0 / 16;
        ensure(b0 + nv <= sh.cout_blocks())?;
        let mut blk = 0;
        for (&(wr, _), f) in t.taps.iter().zip(first.iter_mut()) {
            let (s, q) = sh.locate(wr, t.cin).ok_or(ShapeError)?;
            let kbs = sh.cin_blocks(s);
            ensure(t.groups <= 16 * kbs)?;
            blk = kk * kbs * TILE_BYTES;
            *f = sh.tile(s, b0, q, 0) * TILE_BYTES;
            // The last byte read: block b0 + nv - 1, group groups - 1.
            ensure(*f + (nv - 1) * blk + t.groups * 64 <= self.packed.len())?;
        }
        Ok(blk)
    }
}

/// Per lane `c`, the sum of the 4 signed bytes `4c .. 4c + 4` over `rows` consecutive 64-byte rows
/// of `bytes` starting at byte `at` (a packed tile's column sums: 16 output channels); `None` when
/// the rows are not inside `bytes` or the CPU lacks AVX-512 VNNI.
pub(super) fn column_sums(bytes: &[u8], at: usize, rows: usize) -> Option<[i32; 16]> {
    if !cpu().avx512vnni || at.checked_add(rows.checked_mul(64)?)? > bytes.len() {
        return None;
    }
    /// # Safety
    /// The CPU runs AVX-512 F and VNNI; `rows` rows of 64 bytes from `p` are readable.
    #[target_feature(enable = "avx512f,avx512vnni")]
    unsafe fn sums(p: *const u8, rows: usize) -> [i32; 16] {
        let (mut acc, ones) = (_mm512_setzero_si512(), _mm512_set1_epi8(1));
        for r in 0..rows {
            // SAFETY: row `r < rows` is readable (the contract); unaligned load.
            acc = _mm512_dpbusd_epi32(acc, ones, unsafe { _mm512_loadu_si512(p.add(64 * r).cast()) });
        }
        let mut out = [0i32; 16];
        // SAFETY: `out` is 64 bytes; unaligned store.
        unsafe { _mm512_storeu_si512(out.as_mut_ptr().cast(), acc) };
        out
    }
    // SAFETY: the features were detected and the bounds checked just above.
    Some(unsafe { sums(bytes[at..].as_ptr(), rows) })
}

/// The VNNI tile on packed weights: `NV` vectors of 16 channels by `NP` pixels of accumulators;
/// vector `v` lane `c` is output channel `co0 + 16 v + c`. `first[i]`: tap `i`'s packed byte of
/// output block `co0 / 16`, group 0; block `v` is `blk` bytes further, group `g` `64 g` bytes.
///
/// # Safety
/// The CPU runs the enabled features and `VnniPacked::check` returned `blk` and `first` for `t`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vnni")]
unsafe fn vnni_packed_tile<const NV: usize, const NP: usize>(t: &Tile<'_, u8>, packed: &[i8], first: &[usize], blk: usize, out: &mut Sums) {
    let mut acc = [[_mm512_setzero_si512(); NV]; NP];
    let (bp, wp) = (t.buf.as_ptr(), packed.as_ptr());
    for (&(_, bo), &f) in t.taps.iter().zip(first) {
        // SAFETY: `validate` checked `bo + pix0 + (np - 1) * pstep + 4 * groups <= buf.len()`, so every
        // pixel pointer (pixels past `np` repeat pixel 0) and each 4-byte read at group `g < groups`
        // stays inside `buf`; `check` verified `f + (NV - 1) * blk + 64 * groups <= packed.len()`.
        unsafe {
            let px: [*const u8; NP] = core::array::from_fn(|j| bp.add(bo + t.pix0 + if j < t.np { j * t.pstep } else { 0 }));
            let w0 = wp.add(f);
            for g in 0..t.groups {
                let wv: [__m512i; NV] = core::array::from_fn(|v| _mm512_loadu_si512(w0.add(v * blk + 64 * g).cast()));
                for j in 0..NP {
                    let b = _mm512_set1_epi32(px[j].add(4 * g).cast::<i32>().read_unaligned());
                    for v in 0..NV {
                        acc[j][v] = _mm512_dpbusd_epi32(acc[j][v], b, wv[v]);
                    }
                }
            }
        }
    }
    for (j, row) in acc.iter().enumerate().take(t.np) {
        for (v, &a) in row.iter().enumerate() {
            // SAFETY: `out[j]` holds 64 i32 and `16 v + 16 <= 64`; unaligned store.
            unsafe { _mm512_storeu_si512(out[j][16 * v..16 * v + 16].as_mut_ptr().cast(), a) };
        }
    }
}

impl Micro for VnniPacked<'_> {
    type E = u8;
    const GROUP: usize = 4;
    const OFFSET: i64 = 128;
    #[inline]
    fn enc(x: i8) -> u8 {
        (x as u8) ^ 0x80
    }
    fn co_range(self, _cout: usize) -> (usize, usize) {
        (self.lo, self.hi)
    }
    fn tap_sums(self, src: usize, q: usize, ts: &mut [i32]) -> bool {
        let sh = &self.shape;
        if src >= sh.sources || q >= sh.kernel * sh.kernel || !self.lo.is_multiple_of(16) || self.lo + ts.len() > sh.cout {
            return false;
        }
        let bytes: &[u8] = bytemuck::cast_slice(self.packed);
        for (i, chunk) in ts.chunks_mut(16).enumerate() {
            let at = sh.tile(src, self.lo / 16 + i, q, 0) * TILE_BYTES;
            let Some(v) = column_sums(bytes, at, 16 * sh.cin_blocks(src)) else { return false };
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
        true
    }
    fn shape(remaining: usize) -> (usize, usize) {
        if remaining > 48 {
            (64, 6)
        } else if remaining > 32 {
            (48, 8)
        } else if remaining > 16 {
            (32, 12)
        } else {
            (16, 16)
        }
    }
    fn tile(self, t: &Tile<'_, u8>, out: &mut Sums) -> Result<(), ShapeError> {
        let (width, np) = Self::shape(t.nco);
        let nv = width / 16;
        let mut first = [0usize; MAX_TAPS];
        let blk = self.check(t, nv, np, &mut first)?;
        let f = &first[..t.taps.len()];
        // SAFETY: `self` holds a `Vnni` (the CPU features, made only after detection) and `check`
        // just verified every access the tile makes.
        unsafe {
            match nv {
                4 => vnni_packed_tile::<4, 6>(t, self.packed, f, blk, out),
                3 => vnni_packed_tile::<3, 8>(t, self.packed, f, blk, out),
                2 => vnni_packed_tile::<2, 12>(t, self.packed, f, blk, out),
                _ => vnni_packed_tile::<1, 16>(t, self.packed, f, blk, out),
            }
        }
        Ok(())
    }
    fn conv_out(self, rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
        self._v.conv_out(rq, sums, out)
    }
    fn gate_out(self, rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
        self._v.gate_out(rq, sx, sh, out)
    }
}
