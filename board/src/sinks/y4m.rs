//! A Y4M (`C420jpeg`) recording of the display, one frame per drawn frame. The conversion
//! buffer is allocated once; writing a frame does not allocate.

use super::{Sink, SinkError};
use crate::display::Canvas;
use crate::frame::rgb_to_yuv;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Records drawn frames to a Y4M file.
pub struct Y4mSink {
    out: BufWriter<File>,
    width: u32,
    height: u32,
    planes: Vec<u8>,
}

impl Y4mSink {
    /// Creates `path` for a `width` x `height` recording at `fps` frames per second (the
    /// nominal rate written in the header).
    pub fn create(path: &Path, width: u32, height: u32, fps: u32) -> Result<Self, SinkError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| SinkError::Io("create recording folder", e))?;
        }
        let f = File::create(path).map_err(|e| SinkError::Io("create recording", e))?;
        let mut out = BufWriter::with_capacity(1 << 20, f);
        writeln!(
            out,
            "YUV4MPEG2 W{width} H{height} F{}:1 Ip A1:1 C420jpeg",
            fps.max(1)
        )
        .map_err(|e| SinkError::Io("write recording", e))?;
        let (cw, ch) = (width.div_ceil(2) as usize, height.div_ceil(2) as usize);
        Ok(Y4mSink {
            out,
            width,
            height,
            planes: vec![0; width as usize * height as usize + 2 * cw * ch],
        })
    }
}

impl Sink for Y4mSink {
    fn name(&self) -> &'static str {
        "y4m"
    }

    fn write(&mut self, canvas: &Canvas, _index: u64) -> Result<(), SinkError> {
        let (w, h) = (self.width as usize, self.height as usize);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let (y, rest) = self.planes.split_at_mut(w * h);
        let (u, v) = rest.split_at_mut(cw * ch);
        for row in 0..h {
            for x in 0..w {
                let [r, g, b] = canvas.rgb(x as u32, row as u32);
                let [yy, uu, vv] = rgb_to_yuv(r, g, b);
                y[row * w + x] = yy;
                // Chroma from the top-left pixel of each 2x2 block.
                if row % 2 == 0 && x % 2 == 0 {
                    u[(row / 2) * cw + x / 2] = uu;
                    v[(row / 2) * cw + x / 2] = vv;
                }
            }
        }
        self.out
            .write_all(b"FRAME\n")
            .map_err(|e| SinkError::Io("write recording", e))?;
        self.out
            .write_all(&self.planes)
            .map_err(|e| SinkError::Io("write recording", e))?;
        Ok(())
    }

    fn finish(&mut self, _canvas: &Canvas) -> Result<(), SinkError> {
        self.out
            .flush()
            .map_err(|e| SinkError::Io("flush recording", e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::y4m::Y4mSource;
    use crate::capture::{FrameSource, Next};
    use crate::display::pack;
    use crate::frame::FrameBuf;
    use embedded_graphics::prelude::*;
    use embedded_graphics::primitives::Rectangle;

    #[test]
    fn recording_replays_through_the_y4m_source() {
        let dir = std::env::temp_dir().join(format!("dsn-board-y4mrec-{}", std::process::id()));
        let p = dir.join("rec.y4m");
        let mut c = Canvas::new(6, 4);
        c.fill_rect(
            Rectangle::new(Point::zero(), Size::new(2, 2)),
            pack(250, 10, 10),
        );
        {
            let mut s = Y4mSink::create(&p, 6, 4, 25).unwrap();
            s.write(&c, 0).unwrap();
            s.write(&c, 1).unwrap();
            s.finish(&c).unwrap();
        }
        let mut src = Y4mSource::open(&p, Some(0.0), false).unwrap();
        let mut b = FrameBuf::with_capacity(0);
        assert_eq!(src.next_frame(&mut b).unwrap(), Next::Frame);
        let f = b.as_frame().unwrap();
        let red = f.rgb_at(0, 0);
        assert!(red[0] > 200 && red[1] < 40 && red[2] < 40, "{red:?}");
        assert_eq!(f.rgb_at(4, 3), [0, 0, 0]);
        assert_eq!(src.next_frame(&mut b).unwrap(), Next::Frame);
        assert_eq!(src.next_frame(&mut b).unwrap(), Next::Ended);
    }
}
