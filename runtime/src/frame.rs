//! Camera frames as V4L2 delivers them: a pixel format, a size, row strides and borrowed bytes.
//!
//! A [`Frame`] is checked once when it is built; after that every pixel read is in bounds.

use crate::color::{decode_rgb, decode_yuv, expand_limited, ColorEncoding};
use crate::error::RuntimeError;

/// The largest frame width or height accepted, in pixels. Keeps every fixed-point coordinate
/// (Q16.16 in an `i64`) and every byte offset far from overflow.
pub const MAX_FRAME_DIM: u32 = 16_384;

/// Pixel layouts the runtime reads. Names and byte orders are V4L2's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    /// `V4L2_PIX_FMT_YUYV`: packed 4:2:2, bytes `Y0 U Y1 V` per two pixels. Width must be even.
    Yuyv,
    /// `V4L2_PIX_FMT_UYVY`: packed 4:2:2, bytes `U Y0 V Y1` per two pixels. Width must be even.
    Uyvy,
    /// `V4L2_PIX_FMT_NV12`: a Y plane (one byte per pixel), then an interleaved `U V` plane at half
    /// width and half height. Width and height must be even.
    Nv12,
    /// `V4L2_PIX_FMT_RGB24`: packed `R G B`, 3 bytes per pixel.
    Rgb24,
    /// `V4L2_PIX_FMT_BGR24`: packed `B G R`, 3 bytes per pixel.
    Bgr24,
    /// `V4L2_PIX_FMT_GREY`: one luma byte per pixel; R = G = B = Y. Full range (0 black, 255 white)
    /// unless the [`ColorEncoding`] says limited ([`ColorEncoding::rgb_limited`]: 16 black, 235
    /// white, expanded to full range).
    Grey,
}

impl PixelFormat {
    /// Every format, in declaration order.
    pub const ALL: [PixelFormat; 6] = [PixelFormat::Yuyv, PixelFormat::Uyvy, PixelFormat::Nv12, PixelFormat::Rgb24, PixelFormat::Bgr24, PixelFormat::Grey];

    /// Bytes per pixel in the first (or only) plane's rows: 2 for YUYV/UYVY, 1 for NV12's Y plane
    /// and GREY, 3 for RGB24/BGR24.
    pub const fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Yuyv | PixelFormat::Uyvy => 2,
            PixelFormat::Nv12 | PixelFormat::Grey => 1,
            PixelFormat::Rgb24 | PixelFormat::Bgr24 => 3,
        }
    }

    /// Whether the format stores YCbCr (and so depends on the Y'CbCr matrix of a [`ColorEncoding`]).
    pub const fn is_yuv(self) -> bool {
        matches!(
            self,
            PixelFormat::Yuyv | PixelFormat::Uyvy | PixelFormat::Nv12
        )
    }

    /// The smallest row stride, in bytes, for a row of `width` pixels (first plane).
    pub const fn min_stride(self, width: usize) -> usize {
        width * self.bytes_per_pixel()
    }
}

/// One camera frame, borrowed. Build it with [`Frame::new`] (single buffer, as V4L2's single-planar
/// API delivers) or [`Frame::nv12_planes`] (two buffers, as the multi-planar API does).
///
/// Byte lengths: a plane must hold at least `stride * (rows - 1) + row_bytes` bytes, so a buffer with
/// a short last row is accepted; longer buffers (page-rounded mmap buffers) are fine.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    format: PixelFormat,
    width: u32,
    height: u32,
    plane0: &'a [u8],
    stride0: usize,
    plane1: &'a [u8],
    stride1: usize,
    sequence: Option<u32>,
    timestamp_us: Option<u64>,
}

fn plane_need(stride: usize, rows: usize, row_bytes: usize) -> usize {
    if rows == 0 {
        0
    } else {
        stride.saturating_mul(rows - 1).saturating_add(row_bytes)
    }
}

fn check_size(format: PixelFormat, width: u32, height: u32) -> Result<(), RuntimeError> {
    if width == 0 || height == 0 || width > MAX_FRAME_DIM || height > MAX_FRAME_DIM {
        return Err(RuntimeError::FrameSize { width, height });
    }
    let odd_w = matches!(
        format,
        PixelFormat::Yuyv | PixelFormat::Uyvy | PixelFormat::Nv12
    ) && !width.is_multiple_of(2);
    let odd_h = format == PixelFormat::Nv12 && !height.is_multiple_of(2);
    if odd_w || odd_h {
        return Err(RuntimeError::OddDimension {
            format,
            width,
            height,
        });
    }
    Ok(())
}

fn check_stride(stride: usize, min: usize) -> Result<(), RuntimeError> {
    if stride < min {
        return Err(RuntimeError::StrideTooSmall { stride, min });
    }
    Ok(())
}

fn check_len(got: usize, needed: usize) -> Result<(), RuntimeError> {
    if got < needed {
        return Err(RuntimeError::BufferTooShort { needed, got });
    }
    Ok(())
}

/// The bytes a frame in one buffer (as [`Frame::new`] takes it) needs, after checking its
/// geometry: `width` and `height` in pixels within 1..=[`MAX_FRAME_DIM`], an even width for
/// YUYV, UYVY and NV12 and an even height for NV12 (their chroma is shared by pixel pairs),
/// and a `stride` (bytes between row starts) that holds a row. Each plane needs
/// `stride * (rows - 1) + row_bytes` bytes, so a last row that stops at its last pixel is
/// enough; NV12's UV plane starts at byte `stride * height` and has `height / 2` rows.
///
/// The one validation of frame geometry: [`Frame::new`] and the board's frames use it.
///
/// Errors: [`RuntimeError::FrameSize`], [`RuntimeError::OddDimension`],
/// [`RuntimeError::StrideTooSmall`].
pub fn frame_len(
    format: PixelFormat,
    width: u32,
    height: u32,
    stride: usize,
) -> Result<usize, RuntimeError> {
    check_size(format, width, height)?;
    let (w, h) = (width as usize, height as usize);
    let row = format.min_stride(w);
    check_stride(stride, row)?;
    Ok(if format == PixelFormat::Nv12 {
        // The UV row holds a U V pair per two pixels: `width` bytes.
        stride
            .saturating_mul(h)
            .saturating_add(plane_need(stride, h / 2, w))
    } else {
        plane_need(stride, h, row)
    })
}

impl<'a> Frame<'a> {
    /// A frame in one buffer. `width`, `height` in pixels; `stride` in bytes between the starts of
    /// consecutive rows. For NV12 the UV plane follows the Y plane at byte `stride * height`, with
    /// the same stride (V4L2's single-planar NV12).
    ///
    /// Checked by [`frame_len`]; errors: [`RuntimeError::FrameSize`],
    /// [`RuntimeError::OddDimension`], [`RuntimeError::StrideTooSmall`],
    /// [`RuntimeError::BufferTooShort`].
    pub fn new(
        format: PixelFormat,
        width: u32,
        height: u32,
        stride: usize,
        data: &'a [u8],
    ) -> Result<Self, RuntimeError> {
        check_len(data.len(), frame_len(format, width, height, stride)?)?;
        if format == PixelFormat::Nv12 {
            let (y, uv) = data.split_at(stride * height as usize);
            return Ok(Frame {
                format,
                width,
                height,
                plane0: y,
                stride0: stride,
                plane1: uv,
                stride1: stride,
                sequence: None,
                timestamp_us: None,
            });
        }
        Ok(Frame {
            format,
            width,
            height,
            plane0: data,
            stride0: stride,
            plane1: &[],
            stride1: 0,
            sequence: None,
            timestamp_us: None,
        })
    }

    /// An NV12 frame in two buffers: the Y plane (`y_stride` bytes per row, `height` rows) and the
    /// interleaved UV plane (`uv_stride` bytes per row, `height / 2` rows, `width` bytes used per row).
    ///
    /// Errors as [`Frame::new`].
    pub fn nv12_planes(
        width: u32,
        height: u32,
        y: &'a [u8],
        y_stride: usize,
        uv: &'a [u8],
        uv_stride: usize,
    ) -> Result<Self, RuntimeError> {
        check_size(PixelFormat::Nv12, width, height)?;
        let (w, h) = (width as usize, height as usize);
        check_stride(y_stride, w)?;
        check_stride(uv_stride, w)?;
        check_len(y.len(), plane_need(y_stride, h, w))?;
        check_len(uv.len(), plane_need(uv_stride, h / 2, w))?;
        Ok(Frame {
            format: PixelFormat::Nv12,
            width,
            height,
            plane0: y,
            stride0: y_stride,
            plane1: uv,
            stride1: uv_stride,
            sequence: None,
            timestamp_us: None,
        })
    }

    /// The same frame tagged with the capture's sequence number (V4L2 `v4l2_buffer.sequence`), used
    /// to detect dropped frames. Without one, frames are taken as consecutive.
    pub fn with_sequence(mut self, sequence: u32) -> Self {
        self.sequence = Some(sequence);
        self
    }

    /// The same frame tagged with its capture time in microseconds (any epoch; the pose history
    /// carries it through unchanged).
    pub fn with_timestamp_us(mut self, timestamp_us: u64) -> Self {
        self.timestamp_us = Some(timestamp_us);
        self
    }

    /// The pixel format.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The capture sequence number, if tagged.
    pub fn sequence(&self) -> Option<u32> {
        self.sequence
    }

    /// The capture time in microseconds, if tagged.
    pub fn timestamp_us(&self) -> Option<u64> {
        self.timestamp_us
    }

    /// The RGB8 value `[R, G, B]` of pixel (`x`, `y`) (column, row, from the top-left), or `None`
    /// outside the frame, decoded as `enc` says (YUV formats: its matrix and range; RGB and grey:
    /// limited range expanded); 4:2:0 and 4:2:2 chroma is taken from the sample that covers the
    /// pixel (no chroma interpolation).
    pub fn rgb_at(&self, x: u32, y: u32, enc: ColorEncoding) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let rows = self.rows(y as usize);
        Some(match self.format {
            PixelFormat::Yuyv => Yuyv::fetch(rows, x as usize, enc),
            PixelFormat::Uyvy => Uyvy::fetch(rows, x as usize, enc),
            PixelFormat::Nv12 => Nv12::fetch(rows, x as usize, enc),
            PixelFormat::Rgb24 => Rgb24::fetch(rows, x as usize, enc),
            PixelFormat::Bgr24 => Bgr24::fetch(rows, x as usize, enc),
            PixelFormat::Grey => Grey::fetch(rows, x as usize, enc),
        })
    }

    /// Decodes the whole frame to RGB8 at `dst_w` x `dst_h` pixels by nearest neighbour into
    /// `dst` (row-major, 3 bytes a pixel): destination pixel (`dx`, `dy`) is source pixel
    /// (`dx * width / dst_w`, `dy * height / dst_h`) as [`Frame::rgb_at`] decodes it in `enc`.
    /// Only whole rows that `dst` holds are written; nothing when a size is 0.
    pub fn to_rgb_nearest(&self, enc: ColorEncoding, dst: &mut [u8], dst_w: u32, dst_h: u32) {
        match self.format {
            PixelFormat::Yuyv => self.nearest::<Yuyv>(enc, dst, dst_w, dst_h),
            PixelFormat::Uyvy => self.nearest::<Uyvy>(enc, dst, dst_w, dst_h),
            PixelFormat::Nv12 => self.nearest::<Nv12>(enc, dst, dst_w, dst_h),
            PixelFormat::Rgb24 => self.nearest::<Rgb24>(enc, dst, dst_w, dst_h),
            PixelFormat::Bgr24 => self.nearest::<Bgr24>(enc, dst, dst_w, dst_h),
            PixelFormat::Grey => self.nearest::<Grey>(enc, dst, dst_w, dst_h),
        }
    }

    fn nearest<F: Fetch>(&self, enc: ColorEncoding, dst: &mut [u8], dst_w: u32, dst_h: u32) {
        if dst_w == 0 || dst_h == 0 {
            return;
        }
        let (w, h) = (u64::from(self.width), u64::from(self.height));
        let rows = dst.chunks_exact_mut(dst_w as usize * 3).take(dst_h as usize);
        for (dy, row) in rows.enumerate() {
            let src = self.rows((dy as u64 * h / u64::from(dst_h)) as usize);
            for (dx, px) in row.chunks_exact_mut(3).enumerate() {
                let sx = (dx as u64 * w / u64::from(dst_w)) as usize;
                px.copy_from_slice(&F::fetch(src, sx, enc));
            }
        }
    }

    /// The byte rows that hold pixel row `y` (which must be < height): the first plane's row and, for
    /// NV12, the UV row that covers it.
    pub(crate) fn rows(&self, y: usize) -> RowRef<'a> {
        let start0 = y * self.stride0;
        let p0 = self.plane0.get(start0..).unwrap_or(&[]);
        let p1 = if self.format == PixelFormat::Nv12 {
            self.plane1.get((y / 2) * self.stride1..).unwrap_or(&[])
        } else {
            &[]
        };
        RowRef { p0, p1 }
    }
}

/// The bytes of one pixel row (and its chroma row for NV12), from the row's first byte onward.
#[derive(Clone, Copy)]
pub(crate) struct RowRef<'a> {
    pub(crate) p0: &'a [u8],
    pub(crate) p1: &'a [u8],
}

#[inline]
fn byte(s: &[u8], i: usize) -> u8 {
    // Frames are validated at construction, so the fallback is never taken; it keeps reads
    // panic-free without `unsafe`.
    s.get(i).copied().unwrap_or(0)
}

/// Reads one RGB8 pixel of a format from a row. Monomorphised per format so the resize loops carry
/// no per-pixel format branch.
pub(crate) trait Fetch {
    fn fetch(row: RowRef<'_>, x: usize, enc: ColorEncoding) -> [u8; 3];
}

pub(crate) struct Yuyv;
pub(crate) struct Uyvy;
pub(crate) struct Nv12;
pub(crate) struct Rgb24;
pub(crate) struct Bgr24;
pub(crate) struct Grey;

impl Fetch for Yuyv {
    #[inline]
    fn fetch(row: RowRef<'_>, x: usize, enc: ColorEncoding) -> [u8; 3] {
        let pair = (x & !1) * 2;
        decode_yuv(
            byte(row.p0, 2 * x),
            byte(row.p0, pair + 1),
            byte(row.p0, pair + 3),
            enc,
        )
    }
}

impl Fetch for Uyvy {
    #[inline]
    fn fetch(row: RowRef<'_>, x: usize, enc: ColorEncoding) -> [u8; 3] {
        let pair = (x & !1) * 2;
        decode_yuv(
            byte(row.p0, 2 * x + 1),
            byte(row.p0, pair),
            byte(row.p0, pair + 2),
            enc,
        )
    }
}

impl Fetch for Nv12 {
    #[inline]
    fn fetch(row: RowRef<'_>, x: usize, enc: ColorEncoding) -> [u8; 3] {
        let c = x & !1;
        decode_yuv(byte(row.p0, x), byte(row.p1, c), byte(row.p1, c + 1), enc)
    }
}

impl Fetch for Rgb24 {
    #[inline]
    fn fetch(row: RowRef<'_>, x: usize, enc: ColorEncoding) -> [u8; 3] {
        decode_rgb(
            [
                byte(row.p0, 3 * x),
                byte(row.p0, 3 * x + 1),
                byte(row.p0, 3 * x + 2),
            ],
            enc,
        )
    }
}

impl Fetch for Bgr24 {
    #[inline]
    fn fetch(row: RowRef<'_>, x: usize, enc: ColorEncoding) -> [u8; 3] {
        decode_rgb(
            [
                byte(row.p0, 3 * x + 2),
                byte(row.p0, 3 * x + 1),
                byte(row.p0, 3 * x),
            ],
            enc,
        )
    }
}

impl Fetch for Grey {
    #[inline]
    fn fetch(row: RowRef<'_>, x: usize, enc: ColorEncoding) -> [u8; 3] {
        let g = byte(row.p0, x);
        let g = if enc.rgb_limited() { expand_limited(g) } else { g };
        [g, g, g]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_strides_and_lengths_are_checked() {
        let buf = [0u8; 4096];
        assert_eq!(
            Frame::new(PixelFormat::Rgb24, 0, 4, 12, &buf).unwrap_err(),
            RuntimeError::FrameSize {
                width: 0,
                height: 4
            }
        );
        assert!(matches!(
            Frame::new(PixelFormat::Yuyv, 5, 4, 16, &buf),
            Err(RuntimeError::OddDimension { .. })
        ));
        assert!(matches!(
            Frame::new(PixelFormat::Nv12, 4, 5, 4, &buf),
            Err(RuntimeError::OddDimension { .. })
        ));
        assert_eq!(
            Frame::new(PixelFormat::Rgb24, 4, 4, 11, &buf).unwrap_err(),
            RuntimeError::StrideTooSmall {
                stride: 11,
                min: 12
            }
        );
        // 3 full rows of stride 16 plus one row of 12 bytes.
        assert!(Frame::new(PixelFormat::Rgb24, 4, 4, 16, &buf[..60]).is_ok());
        assert_eq!(
            Frame::new(PixelFormat::Rgb24, 4, 4, 16, &buf[..59]).unwrap_err(),
            RuntimeError::BufferTooShort {
                needed: 60,
                got: 59
            }
        );
        // NV12 4x4, stride 8: Y plane 32 bytes, UV plane one stride + 4.
        assert!(Frame::new(PixelFormat::Nv12, 4, 4, 8, &buf[..44]).is_ok());
        assert!(Frame::new(PixelFormat::Nv12, 4, 4, 8, &buf[..43]).is_err());
        assert!(Frame::nv12_planes(4, 4, &buf[..28], 8, &buf[..12], 8).is_ok());
        assert!(Frame::nv12_planes(4, 4, &buf[..28], 8, &buf[..11], 8).is_err());
        assert!(Frame::nv12_planes(4, 4, &buf[..28], 8, &buf[..12], 3).is_err());
        assert!(Frame::new(PixelFormat::Grey, MAX_FRAME_DIM + 1, 1, 1 << 15, &buf).is_err());
        // The lengths `Frame::new` asks for are `frame_len`'s.
        assert_eq!(frame_len(PixelFormat::Rgb24, 4, 4, 16), Ok(60));
        assert_eq!(frame_len(PixelFormat::Nv12, 4, 4, 8), Ok(44));
        assert_eq!(frame_len(PixelFormat::Yuyv, 6, 2, 12), Ok(24));
    }

    #[test]
    fn out_of_frame_reads_are_none() {
        let buf = [7u8; 48];
        let f = Frame::new(PixelFormat::Grey, 4, 4, 4, &buf).unwrap();
        assert_eq!(f.rgb_at(3, 3, ColorEncoding::DEFAULT), Some([7, 7, 7]));
        assert_eq!(f.rgb_at(4, 0, ColorEncoding::DEFAULT), None);
        assert_eq!(f.rgb_at(0, 4, ColorEncoding::DEFAULT), None);
    }

    #[test]
    fn nearest_rgb_samples_rgb_at() {
        let buf: [u8; 48] = core::array::from_fn(|i| (i * 7) as u8);
        let f = Frame::new(PixelFormat::Yuyv, 6, 4, 12, &buf).unwrap();
        let enc = ColorEncoding::DEFAULT;
        let mut out = [0u8; 4 * 3 * 3];
        f.to_rgb_nearest(enc, &mut out, 4, 3);
        for dy in 0..3u32 {
            for dx in 0..4u32 {
                let i = (dy * 4 + dx) as usize * 3;
                assert_eq!(Some([out[i], out[i + 1], out[i + 2]]), f.rgb_at(dx * 6 / 4, dy * 4 / 3, enc));
            }
        }
        // A destination too short for the last row leaves it out; a zero size writes nothing.
        let mut short = [9u8; 4 * 3 * 2 + 5];
        f.to_rgb_nearest(enc, &mut short, 4, 3);
        assert_eq!(&short[24..], &[9; 5]);
        f.to_rgb_nearest(enc, &mut short, 0, 3);
    }

    #[test]
    fn tags_travel_with_the_frame() {
        let buf = [0u8; 16];
        let f = Frame::new(PixelFormat::Grey, 4, 4, 4, &buf)
            .unwrap()
            .with_sequence(41)
            .with_timestamp_us(1234);
        assert_eq!(f.sequence(), Some(41));
        assert_eq!(f.timestamp_us(), Some(1234));
    }
}
