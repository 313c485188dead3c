//! Telemetry as JSON lines: one object per line, `{"t_ms": .., "event": "..", ...}`.
//!
//! `t_ms` is milliseconds since the board started. Events are written (and flushed) as they
//! happen from any thread; serialization goes straight into the writer, so emitting an event
//! does not allocate. Events other than `stats` can also be mirrored to stderr, so that a person
//! watching a terminal sees why the board is waiting or what it recovered from.

use crate::stats::{SourceState, Summary};
use serde::Serialize;
use std::io::{BufWriter, Write};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// One telemetry event. Field units are in their names (`_ms`, `_us`, `_mm`).
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event<'a> {
    /// The board started.
    Start {
        /// `run`, `sim` or `replay`.
        mode: &'a str,
        /// The frame processor's name (`passthrough` shows the camera and no depth).
        processor: &'a str,
        /// True when the processor runs the depth network.
        inference: bool,
        /// Threads the processor runs the network on (the inference thread and its workers).
        threads: u32,
        /// The network's int8 kernel tier (`scalar`, `avx2`, `avx512vnni`); absent without a
        /// network.
        tier: Option<&'a str>,
        /// The board's version.
        version: &'a str,
        /// Display width and height in pixels.
        display: [u32; 2],
    },
    /// The camera could not be opened or configured; the board retries.
    CameraUnavailable {
        /// Device path.
        device: &'a str,
        /// errno name (`ENOENT`, `ENODEV`, ...), or `format` when no usable format exists.
        errno: &'a str,
        /// What failed.
        reason: &'a str,
        /// Attempts so far since the camera was last seen.
        attempt: u32,
        /// Delay before the next attempt, in ms.
        retry_ms: u32,
    },
    /// The camera is open and configured.
    CameraOpened {
        /// Device path.
        device: &'a str,
        /// Driver name from VIDIOC_QUERYCAP.
        driver: &'a str,
        /// Card name from VIDIOC_QUERYCAP.
        card: &'a str,
        /// Negotiated pixel format (fourcc).
        format: &'a str,
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Bytes per line.
        stride: usize,
        /// Frame interval numerator and denominator, in seconds (e.g. `[1, 30]`).
        interval: [u32; 2],
        /// mmap buffers in the queue.
        buffers: u32,
        /// True when this is a reopening after the camera had been lost.
        reconnect: bool,
        /// The colorspace the driver reported (`smpte170m`, `rec709`, `srgb`, ...).
        colorspace: &'a str,
        /// The Y'CbCr matrix the frames are decoded with (`bt601`, `bt709`, `bt2020`).
        ycbcr_encoding: &'a str,
        /// Their quantization (`limited`, `full`).
        quantization: &'a str,
        /// Where the matrix and the quantization came from: `driver`, `default` (the driver
        /// said DEFAULT; the V4L2 rule resolved it) or `config`.
        color_origin: [&'a str; 2],
        /// True when the driver's encoding has no exact decoder and the nearest is used.
        color_approximated: bool,
    },
    /// A pixel format or size the camera offered that the board cannot read (it then asks for
    /// an even size or the next format of its list); said when the refusals change.
    FormatRefused {
        /// The format (fourcc).
        format: &'a str,
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// Why: `odd width for a 4:2:x format`, `odd height for NV12`, `bad size or stride`,
        /// `driver substituted an unsupported format`.
        reason: &'a str,
    },
    /// The network is shown every `stride`-th camera frame from now on (set by `--decimate N`,
    /// or chosen because the network is slower than the camera).
    Decimation {
        /// The stride (1: every frame).
        stride: u32,
        /// The camera's mean frame interval, ms (0 when not measured: a fixed stride).
        camera_interval_ms: f64,
        /// The network's mean time per frame, ms (0 when not measured).
        process_ms: f64,
        /// The largest stride the model was trained on (its blob's `max_stride`).
        trained_max_stride: u32,
        /// True when the stride is beyond that: the frames are further apart than the model
        /// ever saw, so its motion and state may suffer.
        beyond_training: bool,
    },
    /// The valid region of the network's view changed (detected from the scope's black border,
    /// or the whole view when there is none or the fit was implausible): depth is drawn,
    /// scored and recorded only inside it. Model-input pixels.
    Fov {
        /// `full`, `ellipse` or `rectangle`.
        region: &'a str,
        /// Centre and semi-axes `[cx, cy, rx, ry]` of the ellipse, or centre and half-sizes of
        /// the rectangle (absent for `full`).
        ellipse: Option<[f32; 4]>,
        /// Why: `configured`, `detected`, `no border`, or why a fit was implausible (`too
        /// small`, `centre off the frame`, `one-sided`: the whole view is used instead).
        why: &'a str,
        /// The camera frame's sequence number.
        sequence: u32,
    },
    /// Streaming started (first start, restart or reopen).
    Streaming {
        /// The stream epoch (increments on every start).
        epoch: u32,
    },
    /// A buffer flagged `V4L2_BUF_FLAG_ERROR` was skipped.
    BufferError {
        /// Its sequence number.
        sequence: u32,
        /// Its buffer index.
        index: u32,
        /// Error buffers so far.
        total: u64,
    },
    /// A buffer had fewer bytes than the format needs and was skipped.
    ShortBuffer {
        /// Its sequence number.
        sequence: u32,
        /// `bytesused`.
        bytes: usize,
        /// Bytes the format needs.
        need: usize,
    },
    /// Frames were lost before this one (a gap in sequence numbers).
    FramesDropped {
        /// The sequence number after the gap.
        sequence: u32,
        /// Frames missing in this gap.
        dropped: u32,
        /// Frames lost so far.
        total: u64,
    },
    /// The sequence number wrapped past 2^32.
    SequenceWrap {
        /// The number before the wrap.
        from: u32,
        /// The number after it.
        to: u32,
    },
    /// The sequence number went backwards or repeated.
    SequenceDiscontinuity {
        /// The number before.
        from: u32,
        /// The number now.
        to: u32,
    },
    /// A streaming ioctl failed; the board restarts streaming.
    StreamError {
        /// errno name (`EIO` for a fatal streaming error).
        errno: &'a str,
        /// Which operation failed.
        during: &'a str,
    },
    /// Streaming restarted after a stream error.
    StreamRestarted {
        /// The new epoch.
        epoch: u32,
        /// Restarts so far.
        restarts: u32,
    },
    /// The camera went away mid-stream; everything was closed, the board waits for it.
    CameraLost {
        /// errno name (`ENODEV`).
        errno: &'a str,
        /// Which operation failed.
        during: &'a str,
        /// Losses so far.
        disconnects: u32,
    },
    /// No frame arrived for a while though the camera is streaming.
    Stall {
        /// ms since the last frame.
        since_ms: u64,
    },
    /// The recurrent state was reset.
    StateReset {
        /// `start`, `epoch` (stream restarted or camera reopened) or `gap`.
        reason: &'a str,
        /// Stream epoch of the frame that caused it.
        epoch: u32,
        /// Its sequence number.
        sequence: u32,
        /// Frames missing before it.
        gap: u32,
    },
    /// The processor failed on a frame (skipped).
    ProcessError {
        /// Its sequence number.
        sequence: u32,
        /// What failed.
        reason: &'a str,
    },
    /// The source failed for good (a file that cannot be read); the board stops.
    SourceFailed {
        /// Source name.
        source: &'a str,
        /// What failed.
        reason: &'a str,
    },
    /// A sink failed to write.
    SinkError {
        /// Sink name.
        sink: &'a str,
        /// What failed.
        reason: &'a str,
    },
    /// A PNG snapshot was written.
    Snapshot {
        /// Its path.
        path: &'a str,
    },
    /// Periodic figures.
    Stats {
        /// Source state.
        state: SourceState,
        /// Frames received so far.
        captured: u64,
        /// Frames processed so far.
        processed: u64,
        /// Frames drawn so far.
        displayed: u64,
        /// Frames lost so far (sequence gaps).
        dropped: u64,
        /// Error buffers so far.
        error_buffers: u64,
        /// Frames overwritten in the mailbox so far.
        superseded: u64,
        /// Frames drawn per second over the last period.
        fps: f64,
        /// Mean receipt-to-display latency over the last period, in ms.
        latency_ms: f64,
        /// Mean processor time over the last period, in ms.
        process_ms: f64,
        /// Depth at the image centre, in mm (absent without depth).
        centre_depth_mm: Option<f32>,
        /// Sequence number of the frame last drawn.
        sequence: u32,
        /// Its stream epoch.
        epoch: u32,
    },
    /// The board stopped.
    Stop {
        /// The run's summary.
        summary: &'a Summary,
    },
}

#[derive(Serialize)]
struct Line<'a, 'b> {
    t_ms: u64,
    #[serde(flatten)]
    event: &'b Event<'a>,
}

struct Out {
    writer: BufWriter<Box<dyn Write + Send>>,
    mirror_stderr: bool,
    failed: bool,
}

/// A cloneable handle to the telemetry stream.
#[derive(Clone)]
pub struct Telemetry {
    out: Arc<Mutex<Out>>,
    start: Instant,
}

impl Telemetry {
    /// Telemetry written to `writer`; when `mirror_stderr`, events other than `stats` are
    /// also written to stderr.
    pub fn new(writer: Box<dyn Write + Send>, mirror_stderr: bool) -> Self {
        Telemetry {
            out: Arc::new(Mutex::new(Out {
                writer: BufWriter::with_capacity(16 * 1024, writer),
                mirror_stderr,
                failed: false,
            })),
            start: Instant::now(),
        }
    }

    /// Telemetry that goes nowhere.
    pub fn discard() -> Self {
        Self::new(Box::new(std::io::sink()), false)
    }

    /// Milliseconds since this telemetry was created.
    pub fn now_ms(&self) -> u64 {
        self.start.elapsed().as_millis() as u64
    }

    /// Writes one event as a line. A failing writer is reported once on stderr and then
    /// ignored: telemetry never stops the board.
    pub fn emit(&self, event: &Event<'_>) {
        let line = Line {
            t_ms: self.now_ms(),
            event,
        };
        let mut out = self.out.lock().unwrap_or_else(|e| e.into_inner());
        let res = serde_json::to_writer(&mut out.writer, &line)
            .map_err(std::io::Error::from)
            .and_then(|_| out.writer.write_all(b"\n"))
            .and_then(|_| out.writer.flush());
        if let Err(e) = res {
            if !out.failed {
                out.failed = true;
                let _ = writeln!(std::io::stderr(), "dsn-board: telemetry write failed: {e}");
            }
        }
        if out.mirror_stderr && !matches!(event, Event::Stats { .. } | Event::Stop { .. }) {
            // Reuse the buffer: the line goes to stderr in one write.
            let _ = out.writer.flush();
            let mut err = std::io::stderr().lock();
            let mut buf = [0u8; 1024];
            let mut cur = std::io::Cursor::new(&mut buf[..]);
            let _ = cur.write_all(b"dsn-board: ");
            let _ = serde_json::to_writer(&mut cur, &line);
            let _ = cur.write_all(b"\n");
            let n = cur.position() as usize;
            let _ = err.write_all(&buf[..n]);
        }
    }
}

/// The errno name of an OS error code, for telemetry (`"EOTHER"` for codes not listed).
pub fn errno_name(code: i32) -> &'static str {
    match code {
        libc::EPERM => "EPERM",
        libc::ENOENT => "ENOENT",
        libc::EINTR => "EINTR",
        libc::EIO => "EIO",
        libc::ENXIO => "ENXIO",
        libc::EBADF => "EBADF",
        libc::EAGAIN => "EAGAIN",
        libc::ENOMEM => "ENOMEM",
        libc::EACCES => "EACCES",
        libc::EFAULT => "EFAULT",
        libc::EBUSY => "EBUSY",
        libc::ENODEV => "ENODEV",
        libc::EINVAL => "EINVAL",
        libc::ENOSPC => "ENOSPC",
        libc::EPIPE => "EPIPE",
        libc::ENOTTY => "ENOTTY",
        libc::ETIMEDOUT => "ETIMEDOUT",
        libc::ENOSYS => "ENOSYS",
        libc::ESHUTDOWN => "ESHUTDOWN",
        _ => "EOTHER",
    }
}

/// The errno name of an I/O error.
pub fn io_errno_name(e: &std::io::Error) -> &'static str {
    e.raw_os_error().map(errno_name).unwrap_or("EOTHER")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);
    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn events_are_single_json_lines_with_time_and_name() {
        let buf = Shared::default();
        let t = Telemetry::new(Box::new(buf.clone()), false);
        t.emit(&Event::BufferError {
            sequence: 7,
            index: 2,
            total: 1,
        });
        t.emit(&Event::CameraLost {
            errno: errno_name(libc::ENODEV),
            during: "dqbuf",
            disconnects: 1,
        });
        let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        let a: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
        assert_eq!(a["event"], "buffer_error");
        assert_eq!(a["sequence"], 7);
        assert!(a["t_ms"].is_u64());
        let b: serde_json::Value = serde_json::from_str(lines[1]).unwrap();
        assert_eq!(b["event"], "camera_lost");
        assert_eq!(b["errno"], "ENODEV");
    }

    #[test]
    fn a_failing_writer_does_not_panic() {
        struct Broken;
        impl Write for Broken {
            fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
                Err(std::io::Error::from_raw_os_error(libc::ENOSPC))
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let t = Telemetry::new(Box::new(Broken), false);
        t.emit(&Event::Streaming { epoch: 1 });
        t.emit(&Event::Streaming { epoch: 2 });
        assert!(t.out.lock().unwrap().failed);
    }

    #[test]
    fn errno_names() {
        assert_eq!(errno_name(libc::EIO), "EIO");
        assert_eq!(
            io_errno_name(&std::io::Error::from_raw_os_error(libc::ENODEV)),
            "ENODEV"
        );
        assert_eq!(errno_name(99999), "EOTHER");
    }
}
