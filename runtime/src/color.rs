//! YCbCr to RGB8, in integers (the same bits on every target).
//!
//! BT.601 coefficients. The matrix is the usual 8-bit fixed-point form (coefficients scaled by 256,
//! round half up, clamp to [0, 255]):
//!
//! Limited range (Y in [16, 235], Cb/Cr in [16, 240]), with C = Y - 16, D = Cb - 128, E = Cr - 128:
//! `R = (298 C + 409 E + 128) >> 8`, `G = (298 C - 100 D - 208 E + 128) >> 8`,
//! `B = (298 C + 516 D + 128) >> 8`.
//!
//! Full range (JPEG; Y, Cb, Cr in [0, 255]), with C = Y:
//! `R = (256 C + 359 E + 128) >> 8`, `G = (256 C - 88 D - 183 E + 128) >> 8`,
//! `B = (256 C + 454 D + 128) >> 8`.
//!
//! Each result is within 1 of the real-valued BT.601 formula rounded to nearest.

/// The quantisation range of a YUV source. V4L2 cameras deliver [`YuvRange::Limited`] unless they
/// say otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum YuvRange {
    /// Studio swing: Y in [16, 235], chroma in [16, 240] (BT.601 "limited" / "TV" range).
    #[default]
    Limited,
    /// Full swing: Y, Cb, Cr in [0, 255] (JPEG / "PC" range).
    Full,
}

#[inline]
fn clamp8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// Converts one YCbCr sample (8 bits each) to RGB8 `[R, G, B]` with BT.601 coefficients.
#[inline]
pub fn yuv_to_rgb(y: u8, u: u8, v: u8, range: YuvRange) -> [u8; 3] {
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    match range {
        YuvRange::Limited => {
            let c = 298 * (i32::from(y) - 16);
            [
                clamp8((c + 409 * e + 128) >> 8),
                clamp8((c - 100 * d - 208 * e + 128) >> 8),
                clamp8((c + 516 * d + 128) >> 8),
            ]
        }
        YuvRange::Full => {
            let c = 256 * i32::from(y);
            [
                clamp8((c + 359 * e + 128) >> 8),
                clamp8((c - 88 * d - 183 * e + 128) >> 8),
                clamp8((c + 454 * d + 128) >> 8),
            ]
        }
    }
}

/// Luma of an RGB8 pixel, BT.601 weights in Q8 (`(77 R + 150 G + 29 B + 128) >> 8`), in [0, 255].
#[inline]
pub fn luma(rgb: [u8; 3]) -> u8 {
    let v = 77 * u32::from(rgb[0]) + 150 * u32::from(rgb[1]) + 29 * u32::from(rgb[2]) + 128;
    (v >> 8).min(255) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(y: u8, u: u8, v: u8, range: YuvRange) -> [f64; 3] {
        let (yy, d, e) = match range {
            YuvRange::Limited => (
                (f64::from(y) - 16.0) * 255.0 / 219.0,
                (f64::from(u) - 128.0) * 255.0 / 224.0,
                (f64::from(v) - 128.0) * 255.0 / 224.0,
            ),
            YuvRange::Full => (f64::from(y), f64::from(u) - 128.0, f64::from(v) - 128.0),
        };
        // BT.601: Kr = 0.299, Kb = 0.114.
        let r = yy + 1.402 * e;
        let g = yy - 0.344_136 * d - 0.714_136 * e;
        let b = yy + 1.772 * d;
        [r, g, b].map(|c| c.round().clamp(0.0, 255.0))
    }

    #[test]
    fn integer_matrix_is_within_one_of_the_real_formula() {
        for range in [YuvRange::Limited, YuvRange::Full] {
            let mut worst = 0.0f64;
            for y in (0..=255u16).step_by(3) {
                for u in (0..=255u16).step_by(5) {
                    for v in (0..=255u16).step_by(7) {
                        let got = yuv_to_rgb(y as u8, u as u8, v as u8, range);
                        let want = reference(y as u8, u as u8, v as u8, range);
                        for c in 0..3 {
                            worst = worst.max((f64::from(got[c]) - want[c]).abs());
                        }
                    }
                }
            }
            assert!(worst <= 1.0, "{range:?}: worst error {worst}");
        }
    }

    #[test]
    fn black_white_and_grey_are_neutral() {
        assert_eq!(yuv_to_rgb(16, 128, 128, YuvRange::Limited), [0, 0, 0]);
        assert_eq!(
            yuv_to_rgb(235, 128, 128, YuvRange::Limited),
            [255, 255, 255]
        );
        assert_eq!(yuv_to_rgb(0, 128, 128, YuvRange::Full), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(255, 128, 128, YuvRange::Full), [255, 255, 255]);
        let g = yuv_to_rgb(126, 128, 128, YuvRange::Limited);
        assert!(g[0] == g[1] && g[1] == g[2]);
    }

    #[test]
    fn luma_weights_sum_to_one() {
        assert_eq!(luma([255, 255, 255]), 255);
        assert_eq!(luma([0, 0, 0]), 0);
        assert_eq!(luma([255, 0, 0]), 77);
    }
}
