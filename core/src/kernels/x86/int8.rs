//! int8 convolutions for AVX2 and AVX-512 VNNI, bit-identical to [`crate::kernels::int8`].
//!
//! docs/kernels.md describes the method; in short:
//!
//! - Integer sums are exact, so an engine returns the reference's bits when it computes the same
//!   per-source sums `sum_{taps, ci} x' * w` and then runs the reference's own requantization code
//!   ([`int8::conv_output`], [`int8::lstm_gate`], [`int8::disparity_output`]) on them. Only the sums
//!   are computed here.
//! - For each output row, the input pixels that row reads are copied into a small buffer in the
//!   scratch, already padded (the zero point where a tap falls outside the input), encoded for the ISA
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
//! The driver is the arch-neutral one of `kernels/int8_tiles.rs` (shared with the aarch64 `sdot`
//! tier); it also runs the AMX-INT8 micro-kernel of [`super::amx`] (`Micro::SLACK`,
//! `Micro::co_range`, `Micro::tap_sums` and the `*_pass` functions exist for it and for the packed
//! VNNI passes). Its limits (beyond them the scalar reference runs) are in that module.
#![allow(unsafe_code)]

use core::arch::x86_64::*;

use super::cpu;
pub(super) use crate::kernels::int8_tiles::{conv_out_scalar, gate_out_scalar, validate, Band, ConvRq, Engine, GateRq, LayerShape, Micro, Sums, Tile, CO_BLOCK, MAX_NP};
use crate::kernels::int8_tiles::{gate_out_channel, in_i32, rq64, MAX_TAPS};
use crate::kernels::packed::{PackShape, TILE_BYTES};
use crate::kernels::{ensure, ShapeError};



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

/// [`gate_out_scalar`] with AVX2, 4 channels at a time (the last `nco % 4` scalar).
///
/// # Safety
/// The CPU runs AVX2; `out.len() <= CO_BLOCK`.
#[target_feature(enable = "avx2")]
unsafe fn gate_out_avx2(rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
    let nco = out.len();
    let (imin, imax) = (_mm256_set1_epi64x(i32::MIN as i64), _mm256_set1_epi64x(i32::MAX as i64));
    let (lo, hi) = (_mm256_set1_epi64x(-32768), _mm256_set1_epi64x(32767));
    let ld = |a: &[i32; CO_BLOCK], c: usize| -> __m256i {
        // SAFETY: `c + 4 <= nco <= CO_BLOCK`, so the 16 bytes read are inside the array.
        unsafe { _mm256_cvtepi32_epi64(_mm_loadu_si128(a.as_ptr().add(c).cast())) }
    };
    let clamp16 = |v: __m256i| -> __m256i {
        let v = _mm256_blendv_epi8(v, lo, _mm256_cmpgt_epi64(lo, v));
        _mm256_blendv_epi8(v, hi, _mm256_cmpgt_epi64(v, hi))
    };
    let mut c = 0;
    while c + 4 <= nco {
        let ax = _mm256_add_epi64(ld(sx, c), ld(&rq.x.bias, c));
        let ah = _mm256_add_epi64(ld(sh, c), ld(&rq.h.bias, c));
        let out_x = _mm256_or_si256(_mm256_cmpgt_epi64(ax, imax), _mm256_cmpgt_epi64(imin, ax));
        let out_h = _mm256_or_si256(_mm256_cmpgt_epi64(ah, imax), _mm256_cmpgt_epi64(imin, ah));
        if _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_or_si256(out_x, out_h))) != 0 {
            return false;
        }
        // SAFETY: the lanes' multipliers and shifts come from tables of valid multipliers (`r` in
        // [1, 62]) and the CPU runs AVX2 (this function's contract).
        let (gx, gh) = unsafe { (rq_lanes_avx2(ax, ld(&rq.x.m, c), ld(&rq.x.r, c)), rq_lanes_avx2(ah, ld(&rq.h.m, c), ld(&rq.h.r, c))) };
        let g = clamp16(_mm256_add_epi64(clamp16(gx), clamp16(gh)));
        let mut lanes = [0i64; 4];
        // SAFETY: `lanes` holds 4 i64 (32 bytes); unaligned store.
        unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), g) };
        for (o, &l) in out[c..c + 4].iter_mut().zip(&lanes) {
            *o = l as i16; // clamped to [-32768, 32767] above
        }
        c += 4;
    }
    for co in c..nco {
        let Some(g) = gate_out_channel(rq, co, sx[co], sh[co]) else { return false };
        out[co] = g;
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

/// Proof that the CPU runs AVX-512 F, BW, VL, VBMI and VNNI (only [`Vnni::new`] makes one): the
/// engine of [`crate::kernels::tier::Tier::Avx512Vnni`].
#[derive(Clone, Copy)]
pub(crate) struct Vnni(());

impl Vnni {
    fn new() -> Option<Vnni> {
        cpu().avx512vnni.then_some(Vnni(()))
    }
}

/// Proof that the CPU runs AVX2 (only [`Avx2::new`] makes one): the engine of
/// [`crate::kernels::tier::Tier::Avx2`].
#[derive(Clone, Copy)]
pub(crate) struct Avx2(());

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

/// Pixels of one narrow AVX2 tile ([`avx2_narrow_tile`]).
const NARROW_NP: usize = 12;

/// The narrow AVX2 tile, for the last (or only) at most 8 output channels of a layer: 1 vector of 8
/// channels by up to [`NARROW_NP`] pixels, so a 4- to 8-channel layer fills a half to all of each
/// vector, where the 16-channel tile fills a quarter to a half and runs 4 pixels at a time. Weight
/// rows are read 8 bytes at a time: lanes `nco .. 8` then hold the next channels' (or the next
/// row's) weights, whose sums land in lanes the driver never reads. A row closer than 8 bytes to the
/// end of `w` is copied into a zeroed array first.
///
/// # Safety
/// The CPU runs AVX2 and `validate(t, 2, 8, NARROW_NP)` returned `Ok`.
#[target_feature(enable = "avx2")]
unsafe fn avx2_narrow_tile(t: &Tile<'_, i16>, out: &mut Sums) {
    let mut acc = [_mm256_setzero_si256(); NARROW_NP];
    let (full, rem) = (t.cin / 2, t.cin % 2);
    let (bp, cout) = (t.buf.as_ptr(), t.cout);
    let zero = _mm_setzero_si128();
    // The 8 weight bytes from `off` (`off + nco <= w.len()`, which `validate` checked for every row
    // a tile reads), zero past the end of `w`.
    let load = |off: usize| -> __m128i {
        if let Some(b) = t.w.get(off..off + 8) {
            // SAFETY: `b` is 8 readable bytes; unaligned 8-byte load.
            unsafe { _mm_loadl_epi64(b.as_ptr().cast()) }
        } else {
            let mut r = [0i8; 8];
            let tail = &t.w[off.min(t.w.len())..];
            r[..tail.len().min(8)].copy_from_slice(&tail[..tail.len().min(8)]);
            // SAFETY: `r` is 8 bytes; unaligned 8-byte load.
            unsafe { _mm_loadl_epi64(r.as_ptr().cast()) }
        }
    };
    for &(wr, bo) in t.taps {
        let wrow = wr * cout + t.co0;
        // SAFETY: `validate` checked that every pixel pointer plus `2 * groups` elements stays inside
        // `buf` (each read below takes elements `2g, 2g + 1` with `g < groups`).
        unsafe {
            let px: [*const i16; NARROW_NP] = core::array::from_fn(|j| bp.add(bo + t.pix0 + if j < t.np { j * t.pstep } else { 0 }));
            macro_rules! step {
                ($g:expr, $two:expr) => {{
                    let g = $g;
                    let r0 = load(wrow + 2 * g * cout);
                    let r1 = if $two { load(wrow + (2 * g + 1) * cout) } else { zero };
                    let wv = _mm256_cvtepi8_epi16(_mm_unpacklo_epi8(r0, r1));
                    for (j, a) in acc.iter_mut().enumerate() {
                        let b = _mm256_set1_epi32(px[j].add(2 * g).cast::<i32>().read_unaligned());
                        *a = _mm256_add_epi32(*a, _mm256_madd_epi16(b, wv));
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
    for (row, a) in out.iter_mut().zip(&acc).take(t.np) {
        let mut tmp = [0i32; 8];
        // SAFETY: `tmp` holds 8 i32 (32 bytes); unaligned store.
        unsafe { _mm256_storeu_si256(tmp.as_mut_ptr().cast(), *a) };
        row[..8].copy_from_slice(&tmp);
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
    fn shape(remaining: usize) -> (usize, usize) {
        if remaining <= 8 {
            (8, NARROW_NP)
        } else {
            (16, 4)
        }
    }
    fn tile(self, t: &Tile<'_, i16>, out: &mut Sums) -> Result<(), ShapeError> {
        if t.nco <= 8 && t.np <= NARROW_NP {
            validate(t, 2, 8, NARROW_NP)?;
            // SAFETY: `self` proves AVX2 (made only by `Avx2::new` after detection); `validate`
            // checked every buffer access and the weight loads check their own bounds.
            unsafe { avx2_narrow_tile(t, out) };
            return Ok(());
        }
        validate(t, 2, 16, 4)?;
        // SAFETY: `self` proves AVX2; `validate` checked every access; `FULL` is chosen only when
        // `co0 + 16 <= cout`.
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
    fn gate_out(self, rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
        if out.len() > CO_BLOCK {
            return gate_out_scalar(rq, sx, sh, out);
        }
        // SAFETY: `self` proves AVX2; the length was checked just above.
        unsafe { gate_out_avx2(rq, sx, sh, out) }
    }
}



impl Engine for Vnni {
    fn new() -> Option<Vnni> {
        Vnni::new()
    }
    /// With packed weights that match the layer, passes of [`VnniPacked`] over groups of output
    /// channels; otherwise (or when a packed pass finds the layer outside the driver's limits) one
    /// pass over the plain weights.
    fn run(self, layer: &LayerShape<'_>, _weights: &[i8], packed: Option<&[i8]>, scratch: &mut [u8], band: &mut impl Band) -> Result<bool, ShapeError> {
        if let (Some(p), Some(shape)) = (packed, layer.pack_shape()) {
            if packed_passes(self, &shape, p, |m| band.pass(m, scratch))? {
                return Ok(true);
            }
        }
        band.pass(self, scratch)
    }
}

impl Engine for Avx2 {
    fn new() -> Option<Avx2> {
        Avx2::new()
    }
    /// One pass over the plain weights (the `vpmaddwd` operands are pairs of i16, not the packed
    /// groups of 4 bytes).
    fn run(self, _layer: &LayerShape<'_>, _weights: &[i8], _packed: Option<&[i8]>, scratch: &mut [u8], band: &mut impl Band) -> Result<bool, ShapeError> {
        band.pass(self, scratch)
    }
}

/// Runs `pass` once per group of output channels (multiples of 64 where at least 64 fit
/// [`crate::kernels::packed::PASS_TILES`]); `Ok(false)` (nothing written) when `packed` does not have the
/// shape's length or a pass found the layer outside the driver's limits.
fn packed_passes(v: Vnni, shape: &PackShape, packed: &[i8], mut pass: impl FnMut(VnniPacked<'_>) -> Result<bool, ShapeError>) -> Result<bool, ShapeError> {
    if shape.bytes() != Some(packed.len()) {
        return Ok(false);
    }
    let per_pass = shape.pass_channels();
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
