//! The two output heads, float references (f32, and f16 storage with f32 arithmetic).

use super::conv::{conv2d_rows_with, ConvGeometry, Source};
use super::{ensure, FloatElem, ShapeError};
use crate::layer::Activation;

/// Disparity head, output rows `y0 ..`: a conv (stride 1, `[K, K, Cin, 1]` weights) then
/// `sigmoid(v) * a + b` per pixel, giving disparity in 1/mm `[H, W, 1]`; `out` holds a whole number
/// of rows of `W` pixels, the first being row `y0` (the whole head: `y0 = 0`, `H * W` pixels). The
/// conv sum, the sigmoid (of precision `T`) and the affine are f32; the result is stored as `T` (one
/// rounding for f16). Bands of one head give the bits of the whole.
#[allow(clippy::too_many_arguments)]
pub fn disparity_head<T: FloatElem>(
    x: &[T],
    cin: usize,
    hw: (usize, usize),
    kernel: usize,
    weights: &[T],
    bias: &[f32],
    a: f32,
    b: f32,
    y0: usize,
    out: &mut [T],
) -> Result<(), ShapeError> {
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 1, act: Activation::None };
    let n = out.len();
    conv2d_rows_with(&[Source { data: x, channels: cin }], &g, weights, bias, y0, n, |i, v| out[i] = T::narrow(T::sigmoid(v) * a + b))
}

/// Pose head: a 1x1 conv to 6 channels (`[1, 1, Cin, 6]` weights, `[6]` bias), the mean over all
/// pixels (summed in raster order), times `scale`. Output: rx, ry, rz (rad), tx, ty, tz (mm).
/// Everything in f32: per pixel `acc = bias + sum_ci x * w`, `sum += acc` in raster order, then
/// `sum / pixels * scale`, stored as `T` (one rounding for f16).
pub fn pose_head<T: FloatElem>(x: &[T], cin: usize, pixels: usize, weights: &[T], bias: &[f32], scale: &[f32; 6], out: &mut [T]) -> Result<(), ShapeError> {
    ensure(pixels > 0 && cin > 0 && x.len() == pixels * cin && weights.len() == cin * 6 && bias.len() == 6 && out.len() == 6)?;
    let mut sum = [0f32; 6];
    for px in x.chunks_exact(cin) {
        let mut acc = [0f32; 6];
        acc.copy_from_slice(bias);
        for (ci, &v) in px.iter().enumerate() {
            let v = v.widen();
            for (a, &w) in acc.iter_mut().zip(&weights[ci * 6..ci * 6 + 6]) {
                *a += v * w.widen();
            }
        }
        for (s, a) in sum.iter_mut().zip(acc) {
            *s += a;
        }
    }
    for k in 0..6 {
        out[k] = T::narrow(sum[k] / pixels as f32 * scale[k]);
    }
    Ok(())
}
