//! The two output heads, f32 reference.

use super::activation::sigmoid_f32;
use super::conv::{conv2d_f32, ConvGeometry, Source};
use super::{ensure, ShapeError};
use crate::layer::Activation;

/// Disparity head: a conv (stride 1, `[K, K, Cin, 1]` weights) then `sigmoid(v) * a + b` per pixel,
/// giving disparity in 1/mm `[H, W, 1]`.
#[allow(clippy::too_many_arguments)]
pub fn disparity_head_f32(
    x: &[f32],
    cin: usize,
    hw: (usize, usize),
    kernel: usize,
    weights: &[f32],
    bias: &[f32],
    a: f32,
    b: f32,
    out: &mut [f32],
) -> Result<(), ShapeError> {
    let g = ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 1, act: Activation::None };
    conv2d_f32(&[Source { data: x, channels: cin }], &g, weights, bias, out)?;
    for v in out.iter_mut() {
        *v = sigmoid_f32(*v) * a + b;
    }
    Ok(())
}

/// Pose head: a 1x1 conv to 6 channels (`[1, 1, Cin, 6]` weights, `[6]` bias), the mean over all
/// pixels (summed in raster order), times `scale`. Output: rx, ry, rz (rad), tx, ty, tz (mm).
pub fn pose_head_f32(x: &[f32], cin: usize, pixels: usize, weights: &[f32], bias: &[f32], scale: &[f32; 6], out: &mut [f32]) -> Result<(), ShapeError> {
    ensure(pixels > 0 && x.len() == pixels * cin && weights.len() == cin * 6 && bias.len() == 6 && out.len() == 6)?;
    let mut sum = [0f32; 6];
    for px in x.chunks_exact(cin) {
        let mut acc = [0f32; 6];
        acc.copy_from_slice(bias);
        for (ci, &v) in px.iter().enumerate() {
            for (a, &w) in acc.iter_mut().zip(&weights[ci * 6..ci * 6 + 6]) {
                *a += v * w;
            }
        }
        for (s, a) in sum.iter_mut().zip(acc) {
            *s += a;
        }
    }
    for k in 0..6 {
        out[k] = sum[k] / pixels as f32 * scale[k];
    }
    Ok(())
}
