//! int8 convolutions on AMX-INT8 tiles, bit-identical to [`crate::kernels::int8`].
//!
//! The driver, the window buffer and the output steps are those of the AVX-512 VNNI tier
//! ([`super::int8`]); only the micro-kernel differs (docs/kernels.md, "AMX-INT8"):
//!
//! - `tdpbssd` multiplies i8 by i8 and adds groups of 4 into i32, so activations are stored as they
//!   are (no offset, no correction); padding taps hold the source's zero point.
//! - A tile of the sums is 16 output pixels (the rows of the A operand: one pixel's channels, 64 at a
//!   time, loaded with the window's pixel step as the row stride) by up to 64 output channels (four
//!   16 x 16 i32 accumulator tiles).
//! - The weights are repacked once per call into B tiles in a stack cache (`Pack`): per source,
//!   tap, block of 16 output channels and block of 64 input channels, row `r` holds for each output
//!   channel the weights of input channels `4r .. 4r + 4`. When a layer's tiles exceed the cache, the
//!   driver runs in passes over groups of output channels (`Micro::co_range`).
//! - A layer whose blob carries packed weights ([`crate::kernels::packed`]: the same tiles, made by
//!   the quantizer) reads its B tiles from there in place, in passes of at most
//!   [`crate::kernels::packed::PASS_TILES`], and takes no repacking.
//! - A conv with one source merges the K taps of each kernel row into one tap of `K * Cin` channels
//!   (they are contiguous in both the window and the weights), so narrow layers fill the 64-byte rows.
//! - Input channels past `Cin` in the last block of 64 read whatever the window holds there (the
//!   next pixel, or the slack after the last window, `Micro::SLACK`); their B rows are zero, so
//!   they add nothing. Every address is checked before the tile runs.
//! - The tile configuration is loaded once per pass and released (`tilerelease`) when the pass ends
//!   (`Tiles`), so no tile state outlives a call.
//!
//! Layers with fewer than [`MIN_CIN`] channels per (merged) tap in a source (a tile would be mostly
//! zeros) or whose weights do not fit the cache for even 16 output channels, and everything but
//! convs and ConvLSTM gate convs, run the VNNI tier's kernels.
#![allow(unsafe_code)]

use core::arch::asm;
use core::arch::x86_64::*;

use super::cpu;
use super::int8::{self as vnni, Band, ConvRq, Engine, GateRq, LayerShape, Micro, Sums, Tile, CO_BLOCK, IDX_NV1, MAX_NP};
use crate::kernels::int8::QSource;
use crate::kernels::packed::PackShape;
use crate::kernels::{ensure, ShapeError};

/// Fewest channels of every source for a layer to run on AMX (otherwise: the VNNI kernels).
pub const MIN_CIN: usize = 16;
/// Fewest output pixels per parity class (`Ho * Wo / stride^2` of the rows computed) for a
/// transposed conv to run on AMX (otherwise: the VNNI kernel). Measured on the paper preset: up.2
/// (48 per class) ran 2.2 ms on AMX against about 1 ms on VNNI, up.3 (192 per class) 0.35 against 0.9.
pub const MIN_CLASS_PIXELS: usize = 64;
/// B tiles (1 KiB each) of the cache of repacked weights: 192 KiB.
pub const PACK_TILES: usize = 192;
/// Bytes of the cache of repacked weights (in the caller's scratch).
const CACHE_BYTES: usize = PACK_TILES * BTILE;
/// Most taps of one tile (7 x 7).
const MAX_TAPS: usize = 49;

/// Proof that the CPU runs AMX-INT8 with permission, and AVX-512 VNNI (only `AmxCpu::new` makes
/// one): the engine of [`crate::kernels::tier::Tier::Amx`].
#[derive(Clone, Copy)]
pub(crate) struct AmxCpu(());

impl AmxCpu {
    pub(crate) fn new() -> Option<AmxCpu> {
        cpu().amx.then_some(AmxCpu(()))
    }
}

/// The AMX micro-kernel of one pass: the loaded tile configuration and the weights of the pass's
/// output channels as B tiles (`bytes`: the pack's cache, or the blob's packed weights).
#[derive(Clone, Copy)]
pub(super) struct Amx<'a> {
    _tiles: &'a Tiles,
    pack: &'a Pack,
    bytes: &'a [u8],
}

/// The tile configuration, loaded (palette 1: tmm0..7 all 16 rows of 64 bytes; tmm0..3 the
/// accumulators, tmm4 the activations, tmm5..7 the weights) while this value lives; dropping it
/// releases the tile state (`tilerelease`). `ldtilecfg` costs hundreds of cycles, so it is loaded
/// once per pass, not per tile.
pub(super) struct Tiles {
    _cpu: AmxCpu,
}

impl Tiles {
    fn load(cpu: AmxCpu) -> Tiles {
        #[repr(C, align(64))]
        struct Cfg([u8; 64]);
        let mut c = Cfg([0; 64]);
        c.0[0] = 1; // palette
        for t in 0..8 {
            c.0[16 + 2 * t] = 64; // bytes per row (u16, little-endian)
            c.0[48 + t] = 16; // rows
        }
        // SAFETY: `cpu` proves AMX with the tile data permission; `c` is a valid palette-1
        // configuration (16 rows of 64 bytes, tiles 8..15 unused).
        unsafe { asm!("ldtilecfg [{0}]", in(reg) c.0.as_ptr(), options(nostack, readonly, preserves_flags)) };
        Tiles { _cpu: cpu }
    }
}

impl Drop for Tiles {
    fn drop(&mut self) {
        // SAFETY: `_cpu` proves AMX; releasing the tile state is always allowed.
        unsafe { asm!("tilerelease", options(nostack, nomem, preserves_flags)) };
    }
}

/// One B tile: 16 rows (groups of 4 input channels) of 16 dwords (output channels).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct BTile([[u8; 64]; 16]);

/// Bytes of one B tile.
const BTILE: usize = 1024;

/// A layer's weights for the output channels `co_lo .. co_hi` of one pass, as B tiles:
/// tile `base_s + q * tap_s + cb * blk_s + kb` holds source `s`, tap `q`, output channels
/// `co_lo + 16 cb ..` and input channels `64 kb ..` of that source (in the cache `tap_s = ncb *
/// kbs_s`, `blk_s = kbs_s`; in the blob's packed layout `tap_s = kbs_s`, `blk_s = K * K * kbs_s`).
pub(super) struct Pack {
    /// Per source: (tap stride, block stride) in tiles.
    strides: [(usize, usize); 2],
    /// Tiles the pass's store (the cache or the blob's packed weights) holds.
    ntiles: usize,
    /// Input channels of the weight tensor (all sources), taps, output channels.
    cin_total: usize,
    kk: usize,
    cout: usize,
    /// Per source: (first weight row, channels, first tile, blocks of 64 channels).
    srcs: [(usize, usize, usize, usize); 2],
    nsrc: usize,
    co_lo: usize,
    co_hi: usize,
    /// Blocks of 16 output channels of the pass.
    ncb: usize,
    /// Kernel taps per packed tap: 1, or K when the taps of one kernel row are merged into one of
    /// `K * Cin` channels (a conv with one source: its window holds those taps contiguously).
    run: usize,
}

impl Pack {
    /// The pack of a layer with `srcs` and a `kernel` x `kernel` kernel; `rows`: merge the taps of
    /// each kernel row (one source only).
    fn new(kernel: usize, cout: usize, srcs: &[QSource<'_>], rows: bool) -> Pack {
        let mut p = Pack { strides: [(0, 0); 2], ntiles: 0, cin_total: 0, kk: kernel * kernel, cout, srcs: [(0, 0, 0, 0); 2], nsrc: srcs.len().min(2), co_lo: 0, co_hi: 0, ncb: 0, run: 1 };
        let run = if rows && srcs.len() == 1 { kernel.max(1) } else { 1 };
        for (i, x) in srcs.iter().take(2).enumerate() {
            let c = run.saturating_mul(x.channels);
            p.srcs[i] = (p.cin_total, c, 0, c.div_ceil(64));
            p.cin_total = p.cin_total.saturating_add(c);
        }
        (p.kk, p.run) = (p.kk / run, run);
        p
    }

    /// Blocks of 16 output channels per pass (a multiple of 4 when at least 4 fit), or 0 when not
    /// even one block's weights fit the cache.
    fn blocks_per_pass(&self) -> usize {
        let per_block: usize = self.srcs[..self.nsrc].iter().map(|s| self.kk.saturating_mul(s.3)).fold(0, usize::saturating_add);
        if per_block == 0 {
            return 0;
        }
        let n = (PACK_TILES / per_block).min(self.cout.div_ceil(16));
        if n >= 4 {
            n - n % 4
        } else {
            n
        }
    }

    /// Repacks output channels `lo .. hi` of `weights` (`[K, K, cin_total, cout]`). `false`, having
    /// changed nothing the kernels read, when the tensor or the range does not fit.
    fn fill(&mut self, _cpu: AmxCpu, weights: &[i8], lo: usize, hi: usize, cache: &mut [u8]) -> bool {
        let ncb = hi.saturating_sub(lo).div_ceil(16);
        let need = self.kk.checked_mul(self.cin_total).and_then(|r| r.checked_mul(self.cout));
        if lo >= hi || hi > self.cout || need.is_none_or(|n| n > weights.len()) {
            return false;
        }
        let mut base = 0;
        for s in &mut self.srcs[..self.nsrc] {
            s.2 = base;
            base += self.kk * ncb * s.3;
        }
        if base > PACK_TILES {
            return false;
        }
        (self.co_lo, self.co_hi, self.ncb, self.ntiles) = (lo, hi, ncb, PACK_TILES);
        for i in 0..self.nsrc {
            self.strides[i] = (ncb * self.srcs[i].3, self.srcs[i].3);
        }
        // SAFETY: the table is 64 bytes; unaligned load.
        let idx = unsafe { _mm512_loadu_si512(IDX_NV1.as_ptr().cast()) };
        for si in 0..self.nsrc {
            let (off, cin, base, kbs) = self.srcs[si];
            for q in 0..self.kk {
                let wr = q * self.cin_total + off;
                for cb in 0..ncb {
                    let co = lo + 16 * cb;
                    let n = (hi - co).min(16);
                    for kb in 0..kbs {
                        let t = base + (q * ncb + cb) * kbs + kb;
                        let Ok(tile) = bytemuck::try_from_bytes_mut::<[u8; BTILE]>(&mut cache[t * BTILE..][..BTILE]) else { return false };
                        // SAFETY: `_cpu` proves AVX-512 F, BW, VL, VBMI. Rows `wr .. wr + cin` end at
                        // `(q + 1) * cin_total` at most, so with `kk * cin_total * cout <=
                        // weights.len()` (checked above) every row is inside `weights` at channels
                        // `co .. co + n <= cout`; `64 kb < cin`.
                        unsafe { pack_b(weights.as_ptr().add(wr * self.cout + co), self.cout, cin, kb, n, idx, tile) };
                    }
                }
            }
        }
        true
    }

    /// Points the pass for output channels `lo .. hi` (`lo` a multiple of 16) at the blob's packed
    /// weights `packed` of `shape`; `false`, having changed nothing the kernels read, when they do
    /// not match this layer (merged taps, another shape or length).
    fn use_packed(&mut self, shape: &PackShape, packed: &[i8], lo: usize, hi: usize) -> bool {
        let ok = self.run == 1
            && shape.sources == self.nsrc
            && shape.kernel * shape.kernel == self.kk
            && shape.cout == self.cout
            && (0..self.nsrc).all(|i| shape.channels[i] == self.srcs[i].1 && shape.cin_blocks(i) == self.srcs[i].3)
            && shape.bytes() == Some(packed.len())
            && lo.is_multiple_of(16)
            && lo < hi
            && hi <= self.cout;
        let Some(ntiles) = shape.tiles().filter(|_| ok) else { return false };
        let ncb = (hi - lo).div_ceil(16);
        for i in 0..self.nsrc {
            let kbs = self.srcs[i].3;
            self.srcs[i].2 = shape.tile(i, lo / 16, 0, 0);
            self.strides[i] = (kbs, self.kk * kbs);
        }
        (self.co_lo, self.co_hi, self.ncb, self.ntiles) = (lo, hi, ncb, ntiles);
        true
    }
}

/// Repacks, for 16 (or `n < 16`) output channels, the weights of input channels `64 kb ..
/// min(64 kb + 64, cin)` into a B tile: row `r`, dword `c` = the weights of input channels
/// `64 kb + 4r .. + 4` for output channel `c` (zero past `cin` or `n`).
///
/// # Safety
/// The CPU runs AVX-512 F, BW, VL and VBMI; `wrow` points at one weight row's output channel `co`
/// of a tensor with `cout` channels per row, and that row and the next `cin - 1` are readable at
/// channels `co .. co + n`; `n <= 16`; `64 kb < cin`.
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vbmi")]
unsafe fn pack_b(wrow: *const i8, cout: usize, cin: usize, kb: usize, n: usize, idx: __m512i, out: &mut [u8; BTILE]) {
    let ngroups = (cin - 64 * kb).div_ceil(4).min(16);
    let mask: u64 = (1u64 << n) - 1;
    for (r, row) in out.chunks_exact_mut(64).enumerate() {
        let v = if r < ngroups {
            let g = 16 * kb + r;
            let nrows = (cin - 4 * g).min(4);
            // SAFETY: input channels `4g .. 4g + nrows` are below `cin` and the mask selects output
            // channels `co .. co + n`: readable (the contract).
            unsafe { vnni::vnni_weights::<1>(wrow.add(4 * g * cout), cout, nrows, mask, &[idx, idx])[0] }
        } else {
            _mm512_setzero_si512()
        };
        // SAFETY: `row` is 64 bytes (unaligned store).
        unsafe { _mm512_storeu_si512(row.as_mut_ptr().cast(), v) };
    }
}

/// The AMX tile: `np` pixels by `nco` output channels over the tile's taps, into rows `0 .. np`
/// of `out` (rows `np .. 16` get values of no meaning). `bt[i]`: the B tile (index into `bytes`) of
/// tap `i`, this tile's first block of 16 output channels and input block 0; the tile of block `cb`
/// and input block `kb` is `bt[i] + cb * blk + kb`. With fewer than 16 pixels the activation rows are copied
/// to a 16-row staging tile first, so no row past the window is read.
///
/// # Safety
/// The tile configuration of `Tiles` is loaded; `check` returned these `bt` for `t`.
unsafe fn amx_tile(t: &Tile<'_, u8>, bytes: &[u8], bt: &[usize], blk: usize, out: &mut Sums) {
    let ncb = t.nco.div_ceil(16);
    let kbs = t.cin.div_ceil(64);
    let tiles = bytes.as_ptr();
    let mut stage = BTile([[0; 64]; 16]);
    // SAFETY: the configuration is loaded (the contract); register-only.
    unsafe { asm!("tilezero tmm0", "tilezero tmm1", "tilezero tmm2", "tilezero tmm3", options(nostack, nomem, preserves_flags)) };
    for (&(_, bo), &b0) in t.taps.iter().zip(bt) {
        for kb in 0..kbs {
            let a = bo + t.pix0 + 64 * kb;
            let (ap, stride) = if t.np == MAX_NP {
                (t.buf[a..].as_ptr(), t.pstep)
            } else {
                for (j, row) in stage.0.iter_mut().enumerate().take(t.np) {
                    row.copy_from_slice(&t.buf[a + j * t.pstep..][..64]);
                }
                (stage.0.as_ptr().cast::<u8>(), 64)
            };
            // SAFETY: with 16 pixels, `check` verified that for every pixel `j < 16` the 64 bytes
            // at `a + j * pstep` are inside `buf` (tmm4: 16 rows of 64 bytes); otherwise tmm4 reads
            // the 16 rows of `stage`. The tiles `b0 + cb * blk + kb` (`cb < ncb`) are inside `bytes`
            // (`check`; each 16 rows of 64 bytes, stride 64). The products accumulate in tmm0..3.
            unsafe {
                asm!("tileloadd tmm4, [{a} + {s} * 1]", a = in(reg) ap, s = in(reg) stride, options(nostack, readonly, preserves_flags));
                let b = |cb: usize| tiles.add((b0 + cb * blk + kb) * BTILE);
                asm!("tileloadd tmm5, [{b} + {s} * 1]", "tdpbssd tmm0, tmm4, tmm5", b = in(reg) b(0), s = in(reg) 64usize, options(nostack, readonly, preserves_flags));
                if ncb > 1 {
                    asm!("tileloadd tmm6, [{b} + {s} * 1]", "tdpbssd tmm1, tmm4, tmm6", b = in(reg) b(1), s = in(reg) 64usize, options(nostack, readonly, preserves_flags));
                }
                if ncb > 2 {
                    asm!("tileloadd tmm7, [{b} + {s} * 1]", "tdpbssd tmm2, tmm4, tmm7", b = in(reg) b(2), s = in(reg) 64usize, options(nostack, readonly, preserves_flags));
                }
                if ncb > 3 {
                    asm!("tileloadd tmm5, [{b} + {s} * 1]", "tdpbssd tmm3, tmm4, tmm5", b = in(reg) b(3), s = in(reg) 64usize, options(nostack, readonly, preserves_flags));
                }
            }
        }
    }
    // SAFETY: `out` is 16 rows of 64 i32 (256 bytes apart); accumulator tile `l` stores its 16 rows
    // of 16 i32 at columns `16 l .. 16 l + 16`, inside `out`.
    unsafe {
        let o = out.as_mut_ptr().cast::<i32>();
        let s = 4 * CO_BLOCK;
        asm!("tilestored [{o} + {s} * 1], tmm0", o = in(reg) o, s = in(reg) s, options(nostack, preserves_flags));
        if ncb > 1 {
            asm!("tilestored [{o} + {s} * 1], tmm1", o = in(reg) o.add(16), s = in(reg) s, options(nostack, preserves_flags));
        }
        if ncb > 2 {
            asm!("tilestored [{o} + {s} * 1], tmm2", o = in(reg) o.add(32), s = in(reg) s, options(nostack, preserves_flags));
        }
        if ncb > 3 {
            asm!("tilestored [{o} + {s} * 1], tmm3", o = in(reg) o.add(48), s = in(reg) s, options(nostack, preserves_flags));
        }
    }
}

/// Checks every access of `amx_tile` for `t`: `vnni::validate`'s (tile shape, buffer and
/// weight bounds), the activation rows (whole blocks of 64 bytes), and that `bytes` holds every
/// tap's B tiles for the tile's channels; returns each tap's first tile in `bt` and the stride of
/// output blocks.
fn check(t: &Tile<'_, u8>, pack: &Pack, bytes: &[u8], bt: &mut [usize; MAX_TAPS]) -> Result<usize, ShapeError> {
    vnni::validate(t, 1, CO_BLOCK, MAX_NP)?;
    ensure(t.taps.len() <= MAX_TAPS && pack.cin_total > 0 && t.cout == pack.cout)?;
    let kbs = t.cin.div_ceil(64);
    let span = t.pix0.saturating_add((t.np - 1).saturating_mul(t.pstep)).saturating_add(kbs.saturating_mul(64));
    // The tile's output channels are whole blocks of 16 of the pass.
    ensure(t.co0 >= pack.co_lo && (t.co0 - pack.co_lo).is_multiple_of(16) && t.co0 + t.nco <= pack.co_hi)?;
    let cb0 = (t.co0 - pack.co_lo) / 16;
    let ncb = t.nco.div_ceil(16);
    ensure(cb0 + ncb <= pack.ncb && pack.ntiles.checked_mul(BTILE).is_some_and(|n| n <= bytes.len()))?;
    let mut blk = 0;
    for (&(wr, bo), b) in t.taps.iter().zip(bt.iter_mut()) {
        ensure(bo.saturating_add(span) <= t.buf.len())?;
        let (q, off) = (wr / pack.cin_total, wr % pack.cin_total);
        let Some(si) = pack.srcs[..pack.nsrc].iter().position(|s| s.0 == off && s.1 == t.cin) else { return Err(ShapeError) };
        let (base, skbs) = (pack.srcs[si].2, pack.srcs[si].3);
        let (tap, sblk) = pack.strides[si];
        ensure(q < pack.kk && skbs == kbs && (blk == 0 || blk == sblk))?;
        blk = sblk;
        *b = base + q * tap + cb0 * blk;
        // The last tile read: block cb0 + ncb - 1, input block kbs - 1.
        ensure(*b + (ncb - 1) * blk + kbs <= pack.ntiles)?;
    }
    Ok(blk)
}

impl Micro for Amx<'_> {
    type E = u8;
    const GROUP: usize = 1;
    const OFFSET: i64 = 0;
    const SLACK: usize = 64;
    #[inline]
    fn enc(x: i8) -> u8 {
        x as u8
    }
    fn shape(_remaining: usize) -> (usize, usize) {
        (CO_BLOCK, MAX_NP)
    }
    fn co_range(self, _cout: usize) -> (usize, usize) {
        (self.pack.co_lo, self.pack.co_hi)
    }
    fn tap_sums(self, src: usize, q: usize, ts: &mut [i32]) -> bool {
        // From the pass's B tiles (cache or blob), unless the taps are merged.
        let p = self.pack;
        if p.run != 1 || src >= p.nsrc || q >= p.kk || ts.len() != p.co_hi - p.co_lo {
            return false;
        }
        let (base, kbs) = (p.srcs[src].2, p.srcs[src].3);
        let (tap, blk) = p.strides[src];
        for (cb, chunk) in ts.chunks_mut(16).enumerate() {
            let t = base + q * tap + cb * blk;
            if t + kbs > p.ntiles {
                return false;
            }
            let Some(v) = vnni::column_sums(self.bytes, t * BTILE, 16 * kbs) else { return false };
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
        true
    }
    fn tile(self, t: &Tile<'_, u8>, out: &mut Sums) -> Result<(), ShapeError> {
        let mut bt = [0usize; MAX_TAPS];
        let run = self.pack.run;
        if run > 1 {
            // Merge each run of `run` taps whose weight rows and window bytes are both contiguous
            // (tap i of a run at `wr + i * cin`, `bo + i * cin`) into one tap of `run * cin` channels.
            let mut merged = [(0usize, 0usize); MAX_TAPS];
            ensure(t.taps.len().is_multiple_of(run) && t.taps.len() <= MAX_TAPS && t.groups == t.cin)?;
            for (m, chunk) in merged.iter_mut().zip(t.taps.chunks_exact(run)) {
                let (wr, bo) = chunk[0];
                for (i, &(w, b)) in chunk.iter().enumerate() {
                    ensure(Some(w) == wr.checked_add(i * t.cin) && Some(b) == bo.checked_add(i * t.cin))?;
                }
                *m = (wr, bo);
            }
            let c = run * t.cin;
            let t = Tile { buf: t.buf, taps: &merged[..t.taps.len() / run], pix0: t.pix0, pstep: t.pstep, groups: c, cin: c, w: t.w, cout: t.cout, co0: t.co0, nco: t.nco, np: t.np };
            let blk = check(&t, self.pack, self.bytes, &mut bt)?;
            // SAFETY: as below, for the merged tile.
            unsafe { amx_tile(&t, self.bytes, &bt[..t.taps.len()], blk, out) };
            return Ok(());
        }
        let blk = check(t, self.pack, self.bytes, &mut bt)?;
        // SAFETY: `self` holds a `Tiles`, so the configuration is loaded; `check` just verified
        // every access the tile makes and computed `bt`.
        unsafe { amx_tile(t, self.bytes, &bt[..t.taps.len()], blk, out) };
        Ok(())
    }
    fn conv_out(self, rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
        if out.len() > CO_BLOCK {
            return vnni::conv_out_scalar(rq, sums, out);
        }
        // SAFETY: AMX is offered only with AVX-512 VNNI's features (F and VL among them); the
        // length was checked just above.
        unsafe { vnni::conv_out_avx512(rq, sums, out) }
    }
    fn gate_out(self, rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
        if out.len() > CO_BLOCK {
            return vnni::gate_out_scalar(rq, sx, sh, out);
        }
        // SAFETY: as in `conv_out`.
        unsafe { vnni::gate_out_avx512(rq, sx, sh, out) }
    }
}

/// Runs `pass` once per group of output channels whose repacked weights fit the cache; `false`
/// (the caller runs another kernel) when not even 16 channels fit, the weights do not match the
/// layer, or a pass found the layer outside the driver's limits.
///
/// With `packed` (the blob's packed weights, when they match the layer) the tiles are read from
/// there instead, in passes of [`PackShape::pass_channels`] (whose tiles stay in L2 while the pass
/// runs over every output row); the 192 KiB cache in `cache` is then not touched.
#[allow(clippy::too_many_arguments)]
fn passes(
    cpu: AmxCpu,
    layer: &LayerShape<'_>,
    rows: bool,
    weights: &[i8],
    packed: Option<&[i8]>,
    cache: &mut [u8],
    mut pass: impl FnMut(Amx<'_>) -> Result<bool, ShapeError>,
) -> Result<bool, ShapeError> {
    let (kernel, cout, srcs) = (layer.kernel, layer.cout, layer.srcs);
    if let (Some(p), Some(shape)) = (packed, packed.and_then(|_| layer.pack_shape())) {
        let mut pack = Pack::new(kernel, cout, srcs, false);
        let per_pass = shape.pass_channels();
        let bytes: &[u8] = bytemuck::cast_slice(p);
        let mut lo = 0;
        // `use_packed` checks only the layer's shape, so it fails on the first pass or never.
        while lo < cout && pack.use_packed(&shape, p, lo, cout.min(lo + per_pass)) {
            let tiles = Tiles::load(cpu);
            if !pass(Amx { _tiles: &tiles, pack: &pack, bytes })? {
                return Ok(false);
            }
            drop(tiles);
            lo = pack.co_hi;
        }
        if lo > 0 {
            return Ok(lo >= cout);
        }
    }
    let mut pack = Pack::new(kernel, cout, srcs, rows);
    let per_pass = 16 * pack.blocks_per_pass();
    if per_pass == 0 || cout == 0 {
        return Ok(false);
    }
    cache.fill(0);
    let mut lo = 0;
    while lo < cout {
        let hi = cout.min(lo + per_pass);
        if !pack.fill(cpu, weights, lo, hi, cache) {
            return Ok(false);
        }
        let tiles = Tiles::load(cpu);
        if !pass(Amx { _tiles: &tiles, pack: &pack, bytes: &*cache })? {
            return Ok(false);
        }
        drop(tiles);
        lo = hi;
    }
    Ok(true)
}

/// Scratch bytes of one call of the AMX tier: the cache of repacked B tiles, then the driver's
/// buffers ([`crate::kernels::int8_tiles::DRIVER_SCRATCH`]).
pub const SCRATCH_BYTES: usize = CACHE_BYTES + crate::kernels::int8_tiles::DRIVER_SCRATCH;

impl Engine for AmxCpu {
    fn new() -> Option<AmxCpu> {
        AmxCpu::new()
    }
    /// AMX passes for convs and gate convs whose every source has at least [`MIN_CIN`] channels
    /// per (merged) tap and, for transposed convs, at least [`MIN_CLASS_PIXELS`] output pixels per
    /// parity class; the VNNI engine for the rest (and where the weights do not fit the cache).
    fn run(self, layer: &LayerShape<'_>, weights: &[i8], packed: Option<&[i8]>, scratch: &mut [u8], band: &mut impl Band) -> Result<bool, ShapeError> {
        // A conv's taps of one kernel row are merged (their window bytes are contiguous); a
        // transposed conv's are not (a class's taps are `s` columns apart in the kernel), nor a
        // gate conv's (two sources).
        let rows = !layer.transposed && layer.srcs.len() == 1;
        let merged = if rows { layer.kernel } else { 1 };
        let wide = layer.srcs.iter().all(|x| x.channels.saturating_mul(merged) >= MIN_CIN);
        // A transposed conv's output pixels split into stride^2 parity classes, each its own tiles;
        // with few pixels per class the repacking and the partly empty 16-pixel tiles cost more
        // than VNNI.
        let class_pixels = (layer.out_len / layer.cout.max(1)) / layer.stride.saturating_mul(layer.stride).max(1);
        let small_transposed = layer.transposed && class_pixels < MIN_CLASS_PIXELS;
        if wide && !small_transposed && scratch.len() >= SCRATCH_BYTES {
            let (cache, rest) = scratch.split_at_mut(CACHE_BYTES);
            if passes(self, layer, rows, weights, packed, cache, |m| band.pass(m, rest))? {
                return Ok(true);
            }
        }
        match vnni::Vnni::new() {
            Some(v) => v.run(layer, weights, packed, scratch, band),
            None => Ok(false),
        }
    }
}
