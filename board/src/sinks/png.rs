//! PNG snapshots of the display: every `every` drawn frames (0 = none while running) and once
//! more, as `last.png`, when the run stops. Encoding a PNG allocates; snapshots are occasional
//! and not part of the per-frame steady state.

use super::{Sink, SinkError};
use crate::display::Canvas;
use crate::telemetry::{Event, Telemetry};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Writes the canvas as an 8-bit RGB PNG file at `path`.
pub fn write_png(canvas: &Canvas, path: &Path, rgb: &mut Vec<u8>) -> Result<(), SinkError> {
    rgb.clear();
    rgb.reserve(canvas.pixels().len() * 3);
    for &p in canvas.pixels() {
        rgb.extend_from_slice(&[(p >> 16) as u8, (p >> 8) as u8, p as u8]);
    }
    let f = File::create(path).map_err(|e| SinkError::Io("create png", e))?;
    let mut enc = png::Encoder::new(BufWriter::new(f), canvas.width(), canvas.height());
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc
        .write_header()
        .map_err(|e| SinkError::Unusable(format!("png header: {e}")))?;
    w.write_image_data(rgb)
        .map_err(|e| SinkError::Unusable(format!("png data: {e}")))?;
    w.finish()
        .map_err(|e| SinkError::Unusable(format!("png finish: {e}")))?;
    Ok(())
}

/// PNG snapshots into a folder.
pub struct PngSink {
    dir: PathBuf,
    every: u64,
    rgb: Vec<u8>,
    telemetry: Telemetry,
}

impl PngSink {
    /// Snapshots into `dir` (created if missing) every `every` frames (0 = only at the end).
    pub fn new(dir: &Path, every: u64, telemetry: Telemetry) -> Result<Self, SinkError> {
        std::fs::create_dir_all(dir).map_err(|e| SinkError::Io("create snapshot folder", e))?;
        Ok(PngSink {
            dir: dir.to_path_buf(),
            every,
            rgb: Vec::new(),
            telemetry,
        })
    }

    fn snap(&mut self, canvas: &Canvas, name: &str) -> Result<(), SinkError> {
        let path = self.dir.join(name);
        write_png(canvas, &path, &mut self.rgb)?;
        let text = path.display().to_string();
        self.telemetry.emit(&Event::Snapshot { path: &text });
        Ok(())
    }
}

impl Sink for PngSink {
    fn name(&self) -> &'static str {
        "png"
    }

    fn write(&mut self, canvas: &Canvas, index: u64) -> Result<(), SinkError> {
        if self.every > 0 && index.is_multiple_of(self.every) {
            let name = format!("frame-{index:06}.png");
            self.snap(canvas, &name)?;
        }
        Ok(())
    }

    fn finish(&mut self, canvas: &Canvas) -> Result<(), SinkError> {
        self.snap(canvas, "last.png")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::display::pack;
    use embedded_graphics::prelude::*;
    use embedded_graphics::primitives::Rectangle;

    #[test]
    fn snapshot_round_trips() {
        let dir = std::env::temp_dir().join(format!("dsn-board-png-{}", std::process::id()));
        let mut c = Canvas::new(5, 3);
        c.fill_rect(
            Rectangle::new(Point::new(2, 1), Size::new(1, 1)),
            pack(1, 2, 3),
        );
        let mut s = PngSink::new(&dir, 2, Telemetry::discard()).unwrap();
        s.write(&c, 0).unwrap();
        s.write(&c, 1).unwrap();
        s.finish(&c).unwrap();
        assert!(dir.join("frame-000000.png").exists());
        assert!(!dir.join("frame-000001.png").exists());
        let dec = png::Decoder::new(File::open(dir.join("last.png")).unwrap());
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (5, 3));
        let i = (5 + 2) * 3; // row 1, column 2 of a 5-wide image
        assert_eq!(&buf[i..i + 3], &[1, 2, 3]);
    }
}
