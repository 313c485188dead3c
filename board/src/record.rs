//! Recording: what the network saw and what it computed, written as a TUM RGB-D sequence.
//!
//! `--record DIR` writes, for every frame the inference stage processed (and the recorder had
//! room for):
//!
//! ```text
//! rgb/<t>.png          the network-view frame (the model's input: its size and intrinsics), RGB8
//! depth/<t>.png        the predicted depth, 16-bit grey, depth_scale.txt units per mm, 0 = none
//! gt_depth/<t>.png     the true depth on the same grid, when the source knows it (dsn-sim)
//! rgb.txt, depth.txt, gt_depth.txt    TUM lists: `timestamp filename`
//! trajectory.txt       predicted camera-to-world poses, TUM `t tx ty tz qx qy qz qw`, mm; a
//!                      `# reset` line before the first pose of each segment (the recurrent state
//!                      and the integrated trajectory start again there; each segment's world is
//!                      the camera of its first frame)
//! groundtruth.txt      the true camera-to-world poses (mm, the source's world), when known
//! intrinsics.txt       `width height fx fy cx cy` of the network view, pixels, OpenCV convention
//! depth_scale.txt      depth PNG units per mm (100: 0.01 mm steps, up to 655.35 mm)
//! recording.txt        `key = value`: what was recorded and from what, frames recorded and
//!                      dropped (rewritten when the recording ends)
//! telemetry.jsonl      the run's telemetry (the board's default when it records and no
//!                      `--telemetry` path is given)
//! ```
//!
//! `<t>` is the capture timestamp in seconds with 6 decimals (the source's clock; V4L2:
//! CLOCK_MONOTONIC). Timestamps are made strictly increasing (a timestamp not after the last one
//! is moved 1 us past it, and counted), so every TUM tool can associate the lists.
//!
//! The recorder runs on its own thread behind a bounded queue of preallocated frames: the
//! inference thread takes a free frame without waiting, fills it and hands it over; when all are
//! in flight (a slow disk) the frame is not recorded and counted as dropped: inference never
//! waits for the disk. Nothing is allocated per frame on either thread once the queue is built:
//! PNGs are written uncompressed (stored deflate blocks, see [`encode_png_stored`]) into a reused
//! buffer, file names go into a reused path.

use crate::telemetry::{Event, Telemetry};
use dsn_runtime::Pose;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Depth PNG units per millimetre in a recording (as dsn-sim writes): 0.01 mm steps.
pub const DEPTH_UNITS_PER_MM: f64 = 100.0;
/// Frames in flight between the inference thread and the disk by default.
pub const DEFAULT_QUEUE: usize = 8;

/// One frame on its way to the disk. Its buffers are reused from frame to frame.
#[derive(Debug, Default)]
pub struct RecordFrame {
    /// Capture timestamp, seconds.
    pub timestamp_s: f64,
    /// The source's sequence number.
    pub sequence: u32,
    /// Network-view width, pixels.
    pub width: u32,
    /// Network-view height, pixels.
    pub height: u32,
    /// The network-view frame, RGB8 `[height, width, 3]`.
    pub rgb: Vec<u8>,
    /// Predicted depth in mm `[height, width]`, 0 where none.
    pub depth_mm: Vec<f32>,
    /// The predicted camera-to-world pose (mm; world = the camera at the segment's first frame).
    pub pose: Option<Pose>,
    /// True on the first frame of a segment (after a state reset).
    pub reset: bool,
    /// True when `truth_depth_mm` holds the true depth on the network view's grid.
    pub has_truth_depth: bool,
    /// True depth in mm `[height, width]`, 0 where none.
    pub truth_depth_mm: Vec<f32>,
    /// The true camera-to-world pose (mm, the source's world), when known.
    pub truth_pose: Option<Pose>,
}

impl RecordFrame {
    /// Sets the size, growing the buffers only when needed.
    pub fn set_size(&mut self, width: u32, height: u32) {
        let n = width as usize * height as usize;
        if self.rgb.len() < 3 * n {
            self.rgb.resize(3 * n, 0);
        }
        if self.depth_mm.len() < n {
            self.depth_mm.resize(n, 0.0);
        }
        if self.truth_depth_mm.len() < n {
            self.truth_depth_mm.resize(n, 0.0);
        }
        self.width = width;
        self.height = height;
    }

    fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// What a recording is of, written into `recording.txt`.
#[derive(Clone, Debug)]
pub struct RecordConfig {
    /// The output folder (created; must be empty or absent).
    pub dir: PathBuf,
    /// Frames in flight at most (at least 1).
    pub queue: usize,
    /// Network-view size, pixels.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Network-view intrinsics `[fx, fy, cx, cy]`, pixels.
    pub intrinsics: [f32; 4],
    /// `key = value` lines for `recording.txt` (mode, model, source).
    pub notes: Vec<(String, String)>,
}

/// What a finished recording holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecordReport {
    /// Frames written.
    pub recorded: u64,
    /// Frames not recorded because every queued frame was still in flight.
    pub dropped: u64,
    /// Frames whose files could not be written.
    pub write_errors: u64,
    /// Timestamps moved to keep them strictly increasing.
    pub timestamps_adjusted: u64,
}

/// Why a recording could not start.
#[derive(Debug)]
pub struct RecordError(pub String);

impl core::fmt::Display for RecordError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RecordError {}

/// The name of the run's telemetry in a recording folder (when no other path is given).
pub const TELEMETRY_FILE: &str = "telemetry.jsonl";

/// Checks that `dir` can hold a new recording: absent, or empty but for [`TELEMETRY_FILE`] (the
/// board opens its telemetry there before the recorder starts). A recording never overwrites one.
pub fn check_new_folder(dir: &Path) -> Result<(), RecordError> {
    if !dir.exists() {
        return Ok(());
    }
    let entries =
        std::fs::read_dir(dir).map_err(|e| RecordError(format!("{}: {e}", dir.display())))?;
    for e in entries {
        let e = e.map_err(|e| RecordError(format!("{}: {e}", dir.display())))?;
        if e.file_name() != TELEMETRY_FILE {
            return Err(RecordError(format!(
                "{}: the recording folder exists and is not empty (a recording never overwrites one)",
                dir.display()
            )));
        }
    }
    Ok(())
}

/// The inference thread's end of a recording.
pub struct Recorder {
    free: Receiver<Box<RecordFrame>>,
    give_back: SyncSender<Box<RecordFrame>>,
    full: Option<SyncSender<Box<RecordFrame>>>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<RecordReport>>,
}

impl Recorder {
    /// Creates the folder and its fixed files and starts the writer thread. Errors: the folder
    /// exists and is not empty, or cannot be created or written.
    pub fn start(cfg: RecordConfig, telemetry: Telemetry) -> Result<Self, RecordError> {
        let dir = &cfg.dir;
        check_new_folder(dir)?;
        let err =
            |what: &str, e: std::io::Error| RecordError(format!("{}: {what}: {e}", dir.display()));
        for sub in ["rgb", "depth", "gt_depth"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| err(sub, e))?;
        }
        let [fx, fy, cx, cy] = cfg.intrinsics;
        std::fs::write(
            dir.join("intrinsics.txt"),
            format!(
                "# width height fx fy cx cy (pixels, OpenCV convention: pixel centres at integers)\n{} {} {fx} {fy} {cx} {cy}\n",
                cfg.width, cfg.height
            ),
        )
        .map_err(|e| err("intrinsics.txt", e))?;
        std::fs::write(
            dir.join("depth_scale.txt"),
            format!("# depth PNG units per millimetre\n{DEPTH_UNITS_PER_MM}\n"),
        )
        .map_err(|e| err("depth_scale.txt", e))?;
        write_recording_txt(dir, &cfg.notes, None).map_err(|e| err("recording.txt", e))?;
        let list = |name: &str, header: &str| -> Result<BufWriter<File>, RecordError> {
            let mut f = BufWriter::new(File::create(dir.join(name)).map_err(|e| err(name, e))?);
            f.write_all(header.as_bytes()).map_err(|e| err(name, e))?;
            Ok(f)
        };
        let lists = Lists {
            rgb: list("rgb.txt", "# network-view frames\n# timestamp filename\n")?,
            depth: list("depth.txt", "# predicted depth (depth_scale.txt units per mm, 0 = none)\n# timestamp filename\n")?,
            gt_depth: list("gt_depth.txt", "# true depth on the network view's grid\n# timestamp filename\n")?,
            trajectory: list(
                "trajectory.txt",
                "# predicted trajectory (camera-to-world, millimetres); `# reset` starts a segment\n# timestamp tx ty tz qx qy qz qw\n",
            )?,
            groundtruth: list(
                "groundtruth.txt",
                "# ground truth trajectory (camera-to-world, millimetres)\n# timestamp tx ty tz qx qy qz qw\n",
            )?,
        };
        let queue = cfg.queue.max(1);
        let (free_tx, free_rx) = sync_channel::<Box<RecordFrame>>(queue);
        let (full_tx, full_rx) = sync_channel::<Box<RecordFrame>>(queue);
        for _ in 0..queue {
            let mut f = Box::<RecordFrame>::default();
            f.set_size(cfg.width, cfg.height);
            let _ = free_tx.send(f);
        }
        let dropped = Arc::new(AtomicU64::new(0));
        let writer = Writer {
            dir: cfg.dir.clone(),
            path: PathBuf::with_capacity(cfg.dir.as_os_str().len() + 64),
            name: String::with_capacity(32),
            png: Vec::with_capacity(png_stored_len(cfg.width, cfg.height, 3)),
            row: Vec::with_capacity(3 * cfg.width as usize),
            lists,
            notes: cfg.notes.clone(),
            last_t: f64::NEG_INFINITY,
            report: RecordReport::default(),
            telemetry,
            dropped: dropped.clone(),
            reported_error: false,
        };
        let give_back = free_tx.clone();
        let thread = std::thread::Builder::new()
            .name("record".into())
            .spawn(move || writer.run(full_rx, free_tx))
            .map_err(|e| RecordError(format!("cannot start the recording thread: {e}")))?;
        Ok(Recorder {
            free: free_rx,
            give_back,
            full: Some(full_tx),
            dropped,
            thread: Some(thread),
        })
    }

    /// A free frame to fill, without waiting; `None` (counted as dropped) when every frame is
    /// still on its way to the disk.
    pub fn take(&self) -> Option<Box<RecordFrame>> {
        match self.free.try_recv() {
            Ok(f) => Some(f),
            Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => {
                self.dropped.fetch_add(1, Relaxed);
                None
            }
        }
    }

    /// Hands a filled frame to the writer (never waits: the queue holds every frame there is).
    pub fn submit(&self, frame: Box<RecordFrame>) {
        if let Some(tx) = &self.full {
            if tx.try_send(frame).is_err() {
                self.dropped.fetch_add(1, Relaxed);
            }
        }
    }

    /// Returns a frame taken with [`Recorder::take`] unrecorded (counted as dropped).
    pub fn give_back(&self, frame: Box<RecordFrame>) {
        self.dropped.fetch_add(1, Relaxed);
        let _ = self.give_back.try_send(frame);
    }

    /// Frames dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Relaxed)
    }

    /// Writes what is queued, closes the files and returns what the recording holds.
    pub fn finish(mut self) -> RecordReport {
        self.full = None;
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.full = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Lists {
    rgb: BufWriter<File>,
    depth: BufWriter<File>,
    gt_depth: BufWriter<File>,
    trajectory: BufWriter<File>,
    groundtruth: BufWriter<File>,
}

struct Writer {
    dir: PathBuf,
    path: PathBuf,
    name: String,
    png: Vec<u8>,
    row: Vec<u8>,
    lists: Lists,
    notes: Vec<(String, String)>,
    last_t: f64,
    report: RecordReport,
    telemetry: Telemetry,
    dropped: Arc<AtomicU64>,
    reported_error: bool,
}

impl Writer {
    fn run(
        mut self,
        full: Receiver<Box<RecordFrame>>,
        free: SyncSender<Box<RecordFrame>>,
    ) -> RecordReport {
        while let Ok(frame) = full.recv() {
            match self.write_frame(&frame) {
                Ok(()) => self.report.recorded += 1,
                Err(e) => {
                    self.report.write_errors += 1;
                    if !self.reported_error {
                        self.reported_error = true;
                        let mut reason: heapless::String<160> = heapless::String::new();
                        let _ = write!(reason, "{e}");
                        self.telemetry.emit(&Event::SinkError {
                            sink: "record",
                            reason: &reason,
                        });
                    }
                }
            }
            let _ = free.send(frame);
        }
        self.report.dropped = self.dropped.load(Relaxed);
        let l = &mut self.lists;
        let flushed = [
            l.rgb.flush(),
            l.depth.flush(),
            l.gt_depth.flush(),
            l.trajectory.flush(),
            l.groundtruth.flush(),
        ];
        if flushed.iter().any(|r| r.is_err()) {
            self.report.write_errors += 1;
        }
        if write_recording_txt(&self.dir, &self.notes, Some(&self.report)).is_err() {
            self.report.write_errors += 1;
        }
        self.report
    }

    fn write_frame(&mut self, f: &RecordFrame) -> std::io::Result<()> {
        let mut t = f.timestamp_s;
        if !t.is_finite() || t <= self.last_t {
            t = if self.last_t.is_finite() {
                self.last_t + 1e-6
            } else {
                0.0
            };
            self.report.timestamps_adjusted += 1;
        }
        self.last_t = t;
        let n = f.pixels();
        let (w, h) = (f.width, f.height);
        self.name.clear();
        let _ = write!(self.name, "{t:.6}.png");
        // RGB.
        encode_png_stored(
            &mut self.png,
            &mut self.row,
            w,
            h,
            PngPixels::Rgb8(&f.rgb[..3 * n]),
        );
        self.write_file("rgb")?;
        writeln!(self.lists.rgb, "{t:.6} rgb/{}", self.name)?;
        // Predicted depth.
        encode_png_stored(
            &mut self.png,
            &mut self.row,
            w,
            h,
            PngPixels::DepthMm(&f.depth_mm[..n]),
        );
        self.write_file("depth")?;
        writeln!(self.lists.depth, "{t:.6} depth/{}", self.name)?;
        if f.has_truth_depth {
            encode_png_stored(
                &mut self.png,
                &mut self.row,
                w,
                h,
                PngPixels::DepthMm(&f.truth_depth_mm[..n]),
            );
            self.write_file("gt_depth")?;
            writeln!(self.lists.gt_depth, "{t:.6} gt_depth/{}", self.name)?;
        }
        if let Some(p) = &f.pose {
            if f.reset {
                writeln!(self.lists.trajectory, "# reset")?;
            }
            write_tum_pose(&mut self.lists.trajectory, t, p)?;
        }
        if let Some(p) = &f.truth_pose {
            write_tum_pose(&mut self.lists.groundtruth, t, p)?;
        }
        Ok(())
    }

    fn write_file(&mut self, sub: &str) -> std::io::Result<()> {
        self.path.clear();
        self.path.push(&self.dir);
        self.path.push(sub);
        self.path.push(&self.name);
        std::fs::write(&self.path, &self.png)
    }
}

fn write_recording_txt(
    dir: &Path,
    notes: &[(String, String)],
    report: Option<&RecordReport>,
) -> std::io::Result<()> {
    let mut s = String::from(
        "# a dsn-board recording (TUM RGB-D layout; see board/README.md)\nformat = 1\n",
    );
    for (k, v) in notes {
        let _ = writeln!(s, "{k} = {v}");
    }
    let _ = writeln!(s, "depth_units_per_mm = {DEPTH_UNITS_PER_MM}");
    match report {
        Some(r) => {
            let _ = writeln!(
                s,
                "complete = true\nframes_recorded = {}\nframes_dropped = {}\nwrite_errors = {}\ntimestamps_adjusted = {}",
                r.recorded, r.dropped, r.write_errors, r.timestamps_adjusted
            );
        }
        None => s.push_str("complete = false\n"),
    }
    let tmp = dir.join("recording.txt.tmp");
    std::fs::write(&tmp, s)?;
    std::fs::rename(tmp, dir.join("recording.txt"))
}

/// Writes one TUM trajectory line `t tx ty tz qx qy qz qw` (mm; unit quaternion with `qw >= 0`)
/// in `dsn_dataset`'s format ([`dsn_dataset::TumPose`]), without allocating.
pub fn write_tum_pose(out: &mut dyn Write, t: f64, p: &Pose) -> std::io::Result<()> {
    let g = dsn_dataset::Pose::from_rigid(dsn_runtime::Rigid64::from(*p));
    writeln!(out, "{}", dsn_dataset::TumPose(t, &g))
}

/// Pixels for [`encode_png_stored`].
#[derive(Clone, Copy, Debug)]
pub enum PngPixels<'a> {
    /// RGB8, `[h, w, 3]`.
    Rgb8(&'a [u8]),
    /// Depth in mm `[h, w]`, written as 16-bit grey at [`DEPTH_UNITS_PER_MM`] (0 for invalid,
    /// non-finite or non-positive depth; saturating at 65535).
    DepthMm(&'a [f32]),
}

/// Bytes of a stored (uncompressed) PNG of `w` x `h` pixels with `bpp` bytes per pixel.
pub fn png_stored_len(w: u32, h: u32, bpp: usize) -> usize {
    let raw = h as usize * (1 + bpp * w as usize);
    let blocks = raw.div_ceil(65535).max(1);
    8 + 25 + 12 + 2 + raw + 5 * blocks + 4 + 12
}

/// Writes a valid PNG into `out` (cleared first) with its image data in stored deflate blocks:
/// no compression, so no allocation beyond `out`'s and `row`'s capacity once they have grown,
/// and the same bytes on every machine. `row` is scratch for one filtered row.
pub fn encode_png_stored(out: &mut Vec<u8>, row: &mut Vec<u8>, w: u32, h: u32, px: PngPixels<'_>) {
    let (bpp, colour, depth) = match px {
        PngPixels::Rgb8(_) => (3usize, 2u8, 8u8),
        PngPixels::DepthMm(_) => (2usize, 0u8, 16u8),
    };
    out.clear();
    out.extend_from_slice(b"\x89PNG\r\n\x1a\n");
    let mut ihdr = [0u8; 13];
    ihdr[..4].copy_from_slice(&w.to_be_bytes());
    ihdr[4..8].copy_from_slice(&h.to_be_bytes());
    ihdr[8] = depth;
    ihdr[9] = colour;
    chunk(out, b"IHDR", &ihdr);
    // IDAT: zlib header, stored blocks of at most 65535 bytes, Adler-32.
    let raw_len = h as usize * (1 + bpp * w as usize);
    let idat_start = out.len();
    out.extend_from_slice(&[0, 0, 0, 0]);
    out.extend_from_slice(b"IDAT");
    out.extend_from_slice(&[0x78, 0x01]);
    let mut adler = (1u32, 0u32);
    let mut left_in_block = 0usize;
    let mut written = 0usize;
    for y in 0..h as usize {
        row.clear();
        row.push(0); // filter: none
        let n = w as usize;
        match px {
            PngPixels::Rgb8(rgb) => row.extend_from_slice(&rgb[3 * n * y..3 * n * (y + 1)]),
            PngPixels::DepthMm(d) => {
                for &v in &d[n * y..n * (y + 1)] {
                    let u = if v.is_finite() && v > 0.0 {
                        (f64::from(v) * DEPTH_UNITS_PER_MM).round().min(65535.0) as u16
                    } else {
                        0
                    };
                    row.extend_from_slice(&u.to_be_bytes());
                }
            }
        }
        for &b in row.iter() {
            if left_in_block == 0 {
                let len = (raw_len - written).min(65535);
                let last = written + len == raw_len;
                out.push(u8::from(last));
                out.extend_from_slice(&(len as u16).to_le_bytes());
                out.extend_from_slice(&(!(len as u16)).to_le_bytes());
                left_in_block = len;
            }
            out.push(b);
            left_in_block -= 1;
            written += 1;
            adler.0 = (adler.0 + u32::from(b)) % 65521;
            adler.1 = (adler.1 + adler.0) % 65521;
        }
    }
    out.extend_from_slice(&((adler.1 << 16) | adler.0).to_be_bytes());
    let data_len = (out.len() - idat_start - 8) as u32;
    out[idat_start..idat_start + 4].copy_from_slice(&data_len.to_be_bytes());
    let crc = dsn_core::crc32::crc32(&out[idat_start + 4..]);
    out.extend_from_slice(&crc.to_be_bytes());
    chunk(out, b"IEND", &[]);
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = dsn_core::crc32::crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> (png::OutputInfo, Vec<u8>) {
        let mut r = png::Decoder::new(bytes).read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        (info, buf)
    }

    #[test]
    fn stored_pngs_decode_to_the_pixels_written() {
        let (mut out, mut row) = (vec![], vec![]);
        // Large enough for several stored blocks.
        let (w, h) = (301u32, 97u32);
        let rgb: Vec<u8> = (0..3 * w * h).map(|i| (i * 7 % 251) as u8).collect();
        encode_png_stored(&mut out, &mut row, w, h, PngPixels::Rgb8(&rgb));
        assert_eq!(out.len(), png_stored_len(w, h, 3));
        let (info, px) = decode(&out);
        assert_eq!(
            (info.width, info.height, info.color_type, info.bit_depth),
            (w, h, png::ColorType::Rgb, png::BitDepth::Eight)
        );
        assert_eq!(px, rgb);
        let depth: Vec<f32> = (0..w * h)
            .map(|i| {
                if i % 13 == 0 {
                    0.0
                } else if i % 17 == 0 {
                    f32::NAN
                } else {
                    (i % 900) as f32 * 0.731
                }
            })
            .collect();
        encode_png_stored(&mut out, &mut row, w, h, PngPixels::DepthMm(&depth));
        let (info, px) = decode(&out);
        assert_eq!(
            (info.color_type, info.bit_depth),
            (png::ColorType::Grayscale, png::BitDepth::Sixteen)
        );
        for (i, (&d, c)) in depth.iter().zip(px.chunks_exact(2)).enumerate() {
            let v = u16::from_be_bytes([c[0], c[1]]);
            let want = if d.is_finite() && d > 0.0 {
                (f64::from(d) * 100.0).round() as u16
            } else {
                0
            };
            assert_eq!(v, want, "pixel {i}");
        }
        // Saturation.
        encode_png_stored(&mut out, &mut row, 1, 1, PngPixels::DepthMm(&[1e6]));
        assert_eq!(decode(&out).1, vec![0xff, 0xff]);
    }

    #[test]
    fn pose_lines_read_back_as_the_pose_written() {
        for &(ax, ang) in &[([0.0, 0.0, 1.0], 0.3f32), ([1.0, 0.0, 0.0], 3.1), ([0.6, 0.0, 0.8], 1.7)] {
            let [x, y, z]: [f32; 3] = ax;
            let (s, c) = (ang / 2.0).sin_cos();
            let p = Pose::from_quaternion([x * s, y * s, z * s, c], [1.5, -2.25, 30.0]);
            let mut line = Vec::new();
            write_tum_pose(&mut line, 0.5, &p).unwrap();
            let v: Vec<f64> = std::str::from_utf8(&line).unwrap().split_whitespace().map(|f| f.parse().unwrap()).collect();
            assert_eq!(v.len(), 8);
            assert_eq!(&v[..4], &[0.5, 1.5, -2.25, 30.0]);
            let back = Pose::from_quaternion([v[4], v[5], v[6], v[7]].map(|q| q as f32), [0.0; 3]);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((back.r[i][j] - p.r[i][j]).abs() < 1e-6, "{line:?}");
                }
            }
            assert!(v[7] >= 0.0);
        }
    }
}
