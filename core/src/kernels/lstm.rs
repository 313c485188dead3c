//! ConvLSTM cell, float references (f32, and f16 storage with f32 arithmetic). Gate order i, j, f, o
//! (the forget bias is folded into the f bias).

use super::conv::{conv2d_rows, ConvGeometry, Source};
use super::tier::Conv2dF;
use super::{ensure, FloatElem, ShapeError};
use crate::layer::Activation;

/// One ConvLSTM step over `[H, W]` with `C` state channels:
/// `g = conv([x, h])` into `gates` (`[H, W, 4C]`, scratch, stored as `T`), then in place
/// `c = c * sigmoid(f) + sigmoid(i) * tanh(j)` and `h = tanh(c) * sigmoid(o)`.
/// `weights` is `[K, K, Cx + C, 4C]`, `bias` `[4C]` (f32).
#[allow(clippy::too_many_arguments)]
pub fn conv_lstm<T: FloatElem>(
    x: &[T],
    cx: usize,
    h: &mut [T],
    c: &mut [T],
    channels: usize,
    hw: (usize, usize),
    kernel: usize,
    weights: &[T],
    bias: &[f32],
    gates: &mut [T],
) -> Result<(), ShapeError> {
    conv_lstm_with(conv2d_rows::<T>, x, cx, h, c, channels, hw, kernel, weights, bias, gates)
}

/// The geometry of a cell's gate conv: stride 1, same padding, `4 * channels` outputs, no activation.
pub fn gate_geometry(hw: (usize, usize), kernel: usize, channels: usize) -> ConvGeometry {
    ConvGeometry { in_hw: hw, out_hw: hw, kernel, stride: 1, pad: kernel / 2, cout: 4 * channels, act: Activation::None }
}

/// [`conv_lstm`] with the gate conv done by `conv` (a tier's [`conv2d_rows`] twin, same bits).
#[allow(clippy::too_many_arguments)]
pub fn conv_lstm_with<T: FloatElem>(
    conv: Conv2dF<T>,
    x: &[T],
    cx: usize,
    h: &mut [T],
    c: &mut [T],
    channels: usize,
    hw: (usize, usize),
    kernel: usize,
    weights: &[T],
    bias: &[f32],
    gates: &mut [T],
) -> Result<(), ShapeError> {
    let pixels = hw.0 * hw.1;
    ensure(h.len() == pixels * channels && c.len() == h.len() && gates.len() == 4 * h.len())?;
    let g = gate_geometry(hw, kernel, channels);
    conv(&[Source { data: x, channels: cx }, Source { data: &*h, channels }], &g, weights, bias, 0, gates)?;
    lstm_update(gates, h, c, channels)
}

/// The elementwise half of the cell: reads `gates` `[P, 4C]`, updates `h` and `c` `[P, C]` in place.
/// In f32 with the transcendentals of `T`: `cn = c * sigmoid(f) + sigmoid(i) * tanh(j)` (two products,
/// then their sum), `h = tanh(cn) * sigmoid(o)` from the unrounded `cn`; `c` and `h` are then stored
/// as `T` (one rounding each for f16).
pub fn lstm_update<T: FloatElem>(gates: &[T], h: &mut [T], c: &mut [T], channels: usize) -> Result<(), ShapeError> {
    ensure(channels > 0 && h.len() == c.len() && gates.len() == 4 * h.len() && h.len().is_multiple_of(channels))?;
    let rows = gates.chunks_exact(4 * channels).zip(h.chunks_exact_mut(channels)).zip(c.chunks_exact_mut(channels));
    for ((g, hp), cp) in rows {
        let (gi, rest) = g.split_at(channels);
        let (gj, rest) = rest.split_at(channels);
        let (gf, go) = rest.split_at(channels);
        for ch in 0..channels {
            let cn = cp[ch].widen() * T::sigmoid(gf[ch].widen()) + T::sigmoid(gi[ch].widen()) * T::tanh(gj[ch].widen());
            cp[ch] = T::narrow(cn);
            hp[ch] = T::narrow(T::tanh(cn) * T::sigmoid(go[ch].widen()));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_by_hand() {
        // One pixel, one channel: i = 0, j = 0.5, f = 2, o = -1, c = 0.3.
        let gates = [0.0, 0.5, 2.0, -1.0];
        let mut h = [0.9];
        let mut c = [0.3];
        lstm_update(&gates, &mut h, &mut c, 1).unwrap();
        let s = |v: f64| 1.0 / (1.0 + (-v).exp());
        let cn = 0.3 * s(2.0) + s(0.0) * 0.5f64.tanh();
        assert!((c[0] as f64 - cn).abs() < 1e-6);
        assert!((h[0] as f64 - cn.tanh() * s(-1.0)).abs() < 1e-6);
    }
}
