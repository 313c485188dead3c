//! A synthetic test pattern: moving colour bars in any supported pixel format.
//!
//! It is not the endoscope simulator (that is `dsn-sim`, see [`crate::sim_source`]); it has no
//! depth truth. It exists to exercise the board's threads, display and sinks without a camera,
//! and to give the allocation test a source that allocates nothing per frame.

use super::{FrameSource, Next, Pacer, SourceError};
use super::formats::carried_size;
use crate::frame::{rgb_to_yuv, FrameBuf, FrameMeta, PixelFormat};
use std::time::Instant;

/// Moving colour bars.
#[derive(Debug)]
pub struct PatternSource {
    format: PixelFormat,
    width: u32,
    height: u32,
    frames: Option<u64>,
    sent: u64,
    pacer: Pacer,
    /// Sequence numbers to skip (to simulate drops), as a period: every `drop_every`-th
    /// number is skipped; 0 = none.
    drop_every: u32,
    seq: u32,
}

const BARS: [[u8; 3]; 8] = [
    [255, 255, 255],
    [255, 255, 0],
    [0, 255, 255],
    [0, 255, 0],
    [255, 0, 255],
    [255, 0, 0],
    [0, 0, 255],
    [0, 0, 0],
];

impl PatternSource {
    /// A pattern of `width` x `height` in `format`, `frames` frames long (`None` = endless),
    /// paced at `fps` (0 = as fast as possible). As a camera would, a format whose chroma is
    /// shared by pixel pairs gets the even size below the one asked for
    /// ([`carried_size`]).
    pub fn new(
        format: PixelFormat,
        width: u32,
        height: u32,
        frames: Option<u64>,
        fps: f64,
    ) -> Self {
        let (width, height) = carried_size(format, width, height);
        PatternSource {
            format,
            width,
            height,
            frames,
            sent: 0,
            pacer: Pacer::new(fps),
            drop_every: 0,
            seq: 0,
        }
    }

    /// Skips every `n`-th sequence number, as a camera dropping frames would (0 = none).
    pub fn with_drops(mut self, n: u32) -> Self {
        self.drop_every = n;
        self
    }

    fn colour(&self, x: u32, y: u32) -> [u8; 3] {
        let shift = (self.sent as u32).wrapping_mul(4);
        let bar = ((x.wrapping_add(shift)) * 8 / self.width.max(1)) % 8;
        let mut c = BARS[bar as usize];
        if y > self.height * 3 / 4 {
            let g = (x * 255 / self.width.max(1)) as u8;
            c = [g, g, g];
        }
        c
    }
}

impl FrameSource for PatternSource {
    fn name(&self) -> &'static str {
        "pattern"
    }

    fn next_frame(&mut self, dst: &mut FrameBuf) -> Result<Next, SourceError> {
        if self.frames.is_some_and(|n| self.sent >= n) {
            return Ok(Next::Ended);
        }
        self.pacer.wait();
        if self.drop_every > 0 && self.seq % self.drop_every == self.drop_every - 1 {
            self.seq = self.seq.wrapping_add(1);
        }
        let mut meta = FrameMeta::new(self.format, self.width, self.height);
        meta.sequence = self.seq;
        meta.timestamp_us = self.sent * 33_333;
        let need = meta
            .required_bytes()
            .map_err(|e| SourceError::Config(e.to_string()))?;
        let (w, h, s, fmt) = (self.width, self.height, meta.stride, self.format);
        let this = &*self;
        let buf = dst.prepare(meta, need);
        for y in 0..h {
            for x in 0..w {
                let [r, g, b] = this.colour(x, y);
                let (xu, yu) = (x as usize, y as usize);
                match fmt {
                    PixelFormat::Rgb24 => buf[yu * s + xu * 3..][..3].copy_from_slice(&[r, g, b]),
                    PixelFormat::Bgr24 => buf[yu * s + xu * 3..][..3].copy_from_slice(&[b, g, r]),
                    PixelFormat::Grey => {
                        // Full-range luma, as a monochrome sensor gives.
                        buf[yu * s + xu] =
                            ((77 * r as u32 + 150 * g as u32 + 29 * b as u32 + 128) >> 8) as u8
                    }
                    PixelFormat::Yuyv | PixelFormat::Uyvy => {
                        let [yy, u, v] = rgb_to_yuv(r, g, b);
                        let p = yu * s + (xu & !1) * 2;
                        let (yo, uo, vo) = if fmt == PixelFormat::Yuyv {
                            (0, 1, 3)
                        } else {
                            (1, 0, 2)
                        };
                        buf[p + yo + (xu & 1) * 2] = yy;
                        buf[p + uo] = u;
                        buf[p + vo] = v;
                    }
                    PixelFormat::Nv12 => {
                        let [yy, u, v] = rgb_to_yuv(r, g, b);
                        buf[yu * s + xu] = yy;
                        if yu % 2 == 0 && xu % 2 == 0 {
                            let c = s * h as usize + (yu / 2) * s + xu;
                            buf[c] = u;
                            buf[c + 1] = v;
                        }
                    }
                }
            }
        }
        dst.meta.received_at = Instant::now();
        self.sent += 1;
        self.seq = self.seq.wrapping_add(1);
        Ok(Next::Frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::formats::PREFERRED_FORMATS;

    #[test]
    fn pattern_frames_are_valid_in_every_format_and_end() {
        for f in PREFERRED_FORMATS {
            let mut p = PatternSource::new(f, 33, 17, Some(2), 0.0);
            let mut b = FrameBuf::with_capacity(0);
            assert_eq!(p.next_frame(&mut b).unwrap(), Next::Frame);
            let fr = b.as_frame().unwrap();
            // Odd sizes: shared-chroma formats deliver the even size below.
            let want = match f {
                PixelFormat::Yuyv | PixelFormat::Uyvy => (32, 17),
                PixelFormat::Nv12 => (32, 16),
                _ => (33, 17),
            };
            assert_eq!((fr.width(), fr.height()), want, "{f:?}");
            // First bar is white.
            let c = fr.rgb_at(0, 0);
            assert!(c.iter().all(|&v| v > 240), "{f:?} {c:?}");
            assert_eq!(p.next_frame(&mut b).unwrap(), Next::Frame);
            assert_eq!(b.meta.sequence, 1);
            assert_eq!(p.next_frame(&mut b).unwrap(), Next::Ended);
        }
    }

    #[test]
    fn drops_skip_sequence_numbers() {
        let mut p = PatternSource::new(PixelFormat::Grey, 8, 8, Some(6), 0.0).with_drops(3);
        let mut b = FrameBuf::with_capacity(0);
        let mut seqs = vec![];
        while p.next_frame(&mut b).unwrap() == Next::Frame {
            seqs.push(b.meta.sequence);
        }
        assert_eq!(seqs, vec![0, 1, 3, 4, 6, 7]);
    }
}
