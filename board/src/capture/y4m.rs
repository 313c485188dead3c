//! Replay of a YUV4MPEG2 (Y4M) file as a camera.
//!
//! 8-bit colour spaces only: `C420jpeg`, `C420paldv`, `C420mpeg2`, `C420` (all delivered as
//! NV12), `C422` (as YUYV), `C444` (as RGB24) and `Cmono` (as GREY). NV12 and YUYV frames are
//! delivered at an even width (and NV12 at an even height), the last column or row of an
//! odd-sized file cropped ([`crate::capture::formats::carried_size`]). Frame sequence numbers
//! count from 0; timestamps follow the file's frame rate.

use super::{FrameSource, Next, Pacer, SourceError};
use super::formats::carried_size;
use crate::frame::{FrameBuf, FrameMeta, PixelFormat, MAX_FRAME_DIM};
use dsn_runtime::color::decode_yuv;
use dsn_runtime::ColorEncoding;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::time::Instant;

/// Chroma layout of a Y4M stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chroma {
    /// 4:2:0, chroma planes at half width and half height.
    C420,
    /// 4:2:2, chroma planes at half width.
    C422,
    /// 4:4:4.
    C444,
    /// Luma only.
    Mono,
}

/// The stream header of a Y4M file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Y4mHeader {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Frame rate numerator (frames per `fps_den` seconds).
    pub fps_num: u32,
    /// Frame rate denominator.
    pub fps_den: u32,
    /// Chroma layout.
    pub chroma: Chroma,
}

impl Y4mHeader {
    /// Parses a header line (without its newline).
    pub fn parse(line: &[u8]) -> Result<Self, SourceError> {
        let bad = |m: &str| SourceError::Format(format!("Y4M header: {m}"));
        let text = std::str::from_utf8(line).map_err(|_| bad("not ASCII"))?;
        let mut tokens = text.split(' ');
        if tokens.next() != Some("YUV4MPEG2") {
            return Err(bad("missing YUV4MPEG2 signature"));
        }
        let (mut w, mut h, mut num, mut den, mut chroma) = (0u32, 0u32, 30u32, 1u32, Chroma::C420);
        for t in tokens.filter(|t| !t.is_empty()) {
            let (tag, v) = t.split_at(1);
            match tag {
                "W" => w = v.parse().map_err(|_| bad("bad width"))?,
                "H" => h = v.parse().map_err(|_| bad("bad height"))?,
                "F" => {
                    let (n, d) = v.split_once(':').ok_or_else(|| bad("bad frame rate"))?;
                    num = n.parse().map_err(|_| bad("bad frame rate"))?;
                    den = d.parse().map_err(|_| bad("bad frame rate"))?;
                }
                "C" => {
                    chroma = match v {
                        "420jpeg" | "420paldv" | "420mpeg2" | "420" => Chroma::C420,
                        "422" => Chroma::C422,
                        "444" => Chroma::C444,
                        "mono" => Chroma::Mono,
                        other => return Err(bad(&format!("unsupported colour space C{other}"))),
                    }
                }
                "I" if v != "p" && v != "?" => {
                    return Err(bad("interlaced video is not supported"))
                }
                _ => {}
            }
        }
        if w == 0 || h == 0 || w > MAX_FRAME_DIM || h > MAX_FRAME_DIM {
            return Err(bad("missing or bad size"));
        }
        let header = Y4mHeader {
            width: w,
            height: h,
            fps_num: num,
            fps_den: den,
            chroma,
        };
        let (dw, dh) = header.delivered_size();
        if dw == 0 || dh == 0 {
            return Err(bad("size too small for its chroma subsampling"));
        }
        if num == 0 || den == 0 {
            num = 30;
            den = 1;
        }
        Ok(Y4mHeader {
            width: w,
            height: h,
            fps_num: num,
            fps_den: den,
            chroma,
        })
    }

    /// Bytes of one frame's planes.
    pub fn frame_bytes(&self) -> usize {
        let (w, h) = (self.width as usize, self.height as usize);
        let (cw, ch) = self.chroma_size();
        w * h + 2 * cw * ch
    }

    /// Width and height of each chroma plane (0 for mono).
    pub fn chroma_size(&self) -> (usize, usize) {
        let (w, h) = (self.width as usize, self.height as usize);
        match self.chroma {
            Chroma::C420 => (w.div_ceil(2), h.div_ceil(2)),
            Chroma::C422 => (w.div_ceil(2), h),
            Chroma::C444 => (w, h),
            Chroma::Mono => (0, 0),
        }
    }

    /// The pixel format frames are delivered in.
    pub fn delivered_format(&self) -> PixelFormat {
        match self.chroma {
            Chroma::C420 => PixelFormat::Nv12,
            Chroma::C422 => PixelFormat::Yuyv,
            Chroma::C444 => PixelFormat::Rgb24,
            Chroma::Mono => PixelFormat::Grey,
        }
    }

    /// The size frames are delivered at: the file's, cropped to what the delivered format
    /// carries (an even width for NV12 and YUYV, an even height for NV12).
    pub fn delivered_size(&self) -> (u32, u32) {
        carried_size(self.delivered_format(), self.width, self.height)
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.fps_num as f64 / self.fps_den as f64
    }
}

/// Reads a line ending in `\n` into `buf` without allocating; returns its length, or `None`
/// at a clean end of file.
fn read_line<R: BufRead>(r: &mut R, buf: &mut [u8]) -> Result<Option<usize>, SourceError> {
    let mut n = 0;
    loop {
        let mut byte = [0u8; 1];
        match r.read(&mut byte) {
            Ok(0) if n == 0 => return Ok(None),
            Ok(0) => return Err(SourceError::Format("Y4M: truncated line".into())),
            Ok(_) if byte[0] == b'\n' => return Ok(Some(n)),
            Ok(_) => {
                if n == buf.len() {
                    return Err(SourceError::Format("Y4M: line too long".into()));
                }
                buf[n] = byte[0];
                n += 1;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
}

/// Converts one frame's planes (`planes`, the file's layout) into `out`, the delivered format
/// with `stride` bytes per line at the delivered size.
fn convert(h: &Y4mHeader, planes: &[u8], s: usize, out: &mut [u8]) {
    let w = h.width as usize;
    let (dw, dh) = h.delivered_size();
    let (dw, dh) = (dw as usize, dh as usize);
    let (cw, ch) = h.chroma_size();
    let (y, rest) = planes.split_at(w * h.height as usize);
    let (u, v) = rest.split_at(cw * ch);
    match h.chroma {
        Chroma::Mono => out.copy_from_slice(y),
        Chroma::C420 => {
            for row in 0..dh {
                out[row * s..row * s + dw].copy_from_slice(&y[row * w..row * w + dw]);
            }
            let uv = &mut out[s * dh..];
            for cy in 0..dh / 2 {
                for cx in 0..dw / 2 {
                    uv[cy * s + cx * 2] = u[cy * cw + cx];
                    uv[cy * s + cx * 2 + 1] = v[cy * cw + cx];
                }
            }
        }
        Chroma::C422 => {
            for row in 0..dh {
                for x in 0..dw {
                    out[row * s + x * 2] = y[row * w + x];
                    let c = row * cw + x / 2;
                    out[row * s + (x & !1) * 2 + 1] = u[c];
                    out[row * s + (x & !1) * 2 + 3] = v[c];
                }
            }
        }
        Chroma::C444 => {
            for i in 0..dw * dh {
                out[i * 3..i * 3 + 3].copy_from_slice(&decode_yuv(y[i], u[i], v[i], ColorEncoding::DEFAULT));
            }
        }
    }
}

/// A Y4M file played as a camera.
pub struct Y4mSource {
    reader: BufReader<File>,
    header: Y4mHeader,
    planes: Vec<u8>,
    seq: u32,
    pacer: Pacer,
    /// Byte offset of the first frame, for looping.
    data_start: u64,
    looping: bool,
}

impl Y4mSource {
    /// Opens `path`; frames are paced at `fps` (`None` = the file's rate, `Some(0.0)` = as fast
    /// as possible); with `looping` the file restarts at its end.
    pub fn open(path: &Path, fps: Option<f64>, looping: bool) -> Result<Self, SourceError> {
        let mut reader = BufReader::new(File::open(path)?);
        let mut line = [0u8; 512];
        let n = read_line(&mut reader, &mut line)?
            .ok_or_else(|| SourceError::Format("Y4M: empty file".into()))?;
        let header = Y4mHeader::parse(&line[..n])?;
        let pacer = Pacer::new(fps.unwrap_or(header.fps()));
        Ok(Y4mSource {
            reader,
            header,
            planes: vec![0; header.frame_bytes()],
            seq: 0,
            pacer,
            data_start: n as u64 + 1,
            looping,
        })
    }

    /// The file's header.
    pub fn header(&self) -> &Y4mHeader {
        &self.header
    }
}

impl FrameSource for Y4mSource {
    fn name(&self) -> &'static str {
        "y4m"
    }

    fn next_frame(&mut self, dst: &mut FrameBuf) -> Result<Next, SourceError> {
        let mut line = [0u8; 512];
        let n = match read_line(&mut self.reader, &mut line)? {
            Some(n) => n,
            None if self.looping && self.seq > 0 => {
                use std::io::Seek;
                self.reader
                    .seek(std::io::SeekFrom::Start(self.data_start))?;
                match read_line(&mut self.reader, &mut line)? {
                    Some(n) => n,
                    None => return Ok(Next::Ended),
                }
            }
            None => return Ok(Next::Ended),
        };
        if !line[..n].starts_with(b"FRAME") {
            return Err(SourceError::Format("Y4M: expected FRAME".into()));
        }
        self.reader.read_exact(&mut self.planes).map_err(|e| {
            if e.kind() == std::io::ErrorKind::UnexpectedEof {
                SourceError::Format("Y4M: truncated frame".into())
            } else {
                SourceError::Io(e)
            }
        })?;
        self.pacer.wait();
        let h = self.header;
        let (dw, dh) = h.delivered_size();
        let mut meta = FrameMeta::new(h.delivered_format(), dw, dh);
        meta.sequence = self.seq;
        meta.timestamp_us = self.seq as u64 * 1_000_000 * h.fps_den as u64 / h.fps_num as u64;
        let need = meta
            .required_bytes()
            .map_err(|e| SourceError::Format(e.to_string()))?;
        let out = dst.prepare(meta, need);
        convert(&h, &self.planes, meta.stride, out);
        dst.meta.received_at = Instant::now();
        self.seq = self.seq.wrapping_add(1);
        Ok(Next::Frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_headers() {
        let h =
            Y4mHeader::parse(b"YUV4MPEG2 W320 H180 F30000:1001 Ip A1:1 C420jpeg XYSCSS=420JPEG")
                .unwrap();
        assert_eq!((h.width, h.height, h.chroma), (320, 180, Chroma::C420));
        assert!((h.fps() - 29.97).abs() < 0.01);
        assert_eq!(h.frame_bytes(), 320 * 180 * 3 / 2);
        let m = Y4mHeader::parse(b"YUV4MPEG2 W3 H3 Cmono").unwrap();
        assert_eq!(m.frame_bytes(), 9);
        assert!(Y4mHeader::parse(b"YUV4MPEG2 W3 H3 C420p10").is_err());
        assert!(Y4mHeader::parse(b"YUV4MPEG2 H3").is_err());
        assert!(Y4mHeader::parse(b"MPEG W3 H3").is_err());
        assert!(Y4mHeader::parse(b"YUV4MPEG2 W4 H4 It").is_err());
    }

    fn write_file(name: &str, header: &str, frames: &[Vec<u8>]) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("dsn-board-y4m-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        let mut bytes = header.as_bytes().to_vec();
        bytes.push(b'\n');
        for f in frames {
            bytes.extend_from_slice(b"FRAME\n");
            bytes.extend_from_slice(f);
        }
        std::fs::write(&p, bytes).unwrap();
        p
    }

    #[test]
    fn reads_420_frames_as_nv12_and_ends() {
        // 4x2, Y ramp, U = 100, V = 200.
        let mut f = (0..8u8).map(|i| 16 + i * 10).collect::<Vec<_>>();
        f.extend_from_slice(&[100, 100, 200, 200]);
        let p = write_file("a.y4m", "YUV4MPEG2 W4 H2 F25:1 C420jpeg", &[f.clone(), f]);
        let mut s = Y4mSource::open(&p, Some(0.0), false).unwrap();
        let mut b = FrameBuf::with_capacity(0);
        assert_eq!(s.next_frame(&mut b).unwrap(), Next::Frame);
        assert_eq!(b.meta.format, PixelFormat::Nv12);
        assert_eq!(
            b.bytes(),
            &[16, 26, 36, 46, 56, 66, 76, 86, 100, 200, 100, 200]
        );
        assert_eq!(s.next_frame(&mut b).unwrap(), Next::Frame);
        assert_eq!(b.meta.sequence, 1);
        assert_eq!(b.meta.timestamp_us, 40_000);
        assert_eq!(s.next_frame(&mut b).unwrap(), Next::Ended);
    }

    #[test]
    fn odd_sized_420_files_are_cropped_to_an_even_size() {
        // 3x3: Y 0..9, chroma 2x2 planes.
        let mut f: Vec<u8> = (0..9u8).map(|i| 16 + i).collect();
        f.extend_from_slice(&[100, 101, 102, 103, 200, 201, 202, 203]);
        let p = write_file("odd.y4m", "YUV4MPEG2 W3 H3 C420", &[f]);
        let mut s = Y4mSource::open(&p, Some(0.0), false).unwrap();
        assert_eq!(s.header().delivered_size(), (2, 2));
        let mut b = FrameBuf::with_capacity(0);
        assert_eq!(s.next_frame(&mut b).unwrap(), Next::Frame);
        assert_eq!((b.meta.width, b.meta.height), (2, 2));
        assert_eq!(b.bytes(), &[16, 17, 19, 20, 100, 200]);
        assert!(b.as_frame().is_ok());
        assert!(Y4mHeader::parse(b"YUV4MPEG2 W1 H4 C422").is_err());
        assert_eq!(Y4mHeader::parse(b"YUV4MPEG2 W3 H3 C422").unwrap().delivered_size(), (2, 3));
    }

    #[test]
    fn loops_and_reports_truncation() {
        let p = write_file("b.y4m", "YUV4MPEG2 W2 H2 Cmono", &[vec![1, 2, 3, 4]]);
        let mut s = Y4mSource::open(&p, Some(0.0), true).unwrap();
        let mut b = FrameBuf::with_capacity(0);
        for _ in 0..3 {
            assert_eq!(s.next_frame(&mut b).unwrap(), Next::Frame);
            assert_eq!(b.bytes(), &[1, 2, 3, 4]);
        }
        let p = write_file("c.y4m", "YUV4MPEG2 W2 H2 Cmono", &[vec![1, 2, 3]]);
        let mut s = Y4mSource::open(&p, Some(0.0), false).unwrap();
        assert!(matches!(s.next_frame(&mut b), Err(SourceError::Format(_))));
    }
}
