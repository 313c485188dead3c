//! int8 reference kernels (docs/numerics.md, section 4, is the specification).
//!
//! Activations are int8 with a per-tensor `(scale, zero_point)`, weights int8 in [-127, 127]
//! (symmetric, per output channel, the scales folded into the multipliers), biases int32 with the
//! input zero point folded in. Sums are exact integers (taken in i64 here, which equals the contract's
//! int32 whenever the quantizer's overflow proof holds), so the order of accumulation is free.
//! Requantization is the single-rounding `(acc * M + 2^(30 - shift)) >> (31 - shift)`; sigmoid and
//! tanh come from one 256-entry Q0.15 table with linear interpolation. ConvLSTM gates are int16 Q3.12,
//! the cell state int16 at 2^-k.

use super::conv::ConvGeometry;
use super::{ensure, ShapeError};
use crate::layer::Activation;

/// A requantization multiplier: the real multiplier `m = m * 2^(shift - 31)` with `m` in
/// [2^30, 2^31) and `shift` in [-31, 30], or exactly zero as `m = 0, shift = 0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Multiplier {
    /// The integer multiplier, in [2^30, 2^31) (or 0).
    pub m: i32,
    /// The exponent: the result is shifted right by `31 - shift`, in [1, 62].
    pub shift: i32,
}

impl Multiplier {
    /// Whether the pair is one the contract allows.
    pub const fn is_valid(&self) -> bool {
        (self.m == 0 && self.shift == 0) || (self.m >= 1 << 30 && self.shift >= -31 && self.shift <= 30)
    }

    /// The multiplier of a real `m >= 0` (f64, as the quantizer derives it): `m = f * 2^e`,
    /// `f` in [0.5, 1), `M = round_half_away(f * 2^31)` (2^31 becomes 2^30 with `e + 1`), `shift = e`.
    /// `None` when `m` is negative, not finite, or its exponent falls outside [-31, 30].
    pub fn from_real(m: f64) -> Option<Multiplier> {
        if !m.is_finite() || m < 0.0 {
            return None;
        }
        if m == 0.0 {
            return Some(Multiplier { m: 0, shift: 0 });
        }
        // frexp without libm: scale by powers of two (exact) until f is in [0.5, 1).
        let (mut f, mut e) = (m, 0i32);
        while f >= 1.0 {
            f *= 0.5;
            e += 1;
        }
        while f < 0.5 {
            f *= 2.0;
            e -= 1;
            if e < -200 {
                return None;
            }
        }
        let scaled = f * (1u64 << 31) as f64;
        let mut q = (scaled + 0.5) as i64; // positive, so truncation after + 0.5 rounds half away
        if q == 1i64 << 31 {
            q = 1 << 30;
            e += 1;
        }
        let out = Multiplier { m: q as i32, shift: e };
        out.is_valid().then_some(out)
    }

    /// Reads a pair from a parameter table row (`[m, shift]`).
    pub fn from_pair(m: i32, shift: i32) -> Multiplier {
        Multiplier { m, shift }
    }
}

/// `(acc * M + 2^(30 - shift)) >> (31 - shift)`: round to nearest, ties toward +infinity, one
/// rounding. Exact for any `acc` (computed in i128); an invalid multiplier gives 0.
#[inline]
pub fn requant(acc: i64, mul: Multiplier) -> i64 {
    if !mul.is_valid() {
        return 0;
    }
    let r = (31 - mul.shift) as u32; // 1..=62
    let v = (acc as i128) * (mul.m as i128) + (1i128 << (r - 1));
    (v >> r) as i64
}

/// Clamps to int8.
#[inline]
pub fn sat8(v: i64) -> i8 {
    v.clamp(-128, 127) as i8
}

/// Clamps to int16.
#[inline]
pub fn sat16(v: i64) -> i16 {
    v.clamp(-32768, 32767) as i16
}

/// `(v + 2^(n-1)) >> n` for n >= 1 (round half up); `v` for n = 0.
#[inline]
pub fn rshift(v: i64, n: u32) -> i64 {
    if n == 0 {
        v
    } else {
        (v + (1i64 << (n - 1))) >> n
    }
}

/// `T[i] = round_half_away(sigmoid(i / 24) * 32768)`, clamped to 32767: sigmoid in Q0.15 at 1/24
/// steps over [0, 10.625].
pub const SIGMOID_TABLE: [i16; 256] = [
    16384, 16725, 17066, 17407, 17746, 18085, 18421, 18757, 19090, 19420, 19749, 20074, 20397, 20716, 21032, 21344,
    21652, 21956, 22255, 22551, 22841, 23127, 23408, 23684, 23955, 24221, 24482, 24737, 24987, 25231, 25471, 25704,
    25932, 26155, 26372, 26584, 26790, 26991, 27187, 27377, 27562, 27742, 27917, 28086, 28251, 28411, 28566, 28716,
    28862, 29003, 29140, 29272, 29400, 29524, 29644, 29759, 29871, 29979, 30084, 30185, 30282, 30376, 30467, 30555,
    30639, 30721, 30799, 30875, 30948, 31018, 31086, 31151, 31214, 31274, 31333, 31389, 31443, 31495, 31545, 31593,
    31639, 31684, 31727, 31768, 31807, 31846, 31882, 31917, 31951, 31984, 32015, 32045, 32074, 32102, 32128, 32154,
    32179, 32202, 32225, 32247, 32268, 32288, 32307, 32326, 32344, 32361, 32377, 32393, 32408, 32423, 32436, 32450,
    32463, 32475, 32487, 32498, 32509, 32520, 32530, 32539, 32549, 32558, 32566, 32574, 32582, 32590, 32597, 32604,
    32611, 32617, 32623, 32629, 32635, 32640, 32645, 32650, 32655, 32660, 32664, 32668, 32672, 32676, 32680, 32684,
    32687, 32690, 32693, 32696, 32699, 32702, 32705, 32707, 32710, 32712, 32715, 32717, 32719, 32721, 32723, 32725,
    32726, 32728, 32730, 32731, 32733, 32734, 32736, 32737, 32738, 32739, 32741, 32742, 32743, 32744, 32745, 32746,
    32747, 32747, 32748, 32749, 32750, 32751, 32751, 32752, 32753, 32753, 32754, 32754, 32755, 32756, 32756, 32757,
    32757, 32757, 32758, 32758, 32759, 32759, 32759, 32760, 32760, 32760, 32761, 32761, 32761, 32762, 32762, 32762,
    32762, 32763, 32763, 32763, 32763, 32763, 32764, 32764, 32764, 32764, 32764, 32764, 32765, 32765, 32765, 32765,
    32765, 32765, 32765, 32765, 32766, 32766, 32766, 32766, 32766, 32766, 32766, 32766, 32766, 32766, 32766, 32766,
    32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767, 32767,
];

/// Table position of `a * step` with `n` fraction bits (`n` >= 9), interpolated linearly: Q0.15.
#[inline]
fn lookup(a: i64, step: i64, n: u32) -> i64 {
    let u = a * step;
    let i = (u >> n) as usize;
    if i >= 255 {
        return SIGMOID_TABLE[255] as i64;
    }
    let frac = (u >> (n - 9)) & 511;
    let (t0, t1) = (SIGMOID_TABLE[i] as i64, SIGMOID_TABLE[i + 1] as i64);
    t0 + (((t1 - t0) * frac + 256) >> 9)
}

/// sigmoid of an int16 `q` with `n` fraction bits (9 <= n <= 15; others are clamped into that
/// range), Q0.15 in [1, 32767].
#[inline]
pub fn sigmoid_q(q: i16, n: u32) -> i16 {
    let n = n.clamp(9, 15);
    let s = lookup((q as i64).abs(), 24, n);
    (if q >= 0 { s } else { 32768 - s }) as i16
}

/// tanh of an int16 `q` with `n` fraction bits (9 <= n <= 15), as `2 * sigmoid(2x) - 1`, Q0.15 in
/// [-32766, 32766].
#[inline]
pub fn tanh_q(q: i16, n: u32) -> i16 {
    let n = n.clamp(9, 15);
    let t = 2 * lookup((q as i64).abs(), 48, n) - 32768;
    (if q >= 0 { t } else { -t }) as i16
}

/// One int8 input of a convolution: `[H, W, channels]` with its zero point.
#[derive(Clone, Copy, Debug)]
pub struct QSource<'a> {
    /// The elements, `[H, W, channels]`.
    pub data: &'a [i8],
    /// Channels of this source.
    pub channels: usize,
    /// The integer that stands for 0.0 (the padding value).
    pub zero_point: i32,
}

/// The shape checks every int8 conv engine runs first: each source is `[H, W, channels]`, stride and
/// kernel nonzero, at most two sources, `weights` `[K, K, Cin, Cout]`, `out_len` `Ho * Wo * Cout`.
/// Returns Cin (the sum of the sources' channels).
pub(crate) fn check(srcs: &[QSource<'_>], g: &ConvGeometry, weights: &[i8], out_len: usize) -> Result<usize, ShapeError> {
    let (cin, _) = check_rows(srcs, g, weights, 0, out_len)?;
    ensure(out_len == g.out_hw.0 * g.out_hw.1 * g.cout)?;
    Ok(cin)
}

/// [`check`] for a band of output rows: `out_len` is a whole number of output rows `[Wo, Cout]` and
/// the band `y0 .. y0 + rows` lies inside `Ho`. Returns (Cin, rows).
pub(crate) fn check_rows(srcs: &[QSource<'_>], g: &ConvGeometry, weights: &[i8], y0: usize, out_len: usize) -> Result<(usize, usize), ShapeError> {
    let (h, w) = g.in_hw;
    let cin: usize = srcs.iter().map(|s| s.channels).sum();
    for s in srcs {
        ensure(s.data.len() == h * w * s.channels)?;
    }
    ensure(g.stride > 0 && g.kernel > 0 && srcs.len() <= 2)?;
    ensure(weights.len() == g.kernel * g.kernel * cin * g.cout)?;
    let row = g.out_hw.1 * g.cout;
    let rows = out_len.checked_div(row).unwrap_or(0);
    ensure(rows * row == out_len && y0.checked_add(rows).is_some_and(|e| e <= g.out_hw.0))?;
    Ok((cin, rows))
}

/// The integer sums of a conv (`transposed` false) or a gathered transposed conv (true), per
/// source: calls `emit(index, co, [sum over source 0, sum over source 1])` for every output element
/// (`index` into `[Ho, Wo, Cout]`), each sum over all K x K taps and the source's channels of
/// `x' * w`, `x'` the input integer inside the input and the source's zero point outside (or where a
/// transposed tap reads no input pixel). Biases are not included.
pub fn conv_sums_i8(
    srcs: &[QSource<'_>],
    g: &ConvGeometry,
    transposed: bool,
    weights: &[i8],
    out_len: usize,
    emit: impl FnMut(usize, usize, [i64; 2]),
) -> Result<(), ShapeError> {
    check(srcs, g, weights, out_len)?;
    conv_sums_i8_rows(srcs, g, transposed, weights, 0, out_len, emit)
}

/// [`conv_sums_i8`] for the band of output rows `y0 .. y0 + out_len / (Wo * Cout)`: `index` is into
/// the band (`[rows, Wo, Cout]`).
pub fn conv_sums_i8_rows(
    srcs: &[QSource<'_>],
    g: &ConvGeometry,
    transposed: bool,
    weights: &[i8],
    y0: usize,
    out_len: usize,
    mut emit: impl FnMut(usize, usize, [i64; 2]),
) -> Result<(), ShapeError> {
    let (cin, rows) = check_rows(srcs, g, weights, y0, out_len)?;
    let (h, w) = g.in_hw;
    let wo = g.out_hw.1;
    let (k, s, p, cout) = (g.kernel, g.stride, g.pad, g.cout);
    let at = |o: usize, kk: usize, n: usize| -> Option<usize> {
        if transposed {
            let t = (o + p).checked_sub(kk)?;
            (t % s == 0 && t / s < n).then_some(t / s)
        } else {
            (o * s + kk).checked_sub(p).filter(|&v| v < n)
        }
    };
    for oy in y0..y0 + rows {
        for ox in 0..wo {
            for co in 0..cout {
                let mut sums = [0i64; 2];
                for ky in 0..k {
                    let iy = at(oy, ky, h);
                    for kx in 0..k {
                        let ix = at(ox, kx, w);
                        let tap = (ky * k + kx) * cin;
                        let mut ci = 0;
                        for (si, src) in srcs.iter().enumerate() {
                            for c in 0..src.channels {
                                let xv = match (iy, ix) {
                                    (Some(iy), Some(ix)) => src.data[(iy * w + ix) * src.channels + c] as i64,
                                    _ => src.zero_point as i64,
                                };
                                sums[si] += xv * weights[(tap + ci) * cout + co] as i64;
                                ci += 1;
                            }
                        }
                    }
                }
                emit(((oy - y0) * wo + ox) * cout + co, co, sums);
            }
        }
    }
    Ok(())
}

/// Columns of a conv's parameter table row: bias, M, shift, M_neg, shift_neg.
pub const CONV_PARAMS: usize = 5;

/// The output step of an int8 conv (docs/numerics.md 4.3): `acc` already includes the bias;
/// `row` is the layer's `[bias, M, shift, M_neg, shift_neg]`.
#[inline]
pub fn conv_output(acc: i64, row: &[i32], act: Activation, zp_out: i32) -> i8 {
    let pos = Multiplier::from_pair(row[1], row[2]);
    let neg = Multiplier::from_pair(row[3], row[4]);
    let mul = if matches!(act, Activation::LeakyRelu(_)) && acc < 0 { neg } else { pos };
    let v = zp_out as i64 + requant(acc, mul);
    let lo = if act == Activation::Relu { (zp_out as i64).max(-128) } else { -128 };
    v.clamp(lo, 127) as i8
}

/// int8 conv (`transposed` false) or transposed conv (true, cropped to `g.out_hw`) with fused
/// activation (none, ReLU, LeakyReLU): `out = clamp(zp_out + requant(bias + sums, M or M_neg))`.
/// `params` is `[Cout, 5]` (bias, M, shift, M_neg, shift_neg), `weights` `[K, K, Cin, Cout]`.
pub fn conv2d_i8(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, out: &mut [i8]) -> Result<(), ShapeError> {
    check(&[src], g, weights, out.len())?;
    conv2d_i8_rows(src, g, transposed, weights, params, zp_out, 0, out)
}

/// [`conv2d_i8`] for the band of output rows `y0 .. y0 + out.len() / (Wo * Cout)`, `out` the band
/// (`[rows, Wo, Cout]`). Bands of one layer may run in any order or at the same time.
#[allow(clippy::too_many_arguments)]
pub fn conv2d_i8_rows(src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    ensure(params.len() == g.cout * CONV_PARAMS)?;
    ensure(!matches!(g.act, Activation::Sigmoid | Activation::Tanh))?;
    let n = out.len();
    conv_sums_i8_rows(&[src], g, transposed, weights, y0, n, |i, co, sums| {
        let row = &params[co * CONV_PARAMS..(co + 1) * CONV_PARAMS];
        out[i] = conv_output(row[0] as i64 + sums[0], row, g.act, zp_out);
    })
}

/// Columns of a ConvLSTM's parameter table row.
pub const LSTM_PARAMS: usize = 6;

/// What an int8 ConvLSTM step saturated: cell-state elements clamped to int16 this step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LstmStats {
    /// Elements of c' that were clamped.
    pub cell_saturations: u32,
}

/// One int8 ConvLSTM step (docs/numerics.md 4.6): the gate conv over `[x, h]` with the two parts
/// requantized separately to Q3.12 and added with saturation into `gates` (`[H, W, 4C]` int16), then
/// in place `c' = sat16(rshift(f * c, 15) + rshift(i * j, 30 - k))` (c int16 at 2^-k) and
/// `h' = sat8(zp_h + requant(o * tanh(c'), M_o))`. `params` is `[4C + 1, 6]`: rows below 4C
/// `bias_x, M_x, shift_x, bias_h, M_h, shift_h`; row 4C `M_o, shift_o, k, 0, 0, 0`.
#[allow(clippy::too_many_arguments)]
pub fn conv_lstm_i8(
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
    conv_lstm_i8_using(x, h, zp_h, c, channels, hw, params, gates, |x, h, gates| {
        lstm_gates_i8_rows(x, h, hw, kernel, weights, params, 0, gates)
    })
}

/// [`conv_lstm_i8`] with the gate conv given as `gate_conv(x, h, gates)` (all rows from row 0):
/// the shape checks, then the gate conv, then [`lstm_finish`]. The fast tiers pass their own gate
/// conv, which must return the reference's bits.
#[allow(clippy::too_many_arguments)]
pub fn conv_lstm_i8_using(
    x: QSource<'_>,
    h: &mut [i8],
    zp_h: i32,
    c: &mut [i16],
    channels: usize,
    hw: (usize, usize),
    params: &[i32],
    gates: &mut [i16],
    gate_conv: impl FnOnce(QSource<'_>, QSource<'_>, &mut [i16]) -> Result<(), ShapeError>,
) -> Result<LstmStats, ShapeError> {
    let pixels = hw.0 * hw.1;
    ensure(channels > 0 && h.len() == pixels * channels && c.len() == h.len() && gates.len() == 4 * h.len())?;
    ensure(params.len() == (4 * channels + 1) * LSTM_PARAMS)?;
    gate_conv(x, QSource { data: &*h, channels, zero_point: zp_h }, gates)?;
    lstm_finish(gates, h, zp_h, c, channels, params)
}

/// The gate conv of [`conv_lstm_i8`] for the band of rows `y0 .. y0 + gates.len() / (W * 4C)`:
/// `gates` is the band of the `[H, W, 4C]` Q3.12 gates, `h` the whole state `[H, W, C]` (read only)
/// with its zero point. Bands may run in any order or at the same time.
#[allow(clippy::too_many_arguments)]
pub fn lstm_gates_i8_rows(x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    let channels = h.channels;
    ensure(channels > 0 && params.len() == (4 * channels + 1) * LSTM_PARAMS)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 4 * channels, act: Activation::None };
    let n = gates.len();
    conv_sums_i8_rows(&[x, h], &g, false, weights, y0, n, |i, co, sums| {
        gates[i] = lstm_gate(&params[co * LSTM_PARAMS..(co + 1) * LSTM_PARAMS], sums[0], sums[1]);
    })
}

/// One Q3.12 gate of the int8 ConvLSTM (docs/numerics.md 4.6) from the two sums of its gate conv
/// (without biases): `sat16(sat16(requant(bias_x + sum_x, M_x)) + sat16(requant(bias_h + sum_h, M_h)))`,
/// `row` the channel's `[bias_x, M_x, shift_x, bias_h, M_h, shift_h]`.
#[inline]
pub fn lstm_gate(row: &[i32], sum_x: i64, sum_h: i64) -> i16 {
    let gx = sat16(requant(row[0] as i64 + sum_x, Multiplier::from_pair(row[1], row[2])));
    let gh = sat16(requant(row[3] as i64 + sum_h, Multiplier::from_pair(row[4], row[5])));
    sat16(gx as i64 + gh as i64)
}

/// The part of [`conv_lstm_i8`] after the gate conv: reads the cell exponent `k` and the output
/// multiplier from the table's last row (`k` outside [9, 14] is a [`ShapeError`]) and runs
/// [`lstm_update_i8`]. `params` is the whole `[4C + 1, 6]` table.
pub fn lstm_finish(gates: &[i16], h: &mut [i8], zp_h: i32, c: &mut [i16], channels: usize, params: &[i32]) -> Result<LstmStats, ShapeError> {
    let last = params.get(4 * channels * LSTM_PARAMS..).filter(|r| r.len() >= 3).ok_or(ShapeError)?;
    let k = last[2];
    ensure((9..=14).contains(&k))?;
    lstm_update_i8(gates, h, zp_h, c, channels, k as u32, Multiplier::from_pair(last[0], last[1]))
}

/// One output of the int8 disparity head from its conv sum (without bias): `params` is
/// `[bias, M, shift]`; `sigmoid_q(sat16(requant(bias + sum, M)), 12)`, Q0.15.
#[inline]
pub fn disparity_output(params: &[i32], sum: i64) -> i16 {
    sigmoid_q(sat16(requant(params[0] as i64 + sum, Multiplier::from_pair(params[1], params[2]))), 12)
}

/// The elementwise half of the int8 cell: gates `[P, 4C]` Q3.12 (order i, j, f, o), `c` `[P, C]`
/// int16 at 2^-k (9 <= k <= 14), `h` `[P, C]` int8 with zero point `zp_h`, updated in place.
pub fn lstm_update_i8(gates: &[i16], h: &mut [i8], zp_h: i32, c: &mut [i16], channels: usize, k: u32, mul_o: Multiplier) -> Result<LstmStats, ShapeError> {
    ensure(channels > 0 && h.len() == c.len() && gates.len() == 4 * h.len() && h.len().is_multiple_of(channels))?;
    ensure((9..=14).contains(&k))?;
    let mut stats = LstmStats::default();
    let rows = gates.chunks_exact(4 * channels).zip(h.chunks_exact_mut(channels)).zip(c.chunks_exact_mut(channels));
    for ((g, hp), cp) in rows {
        for ch in 0..channels {
            let i = sigmoid_q(g[ch], 12) as i64;
            let j = tanh_q(g[channels + ch], 12) as i64;
            let f = sigmoid_q(g[2 * channels + ch], 12) as i64;
            let o = sigmoid_q(g[3 * channels + ch], 12) as i64;
            let cn = rshift(f * cp[ch] as i64, 15) + rshift(i * j, 30 - k);
            let cs = sat16(cn);
            if cs as i64 != cn {
                stats.cell_saturations += 1;
            }
            cp[ch] = cs;
            let p = o * tanh_q(cs, k) as i64;
            hp[ch] = sat8(zp_h as i64 + requant(p, mul_o));
        }
    }
    Ok(stats)
}

/// int8 disparity head (docs/numerics.md 4.5): the conv sum plus bias, requantized to Q3.12
/// (`params` `[bias, M, shift]`), then sigmoid in Q0.15 into the int16 disparity `[H, W]` (the
/// tensor's scale and zero point carry the affine a, b).
pub fn disparity_head_i8(x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], out: &mut [i16]) -> Result<(), ShapeError> {
    ensure(out.len() == hw.0 * hw.1)?;
    disparity_head_i8_rows(x, hw, kernel, weights, params, 0, out)
}

/// [`disparity_head_i8`] for the band of rows `y0 .. y0 + out.len() / W`, `out` the band.
pub fn disparity_head_i8_rows(x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, out: &mut [i16]) -> Result<(), ShapeError> {
    ensure(params.len() == 3)?;
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 1, act: Activation::None };
    let n = out.len();
    conv_sums_i8_rows(&[x], &g, false, weights, y0, n, |i, _, sums| {
        out[i] = disparity_output(params, sums[0]);
    })
}

/// int8 concat (docs/numerics.md 4.1): per pixel the channels of `a` then those of `b`, each
/// requantized onto the output's grid, `y = sat8(zp_out + requant(x - zp_x, M_x))`; `params` is
/// `[2, 2]`: `M, shift` of `a`, then of `b`. Equal parameters (`M = 2^30, shift = 1`) copy exactly.
pub fn concat_i8(a: QSource<'_>, b: QSource<'_>, pixels: usize, params: &[i32], zp_out: i32, out: &mut [i8]) -> Result<(), ShapeError> {
    let (ca, cb) = (a.channels, b.channels);
    ensure(a.data.len() == pixels * ca && b.data.len() == pixels * cb && out.len() == pixels * (ca + cb) && params.len() == 4)?;
    let (ma, mb) = (Multiplier::from_pair(params[0], params[1]), Multiplier::from_pair(params[2], params[3]));
    for p in 0..pixels {
        let row = &mut out[p * (ca + cb)..(p + 1) * (ca + cb)];
        let (ra, rb) = row.split_at_mut(ca);
        for (o, &x) in ra.iter_mut().zip(&a.data[p * ca..(p + 1) * ca]) {
            *o = sat8(zp_out as i64 + requant(x as i64 - a.zero_point as i64, ma));
        }
        for (o, &x) in rb.iter_mut().zip(&b.data[p * cb..(p + 1) * cb]) {
            *o = sat8(zp_out as i64 + requant(x as i64 - b.zero_point as i64, mb));
        }
    }
    Ok(())
}

/// int8 pose head (docs/numerics.md 4.5): per pixel the 1x1 conv sum plus bias (six channels),
/// summed over the pixels, requantized (`params` `[6, 3]`: bias, M, shift) into the int16 pose.
pub fn pose_head_i8(x: QSource<'_>, pixels: usize, weights: &[i8], params: &[i32], out: &mut [i16]) -> Result<(), ShapeError> {
    let cin = x.channels;
    ensure(pixels > 0 && cin > 0 && x.data.len() == pixels * cin && weights.len() == cin * 6 && params.len() == 18 && out.len() == 6)?;
    let mut sum = [0i64; 6];
    for px in x.data.chunks_exact(cin) {
        for (k, s) in sum.iter_mut().enumerate() {
            let mut acc = params[3 * k] as i64;
            for (ci, &v) in px.iter().enumerate() {
                acc += v as i64 * weights[ci * 6 + k] as i64;
            }
            *s += acc;
        }
    }
    for k in 0..6 {
        out[k] = sat16(requant(sum[k], Multiplier::from_pair(params[3 * k + 1], params[3 * k + 2])));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The layers the kernel tables run, as one argument each (docs/kernels.md section 1).

/// An int8 conv or transposed conv layer as every tier's conv entry reads it
/// ([`crate::kernels::tier::ConvRows`]): the contract of [`conv2d_i8`].
#[derive(Clone, Copy, Debug)]
pub struct ConvLayer<'a> {
    /// The input `[H, W, Cin]` with its zero point.
    pub src: QSource<'a>,
    /// Sizes, kernel, stride, padding, output channels and the fused activation.
    pub geometry: ConvGeometry,
    /// A transposed conv (cropped to `geometry.out_hw`) rather than a conv.
    pub transposed: bool,
    /// `[K, K, Cin, Cout]`.
    pub weights: &'a [i8],
    /// The blob's packed copy of `weights` (docs/kernels.md section 8), when it has one. The
    /// reference never reads it, so the bits never depend on it.
    pub packed: Option<&'a [i8]>,
    /// `[Cout, 5]`: bias, M, shift, M_neg, shift_neg.
    pub params: &'a [i32],
    /// The output's zero point.
    pub zp_out: i32,
}

/// An int8 ConvLSTM's gate conv as every tier's gate entry reads it
/// ([`crate::kernels::tier::GateRows`]): the contract of [`lstm_gates_i8_rows`].
#[derive(Clone, Copy, Debug)]
pub struct GateLayer<'a> {
    /// The cell's input `[H, W, Cx]`.
    pub x: QSource<'a>,
    /// The whole hidden state `[H, W, C]` (read only; `h.channels` is C).
    pub h: QSource<'a>,
    /// (H, W).
    pub hw: (usize, usize),
    /// The gate conv's kernel size K (stride 1, padding K / 2).
    pub kernel: usize,
    /// `[K, K, Cx + C, 4C]`.
    pub weights: &'a [i8],
    /// The blob's packed copy of `weights`, when it has one (as [`ConvLayer::packed`]).
    pub packed: Option<&'a [i8]>,
    /// `[4C + 1, 6]` (see [`conv_lstm_i8`]).
    pub params: &'a [i32],
}

/// An int8 disparity head as every tier's head entry reads it
/// ([`crate::kernels::tier::DisparityRows`]): the contract of [`disparity_head_i8`].
#[derive(Clone, Copy, Debug)]
pub struct DisparityLayer<'a> {
    /// The input `[H, W, Cin]`.
    pub x: QSource<'a>,
    /// (H, W), the output's size too.
    pub hw: (usize, usize),
    /// The kernel size K (stride 1, padding K / 2).
    pub kernel: usize,
    /// `[K, K, Cin, 1]`.
    pub weights: &'a [i8],
    /// `[bias, M, shift]`.
    pub params: &'a [i32],
}

/// The scalar tier's conv entry: [`conv2d_i8_rows`] of `l` for the band starting at output row
/// `y0`. Needs no scratch (`_scratch` may be empty).
pub fn conv_rows(l: &ConvLayer<'_>, y0: usize, out: &mut [i8], _scratch: &mut [u8]) -> Result<(), ShapeError> {
    conv2d_i8_rows(l.src, &l.geometry, l.transposed, l.weights, l.params, l.zp_out, y0, out)
}

/// The scalar tier's gate entry: [`lstm_gates_i8_rows`] of `l` for the band starting at row `y0`.
/// Needs no scratch.
pub fn gate_rows(l: &GateLayer<'_>, y0: usize, gates: &mut [i16], _scratch: &mut [u8]) -> Result<(), ShapeError> {
    lstm_gates_i8_rows(l.x, l.h, l.hw, l.kernel, l.weights, l.params, y0, gates)
}

/// The scalar tier's disparity entry: [`disparity_head_i8_rows`] of `l` for the band starting at
/// row `y0`. Needs no scratch.
pub fn disparity_rows(l: &DisparityLayer<'_>, y0: usize, out: &mut [i16], _scratch: &mut [u8]) -> Result<(), ShapeError> {
    disparity_head_i8_rows(l.x, l.hw, l.kernel, l.weights, l.params, y0, out)
}


#[cfg(test)]
mod tests {
    use super::*;

    fn next(x: &mut u32) -> u32 {
        *x ^= *x << 13;
        *x ^= *x >> 17;
        *x ^= *x << 5;
        *x
    }

    #[test]
    fn requant_rounds_once_ties_up() {
        let half = Multiplier::from_real(0.5).unwrap();
        assert_eq!(half, Multiplier { m: 1 << 30, shift: 0 });
        assert_eq!([requant(1, half), requant(-1, half), requant(3, half), requant(-3, half)], [1, 0, 2, -1]);
        assert_eq!(Multiplier::from_real(1.0).unwrap(), Multiplier { m: 1 << 30, shift: 1 });
        assert_eq!(Multiplier::from_real(0.75).unwrap(), Multiplier { m: 1_610_612_736, shift: 0 });
        assert_eq!(Multiplier::from_real(0.0).unwrap(), Multiplier { m: 0, shift: 0 });
        assert_eq!(requant(12345, Multiplier::default()), 0);
        assert!(Multiplier::from_real(-1.0).is_none() && Multiplier::from_real(f64::NAN).is_none());
        assert!(Multiplier::from_real(2f64.powi(31)).is_none() && Multiplier::from_real(2f64.powi(-40)).is_none());
        // Just below 1: f * 2^31 rounds to 2^31 and renormalizes.
        assert_eq!(Multiplier::from_real(1.0 - 1e-12).unwrap(), Multiplier { m: 1 << 30, shift: 1 });
        assert!(!Multiplier { m: 5, shift: 0 }.is_valid() && requant(7, Multiplier { m: 5, shift: 0 }) == 0);
        // Against f64 over many multipliers and accumulators: within half a step, ties upward.
        let mut s = 7u32;
        for _ in 0..20000 {
            let m = (next(&mut s) as f64 / u32::MAX as f64) * 2f64.powi((next(&mut s) % 40) as i32 - 30);
            let acc = (next(&mut s) as i32 >> (next(&mut s) % 31)) as i64;
            let Some(mul) = Multiplier::from_real(m) else { continue };
            let exact = acc as f64 * mul.m as f64 * 2f64.powi(mul.shift - 31);
            assert_eq!(requant(acc, mul), (exact + 0.5).floor() as i64, "acc {acc} m {m}");
            assert!((mul.m as f64 * 2f64.powi(mul.shift - 31) - m).abs() <= m * 2f64.powi(-30));
        }
    }

    #[test]
    fn sigmoid_and_tanh_tables() {
        let mut worst = (0f64, 0f64);
        for q in i16::MIN..=i16::MAX {
            let x = q as f64 / 4096.0;
            let s = sigmoid_q(q, 12) as f64 / 32768.0;
            let t = tanh_q(q, 12) as f64 / 32768.0;
            worst.0 = worst.0.max((s - 1.0 / (1.0 + (-x).exp())).abs());
            worst.1 = worst.1.max((t - x.tanh()).abs());
            assert_eq!(tanh_q(q.saturating_neg(), 12), if q == i16::MIN { tanh_q(i16::MAX, 12) } else { -tanh_q(q, 12) });
        }
        assert!(worst.0 < 1e-4 && worst.1 < 2e-4, "sigmoid {:e}, tanh {:e}", worst.0, worst.1);
        assert_eq!(sigmoid_q(0, 12), 16384);
        assert_eq!(tanh_q(0, 12), 0);
        // The cell state's exponent: tanh of c at 2^-9 reads the same table.
        assert_eq!(tanh_q(512, 9), tanh_q(4096, 12));
        assert!(SIGMOID_TABLE.windows(2).all(|w| w[0] <= w[1]));
    }

    /// The contract's conv, written from its unfolded definition: `B + sum over taps inside of
    /// (q_x - zp) * q_w`, requantized in f64.
    #[test]
    fn conv_matches_unfolded_definition() {
        let mut s = 99u32;
        for &(h, w, cin, cout, k, st, transposed) in &[(5, 6, 3, 4, 3, 1, false), (6, 5, 2, 3, 3, 2, false), (4, 4, 3, 2, 5, 2, false), (3, 4, 2, 3, 3, 2, true)] {
            let p = if transposed { 1 } else { k / 2 };
            let out_hw = if transposed { (2 * h, 2 * w - 1) } else { ((h + 2 * p - k) / st + 1, (w + 2 * p - k) / st + 1) };
            let zp_x = (next(&mut s) % 60) as i32 - 30;
            let zp_y = (next(&mut s) % 40) as i32 - 20;
            let x: [i8; 256] = core::array::from_fn(|_| next(&mut s) as i8);
            let wt: [i8; 512] = core::array::from_fn(|_| ((next(&mut s) % 255) as i32 - 127) as i8);
            let x = &x[..h * w * cin];
            let wt = &wt[..k * k * cin * cout];
            let big_b: [i32; 8] = core::array::from_fn(|_| (next(&mut s) % 20001) as i32 - 10000);
            let m = [0.0013, 0.0021, 0.0007, 0.0031, 0.0011, 0.0017, 0.0023, 0.0009];
            let mut params = [0i32; 8 * CONV_PARAMS];
            for co in 0..cout {
                let wsum: i64 = (0..k * k * cin).map(|t| wt[t * cout + co] as i64).sum();
                let pos = Multiplier::from_real(m[co]).unwrap();
                let neg = Multiplier::from_real(m[co] * 0.1).unwrap();
                params[co * 5..co * 5 + 5].copy_from_slice(&[(big_b[co] as i64 - zp_x as i64 * wsum) as i32, pos.m, pos.shift, neg.m, neg.shift]);
            }
            for act in [Activation::None, Activation::Relu, Activation::LeakyRelu(0.1)] {
                let g = ConvGeometry { in_hw: (h, w), out_hw, kernel: k, stride: st, pad: p, cout, act };
                let n = out_hw.0 * out_hw.1 * cout;
                let mut out = [0i8; 512];
                conv2d_i8(QSource { data: x, channels: cin, zero_point: zp_x }, &g, transposed, wt, &params[..cout * 5], zp_y, &mut out[..n]).unwrap();
                for oy in 0..out_hw.0 {
                    for ox in 0..out_hw.1 {
                        for co in 0..cout {
                            let mut acc = big_b[co] as i64;
                            for ky in 0..k {
                                for kx in 0..k {
                                    let (iy, ix) = if transposed {
                                        let (ty, tx) = (oy as isize + p as isize - ky as isize, ox as isize + p as isize - kx as isize);
                                        if ty < 0 || tx < 0 || ty % 2 != 0 || tx % 2 != 0 {
                                            continue;
                                        }
                                        (ty / 2, tx / 2)
                                    } else {
                                        ((oy * st + ky) as isize - p as isize, (ox * st + kx) as isize - p as isize)
                                    };
                                    if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                        continue;
                                    }
                                    for ci in 0..cin {
                                        let q = x[(iy as usize * w + ix as usize) * cin + ci] as i64 - zp_x as i64;
                                        acc += q * wt[((ky * k + kx) * cin + ci) * cout + co] as i64;
                                    }
                                }
                            }
                            let real = if matches!(act, Activation::LeakyRelu(_)) && acc < 0 { m[co] * 0.1 } else { m[co] } * acc as f64;
                            let lo = if act == Activation::Relu { zp_y.max(-128) } else { -128 };
                            let want = (zp_y as f64 + real).clamp(lo as f64, 127.0);
                            let got = out[(oy * out_hw.1 + ox) * cout + co] as f64;
                            assert!((got - want).abs() <= 0.5 + 1e-4, "{h}x{w} k{k} s{st} t{transposed} {act:?}: got {got}, want {want}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn lstm_update_by_hand() {
        // One pixel, one channel: i = 0.5, j = 0.25, f = 2.0, o = -1.0 (Q3.12); c = 0.3 at 2^-11;
        // h at scale 1/128, zero point 0.
        let gates = [2048i16, 1024, 8192, -4096];
        let k = 11;
        let mut c = [(0.3f64 * 2048.0).round() as i16];
        let mut h = [0i8];
        let mo = Multiplier::from_real(2f64.powi(-30) * 128.0).unwrap();
        let stats = lstm_update_i8(&gates, &mut h, 0, &mut c, 1, k, mo).unwrap();
        let sg = |v: f64| 1.0 / (1.0 + (-v).exp());
        let cn = 0.3 * sg(2.0) + sg(0.5) * 0.25f64.tanh();
        assert!((c[0] as f64 / 2048.0 - cn).abs() < 2e-3, "c {} vs {cn}", c[0] as f64 / 2048.0);
        assert!((h[0] as f64 / 128.0 - cn.tanh() * sg(-1.0)).abs() < 1.0 / 128.0);
        assert_eq!(stats.cell_saturations, 0);
        // A cell state at the top of its range saturates and is counted.
        let mut c = [32767i16];
        let stats = lstm_update_i8(&[32767, 32767, 32767, 0], &mut h, 0, &mut c, 1, 9, mo).unwrap();
        assert_eq!((c[0], stats.cell_saturations), (32767, 1));
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let g = ConvGeometry { in_hw: (2, 2), out_hw: (2, 2), kernel: 3, stride: 1, pad: 1, cout: 1, act: Activation::None };
        let x = [0i8; 4];
        let mut out = [0i8; 4];
        let src = |d| QSource { data: d, channels: 1, zero_point: 0 };
        assert_eq!(conv2d_i8(src(&x[..3]), &g, false, &[0; 9], &[0; 5], 0, &mut out), Err(ShapeError));
        assert_eq!(conv2d_i8(src(&x), &g, false, &[0; 9], &[0; 4], 0, &mut out), Err(ShapeError));
        assert!(conv2d_i8(src(&x), &g, false, &[0; 9], &[0; 5], 0, &mut out).is_ok());
        let sig = ConvGeometry { act: Activation::Sigmoid, ..g };
        assert!(conv2d_i8(src(&x), &sig, false, &[0; 9], &[0; 5], 0, &mut out).is_err());
        let (mut hh, mut cc, mut gg) = ([0i8; 4], [0i16; 4], [0i16; 16]);
        assert!(conv_lstm_i8(src(&x), &mut hh, 0, &mut cc, 1, (2, 2), 3, &[0; 18], &[0; 30], &mut gg).is_err()); // k = 0
        assert!(lstm_update_i8(&gg, &mut hh, 0, &mut cc, 1, 8, Multiplier::default()).is_err());
        assert!(pose_head_i8(src(&x), 4, &[0; 6], &[0; 17], &mut [0; 6]).is_err());
        assert!(disparity_head_i8(src(&x), (2, 2), 3, &[0; 9], &[0; 3], &mut [0; 4]).is_ok());
    }
}
