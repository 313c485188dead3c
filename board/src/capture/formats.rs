//! The board's side of pixel formats: V4L2 four-character codes, the order of preference, and
//! the size a source delivers a format at. The formats themselves, their validation and their
//! decoding are the runtime's ([`dsn_runtime::PixelFormat`], [`dsn_runtime::frame::frame_len`],
//! [`dsn_runtime::Frame::rgb_at`]).

use crate::frame::PixelFormat;

/// Every format, in the order the board prefers them when a camera offers several.
pub const PREFERRED_FORMATS: [PixelFormat; 6] = [
    PixelFormat::Yuyv,
    PixelFormat::Uyvy,
    PixelFormat::Nv12,
    PixelFormat::Rgb24,
    PixelFormat::Bgr24,
    PixelFormat::Grey,
];

/// The V4L2 four-character code of `format` (`YUYV`, `UYVY`, `NV12`, `RGB3`, `BGR3`, `GREY`).
pub const fn fourcc(format: PixelFormat) -> [u8; 4] {
    match format {
        PixelFormat::Yuyv => *b"YUYV",
        PixelFormat::Uyvy => *b"UYVY",
        PixelFormat::Nv12 => *b"NV12",
        PixelFormat::Rgb24 => *b"RGB3",
        PixelFormat::Bgr24 => *b"BGR3",
        PixelFormat::Grey => *b"GREY",
    }
}

/// The format with this V4L2 four-character code, if the board reads it.
pub fn from_fourcc(code: [u8; 4]) -> Option<PixelFormat> {
    PREFERRED_FORMATS.iter().copied().find(|&f| fourcc(f) == code)
}

/// The four-character code as text (for logs and telemetry).
pub const fn name(format: PixelFormat) -> &'static str {
    match format {
        PixelFormat::Yuyv => "YUYV",
        PixelFormat::Uyvy => "UYVY",
        PixelFormat::Nv12 => "NV12",
        PixelFormat::Rgb24 => "RGB3",
        PixelFormat::Bgr24 => "BGR3",
        PixelFormat::Grey => "GREY",
    }
}

/// The largest size, at most `width` x `height` pixels, that `format` can carry: the width
/// rounded down to even for YUYV, UYVY and NV12 and the height for NV12 (their chroma is shared
/// by pixel pairs, and the runtime refuses odd sizes). A V4L2 camera is asked for this size
/// when it offers an odd one; the pattern and Y4M sources deliver it (cropping the last column
/// or row). May be 0 when a dimension is 1.
pub const fn carried_size(format: PixelFormat, width: u32, height: u32) -> (u32, u32) {
    match format {
        PixelFormat::Yuyv | PixelFormat::Uyvy => (width & !1, height),
        PixelFormat::Nv12 => (width & !1, height & !1),
        PixelFormat::Rgb24 | PixelFormat::Bgr24 | PixelFormat::Grey => (width, height),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourcc_round_trip_and_unknown_codes() {
        for f in PREFERRED_FORMATS {
            assert_eq!(from_fourcc(fourcc(f)), Some(f));
            assert_eq!(name(f).as_bytes(), &fourcc(f));
        }
        assert_eq!(from_fourcc(*b"MJPG"), None);
    }

    #[test]
    fn subsampled_formats_carry_even_sizes() {
        assert_eq!(carried_size(PixelFormat::Yuyv, 333, 251), (332, 251));
        assert_eq!(carried_size(PixelFormat::Uyvy, 333, 251), (332, 251));
        assert_eq!(carried_size(PixelFormat::Nv12, 333, 251), (332, 250));
        assert_eq!(carried_size(PixelFormat::Rgb24, 333, 251), (333, 251));
        assert_eq!(carried_size(PixelFormat::Grey, 1, 1), (1, 1));
        assert_eq!(carried_size(PixelFormat::Nv12, 1, 1), (0, 0));
    }
}
