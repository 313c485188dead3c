//! A recorded sequence as the camera: any layout `dsn_dataset` reads (a dsn-sim sequence, a
//! board recording, TUM RGB-D, 7-Scenes), as RGB24 frames with their true depth and pose attached
//! where the sequence has them.
//!
//! The frame index is the sequence number; the stream epoch goes up at every frame after which
//! the sequence breaks pose continuity (dsn-sim's `jumps.txt`, a recording's `# reset`), so the
//! board resets the recurrent state exactly where the sequence says to.

use super::{FrameSource, Next, Pacer, SourceError};
use crate::frame::{FrameBuf, FrameMeta, PixelFormat};
use dsn_dataset::Dataset;
use std::path::Path;
use std::time::Instant;

/// A dataset folder as a frame source.
pub struct DatasetSource {
    ds: Dataset,
    next: usize,
    epoch: u32,
    pacer: Pacer,
    looping: bool,
}

impl DatasetSource {
    /// Opens the sequence in `dir` (its layout detected), paced at `fps` (`None`: the sequence's
    /// own timestamps' mean rate; 0 = as fast as it decodes). Errors: the folder does not read as
    /// a sequence (the reader's message, naming file and line), or it has no frames.
    pub fn open(dir: &Path, fps: Option<f64>, looping: bool, opts: &dsn_dataset::Options) -> Result<Self, SourceError> {
        let ds = dsn_dataset::open(dir, opts).map_err(|e| SourceError::Format(e.to_string()))?;
        if ds.frames.is_empty() {
            return Err(SourceError::Format(format!("{}: no frames", dir.display())));
        }
        let fps = fps.unwrap_or_else(|| {
            let n = ds.frames.len();
            let span = ds.frames[n - 1].timestamp_s - ds.frames[0].timestamp_s;
            if n > 1 && span > 0.0 {
                (n - 1) as f64 / span
            } else {
                30.0
            }
        });
        Ok(DatasetSource {
            ds,
            next: 0,
            epoch: 0,
            pacer: Pacer::new(fps),
            looping,
        })
    }

    /// The sequence as read (layout, size, intrinsics, notes).
    pub fn dataset(&self) -> &Dataset {
        &self.ds
    }

    /// The camera's intrinsics `[fx, fy, cx, cy]` in pixels at the frame size.
    pub fn intrinsics(&self) -> [f32; 4] {
        let k = self.ds.intrinsics;
        [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32]
    }
}

impl FrameSource for DatasetSource {
    fn name(&self) -> &'static str {
        "dataset"
    }

    fn next_frame(&mut self, dst: &mut FrameBuf) -> Result<Next, SourceError> {
        if self.next >= self.ds.frames.len() {
            if !self.looping {
                return Ok(Next::Ended);
            }
            self.next = 0;
            self.epoch += 1;
        }
        let i = self.next;
        self.pacer.wait();
        let img = self.ds.load_rgb(i).map_err(|e| SourceError::Format(e.to_string()))?;
        let depth = self.ds.load_depth_mm(i).map_err(|e| SourceError::Format(e.to_string()))?;
        let f = &self.ds.frames[i];
        if i > 0 && f.reset_before {
            self.epoch += 1;
        }
        let mut meta = FrameMeta::new(PixelFormat::Rgb24, img.width, img.height);
        meta.sequence = i as u32;
        meta.epoch = self.epoch;
        meta.timestamp_us = (f.timestamp_s.max(0.0) * 1e6) as u64;
        meta.received_at = Instant::now();
        dst.fill(meta, &img.rgb);
        let t = &mut dst.truth;
        t.present = false;
        if let Some(d) = depth {
            if t.depth_mm.len() < d.len() {
                t.depth_mm.resize(d.len(), 0.0);
            }
            t.depth_mm[..d.len()].copy_from_slice(&d);
            t.width = img.width;
            t.height = img.height;
            t.present = true;
        }
        t.pose = f.pose.map(|p| dsn_runtime::Pose::from_f64(p.r, p.t_mm));
        self.next += 1;
        Ok(Next::Frame)
    }
}
