//! Camera frames: pixel formats, a borrowed view ([`FrameRef`]) and an owned, reusable buffer
//! ([`FrameBuf`]), plus conversion of any supported format to RGB888 for display.

use dsn_runtime::color::{decode_rgb, decode_yuv, expand_limited};
use dsn_runtime::ColorEncoding;
use std::time::Instant;

/// A pixel format the board accepts from a camera (the ones the runtime takes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    /// Packed 4:2:2, bytes `Y0 U Y1 V`, 2 bytes per pixel (V4L2 `YUYV`).
    Yuyv,
    /// Packed 4:2:2, bytes `U Y0 V Y1`, 2 bytes per pixel (V4L2 `UYVY`).
    Uyvy,
    /// Planar 4:2:0: a Y plane, then one interleaved `U V` plane at half height (V4L2 `NV12`).
    Nv12,
    /// Packed `R G B`, 3 bytes per pixel (V4L2 `RGB3`).
    Rgb24,
    /// Packed `B G R`, 3 bytes per pixel (V4L2 `BGR3`).
    Bgr24,
    /// 8-bit luma only, 1 byte per pixel (V4L2 `GREY`).
    Grey,
}

/// Every format, in the order the board prefers them when a camera offers several.
pub const PREFERRED_FORMATS: [PixelFormat; 6] = [
    PixelFormat::Yuyv,
    PixelFormat::Uyvy,
    PixelFormat::Nv12,
    PixelFormat::Rgb24,
    PixelFormat::Bgr24,
    PixelFormat::Grey,
];

impl PixelFormat {
    /// The V4L2 four-character code of this format.
    pub const fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Uyvy => *b"UYVY",
            PixelFormat::Nv12 => *b"NV12",
            PixelFormat::Rgb24 => *b"RGB3",
            PixelFormat::Bgr24 => *b"BGR3",
            PixelFormat::Grey => *b"GREY",
        }
    }

    /// The format with this V4L2 four-character code, if the board supports it.
    pub fn from_fourcc(code: [u8; 4]) -> Option<Self> {
        PREFERRED_FORMATS
            .iter()
            .copied()
            .find(|f| f.fourcc() == code)
    }

    /// The four-character code as text (for logs and telemetry).
    pub fn name(self) -> &'static str {
        match self {
            PixelFormat::Yuyv => "YUYV",
            PixelFormat::Uyvy => "UYVY",
            PixelFormat::Nv12 => "NV12",
            PixelFormat::Rgb24 => "RGB3",
            PixelFormat::Bgr24 => "BGR3",
            PixelFormat::Grey => "GREY",
        }
    }

    /// Bytes per pixel in the first plane (1 for the Y plane of NV12).
    pub const fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Yuyv | PixelFormat::Uyvy => 2,
            PixelFormat::Rgb24 | PixelFormat::Bgr24 => 3,
            PixelFormat::Nv12 | PixelFormat::Grey => 1,
        }
    }

    /// The runtime's name for the same layout.
    pub const fn to_runtime(self) -> dsn_runtime::PixelFormat {
        match self {
            PixelFormat::Yuyv => dsn_runtime::PixelFormat::Yuyv,
            PixelFormat::Uyvy => dsn_runtime::PixelFormat::Uyvy,
            PixelFormat::Nv12 => dsn_runtime::PixelFormat::Nv12,
            PixelFormat::Rgb24 => dsn_runtime::PixelFormat::Rgb24,
            PixelFormat::Bgr24 => dsn_runtime::PixelFormat::Bgr24,
            PixelFormat::Grey => dsn_runtime::PixelFormat::Grey,
        }
    }

    /// The smallest valid stride (bytes per line of the first plane) for `width` pixels.
    pub const fn min_stride(self, width: u32) -> usize {
        let w = width as usize;
        match self {
            // 4:2:2 packs two pixels in four bytes; an odd width still needs the full pair.
            PixelFormat::Yuyv | PixelFormat::Uyvy => w.div_ceil(2) * 4,
            // The interleaved chroma line holds a U V pair per two pixels.
            PixelFormat::Nv12 => w.div_ceil(2) * 2,
            _ => w * self.bytes_per_pixel(),
        }
    }

    /// Bytes one frame needs with this stride and height (both planes for NV12; the chroma
    /// plane of NV12 has the same stride as the luma plane and `ceil(height / 2)` lines).
    pub const fn frame_bytes(self, stride: usize, height: u32) -> usize {
        let h = height as usize;
        match self {
            PixelFormat::Nv12 => stride * h + stride * h.div_ceil(2),
            _ => stride * h,
        }
    }
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// Width or height is zero, or larger than [`MAX_DIMENSION`].
    BadSize {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// The stride is smaller than one line of pixels needs.
    StrideTooSmall {
        /// The stride given, in bytes.
        stride: usize,
        /// The smallest valid stride, in bytes.
        min: usize,
    },
    /// Fewer bytes than the format, stride and height need.
    Truncated {
        /// Bytes present.
        len: usize,
        /// Bytes needed.
        need: usize,
    },
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FrameError::BadSize { width, height } => write!(f, "bad frame size {width}x{height}"),
            FrameError::StrideTooSmall { stride, min } => {
                write!(
                    f,
                    "stride {stride} bytes is below the {min} bytes a line needs"
                )
            }
            FrameError::Truncated { len, need } => {
                write!(f, "frame has {len} bytes, its format needs {need}")
            }
        }
    }
}

impl std::error::Error for FrameError {}

/// The largest width or height the board accepts, in pixels.
pub const MAX_DIMENSION: u32 = 8192;

/// Where a frame came from and when: everything about a frame except its pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameMeta {
    /// Pixel layout of the bytes.
    pub format: PixelFormat,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes per line of the first plane (at least [`PixelFormat::min_stride`]).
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
            stride: format.min_stride(width),
            sequence: 0,
            timestamp_us: 0,
            epoch: 0,
            dropped_before: 0,
            received_at: Instant::now(),
            color: ColorEncoding::DEFAULT,
            decimation: 1,
        }
    }

    /// Checks size and stride and returns the byte count a frame with this metadata needs.
    pub fn required_bytes(&self) -> Result<usize, FrameError> {
        if self.width == 0
            || self.height == 0
            || self.width > MAX_DIMENSION
            || self.height > MAX_DIMENSION
        {
            return Err(FrameError::BadSize {
                width: self.width,
                height: self.height,
            });
        }
        let min = self.format.min_stride(self.width);
        if self.stride < min {
            return Err(FrameError::StrideTooSmall {
                stride: self.stride,
                min,
            });
        }
        Ok(self.format.frame_bytes(self.stride, self.height))
    }
}

/// A borrowed camera frame: metadata plus the bytes, checked to be long enough.
#[derive(Clone, Copy, Debug)]
pub struct FrameRef<'a> {
    meta: FrameMeta,
    data: &'a [u8],
}

impl<'a> FrameRef<'a> {
    /// Wraps `data`, checking it holds a whole frame as `meta` describes (extra bytes are cut).
    pub fn new(meta: FrameMeta, data: &'a [u8]) -> Result<Self, FrameError> {
        let need = meta.required_bytes()?;
        match data.get(..need) {
            Some(data) => Ok(FrameRef { meta, data }),
            None => Err(FrameError::Truncated {
                len: data.len(),
                need,
            }),
        }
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

    /// The RGB888 colour of pixel (`x`, `y`); both must be inside the frame. Decoded with the
    /// runtime's decoder in the frame's [`FrameMeta::color`], as the network input is.
    #[inline]
    pub fn rgb_at(&self, x: u32, y: u32) -> [u8; 3] {
        let (x, y, s, d) = (x as usize, y as usize, self.meta.stride, self.data);
        let enc = self.meta.color;
        match self.meta.format {
            PixelFormat::Yuyv => {
                let p = y * s + (x & !1) * 2;
                decode_yuv(d[p + (x & 1) * 2], d[p + 1], d[p + 3], enc)
            }
            PixelFormat::Uyvy => {
                let p = y * s + (x & !1) * 2;
                decode_yuv(d[p + 1 + (x & 1) * 2], d[p], d[p + 2], enc)
            }
            PixelFormat::Nv12 => {
                let luma = d[y * s + x];
                let c = s * self.meta.height as usize + (y / 2) * s + (x & !1);
                decode_yuv(luma, d[c], d[c + 1], enc)
            }
            PixelFormat::Rgb24 => {
                let p = y * s + x * 3;
                decode_rgb([d[p], d[p + 1], d[p + 2]], enc)
            }
            PixelFormat::Bgr24 => {
                let p = y * s + x * 3;
                decode_rgb([d[p + 2], d[p + 1], d[p]], enc)
            }
            PixelFormat::Grey => {
                let v = d[y * s + x];
                let v = if enc.rgb_limited() { expand_limited(v) } else { v };
                [v, v, v]
            }
        }
    }

    /// Converts the frame to RGB888 into `dst` (`[dst_h, dst_w, 3]`, nearest-neighbour
    /// resampling). `dst` must hold at least `dst_w * dst_h * 3` bytes.
    pub fn to_rgb_scaled(&self, dst: &mut [u8], dst_w: u32, dst_h: u32) {
        if dst_w == 0 || dst_h == 0 {
            return;
        }
        let (w, h) = (self.meta.width, self.meta.height);
        let rows = dst
            .chunks_exact_mut(dst_w as usize * 3)
            .take(dst_h as usize);
        for (dy, row) in rows.enumerate() {
            let sy = ((dy as u64 * h as u64) / dst_h as u64) as u32;
            for (dx, px) in row.chunks_exact_mut(3).enumerate() {
                let sx = ((dx as u64 * w as u64) / dst_w as u64) as u32;
                px.copy_from_slice(&self.rgb_at(sx, sy));
            }
        }
    }
}

/// BT.601 limited-range YCbCr to RGB888: the runtime's decoder ([`dsn_runtime::color`]).
#[inline]
pub fn yuv_to_rgb(y: u8, u: u8, v: u8) -> [u8; 3] {
    dsn_runtime::color::yuv_to_rgb(y, u, v, dsn_runtime::YuvRange::Limited)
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
    pub fn as_frame(&self) -> Result<FrameRef<'_>, FrameError> {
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

    fn meta(format: PixelFormat, w: u32, h: u32) -> FrameMeta {
        FrameMeta::new(format, w, h)
    }

    #[test]
    fn the_display_decodes_as_the_network_input_does() {
        use dsn_runtime::{Quantization, YcbcrMatrix};
        // Every format and encoding: the board's pixel equals the runtime's for the same bytes.
        let (w, h) = (6u32, 4u32);
        for format in [PixelFormat::Yuyv, PixelFormat::Uyvy, PixelFormat::Nv12, PixelFormat::Rgb24, PixelFormat::Bgr24, PixelFormat::Grey] {
            let mut m = meta(format, w, h);
            let n = m.required_bytes().unwrap();
            let bytes: Vec<u8> = (0..n).map(|i| (i * 37 % 256) as u8).collect();
            for matrix in [YcbcrMatrix::Bt601, YcbcrMatrix::Bt709, YcbcrMatrix::Bt2020] {
                for quantization in [Quantization::Default, Quantization::Limited, Quantization::Full] {
                    m.color = ColorEncoding { matrix, quantization };
                    let f = FrameRef { meta: m, data: &bytes };
                    let rf = dsn_runtime::Frame::new(format.to_runtime(), w, h, m.stride, &bytes).unwrap();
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
    fn fourcc_round_trip_and_unknown_codes() {
        for f in PREFERRED_FORMATS {
            assert_eq!(PixelFormat::from_fourcc(f.fourcc()), Some(f));
        }
        assert_eq!(PixelFormat::from_fourcc(*b"MJPG"), None);
    }

    #[test]
    fn sizes_per_format() {
        assert_eq!(PixelFormat::Yuyv.min_stride(5), 12);
        assert_eq!(PixelFormat::Rgb24.min_stride(5), 15);
        assert_eq!(PixelFormat::Nv12.min_stride(5), 6);
        assert_eq!(PixelFormat::Nv12.frame_bytes(8, 5), 8 * 5 + 8 * 3);
        assert_eq!(PixelFormat::Grey.frame_bytes(7, 3), 21);
    }

    #[test]
    fn refuses_short_data_bad_stride_and_bad_size() {
        let m = meta(PixelFormat::Yuyv, 4, 2);
        assert_eq!(
            FrameRef::new(m, &[0; 15]).unwrap_err(),
            FrameError::Truncated { len: 15, need: 16 }
        );
        let mut s = m;
        s.stride = 6;
        assert!(matches!(
            FrameRef::new(s, &[0; 64]),
            Err(FrameError::StrideTooSmall { .. })
        ));
        let z = meta(PixelFormat::Grey, 0, 2);
        assert!(matches!(
            FrameRef::new(z, &[0; 64]),
            Err(FrameError::BadSize { .. })
        ));
        // Extra bytes (a driver buffer larger than the image) are cut off.
        let f = FrameRef::new(m, &[0; 40]).unwrap();
        assert_eq!(f.data().len(), 16);
    }

    #[test]
    fn yuv_conversion_of_reference_colours() {
        assert_eq!(yuv_to_rgb(16, 128, 128), [0, 0, 0]);
        assert_eq!(yuv_to_rgb(235, 128, 128), [255, 255, 255]);
        // BT.601 red is about (81, 90, 240).
        let red = yuv_to_rgb(81, 90, 240);
        assert!(red[0] > 250 && red[1] < 5 && red[2] < 5, "{red:?}");
        for c in [[255u8, 0, 0], [0, 255, 0], [0, 0, 255], [128, 64, 32]] {
            let [y, u, v] = rgb_to_yuv(c[0], c[1], c[2]);
            let back = yuv_to_rgb(y, u, v);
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
