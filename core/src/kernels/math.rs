//! Transcendentals of the f16 contract, evaluated in f32 with basic IEEE-754 operations only
//! (add, subtract, multiply, divide, compare, exact integer conversions): no `libm`, no fused
//! multiply-add, so every target and the numpy simulator compute the same bits.
//! docs/numerics.md ("f16: sigmoid and tanh") is the specification; every constant is given there
//! by its bit pattern.

/// log2(e) rounded to f32.
const LOG2E: f32 = f32::from_bits(0x3FB8_AA3B);
/// Taylor coefficients of 2^f = sum (f ln 2)^k / k!, k = 1..7, rounded to f32.
const EXP2_C: [f32; 7] = [
    f32::from_bits(0x3F31_7218),
    f32::from_bits(0x3E75_FDF0),
    f32::from_bits(0x3D63_5847),
    f32::from_bits(0x3C1D_955B),
    f32::from_bits(0x3AAE_C3FF),
    f32::from_bits(0x3921_8489),
    f32::from_bits(0x377F_E5FE),
];
/// Taylor coefficients of tanh(x) / x - 1 in powers of x^2: -1/3, 2/15, -17/315, 62/2835 (f32).
const TANH_C: [f32; 4] = [
    f32::from_bits(0xBEAA_AAAB),
    f32::from_bits(0x3E08_8889),
    f32::from_bits(0xBD5D_0DD1),
    f32::from_bits(0x3CB3_27A4),
];
/// |x| above which sigmoid's argument is clamped (e^-87 is still a normal f32).
pub const SIGMOID_CLAMP: f32 = 87.0;
/// |x| above which tanh's argument is clamped.
pub const TANH_CLAMP: f32 = 9.0;
/// |x| below which tanh uses its odd Taylor polynomial.
pub const TANH_SMALL: f32 = 0.25;

#[inline]
fn abs(x: f32) -> f32 {
    f32::from_bits(x.to_bits() & 0x7FFF_FFFF)
}

/// e^-a for a in [0, 87] (a finite): t = -(a * LOG2E), n = floor(t + 0.5), f = t - n (exact,
/// |f| <= 0.5), 2^f by the degree-7 Taylor polynomial in Horner form, times 2^n built from its bits.
/// Relative error about a * 6e-8 (the rounding of t), below 2e-6 for a <= 30.
#[inline]
pub fn exp_neg(a: f32) -> f32 {
    let t = -(a * LOG2E);
    let u = t + 0.5;
    let mut n = u as i32; // toward zero; u is in [-125.5, 0.5]
    if (n as f32) > u {
        n -= 1;
    }
    let n = n.max(-126);
    let f = t - n as f32;
    let mut p = EXP2_C[6];
    for &c in EXP2_C[..6].iter().rev() {
        p = p * f + c;
    }
    p = p * f + 1.0;
    p * f32::from_bits(((n + 127) as u32) << 23)
}

/// The logistic function 1 / (1 + e^-x) of the f16 contract: a = |x| clamped to 87 (NaN counts as
/// above), e = [`exp_neg`]`(a)`, then 1 / (1 + e) for x >= 0 and e / (1 + e) for x < 0. In (0, 1].
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    let mut a = abs(x);
    if a > SIGMOID_CLAMP || a.is_nan() {
        a = SIGMOID_CLAMP;
    }
    let e = exp_neg(a);
    let d = 1.0 + e;
    if x < 0.0 {
        e / d
    } else {
        1.0 / d
    }
}

/// tanh of the f16 contract: a = |x| clamped to 9 (NaN counts as above); for a < 0.25 the odd
/// polynomial a + a * (a^2 * p(a^2)), otherwise (1 - e) / (1 + e) with e = [`exp_neg`]`(2a)`; the
/// sign of x restored for x < 0. In [-1, 1].
#[inline]
pub fn tanh(x: f32) -> f32 {
    let mut a = abs(x);
    if a > TANH_CLAMP || a.is_nan() {
        a = TANH_CLAMP;
    }
    let r = if a < TANH_SMALL {
        let a2 = a * a;
        let mut p = TANH_C[3];
        for &c in TANH_C[..3].iter().rev() {
            p = p * a2 + c;
        }
        a + a * (a2 * p)
    } else {
        let e = exp_neg(a + a);
        (1.0 - e) / (1.0 + e)
    };
    if x < 0.0 {
        -r
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accuracy_against_libm() {
        let mut worst_s = 0f64;
        let mut worst_t = 0f64;
        let mut x = -30.0f32;
        while x <= 30.0 {
            let s = 1.0 / (1.0 + (-(x as f64)).exp());
            worst_s = worst_s.max(((sigmoid(x) as f64) - s).abs() / s);
            let t = (x as f64).tanh();
            let err = ((tanh(x) as f64) - t).abs() / t.abs().max(1e-30);
            if x != 0.0 {
                worst_t = worst_t.max(err);
            }
            x += 0.001_3;
        }
        // Dominated by the rounding of t = -a * log2(e): about |x| * 6e-8 relative, far below f16's 4.9e-4.
        assert!(worst_s < 3e-6, "sigmoid relative error {worst_s:e}");
        assert!(worst_t < 3e-6, "tanh relative error {worst_t:e}");
    }

    #[test]
    fn edges_are_defined() {
        assert_eq!(sigmoid(0.0), 0.5);
        assert_eq!(sigmoid(f32::INFINITY), 1.0);
        assert!(sigmoid(f32::NEG_INFINITY) > 0.0 && sigmoid(-100.0) < 1e-37);
        assert_eq!(sigmoid(f32::NAN), sigmoid(87.0));
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(-100.0), -tanh(100.0));
        assert!(tanh(f32::NAN) <= 1.0);
        for &v in &[1e-6f32, 0.2499, 0.25, 3.0] {
            assert_eq!(tanh(-v), -tanh(v));
        }
        // exp_neg at the ends of its range stays normal and monotone.
        assert!(exp_neg(87.0) > f32::MIN_POSITIVE);
        assert_eq!(exp_neg(0.0), 1.0);
    }
}
