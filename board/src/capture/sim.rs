//! The simulated endoscope (dsn-sim) as a camera: RGB24 frames with their true depth attached
//! (for the accuracy figures) and the simulator's frame index as the sequence number.

use super::{FrameSource, Next, Pacer, SourceError};
use crate::frame::{FrameBuf, FrameMeta, PixelFormat};
use dsn_sim::{Intrinsics, SimConfig, Simulator, Size};
use std::time::Instant;

/// The simulator as a frame source.
pub struct SimSource {
    sim: Simulator,
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    pacer: Pacer,
    frames: Option<u64>,
    sent: u64,
}

impl SimSource {
    /// A simulated sequence of `width` x `height` frames from `seed` (dsn-sim's seed presets) seen
    /// through a square-pixel camera with a horizontal field of view of `hfov_deg` degrees (whole
    /// angle; [`dsn_sim::DEFAULT_HFOV_DEG`] is the simulator's own default), paced at `fps` (0 = as
    /// fast as it renders), `frames` long (`None` = endless).
    pub fn new(
        seed: u64,
        width: u32,
        height: u32,
        hfov_deg: f64,
        fps: f64,
        frames: Option<u64>,
    ) -> Result<Self, SourceError> {
        let size = Size::new(height, width);
        let mut cfg = SimConfig::preset(seed, size);
        cfg.intrinsics = Intrinsics::try_from_hfov(size, hfov_deg)
            .map_err(|e| SourceError::Config(format!("simulator: {e}")))?;
        let sim =
            Simulator::new(cfg).map_err(|e| SourceError::Config(format!("simulator: {e}")))?;
        let n = width as usize * height as usize;
        Ok(SimSource {
            sim,
            width,
            height,
            rgb: vec![0; n * 3],
            depth: vec![0.0; n],
            pacer: Pacer::new(fps),
            frames,
            sent: 0,
        })
    }

    /// The simulated camera's intrinsics at the frame size: `[fx, fy, cx, cy]` in pixels, OpenCV
    /// convention.
    pub fn intrinsics(&self) -> [f32; 4] {
        let k = self.sim.config().intrinsics;
        [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]
    }
}

impl FrameSource for SimSource {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn next_frame(&mut self, dst: &mut FrameBuf) -> Result<Next, SourceError> {
        if self.frames.is_some_and(|n| self.sent >= n) {
            return Ok(Next::Ended);
        }
        self.pacer.wait();
        let info = self
            .sim
            .render_next(&mut self.rgb, &mut self.depth)
            .map_err(|e| SourceError::Format(format!("simulator: {e}")))?;
        let mut meta = FrameMeta::new(PixelFormat::Rgb24, self.width, self.height);
        meta.sequence = info.index as u32;
        meta.timestamp_us = (info.timestamp_s * 1e6) as u64;
        meta.received_at = Instant::now();
        dst.fill(meta, &self.rgb);
        let t = &mut dst.truth;
        if t.depth_mm.len() < self.depth.len() {
            t.depth_mm.resize(self.depth.len(), 0.0);
        }
        t.depth_mm[..self.depth.len()].copy_from_slice(&self.depth);
        t.width = self.width;
        t.height = self.height;
        t.present = true;
        t.pose = Some(info.pose.to_runtime());
        self.sent += 1;
        Ok(Next::Frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_field_of_view_sets_the_intrinsics() {
        for hfov in [90.0f64, 100.0] {
            let s = SimSource::new(3, 64, 48, hfov, 0.0, Some(1)).unwrap();
            let [fx, fy, cx, cy] = s.intrinsics();
            let want = 32.0 / (0.5 * hfov).to_radians().tan();
            assert!((fx as f64 - want).abs() < 1e-4 && fx == fy, "{hfov}: fx {fx}, want {want}");
            assert_eq!((cx, cy), (31.5, 23.5));
        }
        for bad in [0.0, 170.0, f64::NAN] {
            assert!(matches!(SimSource::new(3, 64, 48, bad, 0.0, Some(1)), Err(SourceError::Config(_))), "{bad}");
        }
    }

    #[test]
    fn frames_carry_truth_and_sequence() {
        let mut s = SimSource::new(3, 64, 48, dsn_sim::DEFAULT_HFOV_DEG, 0.0, Some(2)).unwrap();
        let mut b = FrameBuf::with_capacity(0);
        assert_eq!(s.next_frame(&mut b).unwrap(), Next::Frame);
        assert_eq!(
            (b.meta.width, b.meta.height, b.meta.format),
            (64, 48, PixelFormat::Rgb24)
        );
        assert!(b.truth.present);
        assert!(b.truth.pose.is_some_and(|p| p.is_finite()));
        assert!(b.truth.depth_mm.iter().any(|&d| d > 0.0));
        assert_eq!(s.next_frame(&mut b).unwrap(), Next::Frame);
        assert_eq!(b.meta.sequence, 1);
        assert_eq!(s.next_frame(&mut b).unwrap(), Next::Ended);
        let k = s.intrinsics();
        assert!(k[0] > 0.0 && k[2] > 0.0);
    }
}
