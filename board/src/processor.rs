//! The per-frame work, behind one small trait.
//!
//! [`FrameProcessor`] is the seam between the board (capture, threads, display) and whatever
//! turns a camera frame into what the display shows. The board ships two kinds:
//! - [`Passthrough`]: shows the camera image and **no depth**. It runs no network; it exists to
//!   test capture, display and fault handling on a real V4L2 driver, and is always labelled
//!   `passthrough` in the HUD and telemetry.
//! - [`crate::runtime_processor::RuntimeProcessor`]: the depth network through
//!   `dsn_runtime::Pipeline`.

use crate::frame::{FrameMeta, FrameRef, RgbImage, RuntimeError, TruthDepth};

/// Why a frame could not be processed (the board skips it and counts it).
#[derive(Debug)]
pub enum ProcessError {
    /// The frame itself is malformed.
    Frame(RuntimeError),
    /// The frame's size or format is not one the processor can take.
    Unsupported(&'static str),
    /// The processor failed; the text says where.
    Failed(&'static str),
    /// The processor failed with a message from below (no allocation: a fixed-size string).
    Detail(heapless::String<96>),
}

impl core::fmt::Display for ProcessError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ProcessError::Frame(e) => write!(f, "bad frame: {e}"),
            ProcessError::Unsupported(s) => write!(f, "unsupported frame: {s}"),
            ProcessError::Failed(s) => write!(f, "processing failed: {s}"),
            ProcessError::Detail(s) => write!(f, "processing failed: {s}"),
        }
    }
}

impl std::error::Error for ProcessError {}

impl From<RuntimeError> for ProcessError {
    fn from(e: RuntimeError) -> Self {
        ProcessError::Frame(e)
    }
}

/// A depth map in millimetres whose storage is reused.
#[derive(Clone, Debug, Default)]
pub struct DepthMap {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Depth in mm, `[height, width]` row-major; `0.0` marks an invalid pixel (outside the
    /// endoscope's field of view, or not predicted).
    pub mm: Vec<f32>,
}

impl DepthMap {
    /// Sets the size, growing the storage only when needed.
    pub fn set_size(&mut self, width: u32, height: u32) {
        let n = width as usize * height as usize;
        if self.mm.len() < n {
            self.mm.resize(n, 0.0);
        }
        self.width = width;
        self.height = height;
    }

    /// The values of the current size.
    pub fn values(&self) -> &[f32] {
        &self.mm[..self.width as usize * self.height as usize]
    }

    /// The values of the current size, writable.
    pub fn values_mut(&mut self) -> &mut [f32] {
        let n = self.width as usize * self.height as usize;
        &mut self.mm[..n]
    }

    /// Depth at the centre pixel in mm, if the map is non-empty and the pixel valid.
    pub fn centre_mm(&self) -> Option<f32> {
        if self.width == 0 || self.height == 0 {
            return None;
        }
        let v = self.mm[(self.height as usize / 2) * self.width as usize + self.width as usize / 2];
        (v > 0.0 && v.is_finite()).then_some(v)
    }
}

/// What the display shows for one frame, written in place by a [`FrameProcessor`] (the
/// buffers are reused; nothing is allocated per frame once sizes are stable).
#[derive(Clone, Debug)]
pub struct ProcessedView {
    /// The frame this view came from.
    pub meta: FrameMeta,
    /// The camera image in RGB888 (any size; the display scales it).
    pub image: RgbImage,
    /// True when `depth` holds this frame's prediction.
    pub has_depth: bool,
    /// Predicted depth in mm.
    pub depth: DepthMap,
    /// Camera position in mm in the first frame's camera coordinates (x right, y down,
    /// z forward), integrated from the relative poses; `None` without a pose.
    pub position_mm: Option<[f32; 3]>,
    /// The integrated camera-to-world pose (world = the camera of the first frame after the
    /// last reset; mm); `None` without a pose.
    pub world: Option<dsn_runtime::Pose>,
    /// Time the processor took for this frame, in microseconds.
    pub process_us: u32,
    /// abs-rel of this frame's depth against the simulator's truth, when known.
    pub abs_rel: Option<f32>,
    /// Why the processor reset its recurrent state on this frame by its own policy (a sequence
    /// gap, a restarted sequence, a scene cut), if it did.
    pub reset: Option<&'static str>,
    /// The valid region of the network's view in force for this frame (model-input pixels):
    /// `Some(None)` the whole view, `Some(Some(e))` inside the ellipse `e`; `None` without a
    /// network. Depth outside it is invalid (0).
    pub fov: Option<dsn_runtime::FovMask>,
    /// Why the region is what it is: `configured`, `detected`, `no border`, `dark` (the last
    /// region kept), `unfit` (kept) or the reason a fit was implausible (`too small`, ...).
    pub fov_why: &'static str,
}

impl ProcessedView {
    /// An empty view.
    pub fn new(meta: FrameMeta) -> Self {
        ProcessedView {
            meta,
            image: RgbImage::default(),
            has_depth: false,
            depth: DepthMap::default(),
            position_mm: None,
            world: None,
            process_us: 0,
            abs_rel: None,
            reset: None,
            fov: None,
            fov_why: "",
        }
    }
}

/// The per-frame work: camera frame in, what the display shows out.
pub trait FrameProcessor: Send {
    /// Short name for the HUD and telemetry (`passthrough`, `dsn-f32`, ...).
    fn name(&self) -> &'static str;

    /// True when this processor runs the depth network (false for [`Passthrough`]).
    fn is_inference(&self) -> bool;

    /// Threads the processor works on: the inference thread and its own workers (1: none).
    fn threads(&self) -> usize {
        1
    }

    /// The network's int8 kernel tier (`scalar`, `avx2`, ...), for telemetry; `None` when the
    /// processor runs no network.
    fn tier(&self) -> Option<&'static str> {
        None
    }

    /// Processes one frame into `out`. `out.meta` is set by the caller.
    fn process(
        &mut self,
        frame: &FrameRef<'_>,
        out: &mut ProcessedView,
    ) -> Result<(), ProcessError>;

    /// Forgets everything carried from earlier frames (recurrent state, trajectory). Called
    /// at start, when the stream restarts or the camera is reopened, and after a gap in
    /// sequence numbers larger than the processor can bridge.
    fn reset(&mut self);

    /// The largest frame stride the network was trained on (the blob's `max_stride`; 1 for a
    /// processor without a network): how far the board may decimate the camera for it.
    fn trained_max_stride(&self) -> u32 {
        1
    }

    /// The largest number of lost frames after which the recurrent state is still kept
    /// (`u32::MAX`: the processor decides itself and reports it in [`ProcessedView::reset`]).
    fn max_gap(&self) -> u32 {
        u32::MAX
    }

    /// Copies the network-view image of the last processed frame (the model's input, RGB8
    /// `[h, w, 3]`, the same grid as the depth map) into `out`; returns false when there is none
    /// or `out` is not exactly its size.
    fn network_view(&self, _out: &mut [u8]) -> bool {
        false
    }

    /// Resamples the true depth of a frame onto the grid of the depth this processor writes
    /// (for accuracy figures). Returns false when it cannot. The default accepts truth of the
    /// same size as the last depth map only.
    fn resample_truth(&self, truth: &TruthDepth, out: &mut DepthMap) -> bool {
        if !truth.present || truth.width == 0 || truth.height == 0 {
            return false;
        }
        let n = truth.width as usize * truth.height as usize;
        out.set_size(truth.width, truth.height);
        out.values_mut().copy_from_slice(&truth.depth_mm[..n]);
        true
    }
}

/// Shows the camera image and no depth. It runs no network.
#[derive(Debug)]
pub struct Passthrough {
    max_width: u32,
    max_height: u32,
}

impl Passthrough {
    /// A passthrough that converts frames to RGB at most `max_width` x `max_height` pixels
    /// (larger frames are scaled down, keeping the aspect ratio).
    pub fn new(max_width: u32, max_height: u32) -> Self {
        Passthrough {
            max_width: max_width.max(1),
            max_height: max_height.max(1),
        }
    }
}

impl Default for Passthrough {
    fn default() -> Self {
        Passthrough::new(640, 480)
    }
}

/// The size that fits `w` x `h` into `max_w` x `max_h` keeping the aspect ratio (never larger
/// than the original).
pub fn fit_size(w: u32, h: u32, max_w: u32, max_h: u32) -> (u32, u32) {
    if w <= max_w && h <= max_h {
        return (w, h);
    }
    let sx = max_w as f64 / w as f64;
    let sy = max_h as f64 / h as f64;
    let s = sx.min(sy);
    (
        ((w as f64 * s) as u32).max(1),
        ((h as f64 * s) as u32).max(1),
    )
}

impl FrameProcessor for Passthrough {
    fn name(&self) -> &'static str {
        "passthrough"
    }

    fn is_inference(&self) -> bool {
        false
    }

    fn process(
        &mut self,
        frame: &FrameRef<'_>,
        out: &mut ProcessedView,
    ) -> Result<(), ProcessError> {
        let (w, h) = fit_size(
            frame.width(),
            frame.height(),
            self.max_width,
            self.max_height,
        );
        out.image.set_size(w, h);
        frame.to_rgb_scaled(out.image.pixels_mut(), w, h);
        out.has_depth = false;
        out.depth.set_size(0, 0);
        out.position_mm = None;
        out.world = None;
        out.abs_rel = None;
        out.reset = None;
        Ok(())
    }

    fn reset(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::PixelFormat;

    #[test]
    fn passthrough_shows_the_image_and_no_depth() {
        let meta = FrameMeta::new(PixelFormat::Rgb24, 2, 1);
        let data = [10, 20, 30, 40, 50, 60];
        let f = FrameRef::new(meta, &data).unwrap();
        let mut p = Passthrough::default();
        let mut v = ProcessedView::new(meta);
        p.process(&f, &mut v).unwrap();
        assert_eq!(v.image.pixels(), &data);
        assert!(!v.has_depth);
        assert!(!p.is_inference());
        assert_eq!(p.name(), "passthrough");
    }

    #[test]
    fn passthrough_scales_large_frames_down() {
        let meta = FrameMeta::new(PixelFormat::Grey, 1280, 720);
        let data = vec![128u8; 1280 * 720];
        let f = FrameRef::new(meta, &data).unwrap();
        let mut p = Passthrough::new(640, 480);
        let mut v = ProcessedView::new(meta);
        p.process(&f, &mut v).unwrap();
        assert_eq!((v.image.width, v.image.height), (640, 360));
    }

    #[test]
    fn fit_keeps_aspect() {
        assert_eq!(fit_size(320, 180, 640, 480), (320, 180));
        assert_eq!(fit_size(1920, 1080, 640, 480), (640, 360));
        assert_eq!(fit_size(480, 960, 640, 480), (240, 480));
    }

    #[test]
    fn centre_depth() {
        let mut d = DepthMap::default();
        assert_eq!(d.centre_mm(), None);
        d.set_size(3, 3);
        d.values_mut()[4] = 42.0;
        assert_eq!(d.centre_mm(), Some(42.0));
        d.values_mut()[4] = 0.0;
        assert_eq!(d.centre_mm(), None);
    }
}
