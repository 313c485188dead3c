//! Camera frames: a borrowed view ([`FrameRef`]) and an owned, reusable buffer ([`FrameBuf`]),
//! with the board's metadata (sequence, epoch, receipt time, colour encoding, decimation).
//!
//! Formats, geometry checks and pixel decoding are the runtime's: a [`FrameRef`] is checked by
//! [`dsn_runtime::frame::frame_len`] and wraps a [`dsn_runtime::Frame`], whose decoder both the
//! display and the network input use.

use dsn_runtime::frame::frame_len;
use dsn_runtime::{ColorEncoding, Frame};
use std::time::Instant;

/// The one pixel format type: the runtime's (the board adds only V4L2 codes and preferences,
/// in [`crate::capture::formats`]).
pub use dsn_runtime::frame::PixelFormat;
/// The largest frame width or height accepted, in pixels (the runtime's limit).
pub use dsn_runtime::frame::MAX_FRAME_DIM;
/// Why a frame was refused: the runtime's error ([`RuntimeError::FrameSize`],
/// [`RuntimeError::OddDimension`], [`RuntimeError::StrideTooSmall`],
/// [`RuntimeError::BufferTooShort`]).
pub use dsn_runtime::RuntimeError;

/// Where a frame came from and when: everything about a frame except its pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameMeta {
    /// Pixel layout of the bytes.
    pub format: PixelFormat,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes per line of the first plane (at least [`PixelFormat::min_stride`] of the width).
    pub stride: usize,
    /// The source's frame sequence number (V4L2 `sequence`; wraps at 2^32).
    pub sequence: u32,
    /// The source's timestamp in microseconds (V4L2: CLOCK_MONOTONIC of the capture).
    pub timestamp_us: u64,
    /// Increments each time the stream starts again (open, reconnect, restart after a fatal
    /// error). A change tells the inference stage to reset its recurrent state.
    pub epoch: u32,
    /// Frames the source lost just before this one, counted from sequence numbers.
    pub dropped_before: u32,
    /// When the board received the frame (for the latency figures).
    pub received_at: Instant,
    /// How the source encodes colour (resolved from the V4L2 format, or configured); the
    /// network input and the display both decode with it.
    pub color: ColorEncoding,
    /// The board's decimation stride when this frame was passed on: the network is shown every
    /// `decimation`-th camera frame on purpose (1: every frame). Sequence steps of about
    /// `decimation` are the plan, not lost frames.
    pub decimation: u32,
}

impl FrameMeta {
    /// Metadata for a frame of this format and size with the smallest stride, sequence 0.
    pub fn new(format: PixelFormat, width: u32, height: u32) -> Self {
        FrameMeta {
            format,
            width,
            height,
            stride: format.min_stride(width as usize),
            sequence: 0,
            timestamp_us: 0,
            epoch: 0,
            dropped_before: 0,
            received_at: Instant::now(),
            color: ColorEncoding::DEFAULT,
            decimation: 1,
        }
    }

    /// Checks size and stride and returns the bytes a frame with this metadata needs: the
    /// runtime's one validation ([`frame_len`]: sizes within [`MAX_FRAME_DIM`], even where the
    /// format shares chroma between pixels, a stride that holds a row, a last row that may stop
    /// at its last pixel).
    pub fn required_bytes(&self) -> Result<usize, RuntimeError> {
        frame_len(self.format, self.width, self.height, self.stride)
    }
}

/// A borrowed camera frame: metadata plus the bytes, checked once to hold the whole frame.
#[derive(Clone, Copy, Debug)]
pub struct FrameRef<'a> {
    meta: FrameMeta,
    data: &'a [u8],
    frame: Frame<'a>,
}

impl<'a> FrameRef<'a> {
    /// Wraps `data`, checking it holds a whole frame as `meta` describes (extra bytes are cut).
    pub fn new(meta: FrameMeta, data: &'a [u8]) -> Result<Self, RuntimeError> {
        let need = meta.required_bytes()?;
        let data = data.get(..need).ok_or(RuntimeError::BufferTooShort {
            needed: need,
            got: data.len(),
        })?;
        let frame = Frame::new(meta.format, meta.width, meta.height, meta.stride, data)?;
        Ok(FrameRef { meta, data, frame })
    }

    /// The frame's metadata.
    pub fn meta(&self) -> &FrameMeta {
        &self.meta
    }

    /// Pixel format.
    pub fn format(&self) -> PixelFormat {
        self.meta.format
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.meta.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.meta.height
    }

    /// Bytes per line of the first plane.
    pub fn stride(&self) -> usize {
        self.meta.stride
    }

    /// Sequence number from the source.
    pub fn sequence(&self) -> u32 {
        self.meta.sequence
    }

    /// Source timestamp in microseconds.
    pub fn timestamp_us(&self) -> u64 {
        self.meta.timestamp_us
    }

    /// The frame's bytes, exactly [`FrameMeta::required_bytes`] long.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// The same frame as the runtime reads it (untagged: no sequence or timestamp).
    pub fn runtime(&self) -> Frame<'a> {
        self.frame
    }

    /// The RGB888 colour of pixel (`x`, `y`), black outside the frame. Decoded by the runtime
    /// ([`Frame::rgb_at`]) in the frame's [`FrameMeta::color`], as the network input is.
    #[inline]
    pub fn rgb_at(&self, x: u32, y: u32) -> [u8; 3] {
        self.frame.rgb_at(x, y, self.meta.color).unwrap_or([0; 3])
    }

    /// Converts the frame to RGB888 into `dst` (`[dst_h, dst_w, 3]`, nearest-neighbour
    /// resampling), decoded by the runtime ([`Frame::to_rgb_nearest`]) in the frame's
    /// [`FrameMeta::color`]. `dst` must hold at least `dst_w * dst_h * 3` bytes (only whole rows
    /// it holds are written).
    pub fn to_rgb_scaled(&self, dst: &mut [u8], dst_w: u32, dst_h: u32) {
        self.frame.to_rgb_nearest(self.meta.color, dst, dst_w, dst_h);
    }
}

/// RGB888 to BT.601 limited-range YCbCr, in integer arithmetic.
#[inline]
pub fn rgb_to_yuv(r: u8, g: u8, b: u8) -> [u8; 3] {
    let (r, g, b) = (r as i32, g as i32, b as i32);
    let y = ((66 * r + 129 * g + 25 * b + 128) >> 8) + 16;
    let u = ((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128;
    let v = ((112 * r - 94 * g - 18 * b + 128) >> 8) + 128;
    [
        y.clamp(0, 255) as u8,
        u.clamp(0, 255) as u8,
        v.clamp(0, 255) as u8,
    ]
}

/// Depth the simulator says is true for a frame, carried beside it for accuracy figures.
#[derive(Clone, Debug, Default)]
pub struct TruthDepth {
    /// Width of the depth map in pixels.
    pub width: u32,
    /// Height of the depth map in pixels.
    pub height: u32,
    /// Depth in millimetres, `[height, width]` row-major; `0.0` where there is no truth.
    pub depth_mm: Vec<f32>,
    /// True when `depth_mm` holds this frame's truth.
    pub present: bool,
    /// The true camera-to-world pose (OpenCV camera axes, mm), when known.
    pub pose: Option<dsn_runtime::Pose>,
}

/// An owned frame whose storage is reused from frame to frame (it only grows).
#[derive(Debug)]
pub struct FrameBuf {
    /// The frame's metadata.
    pub meta: FrameMeta,
    data: Vec<u8>,
    len: usize,
    /// True depth, when the source knows it (the simulator).
    pub truth: TruthDepth,
}

impl FrameBuf {
    /// An empty buffer with room for `capacity` bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        FrameBuf {
            meta: FrameMeta::new(PixelFormat::Grey, 1, 1),
            data: vec![0; capacity],
            len: 0,
            truth: TruthDepth::default(),
        }
    }

    /// Makes room for `len` bytes (growing the storage only when needed) and returns them to
    /// be filled; the metadata is set to `meta`.
    pub fn prepare(&mut self, meta: FrameMeta, len: usize) -> &mut [u8] {
        if self.data.len() < len {
            self.data.resize(len, 0);
        }
        self.meta = meta;
        self.len = len;
        self.truth.present = false;
        self.truth.pose = None;
        &mut self.data[..len]
    }

    /// Copies `src` in as a frame described by `meta`.
    pub fn fill(&mut self, meta: FrameMeta, src: &[u8]) {
        self.prepare(meta, src.len()).copy_from_slice(src);
    }

    /// The bytes of the current frame.
    pub fn bytes(&self) -> &[u8] {
        &self.data[..self.len]
    }

    /// A checked borrowed view of the current frame.
    pub fn as_frame(&self) -> Result<FrameRef<'_>, RuntimeError> {
        FrameRef::new(self.meta, self.bytes())
    }
}

/// An RGB888 image whose storage is reused (it only grows).
#[derive(Clone, Debug, Default)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `[height, width, 3]` bytes, R then G then B.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// Sets the size, growing the storage only when needed.
    pub fn set_size(&mut self, width: u32, height: u32) {
        let n = width as usize * height as usize * 3;
        if self.data.len() < n {
            self.data.resize(n, 0);
        }
        self.width = width;
        self.height = height;
    }

    /// The pixels of the current size.
    pub fn pixels(&self) -> &[u8] {
        &self.data[..self.width as usize * self.height as usize * 3]
    }

    /// The pixels of the current size, writable.
    pub fn pixels_mut(&mut self) -> &mut [u8] {
        let n = self.width as usize * self.height as usize * 3;
        &mut self.data[..n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::formats::PREFERRED_FORMATS;
    use dsn_runtime::color::decode_yuv;

    fn meta(format: PixelFormat, w: u32, h: u32) -> FrameMeta {
        FrameMeta::new(format, w, h)
    }

    #[test]
    fn the_display_decodes_as_the_network_input_does() {
        use dsn_runtime::{Quantization, YcbcrMatrix};
        // Every format and encoding: the board's pixel equals the runtime's for the same bytes.
        let (w, h) = (6u32, 4u32);
        for format in PREFERRED_FORMATS {
            let mut m = meta(format, w, h);
            let n = m.required_bytes().unwrap();
            let bytes: Vec<u8> = (0..n).map(|i| (i * 37 % 256) as u8).collect();
            for matrix in [YcbcrMatrix::Bt601, YcbcrMatrix::Bt709, YcbcrMatrix::Bt2020] {
                for quantization in [Quantization::Default, Quantization::Limited, Quantization::Full] {
                    m.color = ColorEncoding { matrix, quantization };
                    let f = FrameRef::new(m, &bytes).unwrap();
                    let rf = Frame::new(format, w, h, m.stride, &bytes).unwrap();
                    for y in 0..h {
                        for x in 0..w {
                            assert_eq!(Some(f.rgb_at(x, y)), rf.rgb_at(x, y, m.color), "{format:?} {matrix:?} {quantization:?} ({x}, {y})");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_board_accepts_exactly_what_the_runtime_accepts() {
        let buf = [0u8; 4096];
        for format in PREFERRED_FORMATS {
            for (w, h) in [(4, 4), (5, 4), (4, 5), (5, 5), (1, 1), (0, 2)] {
                for extra in [0usize, 3] {
                    let stride = format.min_stride(w as usize) + extra;
                    let m = FrameMeta { stride, ..meta(format, w, h) };
                    let board = FrameRef::new(m, &buf).map(|_| ());
                    let runtime = Frame::new(format, w, h, stride, &buf).map(|_| ());
                    assert_eq!(board, runtime, "{format:?} {w}x{h} stride {stride}");
                }
            }
        }
    }

    #[test]
    fn sizes_strides_and_lengths() {
        // Odd widths of shared-chroma formats are refused (a V4L2 camera is asked for the even
        // width instead; the pattern and Y4M sources deliver it).
        for f in [PixelFormat::Yuyv, PixelFormat::Uyvy, PixelFormat::Nv12] {
            assert!(matches!(meta(f, 5, 4).required_bytes(), Err(RuntimeError::OddDimension { .. })), "{f:?}");
        }
        assert!(matches!(meta(PixelFormat::Nv12, 4, 5).required_bytes(), Err(RuntimeError::OddDimension { .. })));
        assert_eq!(meta(PixelFormat::Rgb24, 5, 3).required_bytes(), Ok(45));
        // NV12: the UV plane starts after `stride * height` bytes and has `height / 2` rows.
        assert_eq!(meta(PixelFormat::Nv12, 8, 6).required_bytes(), Ok(8 * 6 + 8 * 3));
        // A last row that stops at its last pixel is enough.
        let m = FrameMeta { stride: 16, ..meta(PixelFormat::Grey, 7, 3) };
        assert_eq!(m.required_bytes(), Ok(16 * 2 + 7));
        // The largest size is the runtime's.
        assert!(meta(PixelFormat::Grey, MAX_FRAME_DIM, 1).required_bytes().is_ok());
        assert!(matches!(meta(PixelFormat::Grey, MAX_FRAME_DIM + 1, 1).required_bytes(), Err(RuntimeError::FrameSize { .. })));
    }

    #[test]
    fn refuses_short_data_bad_stride_and_bad_size() {
        let m = meta(PixelFormat::Yuyv, 4, 2);
        assert_eq!(
            FrameRef::new(m, &[0; 15]).unwrap_err(),
            RuntimeError::BufferTooShort { needed: 16, got: 15 }
        );
        let mut s = m;
        s.stride = 6;
        assert!(matches!(
            FrameRef::new(s, &[0; 64]),
            Err(RuntimeError::StrideTooSmall { .. })
        ));
        let z = meta(PixelFormat::Grey, 0, 2);
        assert!(matches!(
            FrameRef::new(z, &[0; 64]),
            Err(RuntimeError::FrameSize { .. })
        ));
        // Extra bytes (a driver buffer larger than the image) are cut off.
        let f = FrameRef::new(m, &[0; 40]).unwrap();
        assert_eq!(f.data().len(), 16);
        assert_eq!(f.rgb_at(4, 0), [0; 3], "outside the frame is black");
    }

    #[test]
    fn the_encoder_round_trips_through_the_runtime_decoder() {
        let dec = |y, u, v| decode_yuv(y, u, v, ColorEncoding::DEFAULT);
        assert_eq!(dec(16, 128, 128), [0, 0, 0]);
        assert_eq!(dec(235, 128, 128), [255, 255, 255]);
        for c in [[255u8, 0, 0], [0, 255, 0], [0, 0, 255], [128, 64, 32]] {
            let [y, u, v] = rgb_to_yuv(c[0], c[1], c[2]);
            let back = dec(y, u, v);
            for k in 0..3 {
                assert!(
                    (back[k] as i32 - c[k] as i32).abs() <= 3,
                    "{c:?} -> {back:?}"
                );
            }
        }
    }

    #[test]
    fn every_format_decodes_the_same_picture() {
        // A 4x2 picture: left half red, right half blue, second row green.
        let want = |x: u32, y: u32| -> [u8; 3] {
            if y == 1 {
                [0, 255, 0]
            } else if x < 2 {
                [255, 0, 0]
            } else {
                [0, 0, 255]
            }
        };
        let (w, h) = (4u32, 2u32);
        for f in PREFERRED_FORMATS {
            let m = meta(f, w, h);
            let mut d = vec![0u8; m.required_bytes().unwrap()];
            for y in 0..h {
                for x in 0..w {
                    let [r, g, b] = want(x, y);
                    let [yy, u, v] = rgb_to_yuv(r, g, b);
                    let s = m.stride;
                    let (x, y) = (x as usize, y as usize);
                    match f {
                        PixelFormat::Yuyv => {
                            d[y * s + x * 2] = yy;
                            d[y * s + (x & !1) * 2 + 1] = u;
                            d[y * s + (x & !1) * 2 + 3] = v;
                        }
                        PixelFormat::Uyvy => {
                            d[y * s + x * 2 + 1] = yy;
                            d[y * s + (x & !1) * 2] = u;
                            d[y * s + (x & !1) * 2 + 2] = v;
                        }
                        PixelFormat::Nv12 => {
                            d[y * s + x] = yy;
                            if y == 0 {
                                let c = s * h as usize + (x & !1);
                                d[c] = u;
                                d[c + 1] = v;
                            }
                        }
                        PixelFormat::Rgb24 => d[y * s + x * 3..][..3].copy_from_slice(&[r, g, b]),
                        PixelFormat::Bgr24 => d[y * s + x * 3..][..3].copy_from_slice(&[b, g, r]),
                        PixelFormat::Grey => d[y * s + x] = yy,
                    }
                }
            }
            let fr = FrameRef::new(m, &d).unwrap();
            for y in 0..h {
                for x in 0..w {
                    let got = fr.rgb_at(x, y);
                    let exp = want(x, y);
                    if f == PixelFormat::Grey {
                        let [yy, _, _] = rgb_to_yuv(exp[0], exp[1], exp[2]);
                        assert_eq!(got, [yy; 3]);
                    } else if f == PixelFormat::Nv12 && y == 1 {
                        // 4:2:0 shares chroma with row 0: only the luma matches green.
                        continue;
                    } else {
                        for k in 0..3 {
                            assert!((got[k] as i32 - exp[k] as i32).abs() <= 3, "{f:?} {x},{y}");
                        }
                    }
                }
            }
            let mut rgb = vec![0u8; 2 * 3];
            fr.to_rgb_scaled(&mut rgb, 2, 1);
            assert_eq!(&rgb[..3], &fr.rgb_at(0, 0));
            assert_eq!(&rgb[3..], &fr.rgb_at(2, 0));
        }
    }

    #[test]
    fn frame_buf_reuses_its_storage() {
        let mut b = FrameBuf::with_capacity(64);
        let p = b.data.as_ptr();
        b.fill(meta(PixelFormat::Grey, 4, 4), &[7; 16]);
        assert_eq!(b.bytes(), &[7; 16]);
        b.fill(meta(PixelFormat::Grey, 8, 8), &[9; 64]);
        assert_eq!(b.data.as_ptr(), p);
        assert_eq!(b.as_frame().unwrap().rgb_at(7, 7), [9, 9, 9]);
    }
}
