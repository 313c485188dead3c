//! The int8 convolution driver shared by the fast tiers (x86: AVX2, AVX-512 VNNI, AMX; aarch64:
//! NEON with `sdot`), safe code. docs/kernels.md section 3 describes it: per band of output rows,
//! output row, parity class (transposed convs) and strip of pixels, the input pixels the strip reads
//! are copied into a buffer in the caller's scratch ([`Work`]), padded (the zero point where a tap falls outside the input) and
//! encoded for the ISA, with channels padded to a whole dot-product group; an ISA's micro-kernel
//! ([`Micro`]) then computes the exact per-source sums of a tile of pixels by output channels, and
//! the driver adds the per-channel constants the tile does not compute (an encoding's offset, a
//! transposed conv's skipped taps) and runs the output step: the reference's requantization, or an
//! ISA's vectorized copy of it proven equal (section 4). Integer sums do not depend on their order,
//! so the results are the reference's bits.
//!
//! Limits (beyond them the callers run the scalar reference): a source's channels and the taps of
//! one output row must fit the window buffer ([`BUF_BYTES`]); the per-class constants must fit
//! [`MAX_EXTRA`]; `128 * 128 * K * K * Cin_source < 2^31`; K <= 7.

use crate::kernels::conv::ConvGeometry;
use crate::kernels::int8::{self, ConvLayer, DisparityLayer, GateLayer, QSource, CONV_PARAMS, LSTM_PARAMS};
use crate::kernels::packed::PackShape;
use crate::kernels::{ensure, ShapeError};
use crate::layer::Activation;

/// Bytes of the scratch buffer that holds the encoded input window of one output row strip.
pub const BUF_BYTES: usize = 32 * 1024;
/// Entries of the per-class, per-channel constant table (sources x classes x Cout).
pub const MAX_EXTRA: usize = 4096;
/// Most output channels of a layer on the fast path (the per-tap column sums).
pub(crate) const MAX_TS: usize = 2048;
/// Output channels of one tile's sums.
pub(crate) const CO_BLOCK: usize = 64;
/// Most output pixels in one tile.
pub(crate) const MAX_NP: usize = 16;
/// Most taps (7 x 7).
pub(crate) const MAX_TAPS: usize = 49;

pub(crate) type Sums = [[i32; CO_BLOCK]; MAX_NP];

/// Scratch bytes one call of the driver needs ([`Work`]): the window buffer, the per-class
/// constants, the per-tap column sums and two sources' tile sums, 64 KiB.
pub const DRIVER_SCRATCH: usize = BUF_BYTES + 4 * MAX_EXTRA + 4 * MAX_TS + core::mem::size_of::<[Sums; 2]>();

/// The driver's working memory, carved from a caller's scratch instead of the stack.
pub(crate) struct Work<'s> {
    /// The encoded input window (zeroed when carved).
    raw: &'s mut [u8],
    /// Per source, class and output channel: the constants the tiles do not compute.
    ext: &'s mut [i32],
    /// One tap's column sums per output channel.
    ts: &'s mut [i32],
    /// Each source's tile sums.
    sums: &'s mut [Sums; 2],
}

impl<'s> Work<'s> {
    /// The first [`DRIVER_SCRATCH`] bytes of `scratch` (64-byte aligned) as the driver's buffers; a
    /// shorter or misaligned `scratch` is a [`ShapeError`].
    pub(crate) fn carve(scratch: &'s mut [u8]) -> Result<Work<'s>, ShapeError> {
        ensure(scratch.len() >= DRIVER_SCRATCH && (scratch.as_ptr() as usize).is_multiple_of(64))?;
        let (raw, rest) = scratch.split_at_mut(BUF_BYTES);
        let (ext, rest) = rest.split_at_mut(4 * MAX_EXTRA);
        let (ts, rest) = rest.split_at_mut(4 * MAX_TS);
        let sums = &mut rest[..core::mem::size_of::<[Sums; 2]>()];
        raw.fill(0);
        let cast = |b: &'s mut [u8]| bytemuck::try_cast_slice_mut::<u8, i32>(b).map_err(|_| ShapeError);
        Ok(Work { raw, ext: cast(ext)?, ts: cast(ts)?, sums: bytemuck::try_from_bytes_mut(sums).map_err(|_| ShapeError)? })
    }
}

/// One tile of work for a micro-kernel: `np` output pixels by `nco` output channels over one
/// source. Every offset is validated by [`validate`] before a micro-kernel touches memory.
pub(crate) struct Tile<'a, E> {
    /// The encoded input window.
    pub(crate) buf: &'a [E],
    /// Per tap: (weight row of this source's channel 0 at that tap, buffer offset of pixel 0).
    pub(crate) taps: &'a [(usize, usize)],
    /// Added to every tap's buffer offset (the tile's first pixel within the strip).
    pub(crate) pix0: usize,
    /// Buffer elements from one pixel of the tile to the next.
    pub(crate) pstep: usize,
    /// Channel groups per buffer pixel (`groups * GROUP >= cin`).
    pub(crate) groups: usize,
    /// Channels of this source.
    pub(crate) cin: usize,
    /// The whole weight tensor `[K, K, Cin_total, Cout]`.
    pub(crate) w: &'a [i8],
    pub(crate) cout: usize,
    pub(crate) co0: usize,
    pub(crate) nco: usize,
    pub(crate) np: usize,
}

/// Checks every memory access a micro-kernel makes for `t`: buffer reads `[off, off + groups *
/// group)` for each tap and pixel, weight rows `wr .. wr + cin` bytes `co0 .. co0 + nco`.
pub(crate) fn validate<E>(t: &Tile<'_, E>, group: usize, width: usize, max_np: usize) -> Result<(), ShapeError> {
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
pub(crate) trait Micro: Copy {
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
pub(crate) struct RqTable {
    pub(crate) bias: [i32; CO_BLOCK],
    pub(crate) m: [i32; CO_BLOCK],
    pub(crate) r: [i32; CO_BLOCK],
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
pub(crate) struct ConvRq {
    pub(crate) pos: RqTable,
    pub(crate) neg: RqTable,
    pub(crate) leaky: bool,
    pub(crate) zp: i32,
    pub(crate) lo: i32,
    /// The block loaded (`usize::MAX`: none) and whether its multipliers are all valid.
    pub(crate) co0: usize,
    pub(crate) ok: bool,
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
pub(crate) struct GateRq {
    pub(crate) x: RqTable,
    pub(crate) h: RqTable,
    pub(crate) co0: usize,
    pub(crate) ok: bool,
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
pub(crate) fn rq64(acc: i64, m: i32, r: i32) -> i64 {
    (acc * m as i64 + (1i64 << (r - 1))) >> r
}

#[inline]
pub(crate) fn in_i32(v: i64) -> bool {
    v == v as i32 as i64
}

pub(crate) fn conv_out_scalar(rq: &ConvRq, sums: &[i32; CO_BLOCK], out: &mut [i8]) -> bool {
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

/// The gate step of channel `co` of the loaded block from its two sums: the bits of
/// [`int8::lstm_gate`], or `None` when an accumulator is outside i32.
#[inline]
pub(crate) fn gate_out_channel(rq: &GateRq, co: usize, sum_x: i32, sum_h: i32) -> Option<i16> {
    let (ax, ah) = (rq.x.bias[co] as i64 + sum_x as i64, rq.h.bias[co] as i64 + sum_h as i64);
    if !in_i32(ax) || !in_i32(ah) {
        return None;
    }
    let gx = rq64(ax, rq.x.m[co], rq.x.r[co]).clamp(-32768, 32767);
    let gh = rq64(ah, rq.h.m[co], rq.h.r[co]).clamp(-32768, 32767);
    Some((gx + gh).clamp(-32768, 32767) as i16)
}

pub(crate) fn gate_out_scalar(rq: &GateRq, sx: &[i32; CO_BLOCK], sh: &[i32; CO_BLOCK], out: &mut [i16]) -> bool {
    for (co, ((y, &a), &b)) in out.iter_mut().zip(sx).zip(sh).enumerate() {
        let Some(g) = gate_out_channel(rq, co, a, b) else { return false };
        *y = g;
    }
    true
}

// ---------------------------------------------------------------------------------------------
// The driver, shared by both ISAs (safe code).

/// Whether output index `o` (row or column) reads input at tap `kk` ("listed"), and at which input
/// index: conv: always, `o * s + kk - p`; transposed: when `s` divides `o + p - kk`, `(o + p - kk) / s`.
#[inline]
pub(crate) fn tap_index(transposed: bool, o: usize, kk: usize, s: usize, p: usize) -> Option<isize> {
    let (o, kk, s, p) = (o as isize, kk as isize, s as isize, p as isize);
    if transposed {
        let t = o + p - kk;
        (t.rem_euclid(s) == 0).then_some(t.div_euclid(s))
    } else {
        Some(o * s + kk - p)
    }
}

/// The quantities of one [`conv_sums`] call that do not change from row to row.
struct Plan {
    /// Channels of all sources together (the weight tensor's `Cin`).
    cin_total: usize,
    /// Output rows of the band.
    rows: usize,
    /// Input height and width, output width.
    h: usize,
    w: usize,
    wo: usize,
    /// Kernel size, stride, padding and output channels.
    k: usize,
    s: usize,
    p: usize,
    cout: usize,
    transposed: bool,
    /// The pass's output channels `co_lo .. co_hi`.
    co_lo: usize,
    co_hi: usize,
    /// Parity classes per axis: the stride for a transposed conv, else 1.
    ncls: usize,
    /// Buffer elements a window may fill (the buffer less the micro-kernel's slack).
    cap: usize,
    /// Each source's channels padded to a whole group, and their sum.
    cpad: [usize; 2],
    cpad_sum: usize,
    /// Buffer columns from one output pixel of a strip to the next.
    cstep: usize,
}

impl Plan {
    /// The plan of a band, `Ok(None)` when the layer is outside the engine's limits, `Err` when
    /// the tensors do not fit the geometry.
    #[allow(clippy::too_many_arguments)]
    fn new<M: Micro>(m: M, srcs: &[QSource<'_>], g: &ConvGeometry, transposed: bool, weights: &[i8], y0: usize, out_len: usize, buf_len: usize) -> Result<Option<Plan>, ShapeError> {
        let (cin_total, rows) = int8::check_rows(srcs, g, weights, y0, out_len)?;
        let (k, s, cout) = (g.kernel, g.stride, g.cout);
        let nsrc = srcs.len();
        if nsrc == 0 || out_len == 0 || k > 7 || srcs.iter().any(|x| x.channels == 0 || !(-128..=127).contains(&x.zero_point)) {
            return Ok(None);
        }
        // Exact i32 sums: |x'| <= 128 and |w| <= 128 (the contract's weights are within 127; any
        // i8 is covered), so the reference's sum of a source is below 128 * 128 * K * K * Cin_source.
        if srcs.iter().any(|x| 128u64 * 128 * (k * k) as u64 * x.channels as u64 >= 1 << 31) {
            return Ok(None);
        }
        let (co_lo, co_hi) = m.co_range(cout);
        let co_hi = co_hi.min(cout);
        let co_lo = co_lo.min(co_hi);
        let ncls = if transposed { s } else { 1 };
        if nsrc * ncls * ncls * cout > MAX_EXTRA || cout > MAX_TS {
            return Ok(None);
        }
        let cap = buf_len.saturating_sub(M::SLACK);
        let cpad: [usize; 2] = core::array::from_fn(|i| srcs.get(i).map_or(0, |x| x.channels.div_ceil(M::GROUP) * M::GROUP));
        let cpad_sum = cpad[0] + cpad[1];
        // The most kernel rows one output row reads, and as many columns per pixel.
        let taps_max = if transposed { (k - 1) / s + 1 } else { k };
        if taps_max * taps_max * cpad_sum > cap {
            return Ok(None);
        }
        let cstep = if transposed { 1 } else { s };
        let (h, w) = g.in_hw;
        Ok(Some(Plan { cin_total, rows, h, w, wo: g.out_hw.1, k, s, p: g.pad, cout, transposed, co_lo, co_hi, ncls, cap, cpad, cpad_sum, cstep }))
    }

    /// Index into the constant table of source `si`, class `(cy, cx)`, channel 0.
    fn ext_index(&self, si: usize, cy: usize, cx: usize) -> usize {
        ((si * self.ncls + cy) * self.ncls + cx) * self.cout
    }
}

/// Writes, per source, class `(cy, cx)` and pass channel, the part of the reference's sum the tiles
/// do not compute: `OFFSET * -(sum w over the listed taps) + zp * (sum w over the others)`. Each
/// tap's column sums `ts[co] = sum_ci w[tap, ci, co]` are formed once and added into every class
/// with that class's coefficient.
fn class_constants<M: Micro>(m: M, srcs: &[QSource<'_>], pl: &Plan, weights: &[i8], ext: &mut [i32], ts: &mut [i32]) {
    let (k, s, p, cout, ncls) = (pl.k, pl.s, pl.p, pl.cout, pl.ncls);
    let (co_lo, co_hi) = (pl.co_lo, pl.co_hi);
    ext[..srcs.len() * ncls * ncls * cout].fill(0);
    let mut ci_off = 0;
    for (si, x) in srcs.iter().enumerate() {
        for ky in 0..k {
            for kx in 0..k {
                let coef = |cy: usize, cx: usize| {
                    let listed = tap_index(pl.transposed, cy, ky, s, p).is_some() && tap_index(pl.transposed, cx, kx, s, p).is_some();
                    if listed { -(M::OFFSET as i32) } else { x.zero_point }
                };
                if (0..ncls).all(|cy| (0..ncls).all(|cx| coef(cy, cx) == 0)) {
                    continue; // this tap adds nothing to any class
                }
                // Only the pass's channels: a pass reads no other.
                let ts = &mut ts[co_lo..co_hi];
                if !m.tap_sums(si, ky * k + kx, ts) {
                    ts.fill(0);
                    let row0 = (ky * k + kx) * pl.cin_total + ci_off;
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
                        let e = &mut ext[pl.ext_index(si, cy, cx) + co_lo..][..co_hi - co_lo];
                        for (a, &t) in e.iter_mut().zip(ts.iter()) {
                            *a = a.wrapping_add(coef.wrapping_mul(t));
                        }
                    }
                }
            }
        }
        ci_off += x.channels;
    }
}

/// The listed kernel rows of output row `oy` and the input row each reads (`None`: outside the
/// input), and how many there are.
fn row_taps(pl: &Plan, oy: usize) -> ([(usize, Option<usize>); 7], usize) {
    let mut kys = [(0usize, None::<usize>); 7];
    let mut nky = 0;
    for ky in 0..pl.k {
        if let Some(iy) = tap_index(pl.transposed, oy, ky, pl.s, pl.p) {
            kys[nky] = (ky, usize::try_from(iy).ok().filter(|&v| v < pl.h));
            nky += 1;
        }
    }
    (kys, nky)
}

/// The listed kernel columns of column class `cx` and the input column each reads for the class's
/// first pixel (pixel j adds `j * cstep`), and how many there are.
fn column_taps(pl: &Plan, cx: usize) -> ([(usize, isize); 7], usize) {
    let mut kxs = [(0usize, 0isize); 7];
    let mut nkx = 0;
    for kx in 0..pl.k {
        if let Some(ix) = tap_index(pl.transposed, cx, kx, pl.s, pl.p) {
            kxs[nkx] = (kx, ix);
            nkx += 1;
        }
    }
    (kxs, nkx)
}

/// One strip of output pixels of one row and class: the taps it reads and where its window lies.
struct Strip<'t> {
    /// Listed kernel rows with their input rows.
    kys: &'t [(usize, Option<usize>)],
    /// Listed kernel columns with the input column of the class's first pixel.
    kxs: &'t [(usize, isize)],
    /// The leftmost input column any tap of the class reads at its first pixel.
    ix_min: isize,
    /// Buffer columns of the window and the input column of buffer column 0.
    ncols: usize,
    col0: isize,
}

/// Fills the window of every source for strip `st`, laid out `[source][row][column][cpad]` (the
/// encoded input inside it, the encoded zero point outside, zeros in the padding channels), and
/// writes each source's taps: (weight row of its channel 0, buffer offset of the strip's first
/// pixel). Returns the number of taps per source.
fn fill_window<M: Micro>(srcs: &[QSource<'_>], pl: &Plan, st: &Strip<'_>, buf: &mut [M::E], taps: &mut [[(usize, usize); MAX_TAPS]; 2]) -> [usize; 2] {
    let (ncols, col0, w) = (st.ncols, st.col0, pl.w);
    let (nky, nkx) = (st.kys.len(), st.kxs.len());
    let mut base = 0;
    let mut ntaps = [0usize; 2];
    let mut ci_off = 0;
    for (si, x) in srcs.iter().enumerate() {
        let cp = pl.cpad[si];
        let zp = M::enc(x.zero_point as i8); // in range: checked by the plan
        let ch = x.channels;
        for (r, &(ky, iy)) in st.kys.iter().enumerate() {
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
            for (t, &(kx, ix0)) in st.kxs.iter().enumerate() {
                let col = (ix0 - st.ix_min) as usize;
                taps[si][r * nkx + t] = ((ky * pl.k + kx) * pl.cin_total + ci_off, base + (r * ncols + col) * cp);
            }
        }
        ntaps[si] = nky * nkx;
        base += nky * ncols * cp;
        ci_off += x.channels;
    }
    ntaps
}

/// Where a strip's tiles go: output row `oy` (band row `oy - y0`), class `(cy, cx)` and the strip's
/// first pixel `j0` within the class, with `nj` pixels.
struct StripOut {
    oy: usize,
    y0: usize,
    cy: usize,
    cx: usize,
    j0: usize,
    nj: usize,
    /// Output columns from one pixel of the class to the next.
    dox: usize,
}

/// Runs the micro-kernel over every tile (pixels by channel block) of a filled strip, adds the
/// class constants and emits each pixel's sums.
#[allow(clippy::too_many_arguments)]
fn strip_tiles<M: Micro>(
    m: M,
    srcs: &[QSource<'_>],
    pl: &Plan,
    weights: &[i8],
    buf: &[M::E],
    taps: &[[(usize, usize); MAX_TAPS]; 2],
    ntaps: [usize; 2],
    ext: &[i32],
    sums: &mut [Sums; 2],
    at: &StripOut,
    emit: &mut impl FnMut(usize, usize, usize, &[i32; CO_BLOCK], &[i32; CO_BLOCK]),
) -> Result<(), ShapeError> {
    let zeros = [0i32; CO_BLOCK];
    let mut co0 = pl.co_lo;
    while co0 < pl.co_hi {
        let (width, np) = M::shape(pl.co_hi - co0);
        let nco = width.min(pl.co_hi - co0);
        let mut jt = 0;
        while jt < at.nj {
            let npt = np.min(at.nj - jt);
            for (si, x) in srcs.iter().enumerate() {
                let e = &ext[pl.ext_index(si, at.cy, at.cx) + co0..][..nco];
                let sm = &mut sums[si];
                if ntaps[si] > 0 {
                    let t = Tile {
                        buf,
                        taps: &taps[si][..ntaps[si]],
                        pix0: jt * pl.cstep * pl.cpad[si],
                        pstep: pl.cstep * pl.cpad[si],
                        groups: pl.cpad[si] / M::GROUP,
                        cin: x.channels,
                        w: weights,
                        cout: pl.cout,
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
            let [s0, s1] = &*sums;
            for (jj, (r0, r1)) in s0.iter().zip(s1).take(npt).enumerate() {
                let ox = at.cx + (at.j0 + jt + jj) * at.dox;
                emit(((at.oy - at.y0) * pl.wo + ox) * pl.cout, co0, nco, r0, if srcs.len() > 1 { r1 } else { &zeros });
            }
            jt += npt;
        }
        co0 += nco;
    }
    Ok(())
}

/// Computes the per-source sums of an int8 conv (`transposed` false) or gathered transposed conv
/// over `srcs` (at most 2) for the band of output rows `y0 .. y0 + out_len / (Wo * Cout)` and calls
/// `emit(obase, co0, nco, sums_0, sums_1)` for every output pixel of the band and block of channels,
/// `obase = ((oy - y0) * Wo + ox) * Cout`, `sums_s[c]` the exact sum of source `s`
/// for channel `co0 + c` (as the reference defines it, without bias). Returns `Ok(false)`, having
/// emitted nothing, when the layer is outside this engine's limits (the caller then runs the
/// reference).
///
/// Its steps, each its own function: the [`Plan`] (limits), the [`class_constants`], and per
/// output row, column class and strip of pixels, [`fill_window`] then [`strip_tiles`].
#[allow(clippy::too_many_arguments)]
pub(crate) fn conv_sums<M: Micro>(
    m: M,
    srcs: &[QSource<'_>],
    g: &ConvGeometry,
    transposed: bool,
    weights: &[i8],
    y0: usize,
    out_len: usize,
    work: &mut Work<'_>,
    mut emit: impl FnMut(usize, usize, usize, &[i32; CO_BLOCK], &[i32; CO_BLOCK]),
) -> Result<bool, ShapeError> {
    let Work { raw, ext, ts, sums } = work;
    let buf_len = raw.len() / core::mem::size_of::<M::E>();
    let Some(pl) = Plan::new(m, srcs, g, transposed, weights, y0, out_len, buf_len)? else { return Ok(false) };
    let Ok(buf) = bytemuck::try_cast_slice_mut::<u8, M::E>(raw) else { return Ok(false) };
    class_constants(m, srcs, &pl, weights, ext, ts);

    for s in sums.iter_mut() {
        *s = [[0; CO_BLOCK]; MAX_NP];
    }
    let mut taps = [[(0usize, 0usize); MAX_TAPS]; 2];
    let (wo, cstep) = (pl.wo, pl.cstep);
    for oy in y0..y0 + pl.rows {
        let cy = if transposed { oy % pl.s } else { 0 };
        let (kys, nky) = row_taps(&pl, oy);
        for cx in 0..pl.ncls.min(wo) {
            // Output columns of this class: ox = cx + dox * j.
            let dox = if transposed { pl.s } else { 1 };
            let npx = (wo - cx).div_ceil(dox);
            let (kxs, nkx) = column_taps(&pl, cx);
            let (ix_min, ix_max) = if nkx == 0 { (0, 0) } else { kxs[..nkx].iter().fold((isize::MAX, isize::MIN), |(a, b), &(_, ix)| (a.min(ix), b.max(ix))) };
            let kspan = (ix_max - ix_min) as usize + 1;
            // Pixels per strip: nky * (kspan + (nj - 1) * cstep) * cpad_sum <= cap.
            let cols = pl.cap / (nky.max(1) * pl.cpad_sum);
            if cols < kspan {
                return Err(ShapeError); // excluded by the plan's size check
            }
            let nj_max = ((cols - kspan) / cstep + 1).min(npx);
            let mut j0 = 0;
            while j0 < npx {
                let nj = nj_max.min(npx - j0);
                let st = Strip { kys: &kys[..nky], kxs: &kxs[..nkx], ix_min, ncols: kspan + (nj - 1) * cstep, col0: ix_min + (j0 * cstep) as isize };
                let ntaps = fill_window::<M>(srcs, &pl, &st, buf, &mut taps);
                let at = StripOut { oy, y0, cy, cx, j0, nj, dox };
                strip_tiles(m, srcs, &pl, weights, buf, &taps, ntaps, ext, sums, &at, &mut emit)?;
                j0 += nj;
            }
        }
    }
    Ok(true)
}

/// One pass of the driver over the channels `m.co_range(Cout)` of a conv band; `Ok(false)`, having
/// written nothing, when the layer is outside the engine's limits (the caller runs the reference).
#[allow(clippy::too_many_arguments)]
pub(crate) fn conv2d_pass<M: Micro>(m: M, src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8], work: &mut Work<'_>) -> Result<bool, ShapeError> {
    ensure(params.len() == g.cout * CONV_PARAMS)?;
    ensure(!matches!(g.act, Activation::Sigmoid | Activation::Tanh))?;
    let n = out.len();
    let act = g.act;
    let mut rq = ConvRq::new(act, zp_out);
    let done = conv_sums(m, &[src], g, transposed, weights, y0, n, work, |obase, co0, nco, s0, _| {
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

/// As [`conv2d_pass`], for a band of a ConvLSTM's gate conv.
#[allow(clippy::too_many_arguments)]
pub(crate) fn lstm_gates_pass<M: Micro>(m: M, x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, gates: &mut [i16], work: &mut Work<'_>) -> Result<bool, ShapeError> {
    let channels = h.channels;
    ensure(channels > 0 && params.len() == (4 * channels + 1) * LSTM_PARAMS)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 4 * channels, act: Activation::None };
    let n = gates.len();
    let mut rq = GateRq::new();
    let done = conv_sums(m, &[x, h], &g, false, weights, y0, n, work, |obase, co0, nco, s0, s1| {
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

/// As [`conv2d_pass`], for a band of the disparity head.
#[allow(clippy::too_many_arguments)]
fn disparity_pass<M: Micro>(m: M, x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, out: &mut [i16], work: &mut Work<'_>) -> Result<bool, ShapeError> {
    ensure(params.len() == 3)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 1, act: Activation::None };
    let n = out.len();
    conv_sums(m, &[x], &g, false, weights, y0, n, work, |obase, _, _, s0, _| {
        out[obase] = int8::disparity_output(params, s0[0] as i64);
    })
}

// ---------------------------------------------------------------------------------------------
// One entry per op for every tier (docs/kernels.md section 1): an [`Engine`] plans the passes of a
// band and makes their micro-kernels; a [`Band`] runs one pass of the driver with any of them.

/// What an engine sees of a layer band when it plans its passes.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) struct LayerShape<'a> {
    /// The sources (1, or 2 for a gate conv: x then h).
    pub(crate) srcs: &'a [QSource<'a>],
    /// Kernel size K and stride.
    pub(crate) kernel: usize,
    pub(crate) stride: usize,
    /// Output channels.
    pub(crate) cout: usize,
    /// A transposed conv.
    pub(crate) transposed: bool,
    /// Elements of the band's output.
    pub(crate) out_len: usize,
}

impl LayerShape<'_> {
    /// The shape the blob's packed weights of this layer have ([`PackShape::new`] of its kernel,
    /// output channels and sources), or `None` for a layer no packing describes.
    #[cfg_attr(not(any(target_arch = "x86_64", target_arch = "aarch64")), allow(dead_code))]
    pub(crate) fn pack_shape(&self) -> Option<PackShape> {
        let channels: [usize; 2] = core::array::from_fn(|i| self.srcs.get(i).map_or(0, |x| x.channels));
        PackShape::new(self.kernel, self.cout, &channels[..self.srcs.len().min(2)])
    }
}

/// A band of one layer that the driver computes, pass by pass, with any micro-kernel.
pub(crate) trait Band {
    /// One pass of the driver with `m` over the band's channels `m.co_range(Cout)`, its buffers
    /// carved from `scratch` ([`DRIVER_SCRATCH`] bytes); `Ok(false)`, having written nothing, when
    /// the layer is outside the driver's limits.
    fn pass<M: Micro>(&mut self, m: M, scratch: &mut [u8]) -> Result<bool, ShapeError>;
}

/// An ISA's engine: the proof that the CPU runs it and the way it splits a band into passes.
pub(crate) trait Engine: Copy {
    /// The engine, when this CPU runs its ISA.
    fn new() -> Option<Self>;
    /// Runs every pass of `band` (weights `weights`, the blob's packed copy `packed` where it has
    /// one), its buffers in `scratch`; `Ok(false)` when the band is outside the engine's limits
    /// (the caller runs the reference, which rewrites the whole band).
    fn run(self, layer: &LayerShape<'_>, weights: &[i8], packed: Option<&[i8]>, scratch: &mut [u8], band: &mut impl Band) -> Result<bool, ShapeError>;
}

struct ConvBand<'l, 'o> {
    l: &'l ConvLayer<'l>,
    y0: usize,
    out: &'o mut [i8],
}

impl Band for ConvBand<'_, '_> {
    fn pass<M: Micro>(&mut self, m: M, scratch: &mut [u8]) -> Result<bool, ShapeError> {
        let l = self.l;
        conv2d_pass(m, l.src, &l.geometry, l.transposed, l.weights, l.params, l.zp_out, self.y0, self.out, &mut Work::carve(scratch)?)
    }
}

struct GateBand<'l, 'o> {
    l: &'l GateLayer<'l>,
    y0: usize,
    gates: &'o mut [i16],
}

impl Band for GateBand<'_, '_> {
    fn pass<M: Micro>(&mut self, m: M, scratch: &mut [u8]) -> Result<bool, ShapeError> {
        let l = self.l;
        lstm_gates_pass(m, l.x, l.h, l.hw, l.kernel, l.weights, l.params, self.y0, self.gates, &mut Work::carve(scratch)?)
    }
}

struct DisparityBand<'l, 'o> {
    l: &'l DisparityLayer<'l>,
    y0: usize,
    out: &'o mut [i16],
}

impl Band for DisparityBand<'_, '_> {
    fn pass<M: Micro>(&mut self, m: M, scratch: &mut [u8]) -> Result<bool, ShapeError> {
        let l = self.l;
        disparity_pass(m, l.x, l.hw, l.kernel, l.weights, l.params, self.y0, self.out, &mut Work::carve(scratch)?)
    }
}

/// The conv entry of a tier on engine `E` ([`crate::kernels::tier::ConvRows`]): the reference's
/// contract and bits, the reference itself where the CPU lacks the ISA or the layer is outside the
/// engine's limits.
pub(crate) fn conv_rows<E: Engine>(l: &ConvLayer<'_>, y0: usize, out: &mut [i8], scratch: &mut [u8]) -> Result<(), ShapeError> {
    if let Some(e) = E::new() {
        let g = &l.geometry;
        let srcs = [l.src];
        let shape = LayerShape { srcs: &srcs, kernel: g.kernel, stride: g.stride, cout: g.cout, transposed: l.transposed, out_len: out.len() };
        if e.run(&shape, l.weights, l.packed, scratch, &mut ConvBand { l, y0, out: &mut *out })? {
            return Ok(());
        }
    }
    int8::conv_rows(l, y0, out, scratch)
}

/// The ConvLSTM gate entry of a tier on engine `E` ([`crate::kernels::tier::GateRows`]), as
/// [`conv_rows`].
pub(crate) fn gate_rows<E: Engine>(l: &GateLayer<'_>, y0: usize, gates: &mut [i16], scratch: &mut [u8]) -> Result<(), ShapeError> {
    if let Some(e) = E::new() {
        let srcs = [l.x, l.h];
        let shape = LayerShape { srcs: &srcs, kernel: l.kernel, stride: 1, cout: 4 * l.h.channels, transposed: false, out_len: gates.len() };
        if e.run(&shape, l.weights, l.packed, scratch, &mut GateBand { l, y0, gates: &mut *gates })? {
            return Ok(());
        }
    }
    int8::gate_rows(l, y0, gates, scratch)
}

/// The disparity-head entry of a tier on engine `E` ([`crate::kernels::tier::DisparityRows`]), as
/// [`conv_rows`].
pub(crate) fn disparity_rows<E: Engine>(l: &DisparityLayer<'_>, y0: usize, out: &mut [i16], scratch: &mut [u8]) -> Result<(), ShapeError> {
    if let Some(e) = E::new() {
        let srcs = [l.x];
        let shape = LayerShape { srcs: &srcs, kernel: l.kernel, stride: 1, cout: 1, transposed: false, out_len: out.len() };
        if e.run(&shape, l.weights, None, scratch, &mut DisparityBand { l, y0, out: &mut *out })? {
            return Ok(());
        }
    }
    int8::disparity_rows(l, y0, out, scratch)
}
