//! The int8 tables' band entries called with positional arguments and a scratch of the table's
//! stated size, for the tier tests and the kernel benchmark. The scratch is filled with a pattern
//! before every call: an entry's results must not depend on what its scratch held.
#![allow(dead_code)] // each test binary uses its own part
#![allow(clippy::too_many_arguments)]

use dsn_core::kernels::conv::ConvGeometry;
use dsn_core::kernels::int8::{self, ConvLayer, DisparityLayer, GateLayer, LstmStats, QSource};
use dsn_core::kernels::ShapeError;
use dsn_core::{as_bytes_mut, blocks_for, Block64, Int8Kernels};

/// 64-byte aligned scratch of `k`'s stated size (at least one block), filled with `0xA5`.
pub fn scratch(k: &Int8Kernels) -> Vec<Block64> {
    vec![Block64([0xA5; 64]); blocks_for(k.scratch_bytes()).max(1)]
}

/// A whole conv or transposed conv layer (`out` all of `[Ho, Wo, Cout]`) through `k.conv_rows`.
pub fn conv2d(k: &Int8Kernels, src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], params: &[i32], zp_out: i32, out: &mut [i8]) -> Result<(), ShapeError> {
    if out.len() != g.out_hw.0 * g.out_hw.1 * g.cout {
        return Err(ShapeError);
    }
    conv2d_rows(k, src, g, transposed, weights, None, params, zp_out, 0, out)
}

/// A band of a conv's rows from row `y0` through `k.conv_rows`.
pub fn conv2d_rows(k: &Int8Kernels, src: QSource<'_>, g: &ConvGeometry, transposed: bool, weights: &[i8], packed: Option<&[i8]>, params: &[i32], zp_out: i32, y0: usize, out: &mut [i8]) -> Result<(), ShapeError> {
    let l = ConvLayer { src, geometry: *g, transposed, weights, packed, params, zp_out };
    let mut s = scratch(k);
    (k.conv_rows)(&l, y0, out, as_bytes_mut(&mut s))
}

/// A band of a ConvLSTM's gate rows from row `y0` through `k.gate_rows`.
pub fn gate_rows(k: &Int8Kernels, x: QSource<'_>, h: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], packed: Option<&[i8]>, params: &[i32], y0: usize, gates: &mut [i16]) -> Result<(), ShapeError> {
    let l = GateLayer { x, h, hw, kernel, weights, packed, params };
    let mut s = scratch(k);
    (k.gate_rows)(&l, y0, gates, as_bytes_mut(&mut s))
}

/// A whole ConvLSTM step as the executor runs it: the gate conv through `k.gate_rows`, then the
/// elementwise update (the reference's shape checks first, [`int8::conv_lstm_i8_using`]).
pub fn conv_lstm(k: &Int8Kernels, x: QSource<'_>, h: &mut [i8], zp_h: i32, c: &mut [i16], channels: usize, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], gates: &mut [i16]) -> Result<LstmStats, ShapeError> {
    int8::conv_lstm_i8_using(x, h, zp_h, c, channels, hw, params, gates, |x, h, gates| gate_rows(k, x, h, hw, kernel, weights, None, params, 0, gates))
}

/// The whole disparity head (`out` `[H, W]`) through `k.disparity_rows`.
pub fn disparity_head(k: &Int8Kernels, x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], out: &mut [i16]) -> Result<(), ShapeError> {
    if out.len() != hw.0 * hw.1 {
        return Err(ShapeError);
    }
    disparity_rows(k, x, hw, kernel, weights, params, 0, out)
}

/// A band of the disparity head's rows from row `y0` through `k.disparity_rows`.
pub fn disparity_rows(k: &Int8Kernels, x: QSource<'_>, hw: (usize, usize), kernel: usize, weights: &[i8], params: &[i32], y0: usize, out: &mut [i16]) -> Result<(), ShapeError> {
    let l = DisparityLayer { x, hw, kernel, weights, params };
    let mut s = scratch(k);
    (k.disparity_rows)(&l, y0, out, as_bytes_mut(&mut s))
}
