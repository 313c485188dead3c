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

/// The Y'CbCr matrix of a YUV source (V4L2 `ycbcr_enc`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum YcbcrMatrix {
    /// ITU-R BT.601 (Kr 0.299, Kb 0.114): SDTV, webcams, JPEG.
    #[default]
    Bt601,
    /// ITU-R BT.709 (Kr 0.2126, Kb 0.0722): HDTV, HDMI sources at 720p and above.
    Bt709,
    /// ITU-R BT.2020 non-constant luminance (Kr 0.2627, Kb 0.0593): UHD.
    Bt2020,
}

impl YcbcrMatrix {
    /// A short name: `bt601`, `bt709`, `bt2020`.
    pub fn name(self) -> &'static str {
        match self {
            YcbcrMatrix::Bt601 => "bt601",
            YcbcrMatrix::Bt709 => "bt709",
            YcbcrMatrix::Bt2020 => "bt2020",
        }
    }

    /// Parses [`YcbcrMatrix::name`] (also `601`, `709`, `2020`).
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "bt601" | "601" => Some(YcbcrMatrix::Bt601),
            "bt709" | "709" => Some(YcbcrMatrix::Bt709),
            "bt2020" | "2020" => Some(YcbcrMatrix::Bt2020),
            _ => None,
        }
    }
}

/// The quantization of a source's samples (V4L2 `quantization`), for YUV and RGB formats alike.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Quantization {
    /// What the pixel format implies when the source says nothing (V4L2's default rule): limited
    /// range for YUV formats, full range for RGB and grey.
    #[default]
    Default,
    /// Studio swing: Y (and R, G, B) in [16, 235], chroma in [16, 240].
    Limited,
    /// Full swing: every sample in [0, 255].
    Full,
}

impl Quantization {
    /// A short name: `default`, `limited`, `full`.
    pub fn name(self) -> &'static str {
        match self {
            Quantization::Default => "default",
            Quantization::Limited => "limited",
            Quantization::Full => "full",
        }
    }

    /// Parses [`Quantization::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "default" => Some(Quantization::Default),
            "limited" => Some(Quantization::Limited),
            "full" => Some(Quantization::Full),
            _ => None,
        }
    }
}

/// How a source encodes colour: the Y'CbCr matrix (YUV formats only) and the quantization (all
/// formats). The one description of a frame's colour that the network input and the board's
/// display both decode with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ColorEncoding {
    /// The Y'CbCr matrix.
    pub matrix: YcbcrMatrix,
    /// The quantization.
    pub quantization: Quantization,
}

impl ColorEncoding {
    /// BT.601 with the format's default quantization: what a V4L2 camera that says nothing sends.
    pub const DEFAULT: ColorEncoding = ColorEncoding {
        matrix: YcbcrMatrix::Bt601,
        quantization: Quantization::Default,
    };

    /// BT.601, full range for every format.
    pub const FULL: ColorEncoding = ColorEncoding {
        matrix: YcbcrMatrix::Bt601,
        quantization: Quantization::Full,
    };

    /// The range of a YUV format's samples ([`Quantization::Default`] is limited).
    #[inline]
    pub fn yuv_range(self) -> YuvRange {
        match self.quantization {
            Quantization::Full => YuvRange::Full,
            Quantization::Default | Quantization::Limited => YuvRange::Limited,
        }
    }

    /// True when an RGB or grey format's samples are limited range ([`Quantization::Default`]
    /// is full).
    #[inline]
    pub fn rgb_limited(self) -> bool {
        self.quantization == Quantization::Limited
    }
}

/// One YCbCr sample to RGB8 with the matrix and range given; BT.601 gives exactly
/// [`yuv_to_rgb`]'s bits. Coefficients in Q8 as [`yuv_to_rgb`]'s (round half up, clamp).
#[inline]
pub fn decode_ycbcr(y: u8, u: u8, v: u8, matrix: YcbcrMatrix, range: YuvRange) -> [u8; 3] {
    // [R from Cr, G from Cb, G from Cr, B from Cb] for each matrix, limited then full range:
    // 256 * (2 (1 - Kr), 2 Kb (1 - Kb) / Kg, 2 Kr (1 - Kr) / Kg, 2 (1 - Kb)), scaled by 255 / 224
    // for limited range.
    let (k, c) = match (matrix, range) {
        (YcbcrMatrix::Bt601, _) => return yuv_to_rgb(y, u, v, range),
        (YcbcrMatrix::Bt709, YuvRange::Limited) => ([459, 55, 136, 541], 298 * (i32::from(y) - 16)),
        (YcbcrMatrix::Bt709, YuvRange::Full) => ([403, 48, 120, 475], 256 * i32::from(y)),
        (YcbcrMatrix::Bt2020, YuvRange::Limited) => ([430, 48, 167, 548], 298 * (i32::from(y) - 16)),
        (YcbcrMatrix::Bt2020, YuvRange::Full) => ([377, 42, 146, 482], 256 * i32::from(y)),
    };
    let d = i32::from(u) - 128;
    let e = i32::from(v) - 128;
    [
        clamp8((c + k[0] * e + 128) >> 8),
        clamp8((c - k[1] * d - k[2] * e + 128) >> 8),
        clamp8((c + k[3] * d + 128) >> 8),
    ]
}

/// A limited-range RGB or grey sample ([16, 235]) expanded to full range, `(255 (v - 16) + 109) /
/// 219` clamped to [0, 255].
#[inline]
pub fn expand_limited(v: u8) -> u8 {
    clamp8((255 * (i32::from(v) - 16) + 109).div_euclid(219))
}

/// One YCbCr sample to RGB8 in `enc` (its matrix, and its quantization as a YUV format reads it).
#[inline]
pub fn decode_yuv(y: u8, u: u8, v: u8, enc: ColorEncoding) -> [u8; 3] {
    decode_ycbcr(y, u, v, enc.matrix, enc.yuv_range())
}

/// One RGB8 sample in `enc` (limited range expanded; full and default kept).
#[inline]
pub fn decode_rgb(rgb: [u8; 3], enc: ColorEncoding) -> [u8; 3] {
    if enc.rgb_limited() {
        rgb.map(expand_limited)
    } else {
        rgb
    }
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

    fn reference_matrix(y: u8, u: u8, v: u8, kr: f64, kb: f64, range: YuvRange) -> [f64; 3] {
        let (yy, d, e) = match range {
            YuvRange::Limited => (
                (f64::from(y) - 16.0) * 255.0 / 219.0,
                (f64::from(u) - 128.0) * 255.0 / 224.0,
                (f64::from(v) - 128.0) * 255.0 / 224.0,
            ),
            YuvRange::Full => (f64::from(y), f64::from(u) - 128.0, f64::from(v) - 128.0),
        };
        let kg = 1.0 - kr - kb;
        let r = yy + 2.0 * (1.0 - kr) * e;
        let g = yy - 2.0 * kb * (1.0 - kb) / kg * d - 2.0 * kr * (1.0 - kr) / kg * e;
        let b = yy + 2.0 * (1.0 - kb) * d;
        [r, g, b].map(|c| c.round().clamp(0.0, 255.0))
    }

    /// Every matrix (BT.601 through `decode_ycbcr`, which is `yuv_to_rgb`'s exact bits) against
    /// the real-valued formula rounded to nearest.
    #[test]
    fn every_matrix_is_within_one_of_its_real_formula() {
        for (m, kr, kb) in [
            (YcbcrMatrix::Bt601, 0.299, 0.114),
            (YcbcrMatrix::Bt709, 0.2126, 0.0722),
            (YcbcrMatrix::Bt2020, 0.2627, 0.0593),
        ] {
            for range in [YuvRange::Limited, YuvRange::Full] {
                let mut worst = 0.0f64;
                for y in (0..=255u16).step_by(3) {
                    for u in (0..=255u16).step_by(5) {
                        for v in (0..=255u16).step_by(7) {
                            let got = decode_ycbcr(y as u8, u as u8, v as u8, m, range);
                            let want = reference_matrix(y as u8, u as u8, v as u8, kr, kb, range);
                            for c in 0..3 {
                                worst = worst.max((f64::from(got[c]) - want[c]).abs());
                            }
                        }
                    }
                }
                assert!(worst <= 1.0, "{m:?} {range:?}: worst error {worst}");
            }
        }
        // BT.601 is exactly the historical decoder.
        for (y, u, v) in [(16, 128, 128), (81, 90, 240), (145, 54, 34), (235, 128, 128)] {
            for range in [YuvRange::Limited, YuvRange::Full] {
                assert_eq!(decode_ycbcr(y, u, v, YcbcrMatrix::Bt601, range), yuv_to_rgb(y, u, v, range));
            }
        }
    }

    #[test]
    fn bt709_green_bars_decode_to_green() {
        // 75 % green in BT.709 limited range (vivid's HDMI colour bars): Y 134, Cb 63, Cr 52.
        let g = decode_ycbcr(134, 63, 52, YcbcrMatrix::Bt709, YuvRange::Limited);
        assert!(g[0] <= 3 && g[1].abs_diff(191) <= 3 && g[2] <= 3, "{g:?}");
        // Decoded with BT.601 instead it is visibly wrong (the bug this encoding exists for).
        let w = yuv_to_rgb(134, 63, 52, YuvRange::Limited);
        assert!(w[0] > 10 || w[1].abs_diff(191) > 10, "{w:?}");
    }

    #[test]
    fn limited_rgb_expands_and_default_keeps() {
        assert_eq!(expand_limited(16), 0);
        assert_eq!(expand_limited(235), 255);
        assert_eq!(expand_limited(0), 0);
        assert_eq!(expand_limited(255), 255);
        assert_eq!(expand_limited(126), 128);
        let lim = ColorEncoding { matrix: YcbcrMatrix::Bt601, quantization: Quantization::Limited };
        assert_eq!(decode_rgb([16, 180, 235], lim), [0, 191, 255]);
        assert_eq!(decode_rgb([16, 180, 235], ColorEncoding::DEFAULT), [16, 180, 235]);
        assert_eq!(ColorEncoding::DEFAULT.yuv_range(), YuvRange::Limited);
        assert_eq!(ColorEncoding::FULL.yuv_range(), YuvRange::Full);
    }

    #[test]
    fn luma_weights_sum_to_one() {
        assert_eq!(luma([255, 255, 255]), 255);
        assert_eq!(luma([0, 0, 0]), 0);
        assert_eq!(luma([255, 0, 0]), 77);
    }
}
