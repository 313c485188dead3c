//! Activation functions, float references (f32, and f16 storage with f32 arithmetic).

use super::FloatElem;
use crate::layer::Activation;

/// The logistic function 1 / (1 + e^-x), with `libm`'s `expf` so every target agrees.
#[inline]
pub fn sigmoid_f32(x: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-x))
}

/// tanh(x), with `libm`'s `tanhf`.
#[inline]
pub fn tanh_f32(x: f32) -> f32 {
    libm::tanhf(x)
}

/// Applies `act` to one value.
#[inline]
pub fn apply_f32(act: Activation, x: f32) -> f32 {
    match act {
        Activation::None => x,
        // `x > 0 ? x : +0.0`: -0.0 and NaN give +0.0 on every target (f32::max leaves the sign of a
        // zero unspecified).
        Activation::Relu => {
            if x > 0.0 {
                x
            } else {
                0.0
            }
        }
        Activation::LeakyRelu(slope) => {
            if x >= 0.0 {
                x
            } else {
                x * slope
            }
        }
        Activation::Sigmoid => sigmoid_f32(x),
        Activation::Tanh => tanh_f32(x),
    }
}

/// Applies `act` to one f32 value with the transcendentals of precision `T` (f32: `libm`; f16: the
/// contract's own, [`super::math`]).
#[inline]
pub fn apply<T: FloatElem>(act: Activation, x: f32) -> f32 {
    match act {
        Activation::Sigmoid => T::sigmoid(x),
        Activation::Tanh => T::tanh(x),
        other => apply_f32(other, x),
    }
}

/// `out[i] = act(x[i])`, computed in f32 and stored as `T` (one rounding for f16); the slices must
/// have equal lengths.
pub fn activation<T: FloatElem>(act: Activation, x: &[T], out: &mut [T]) -> Result<(), super::ShapeError> {
    super::ensure(x.len() == out.len())?;
    for (o, &v) in out.iter_mut().zip(x) {
        *o = T::narrow(apply::<T>(act, v.widen()));
    }
    Ok(())
}

/// [`activation`] on f32 tensors (the float reference).
pub fn activation_f32(act: Activation, x: &[f32], out: &mut [f32]) -> Result<(), super::ShapeError> {
    activation(act, x, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values() {
        assert_eq!(sigmoid_f32(0.0), 0.5);
        assert!((sigmoid_f32(2.0) - 0.880_797_1).abs() < 1e-6);
        assert!((tanh_f32(0.5) - 0.462_117_16).abs() < 1e-6);
        assert_eq!(apply_f32(Activation::LeakyRelu(0.1), -2.0), -0.2);
        assert_eq!(apply_f32(Activation::Relu, -2.0), 0.0);
        assert_eq!(apply_f32(Activation::Relu, 3.0), 3.0);
        let mut out = [0.0; 2];
        assert!(activation_f32(Activation::Tanh, &[0.0], &mut out).is_err());
    }
}
