//! Crop and resize so that the camera's intrinsics become the model's.
//!
//! Pixel coordinates follow OpenCV: pixel (u, v) has its centre at (u, v), the image spans
//! [-0.5, W - 0.5] x [-0.5, H - 0.5], and a pinhole camera with intrinsics (fx, fy, cx, cy) sees the
//! ray (X/Z, Y/Z) at `u = fx * X/Z + cx`, `v = fy * Y/Z + cy`.
//!
//! A model trained with intrinsics (fx', fy', cx', cy') at input size W' x H' sees the same ray at
//! `u' = fx' * X/Z + cx'`. So model pixel u' samples the camera frame at
//! `u = cx + (u' - cx') * fx / fx'` (and likewise in v): an axis-aligned crop and a scale, which is
//! what the paper does to bring every sequence to uniform intrinsics. The mapping is computed once in
//! `f64` and kept in Q16.16; sampling is bilinear with Q11 weights and a single rounding, so every
//! target produces the same bytes.

use crate::color::ColorEncoding;
use crate::error::RuntimeError;
use crate::frame::{Bgr24, Fetch, Frame, Grey, Nv12, PixelFormat, Rgb24, Uyvy, Yuyv};

/// Pinhole intrinsics in pixels, at a stated image size, OpenCV pixel-centre convention (see the
/// module docs). Lens distortion is not modelled: undistort upstream if the scope needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point x, pixels from the centre of the left column.
    pub cx: f32,
    /// Principal point y, pixels from the centre of the top row.
    pub cy: f32,
}

impl Intrinsics {
    fn valid(&self) -> bool {
        self.fx.is_finite()
            && self.fy.is_finite()
            && self.cx.is_finite()
            && self.cy.is_finite()
            && self.fx > 0.0
            && self.fy > 0.0
    }
}

/// Half a source pixel of slack (in Q16.16 terms about 65 units) for the coverage test, so that a
/// crop that exactly touches the frame edge is not refused over rounding.
const COVER_EPS: f64 = 1e-3;

const Q: u32 = 16;
const ONE: i64 = 1 << Q;
const WBITS: u32 = 11;
const WONE: u32 = 1 << WBITS;

/// One axis of the mapping: model index `i` samples the source at `start + i * step` (Q16.16
/// source pixels), clamped to [0, src_len - 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Axis {
    start: i64,
    step: i64,
    src_len: u32,
    dst_len: u32,
}

impl Axis {
    /// `offset`, `scale`: model pixel i samples source pixel `offset + i * scale`.
    fn new(offset: f64, scale: f64, src_len: u32, dst_len: u32) -> Result<Self, RuntimeError> {
        if !(offset.is_finite() && scale.is_finite() && scale > 0.0) {
            return Err(RuntimeError::BadIntrinsics);
        }
        // The model's image spans [-0.5, dst - 0.5]; its footprint in the source must lie inside
        // [-0.5, src - 0.5].
        let lo = offset - 0.5 * scale;
        let hi = offset + (f64::from(dst_len) - 0.5) * scale;
        if lo < -0.5 - COVER_EPS || hi > f64::from(src_len) - 0.5 + COVER_EPS {
            return Err(RuntimeError::CannotCover);
        }
        Ok(Axis {
            start: libm::round(offset * ONE as f64) as i64,
            step: libm::round(scale * ONE as f64) as i64,
            src_len,
            dst_len,
        })
    }

    /// Source index of the lower neighbour and the Q11 weight of the upper one.
    #[inline]
    fn tap(&self, i: u32) -> (usize, usize, u32) {
        let max = (i64::from(self.src_len) - 1) << Q;
        let p = (self.start + i64::from(i) * self.step).clamp(0, max);
        let i0 = (p >> Q) as usize;
        let frac = ((p & (ONE - 1)) >> (Q - WBITS)) as u32;
        let i1 = if frac == 0 { i0 } else { i0 + 1 };
        (i0, i1.min(self.src_len as usize - 1), frac)
    }

    fn source_of(&self, i: f64) -> f64 {
        (self.start as f64 + i * self.step as f64) / ONE as f64
    }
}

/// The crop-and-resize from a camera frame to the model's input, in fixed point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CropResize {
    x: Axis,
    y: Axis,
}

impl CropResize {
    /// The mapping that makes a `frame_width` x `frame_height` camera with intrinsics `camera` look
    /// like a `input_width` x `input_height` camera with intrinsics `model` (all in pixels).
    ///
    /// Errors: [`RuntimeError::BadIntrinsics`] (non-finite, or focal length <= 0),
    /// [`RuntimeError::FrameSize`] (a zero or oversized dimension), [`RuntimeError::CannotCover`]
    /// (the model's field of view reaches outside the camera's frame).
    pub fn new(
        camera: Intrinsics,
        frame_width: u32,
        frame_height: u32,
        model: Intrinsics,
        input_width: u32,
        input_height: u32,
    ) -> Result<Self, RuntimeError> {
        if !camera.valid() || !model.valid() {
            return Err(RuntimeError::BadIntrinsics);
        }
        check_dims(frame_width, frame_height)?;
        check_dims(input_width, input_height)?;
        let sx = f64::from(camera.fx) / f64::from(model.fx);
        let sy = f64::from(camera.fy) / f64::from(model.fy);
        let ox = f64::from(camera.cx) - f64::from(model.cx) * sx;
        let oy = f64::from(camera.cy) - f64::from(model.cy) * sy;
        Ok(CropResize {
            x: Axis::new(ox, sx, frame_width, input_width)?,
            y: Axis::new(oy, sy, frame_height, input_height)?,
        })
    }

    /// A plain crop-and-scale: the source rectangle with top-left corner (`left`, `top`) and size
    /// `width` x `height` (source pixels, corner convention: the full frame is (0, 0, W, H)) is
    /// resized onto `input_width` x `input_height`.
    ///
    /// Errors: [`RuntimeError::FrameSize`], [`RuntimeError::CannotCover`] (the rectangle leaves the
    /// frame), [`RuntimeError::BadIntrinsics`] (a non-finite or non-positive size).
    #[allow(clippy::too_many_arguments)]
    pub fn from_rect(
        frame_width: u32,
        frame_height: u32,
        left: f32,
        top: f32,
        width: f32,
        height: f32,
        input_width: u32,
        input_height: u32,
    ) -> Result<Self, RuntimeError> {
        check_dims(frame_width, frame_height)?;
        check_dims(input_width, input_height)?;
        let sx = f64::from(width) / f64::from(input_width);
        let sy = f64::from(height) / f64::from(input_height);
        let ox = f64::from(left) + 0.5 * sx - 0.5;
        let oy = f64::from(top) + 0.5 * sy - 0.5;
        Ok(CropResize {
            x: Axis::new(ox, sx, frame_width, input_width)?,
            y: Axis::new(oy, sy, frame_height, input_height)?,
        })
    }

    /// Source frame width, pixels.
    pub fn frame_width(&self) -> u32 {
        self.x.src_len
    }

    /// Source frame height, pixels.
    pub fn frame_height(&self) -> u32 {
        self.y.src_len
    }

    /// Model input width, pixels.
    pub fn input_width(&self) -> u32 {
        self.x.dst_len
    }

    /// Model input height, pixels.
    pub fn input_height(&self) -> u32 {
        self.y.dst_len
    }

    /// The source position (pixels, centre convention) that model pixel (`u`, `v`) samples, as the
    /// fixed-point mapping holds it (before clamping to the frame).
    pub fn source_of(&self, u: f64, v: f64) -> (f64, f64) {
        (self.x.source_of(u), self.y.source_of(v))
    }

    /// The crop in the source, corner convention: `(left, top, width, height)` in source pixels.
    pub fn crop_rect(&self) -> (f64, f64, f64, f64) {
        let sx = self.x.step as f64 / ONE as f64;
        let sy = self.y.step as f64 / ONE as f64;
        let (l, t) = self.source_of(-0.5, -0.5);
        (
            l + 0.5,
            t + 0.5,
            sx * f64::from(self.x.dst_len),
            sy * f64::from(self.y.dst_len),
        )
    }

    /// Checks that `frame` has the size this mapping was built for.
    pub fn check_frame(&self, frame: &Frame<'_>) -> Result<(), RuntimeError> {
        if frame.width() != self.x.src_len || frame.height() != self.y.src_len {
            return Err(RuntimeError::FrameGeometry {
                expected_width: self.x.src_len,
                expected_height: self.y.src_len,
                width: frame.width(),
                height: frame.height(),
            });
        }
        Ok(())
    }

    /// Writes model row `row` (0 = top) as RGB8, layout `[W, 3]`, into `out[..3 * input_width]`.
    ///
    /// Errors: [`RuntimeError::FrameGeometry`] (the frame is not the mapped size),
    /// [`RuntimeError::BufferTooShort`] (`out` too short), [`RuntimeError::FrameSize`] (`row` out of
    /// range).
    pub fn resize_row(
        &self,
        frame: &Frame<'_>,
        color: ColorEncoding,
        row: u32,
        out: &mut [u8],
    ) -> Result<(), RuntimeError> {
        self.check_frame(frame)?;
        if row >= self.y.dst_len {
            return Err(RuntimeError::FrameSize {
                width: self.x.dst_len,
                height: row,
            });
        }
        let need = 3 * self.x.dst_len as usize;
        let got = out.len();
        let out = out
            .get_mut(..need)
            .ok_or(RuntimeError::BufferTooShort { needed: need, got })?;
        match frame.format() {
            PixelFormat::Yuyv => self.row_for::<Yuyv>(frame, color, row, out),
            PixelFormat::Uyvy => self.row_for::<Uyvy>(frame, color, row, out),
            PixelFormat::Nv12 => self.row_for::<Nv12>(frame, color, row, out),
            PixelFormat::Rgb24 => self.row_for::<Rgb24>(frame, color, row, out),
            PixelFormat::Bgr24 => self.row_for::<Bgr24>(frame, color, row, out),
            PixelFormat::Grey => self.row_for::<Grey>(frame, color, row, out),
        }
        Ok(())
    }

    fn row_for<F: Fetch>(&self, frame: &Frame<'_>, color: ColorEncoding, row: u32, out: &mut [u8]) {
        let (y0, y1, wy) = self.y.tap(row);
        let r0 = frame.rows(y0);
        let r1 = frame.rows(y1);
        let wy0 = WONE - wy;
        for (i, px) in out.chunks_exact_mut(3).enumerate() {
            let (x0, x1, wx) = self.x.tap(i as u32);
            let wx0 = WONE - wx;
            let a = F::fetch(r0, x0, color);
            let b = F::fetch(r0, x1, color);
            let c = F::fetch(r1, x0, color);
            let d = F::fetch(r1, x1, color);
            let (w00, w01, w10, w11) = (wx0 * wy0, wx * wy0, wx0 * wy, wx * wy);
            for ch in 0..3 {
                let acc = u32::from(a[ch]) * w00
                    + u32::from(b[ch]) * w01
                    + u32::from(c[ch]) * w10
                    + u32::from(d[ch]) * w11;
                px[ch] = ((acc + (1 << (2 * WBITS - 1))) >> (2 * WBITS)) as u8;
            }
        }
    }
}

fn check_dims(w: u32, h: u32) -> Result<(), RuntimeError> {
    if w == 0 || h == 0 || w > crate::frame::MAX_FRAME_DIM || h > crate::frame::MAX_FRAME_DIM {
        return Err(RuntimeError::FrameSize {
            width: w,
            height: h,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(fx: f32, fy: f32, cx: f32, cy: f32) -> Intrinsics {
        Intrinsics { fx, fy, cx, cy }
    }

    #[test]
    fn mapping_numbers_follow_the_intrinsics() {
        // Camera: 640x480, f = 400, centred. Model: 256x192 at f = 200, centred: scale 2, the crop
        // is 512x384 centred in the frame.
        let m = CropResize::new(
            cam(400.0, 400.0, 319.5, 239.5),
            640,
            480,
            cam(200.0, 200.0, 127.5, 95.5),
            256,
            192,
        )
        .unwrap();
        let (l, t, w, h) = m.crop_rect();
        assert!(
            (l - 64.0).abs() < 1e-3 && (t - 48.0).abs() < 1e-3,
            "{l} {t}"
        );
        assert!(
            (w - 512.0).abs() < 1e-3 && (h - 384.0).abs() < 1e-3,
            "{w} {h}"
        );
        let (u, v) = m.source_of(127.5, 95.5);
        assert!((u - 319.5).abs() < 1e-3 && (v - 239.5).abs() < 1e-3);
    }

    #[test]
    fn a_camera_narrower_than_the_model_is_refused() {
        // Camera f = 400 at 320 px wide sees +-0.4 rad-ish; model f = 100 at 256 wide sees far more.
        let e = CropResize::new(
            cam(400.0, 400.0, 159.5, 119.5),
            320,
            240,
            cam(100.0, 100.0, 127.5, 95.5),
            256,
            192,
        );
        assert_eq!(e.unwrap_err(), RuntimeError::CannotCover);
        // Principal point pushed so far right that the crop leaves the frame.
        let e = CropResize::new(
            cam(200.0, 200.0, 600.0, 239.5),
            640,
            480,
            cam(200.0, 200.0, 127.5, 95.5),
            256,
            192,
        );
        assert_eq!(e.unwrap_err(), RuntimeError::CannotCover);
        let e = CropResize::new(
            cam(f32::NAN, 1.0, 0.0, 0.0),
            640,
            480,
            cam(200.0, 200.0, 127.5, 95.5),
            256,
            192,
        );
        assert_eq!(e.unwrap_err(), RuntimeError::BadIntrinsics);
    }

    #[test]
    fn exact_full_frame_cover_is_accepted() {
        let m = CropResize::from_rect(640, 480, 0.0, 0.0, 640.0, 480.0, 256, 192).unwrap();
        let (l, t, w, h) = m.crop_rect();
        assert!(
            l.abs() < 1e-3
                && t.abs() < 1e-3
                && (w - 640.0).abs() < 1e-2
                && (h - 480.0).abs() < 1e-2
        );
        assert!(CropResize::from_rect(640, 480, -1.0, 0.0, 640.0, 480.0, 256, 192).is_err());
    }

    #[test]
    fn identity_copies_pixels() {
        let mut buf = [0u8; 5 * 4 * 3];
        for (i, b) in buf.iter_mut().enumerate() {
            *b = (i * 7 % 251) as u8;
        }
        let f = Frame::new(PixelFormat::Rgb24, 5, 4, 15, &buf).unwrap();
        let m = CropResize::from_rect(5, 4, 0.0, 0.0, 5.0, 4.0, 5, 4).unwrap();
        let mut row = [0u8; 15];
        for y in 0..4 {
            m.resize_row(&f, ColorEncoding::DEFAULT, y, &mut row).unwrap();
            assert_eq!(&row[..], &buf[y as usize * 15..][..15]);
        }
        assert!(m.resize_row(&f, ColorEncoding::DEFAULT, 4, &mut row).is_err());
        assert!(m
            .resize_row(&f, ColorEncoding::DEFAULT, 0, &mut row[..14])
            .is_err());
        let other = Frame::new(PixelFormat::Rgb24, 4, 4, 15, &buf).unwrap();
        assert!(matches!(
            m.resize_row(&other, ColorEncoding::DEFAULT, 0, &mut row),
            Err(RuntimeError::FrameGeometry { .. })
        ));
    }
}
