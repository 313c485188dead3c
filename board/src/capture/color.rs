//! A V4L2 format's colour description resolved to the [`ColorEncoding`] the board decodes with.
//!
//! The driver reports `colorspace`, `ycbcr_enc` and `quantization` with the format; either may be
//! `DEFAULT`, which the V4L2 specification resolves from the colorspace (videodev2.h's
//! `V4L2_MAP_YCBCR_ENC_DEFAULT` and `V4L2_MAP_QUANTIZATION_DEFAULT`):
//!
//! - Y'CbCr encoding: Rec. 709 and DCI-P3 colorspaces use BT.709, BT.2020 uses BT.2020, SMPTE 240M
//!   its own (decoded with BT.709, the nearest, and said so), every other colorspace BT.601;
//! - quantization: full range for RGB formats (limited for RGB in BT.2020) and for the JPEG
//!   colorspace, limited range for Y'CbCr and grey otherwise.
//!
//! A configuration (`[camera] ycbcr_encoding`, `quantization`) overrides either, for a camera
//! that reports wrongly.

use crate::frame::PixelFormat;
use dsn_runtime::{ColorEncoding, Quantization, YcbcrMatrix};
use v4l::v4l_sys as sys;

/// What was used for each part of the encoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Origin {
    /// The driver stated it.
    Driver,
    /// The driver said `DEFAULT`; resolved by the V4L2 rule.
    Default,
    /// The configuration set it.
    Config,
}

impl Origin {
    /// `driver`, `default` or `config`.
    pub fn name(self) -> &'static str {
        match self {
            Origin::Driver => "driver",
            Origin::Default => "default",
            Origin::Config => "config",
        }
    }
}

/// A resolved colour description, with where each part came from (for telemetry).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ResolvedColor {
    /// What the frames are decoded with (the quantization is never `Default` here).
    pub encoding: ColorEncoding,
    /// The colorspace the driver reported (`smpte170m`, `rec709`, ...).
    pub colorspace: &'static str,
    /// Where the matrix came from.
    pub matrix_origin: Origin,
    /// Where the quantization came from.
    pub quantization_origin: Origin,
    /// True when the driver's encoding has no exact decoder here (SMPTE 240M, BT.2020 constant
    /// luminance) and the nearest was used.
    pub approximated: bool,
}

/// The V4L2 colorspace's short name.
pub fn colorspace_name(c: u32) -> &'static str {
    match c {
        sys::v4l2_colorspace_V4L2_COLORSPACE_DEFAULT => "default",
        sys::v4l2_colorspace_V4L2_COLORSPACE_SMPTE170M => "smpte170m",
        sys::v4l2_colorspace_V4L2_COLORSPACE_SMPTE240M => "smpte240m",
        sys::v4l2_colorspace_V4L2_COLORSPACE_REC709 => "rec709",
        sys::v4l2_colorspace_V4L2_COLORSPACE_BT878 => "bt878",
        sys::v4l2_colorspace_V4L2_COLORSPACE_470_SYSTEM_M => "470m",
        sys::v4l2_colorspace_V4L2_COLORSPACE_470_SYSTEM_BG => "470bg",
        sys::v4l2_colorspace_V4L2_COLORSPACE_JPEG => "jpeg",
        sys::v4l2_colorspace_V4L2_COLORSPACE_SRGB => "srgb",
        sys::v4l2_colorspace_V4L2_COLORSPACE_OPRGB => "oprgb",
        sys::v4l2_colorspace_V4L2_COLORSPACE_BT2020 => "bt2020",
        sys::v4l2_colorspace_V4L2_COLORSPACE_RAW => "raw",
        sys::v4l2_colorspace_V4L2_COLORSPACE_DCI_P3 => "dci-p3",
        _ => "unknown",
    }
}

/// Resolves a format's colour description (`priv_magic`: whether the driver's extended fields
/// `ycbcr_enc` and `quantization` are valid, i.e. `priv` held `V4L2_PIX_FMT_PRIV_MAGIC`), with
/// the configuration's overrides applied last.
pub fn resolve(
    format: PixelFormat,
    colorspace: u32,
    ycbcr_enc: u32,
    quantization: u32,
    priv_magic: bool,
    matrix_override: Option<YcbcrMatrix>,
    quantization_override: Option<Quantization>,
) -> ResolvedColor {
    let (ycbcr_enc, quantization) = if priv_magic { (ycbcr_enc, quantization) } else { (0, 0) };
    let is_rgb = matches!(format, PixelFormat::Rgb24 | PixelFormat::Bgr24);
    let mut approximated = false;
    let enc = if ycbcr_enc == sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_DEFAULT {
        match colorspace {
            sys::v4l2_colorspace_V4L2_COLORSPACE_REC709 | sys::v4l2_colorspace_V4L2_COLORSPACE_DCI_P3 => {
                sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_709
            }
            sys::v4l2_colorspace_V4L2_COLORSPACE_BT2020 => sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_BT2020,
            sys::v4l2_colorspace_V4L2_COLORSPACE_SMPTE240M => sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_SMPTE240M,
            _ => sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_601,
        }
    } else {
        ycbcr_enc
    };
    let matrix = match enc {
        sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_709 | sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_XV709 => YcbcrMatrix::Bt709,
        sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_BT2020 => YcbcrMatrix::Bt2020,
        sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_BT2020_CONST_LUM => {
            approximated = true;
            YcbcrMatrix::Bt2020
        }
        sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_SMPTE240M => {
            approximated = true;
            YcbcrMatrix::Bt709
        }
        _ => YcbcrMatrix::Bt601,
    };
    let q = match quantization {
        sys::v4l2_quantization_V4L2_QUANTIZATION_FULL_RANGE => Quantization::Full,
        sys::v4l2_quantization_V4L2_QUANTIZATION_LIM_RANGE => Quantization::Limited,
        _ if is_rgb && colorspace == sys::v4l2_colorspace_V4L2_COLORSPACE_BT2020 => Quantization::Limited,
        _ if is_rgb || colorspace == sys::v4l2_colorspace_V4L2_COLORSPACE_JPEG => Quantization::Full,
        _ => Quantization::Limited,
    };
    let matrix_origin = if matrix_override.is_some() {
        Origin::Config
    } else if ycbcr_enc == sys::v4l2_ycbcr_encoding_V4L2_YCBCR_ENC_DEFAULT {
        Origin::Default
    } else {
        Origin::Driver
    };
    let quantization_origin = match quantization_override {
        Some(Quantization::Default) | None if quantization == sys::v4l2_quantization_V4L2_QUANTIZATION_DEFAULT => Origin::Default,
        Some(Quantization::Default) | None => Origin::Driver,
        Some(_) => Origin::Config,
    };
    let q = match quantization_override {
        Some(o) if o != Quantization::Default => o,
        _ => q,
    };
    ResolvedColor {
        encoding: ColorEncoding {
            matrix: matrix_override.unwrap_or(matrix),
            quantization: q,
        },
        colorspace: colorspace_name(colorspace),
        matrix_origin,
        quantization_origin,
        approximated: approximated && matrix_override.is_none(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REC709: u32 = sys::v4l2_colorspace_V4L2_COLORSPACE_REC709;
    const SRGB: u32 = sys::v4l2_colorspace_V4L2_COLORSPACE_SRGB;
    const SDTV: u32 = sys::v4l2_colorspace_V4L2_COLORSPACE_SMPTE170M;
    const FULL: u32 = sys::v4l2_quantization_V4L2_QUANTIZATION_FULL_RANGE;
    const LIM: u32 = sys::v4l2_quantization_V4L2_QUANTIZATION_LIM_RANGE;

    #[test]
    fn defaults_follow_the_v4l2_rules() {
        // An HDMI 720p source: Rec. 709 colorspace, everything else default.
        let r = resolve(PixelFormat::Yuyv, REC709, 0, 0, true, None, None);
        assert_eq!(r.encoding.matrix, YcbcrMatrix::Bt709);
        assert_eq!(r.encoding.quantization, Quantization::Limited);
        assert_eq!((r.colorspace, r.matrix_origin, r.quantization_origin), ("rec709", Origin::Default, Origin::Default));
        // A webcam: SMPTE 170M, BT.601 limited.
        let r = resolve(PixelFormat::Nv12, SDTV, 0, 0, true, None, None);
        assert_eq!(r.encoding, ColorEncoding { matrix: YcbcrMatrix::Bt601, quantization: Quantization::Limited });
        // RGB defaults to full range, JPEG colorspace too.
        assert_eq!(resolve(PixelFormat::Rgb24, SRGB, 0, 0, true, None, None).encoding.quantization, Quantization::Full);
        let jpeg = sys::v4l2_colorspace_V4L2_COLORSPACE_JPEG;
        assert_eq!(resolve(PixelFormat::Yuyv, jpeg, 0, 0, true, None, None).encoding.quantization, Quantization::Full);
        // Grey is luma: limited by default.
        assert_eq!(resolve(PixelFormat::Grey, SRGB, 0, 0, true, None, None).encoding.quantization, Quantization::Limited);
    }

    #[test]
    fn the_driver_is_believed_then_the_configuration() {
        let r = resolve(PixelFormat::Yuyv, SDTV, 0, FULL, true, None, None);
        assert_eq!((r.encoding.quantization, r.quantization_origin), (Quantization::Full, Origin::Driver));
        let r = resolve(PixelFormat::Rgb24, SRGB, 0, LIM, true, None, None);
        assert_eq!(r.encoding.quantization, Quantization::Limited, "an RGB3 camera that says limited");
        // Extended fields without the magic are not read.
        let r = resolve(PixelFormat::Yuyv, SDTV, 2, FULL, false, None, None);
        assert_eq!(r.encoding, ColorEncoding { matrix: YcbcrMatrix::Bt601, quantization: Quantization::Limited });
        let r = resolve(PixelFormat::Yuyv, SDTV, 0, 0, true, Some(YcbcrMatrix::Bt709), Some(Quantization::Full));
        assert_eq!(r.encoding, ColorEncoding { matrix: YcbcrMatrix::Bt709, quantization: Quantization::Full });
        assert_eq!((r.matrix_origin, r.quantization_origin), (Origin::Config, Origin::Config));
        let r = resolve(PixelFormat::Yuyv, sys::v4l2_colorspace_V4L2_COLORSPACE_SMPTE240M, 0, 0, true, None, None);
        assert!(r.approximated && r.encoding.matrix == YcbcrMatrix::Bt709);
    }
}
