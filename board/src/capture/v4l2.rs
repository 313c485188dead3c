//! A V4L2 camera: mmap streaming with format negotiation, frame interval, poll with a timeout,
//! and recovery from everything a camera can do.
//!
//! This uses the v4l crate's bindings and ioctl wrappers (`v4l::v4l_sys`, `v4l::v4l2`), and
//! manages the buffer queue itself, because the crate's higher-level stream and device types
//! have known pitfalls for a box that must never crash (v4l 0.14):
//! - its stream hands out the whole mmap buffer, not `bytesused` of it: here every frame is cut
//!   to `bytesused` (and refused if shorter than the format needs);
//! - after a failed dequeue its stream re-queues the buffer it last handed out, which the
//!   driver may still hold: here each buffer's owner (driver or board) is tracked, and only a
//!   buffer the board owns is ever queued;
//! - its stream and buffer arena panic when stream-off or unmapping fails, its device handle
//!   panics when `close` fails, and its format and capability conversions panic on values a
//!   driver may report (an unknown colorspace, a non-UTF-8 card name): here every teardown
//!   error is logged and ignored, and driver data is converted without panicking.
//!
//! Faults and what the source does:
//! - camera missing at start (ENOENT, ENODEV, EACCES, ...): retry every `retry`, logging why;
//! - camera gone mid-stream (ENODEV, ENXIO): close everything, wait for it, reopen, new epoch;
//! - a buffer flagged `V4L2_BUF_FLAG_ERROR`: skipped and counted;
//! - EIO (or any other streaming error): stream off, re-queue every buffer, stream on, new
//!   epoch; if that fails, close and reopen;
//! - sequence gaps are counted as dropped frames; wrap-around is not a loss.

use super::{FrameSource, Next, SourceError};
use super::formats::{carried_size, fourcc, from_fourcc, name, PREFERRED_FORMATS};
use crate::frame::{FrameBuf, FrameMeta, PixelFormat, RuntimeError};
use crate::seq::SequenceTracker;
use crate::sys as ffi;
use crate::stats::{Counters, SourceState};
use crate::telemetry::{errno_name, Event, Telemetry};
use std::io;
use std::os::raw::c_int;
use std::path::PathBuf;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::{Duration, Instant};
use v4l::v4l2;
use v4l::v4l_sys as sys;

/// How to open and run the camera.
#[derive(Clone, Debug)]
pub struct CameraConfig {
    /// Device node, e.g. `/dev/video0`.
    pub device: PathBuf,
    /// Requested width in pixels (the driver picks the nearest it supports).
    pub width: u32,
    /// Requested height in pixels.
    pub height: u32,
    /// Requested frames per second (0 = leave the driver's default interval).
    pub fps: u32,
    /// mmap buffers to request (at least 2).
    pub buffers: u32,
    /// Pixel formats in order of preference (only ones the board supports).
    pub formats: Vec<PixelFormat>,
    /// Longest wait for one frame in one call, before returning [`Next::Idle`].
    pub poll_timeout: Duration,
    /// Delay between attempts to open a missing camera.
    pub retry: Duration,
    /// After this long without a frame while streaming, a `stall` event is written.
    pub stall_after: Duration,
    /// Decode with this Y'CbCr matrix whatever the driver says (`[camera] ycbcr_encoding`).
    pub matrix_override: Option<dsn_runtime::YcbcrMatrix>,
    /// Decode with this quantization whatever the driver says (`[camera] quantization`).
    pub quantization_override: Option<dsn_runtime::Quantization>,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            device: PathBuf::from("/dev/video0"),
            width: 640,
            height: 480,
            fps: 30,
            buffers: 4,
            formats: PREFERRED_FORMATS.to_vec(),
            poll_timeout: Duration::from_millis(200),
            retry: Duration::from_millis(500),
            stall_after: Duration::from_secs(2),
            matrix_override: None,
            quantization_override: None,
        }
    }
}

fn errno(e: &io::Error) -> i32 {
    e.raw_os_error().unwrap_or(libc::EIO)
}

fn c_text(bytes: &[u8]) -> &str {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    match std::str::from_utf8(&bytes[..end]) {
        Ok(s) => s,
        Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
    }
}

/// An open file descriptor, closed on drop (a failing close is ignored, never a panic).
#[derive(Debug)]
struct Fd(c_int);

impl Drop for Fd {
    fn drop(&mut self) {
        // Errors from close cannot be acted on; the descriptor is released either way.
        let _ = v4l2::close(self.0);
    }
}

/// What the camera negotiated.
#[derive(Clone, Copy, Debug)]
pub struct Negotiated {
    /// Pixel format.
    pub format: PixelFormat,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes per line.
    pub stride: usize,
    /// Bytes a frame needs.
    pub frame_bytes: usize,
    /// Frame interval in seconds as `[numerator, denominator]` (`[0, 0]` if unknown).
    pub interval: [u32; 2],
    /// Buffers in the queue.
    pub buffers: u32,
    /// How the frames encode colour, resolved from the format (and the configuration).
    pub color: super::color::ResolvedColor,
}

/// Why opening failed: the errno (or a name like `format`) and the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OpenError {
    /// errno name, or `caps` / `format` / `buffers` when the device is not usable.
    pub errno: &'static str,
    /// Which step failed.
    pub during: &'static str,
    /// The raw errno (0 when not an OS error).
    pub code: i32,
}

impl OpenError {
    fn os(e: &io::Error, during: &'static str) -> Self {
        let code = errno(e);
        OpenError {
            errno: errno_name(code),
            during,
            code,
        }
    }
    fn usable(errno: &'static str, during: &'static str) -> Self {
        OpenError {
            errno,
            during,
            code: 0,
        }
    }
}

/// An open, configured camera with its buffers mapped.
struct Stream {
    fd: Fd,
    maps: Vec<ffi::Mmap>,
    /// `queued[i]`: the driver owns buffer `i`.
    queued: Vec<bool>,
    streaming: bool,
    fmt: Negotiated,
    driver: [u8; 16],
    card: [u8; 32],
}

const BUF_TYPE: u32 = sys::v4l2_buf_type_V4L2_BUF_TYPE_VIDEO_CAPTURE;
const MEMORY: u32 = sys::v4l2_memory_V4L2_MEMORY_MMAP;

/// The formats refused while opening the camera once.
pub type Refusals = heapless::Vec<Refusal, 16>;

/// A format the driver was asked for and the board could not use, and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Refusal {
    /// The format asked for (or the one the driver gave instead).
    pub format: PixelFormat,
    /// The size the driver gave (or was asked for, when it refused the request).
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Why it was not used.
    pub reason: &'static str,
}

/// Asks for `want` at `w` x `h`. Outer error: the ioctl failed (the device is unusable); inner
/// error: the driver substituted a format the board does not read.
fn set_format(
    fd: c_int,
    want: PixelFormat,
    w: u32,
    h: u32,
) -> Result<Result<(sys::v4l2_pix_format, PixelFormat), &'static str>, OpenError> {
    let mut f: sys::v4l2_format = ffi::zeroed();
    f.type_ = BUF_TYPE;
    // `pix` is the union member the kernel reads for a VIDEO_CAPTURE format.
    f.fmt.pix.width = w;
    f.fmt.pix.height = h;
    f.fmt.pix.pixelformat = u32::from_le_bytes(fourcc(want));
    f.fmt.pix.field = sys::v4l2_field_V4L2_FIELD_NONE;
    // The extended fields (Y'CbCr encoding, quantization) are valid only with the magic; zero
    // in them asks for the driver's defaults.
    f.fmt.pix.priv_ = sys::V4L2_PIX_FMT_PRIV_MAGIC;
    ffi::ioctl(fd, ffi::VIDIOC_S_FMT, &mut f).map_err(|e| OpenError::os(&e, "s_fmt"))?;
    let pix = ffi::format_pix(&f);
    Ok(match from_fourcc(pix.pixelformat.to_le_bytes()) {
        Some(format) => Ok((pix, format)),
        None => Err("driver substituted an unsupported format"),
    })
}

/// The stride and frame size (bytes) of a negotiated format, if the board and the runtime can
/// read it, by the runtime's one check ([`FrameMeta::required_bytes`]): a size within limits, a
/// stride that holds a row, an even width for 4:2:2 and 4:2:0 formats and an even height for
/// NV12 (their chroma is shared by pixel pairs). The frame size lets the last row stop at its
/// last pixel. The error is the `format_refused` reason.
pub fn usable_size(format: PixelFormat, pix: &sys::v4l2_pix_format) -> Result<(usize, usize), &'static str> {
    let stride = if pix.bytesperline == 0 { format.min_stride(pix.width as usize) } else { pix.bytesperline as usize };
    let meta = FrameMeta { stride, ..FrameMeta::new(format, pix.width, pix.height) };
    match meta.required_bytes() {
        Ok(frame_bytes) => Ok((stride, frame_bytes)),
        Err(RuntimeError::OddDimension { width, .. }) if width % 2 == 1 => Err("odd width for a 4:2:x format"),
        Err(RuntimeError::OddDimension { .. }) => Err("odd height for NV12"),
        Err(_) => Err("bad size or stride"),
    }
}

/// The fourccs the device offers (at most 64).
fn offered_formats(fd: c_int) -> heapless::Vec<[u8; 4], 64> {
    let mut offered: heapless::Vec<[u8; 4], 64> = heapless::Vec::new();
    for index in 0..64 {
        let mut d: sys::v4l2_fmtdesc = ffi::zeroed();
        d.index = index;
        d.type_ = BUF_TYPE;
        if ffi::ioctl(fd, ffi::VIDIOC_ENUM_FMT, &mut d).is_err() {
            break;
        }
        let _ = offered.push(d.pixelformat.to_le_bytes());
    }
    offered
}

/// Our formats the device offers, in our order of preference: the first that gives a usable
/// size, as `(pix, format, stride, frame_bytes)`, or `None`.
fn negotiate(
    fd: c_int,
    cfg: &CameraConfig,
    offered: &[[u8; 4]],
    refusals: &mut Refusals,
) -> Result<Option<(sys::v4l2_pix_format, PixelFormat, usize, usize)>, OpenError> {
    // Our formats the device offers, in our order of preference; the first that gives a
    // usable size wins. A 4:2:x format at an odd width (or NV12 at an odd height) is asked
    // for again at the even size below; if the driver still gives an unusable one, the next
    // format is tried. Each refusal is kept for a `format_refused` event.
    refusals.clear();
    let candidates = cfg.formats.iter().copied().filter(|&f| offered.contains(&fourcc(f)));
    let mut chosen = None;
    for want in candidates {
        let (mut w, mut h) = (cfg.width, cfg.height);
        let mut tries = 0;
        loop {
            tries += 1;
            let (pix, format) = match set_format(fd, want, w, h)? {
                Ok(v) => v,
                Err(reason) => {
                    let _ = refusals.push(Refusal { format: want, width: w, height: h, reason });
                    break;
                }
            };
            match usable_size(format, &pix) {
                Ok((stride, frame_bytes)) => {
                    chosen = Some((pix, format, stride, frame_bytes));
                    break;
                }
                Err(reason) => {
                    let _ = refusals.push(Refusal { format, width: pix.width, height: pix.height, reason });
                    let (even_w, even_h) = carried_size(format, pix.width, pix.height);
                    if tries >= 2 || even_w == 0 || even_h == 0 || (even_w, even_h) == (pix.width, pix.height) {
                        break;
                    }
                    (w, h) = (even_w, even_h);
                }
            }
        }
        if chosen.is_some() {
            break;
        }
    }
    Ok(chosen)
}

/// Asks for `fps` frames per second (0: leave the driver's default) and returns the frame
/// interval in force as `[numerator, denominator]` seconds (`[0, 0]` if unknown).
fn frame_interval(fd: c_int, fps: u32) -> [u32; 2] {
    // Best effort: not every driver can set one.
    let mut interval = [0, 0];
    if fps > 0 {
        let mut p: sys::v4l2_streamparm = ffi::zeroed();
        p.type_ = BUF_TYPE;
        // `capture` is the member the kernel reads for a VIDEO_CAPTURE stream.
        p.parm.capture.timeperframe.numerator = 1;
        p.parm.capture.timeperframe.denominator = fps;
        let _ = ffi::ioctl(fd, ffi::VIDIOC_S_PARM, &mut p);
    }
    let mut p: sys::v4l2_streamparm = ffi::zeroed();
    p.type_ = BUF_TYPE;
    if ffi::ioctl(fd, ffi::VIDIOC_G_PARM, &mut p).is_ok() {
        interval = ffi::capture_interval(&p);
    }
    interval
}

impl Stream {
    fn open(cfg: &CameraConfig, refusals: &mut Refusals) -> Result<Stream, OpenError> {
        let fd = v4l2::open(
            &cfg.device,
            libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC,
        )
        .map_err(|e| OpenError::os(&e, "open"))?;
        let mut s = Stream {
            fd: Fd(fd),
            maps: Vec::new(),
            queued: Vec::new(),
            streaming: false,
            fmt: Negotiated {
                format: PixelFormat::Grey,
                width: 0,
                height: 0,
                stride: 0,
                frame_bytes: 0,
                interval: [0, 0],
                buffers: 0,
                color: super::color::resolve(PixelFormat::Grey, 0, 0, 0, false, None, None),
            },
            driver: [0; 16],
            card: [0; 32],
        };
        s.configure(cfg, refusals)?;
        Ok(s)
    }

    fn configure(&mut self, cfg: &CameraConfig, refusals: &mut Refusals) -> Result<(), OpenError> {
        let fd = self.fd.0;
        self.query_caps()?;
        let offered = offered_formats(fd);
        let chosen = negotiate(fd, cfg, &offered, refusals)?;
        let Some((pix, format, stride, frame_bytes)) = chosen else {
            return Err(OpenError::usable(
                "format",
                if refusals.is_empty() {
                    "no supported pixel format offered"
                } else {
                    "no offered format gives a usable size"
                },
            ));
        };
        let ycbcr_enc = ffi::pix_ycbcr_enc(&pix);
        let interval = frame_interval(fd, cfg.fps);
        let buffers = self.map_buffers(cfg.buffers)?;
        self.fmt = Negotiated {
            format,
            width: pix.width,
            height: pix.height,
            stride,
            frame_bytes,
            interval,
            buffers,
            color: super::color::resolve(
                format,
                pix.colorspace,
                ycbcr_enc,
                pix.quantization,
                pix.priv_ == sys::V4L2_PIX_FMT_PRIV_MAGIC,
                cfg.matrix_override,
                cfg.quantization_override,
            ),
        };
        Ok(())
    }

    /// The driver's and card's names, and whether it is a streaming capture device.
    fn query_caps(&mut self) -> Result<(), OpenError> {
        let fd = self.fd.0;
        let mut cap: sys::v4l2_capability = ffi::zeroed();
        ffi::ioctl(fd, ffi::VIDIOC_QUERYCAP, &mut cap).map_err(|e| OpenError::os(&e, "querycap"))?;
        self.driver = cap.driver;
        self.card = cap.card;
        let caps = if cap.capabilities & sys::V4L2_CAP_DEVICE_CAPS != 0 {
            cap.device_caps
        } else {
            cap.capabilities
        };
        if caps & sys::V4L2_CAP_VIDEO_CAPTURE == 0 || caps & sys::V4L2_CAP_STREAMING == 0 {
            return Err(OpenError::usable("caps", "not a streaming capture device"));
        }
        Ok(())
    }

    /// Requests `count` (at least 2) mmap buffers and maps each; returns how many there are.
    fn map_buffers(&mut self, count: u32) -> Result<u32, OpenError> {
        let fd = self.fd.0;
        let mut rb: sys::v4l2_requestbuffers = ffi::zeroed();
        rb.count = count.max(2);
        rb.type_ = BUF_TYPE;
        rb.memory = MEMORY;
        ffi::ioctl(fd, ffi::VIDIOC_REQBUFS, &mut rb).map_err(|e| OpenError::os(&e, "reqbufs"))?;
        if rb.count < 2 {
            return Err(OpenError::usable(
                "buffers",
                "driver gave fewer than 2 buffers",
            ));
        }
        for index in 0..rb.count {
            let mut b: sys::v4l2_buffer = ffi::zeroed();
            b.index = index;
            b.type_ = BUF_TYPE;
            b.memory = MEMORY;
            ffi::ioctl(fd, ffi::VIDIOC_QUERYBUF, &mut b)
                .map_err(|e| OpenError::os(&e, "querybuf"))?;
            let offset = ffi::buffer_offset(&b);
            let map = ffi::Mmap::map(fd, b.length as usize, offset as libc::off_t)
                .map_err(|e| OpenError::os(&e, "mmap"))?;
            self.maps.push(map);
            self.queued.push(false);
        }
        Ok(rb.count)
    }

    /// Queues every buffer the board owns, then streams on.
    fn start(&mut self) -> io::Result<()> {
        for i in 0..self.maps.len() {
            if !self.queued[i] {
                self.queue(i as u32)?;
            }
        }
        let mut t = BUF_TYPE as c_int;
        ffi::ioctl(self.fd.0, ffi::VIDIOC_STREAMON, &mut t)?;
        self.streaming = true;
        Ok(())
    }

    /// Streams off. Per the V4L2 API this returns every buffer to the board, even when the
    /// call fails on a device that is gone (its queue is torn down either way).
    fn stop(&mut self) -> io::Result<()> {
        let mut t = BUF_TYPE as c_int;
        let r = ffi::ioctl(self.fd.0, ffi::VIDIOC_STREAMOFF, &mut t);
        self.streaming = false;
        self.queued.iter_mut().for_each(|q| *q = false);
        r
    }

    fn queue(&mut self, index: u32) -> io::Result<()> {
        let i = index as usize;
        if i >= self.maps.len() || self.queued[i] {
            // Never queue a buffer the driver already holds.
            return Ok(());
        }
        let mut b: sys::v4l2_buffer = ffi::zeroed();
        b.index = index;
        b.type_ = BUF_TYPE;
        b.memory = MEMORY;
        ffi::ioctl(self.fd.0, ffi::VIDIOC_QBUF, &mut b)?;
        self.queued[i] = true;
        Ok(())
    }

    /// Dequeues a filled buffer. On error no buffer changes owner.
    fn dequeue(&mut self) -> io::Result<sys::v4l2_buffer> {
        let mut b: sys::v4l2_buffer = ffi::zeroed();
        b.type_ = BUF_TYPE;
        b.memory = MEMORY;
        ffi::ioctl(self.fd.0, ffi::VIDIOC_DQBUF, &mut b)?;
        let i = b.index as usize;
        if i >= self.maps.len() {
            return Err(io::Error::from_raw_os_error(libc::EINVAL));
        }
        self.queued[i] = false;
        Ok(b)
    }

    /// Waits up to `timeout` for the fd; returns `revents` (0 on timeout).
    fn poll(&self, timeout: Duration) -> io::Result<i16> {
        let ms = timeout.as_millis().min(i32::MAX as u128) as c_int;
        ffi::poll(self.fd.0, libc::POLLIN | libc::POLLPRI, ms)
    }

    /// The first `bytes` bytes of buffer `index`. The board owns the buffer (it was just
    /// dequeued and is not queued again until the borrow ends), so the driver does not write it
    /// meanwhile.
    fn buffer(&self, index: usize, bytes: usize) -> &[u8] {
        self.maps[index].bytes(bytes)
    }

    /// Stream off, unmap, free the buffers; every error is collected, none is fatal.
    fn teardown(&mut self, log: &mut dyn FnMut(&'static str, &io::Error)) {
        if self.streaming {
            if let Err(e) = self.stop() {
                log("streamoff", &e);
            }
        }
        for m in self.maps.drain(..) {
            if let Err(e) = m.unmap() {
                log("munmap", &e);
            }
        }
        self.queued.clear();
        let mut rb: sys::v4l2_requestbuffers = ffi::zeroed();
        rb.type_ = BUF_TYPE;
        rb.memory = MEMORY;
        if let Err(e) = ffi::ioctl(self.fd.0, ffi::VIDIOC_REQBUFS, &mut rb) {
            log("reqbufs0", &e);
        }
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        self.teardown(&mut |_, _| {});
    }
}

/// Names of the teardown errors worth reporting (ENODEV is expected after a disconnect).
fn report_teardown(t: &Telemetry) -> impl FnMut(&'static str, &io::Error) + '_ {
    move |during, e| {
        if errno(e) != libc::ENODEV {
            t.emit(&Event::StreamError {
                errno: errno_name(errno(e)),
                during,
            });
        }
    }
}

/// A V4L2 camera as a [`FrameSource`].
pub struct V4l2Source {
    cfg: CameraConfig,
    device_text: String,
    telemetry: Telemetry,
    counters: Arc<Counters>,
    stream: Option<Stream>,
    seq: SequenceTracker,
    epoch: u32,
    ever_opened: bool,
    attempts: u32,
    last_failure: Option<OpenError>,
    next_attempt: Instant,
    last_frame: Instant,
    stalled: bool,
    /// Polls that reported an error condition but dequeued nothing, in a row.
    idle_errors: u32,
    /// The formats refused at the last opening attempt (reported when they change).
    last_refusals: Refusals,
}

impl V4l2Source {
    /// A camera source; nothing is opened until the first [`FrameSource::next_frame`].
    pub fn new(
        cfg: CameraConfig,
        telemetry: Telemetry,
        counters: Arc<Counters>,
    ) -> Result<Self, SourceError> {
        use std::os::unix::ffi::OsStrExt;
        if cfg.device.as_os_str().as_bytes().contains(&0) {
            return Err(SourceError::Config(
                "device path contains a NUL byte".into(),
            ));
        }
        if cfg.formats.is_empty() {
            return Err(SourceError::Config("no pixel formats allowed".into()));
        }
        let device_text = cfg.device.display().to_string();
        counters.set_state(SourceState::Starting);
        Ok(V4l2Source {
            cfg,
            device_text,
            telemetry,
            counters,
            stream: None,
            seq: SequenceTracker::new(),
            epoch: 0,
            ever_opened: false,
            attempts: 0,
            last_failure: None,
            next_attempt: Instant::now(),
            last_frame: Instant::now(),
            stalled: false,
            idle_errors: 0,
            last_refusals: Refusals::new(),
        })
    }

    /// The negotiated format, while the camera is open.
    pub fn negotiated(&self) -> Option<Negotiated> {
        self.stream.as_ref().map(|s| s.fmt)
    }

    /// The current stream epoch (increments at every stream start).
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    fn try_open(&mut self) -> Next {
        let now = Instant::now();
        if now < self.next_attempt {
            std::thread::sleep((self.next_attempt - now).min(self.cfg.poll_timeout));
            return Next::Idle;
        }
        let mut refusals = Refusals::new();
        let result = Stream::open(&self.cfg, &mut refusals).and_then(|mut s| {
            s.start().map_err(|e| OpenError::os(&e, "streamon"))?;
            Ok(s)
        });
        // Said once per distinct refusal, not at every retry of a camera that stays unusable.
        if refusals != self.last_refusals {
            for r in &refusals {
                self.telemetry.emit(&Event::FormatRefused {
                    format: name(r.format),
                    width: r.width,
                    height: r.height,
                    reason: r.reason,
                });
            }
            self.last_refusals = refusals;
        }
        match result {
            Ok(s) => {
                let f = s.fmt;
                self.telemetry.emit(&Event::CameraOpened {
                    device: &self.device_text,
                    driver: c_text(&s.driver),
                    card: c_text(&s.card),
                    format: name(f.format),
                    width: f.width,
                    height: f.height,
                    stride: f.stride,
                    interval: f.interval,
                    buffers: f.buffers,
                    reconnect: self.ever_opened,
                    colorspace: f.color.colorspace,
                    ycbcr_encoding: f.color.encoding.matrix.name(),
                    quantization: f.color.encoding.quantization.name(),
                    color_origin: [f.color.matrix_origin.name(), f.color.quantization_origin.name()],
                    color_approximated: f.color.approximated,
                });
                if self.ever_opened {
                    self.counters.reconnects.fetch_add(1, Relaxed);
                }
                self.ever_opened = true;
                self.attempts = 0;
                self.last_failure = None;
                self.stream = Some(s);
                self.begin_epoch();
                Next::Idle
            }
            Err(e) => {
                self.attempts = self.attempts.saturating_add(1);
                self.counters.set_state(SourceState::Waiting);
                // Log the first failure, every change of reason, and then sparsely.
                if self.last_failure != Some(e) || self.attempts.is_power_of_two() {
                    self.telemetry.emit(&Event::CameraUnavailable {
                        device: &self.device_text,
                        errno: e.errno,
                        reason: e.during,
                        attempt: self.attempts,
                        retry_ms: self.cfg.retry.as_millis() as u32,
                    });
                }
                self.last_failure = Some(e);
                self.next_attempt = Instant::now() + self.cfg.retry;
                Next::Idle
            }
        }
    }

    fn begin_epoch(&mut self) {
        self.epoch = self.epoch.wrapping_add(1);
        self.seq.restart();
        self.last_frame = Instant::now();
        self.stalled = false;
        self.idle_errors = 0;
        self.counters.set_state(SourceState::Streaming);
        self.telemetry.emit(&Event::Streaming { epoch: self.epoch });
    }

    /// The camera is gone: close everything and wait for it to come back.
    fn lose(&mut self, e: &io::Error, during: &'static str) {
        let d = self.counters.disconnects.fetch_add(1, Relaxed) + 1;
        self.telemetry.emit(&Event::CameraLost {
            errno: errno_name(errno(e)),
            during,
            disconnects: d,
        });
        if let Some(mut s) = self.stream.take() {
            s.teardown(&mut report_teardown(&self.telemetry));
        }
        self.counters.set_state(SourceState::Waiting);
        self.next_attempt = Instant::now();
    }

    /// A streaming error: stream off, re-queue everything, stream on; reopen if that fails.
    fn restart(&mut self, e: &io::Error, during: &'static str) {
        let code = errno(e);
        if is_gone(code) {
            return self.lose(e, during);
        }
        self.telemetry.emit(&Event::StreamError {
            errno: errno_name(code),
            during,
        });
        let Some(s) = self.stream.as_mut() else {
            return;
        };
        let _ = s.stop();
        match s.start() {
            Ok(()) => {
                let r = self.counters.stream_restarts.fetch_add(1, Relaxed) + 1;
                self.telemetry.emit(&Event::StreamRestarted {
                    epoch: self.epoch.wrapping_add(1),
                    restarts: r,
                });
                self.begin_epoch();
            }
            Err(e2) if is_gone(errno(&e2)) => self.lose(&e2, "streamon"),
            Err(e2) => {
                self.telemetry.emit(&Event::StreamError {
                    errno: errno_name(errno(&e2)),
                    during: "restart",
                });
                if let Some(mut s) = self.stream.take() {
                    s.teardown(&mut report_teardown(&self.telemetry));
                }
                self.counters.set_state(SourceState::Waiting);
                self.next_attempt = Instant::now() + self.cfg.retry;
            }
        }
    }

    fn handle_buffer(&mut self, b: sys::v4l2_buffer, dst: &mut FrameBuf) -> Next {
        let received_at = Instant::now();
        self.last_frame = received_at;
        self.stalled = false;
        self.idle_errors = 0;
        let step = self.seq.observe(b.sequence);
        if step.dropped > 0 {
            let total = self
                .counters
                .dropped
                .fetch_add(step.dropped as u64, Relaxed)
                + step.dropped as u64;
            self.telemetry.emit(&Event::FramesDropped {
                sequence: b.sequence,
                dropped: step.dropped,
                total,
            });
        }
        if step.wrapped {
            self.counters.seq_wraps.fetch_add(1, Relaxed);
            let from = b.sequence.wrapping_sub(step.dropped).wrapping_sub(1);
            self.telemetry.emit(&Event::SequenceWrap {
                from,
                to: b.sequence,
            });
        }
        if step.discontinuity {
            self.telemetry.emit(&Event::SequenceDiscontinuity {
                from: 0,
                to: b.sequence,
            });
        }
        let Some(s) = self.stream.as_mut() else {
            return Next::Idle;
        };
        let f = s.fmt;
        let index = b.index;
        let mut out = Next::Idle;
        if b.flags & sys::V4L2_BUF_FLAG_ERROR != 0 {
            let total = self.counters.error_buffers.fetch_add(1, Relaxed) + 1;
            self.telemetry.emit(&Event::BufferError {
                sequence: b.sequence,
                index,
                total,
            });
        } else if (b.bytesused as usize) < f.frame_bytes {
            self.counters.short_buffers.fetch_add(1, Relaxed);
            self.telemetry.emit(&Event::ShortBuffer {
                sequence: b.sequence,
                bytes: b.bytesused as usize,
                need: f.frame_bytes,
            });
        } else {
            // Cut to bytesused, then to what the format needs.
            let bytes = s.buffer(index as usize, b.bytesused as usize);
            let meta = FrameMeta {
                format: f.format,
                width: f.width,
                height: f.height,
                stride: f.stride,
                sequence: b.sequence,
                timestamp_us: (b.timestamp.tv_sec as u64)
                    .wrapping_mul(1_000_000)
                    .wrapping_add(b.timestamp.tv_usec as u64),
                epoch: self.epoch,
                dropped_before: step.dropped,
                received_at,
                color: f.color.encoding,
                decimation: 1,
            };
            dst.fill(meta, &bytes[..f.frame_bytes]);
            out = Next::Frame;
        }
        // Hand the buffer back to the driver.
        if let Err(e) = s.queue(index) {
            self.restart(&e, "qbuf");
        }
        out
    }
}

fn is_gone(code: i32) -> bool {
    matches!(
        code,
        libc::ENODEV | libc::ENXIO | libc::ESHUTDOWN | libc::EBADF
    )
}

impl FrameSource for V4l2Source {
    fn name(&self) -> &'static str {
        "v4l2"
    }

    fn next_frame(&mut self, dst: &mut FrameBuf) -> Result<Next, SourceError> {
        let Some(s) = self.stream.as_mut() else {
            return Ok(self.try_open());
        };
        let revents = match s.poll(self.cfg.poll_timeout) {
            Ok(r) => r,
            Err(e) if errno(&e) == libc::EINTR => return Ok(Next::Idle),
            Err(e) => {
                self.restart(&e, "poll");
                return Ok(Next::Idle);
            }
        };
        if revents == 0 {
            let since = self.last_frame.elapsed();
            if since >= self.cfg.stall_after && !self.stalled {
                self.stalled = true;
                self.telemetry.emit(&Event::Stall {
                    since_ms: since.as_millis() as u64,
                });
            }
            return Ok(Next::Idle);
        }
        match s.dequeue() {
            Ok(b) => Ok(self.handle_buffer(b, dst)),
            Err(e) => {
                let code = errno(&e);
                if code == libc::EAGAIN || code == libc::EINTR {
                    // Woken without a buffer. An error condition that dequeues nothing, poll
                    // after poll, is a broken stream: restart it rather than spin.
                    if revents & (libc::POLLERR | libc::POLLHUP) != 0 {
                        self.idle_errors += 1;
                        if self.idle_errors >= 3 {
                            self.idle_errors = 0;
                            self.restart(&e, "poll");
                        } else {
                            std::thread::sleep(Duration::from_millis(10));
                        }
                    }
                    Ok(Next::Idle)
                } else {
                    self.restart(&e, "dqbuf");
                    Ok(Next::Idle)
                }
            }
        }
    }
}

impl Drop for V4l2Source {
    fn drop(&mut self) {
        if let Some(mut s) = self.stream.take() {
            s.teardown(&mut report_teardown(&self.telemetry));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pix(w: u32, h: u32, bpl: u32) -> sys::v4l2_pix_format {
        let mut p: sys::v4l2_pix_format = ffi::zeroed();
        p.width = w;
        p.height = h;
        p.bytesperline = bpl;
        p
    }

    #[test]
    fn odd_sizes_of_subsampled_formats_are_refused_with_a_reason() {
        // vivid's scaled TV input: 333 x 251.
        assert_eq!(usable_size(PixelFormat::Yuyv, &pix(333, 251, 666)), Err("odd width for a 4:2:x format"));
        assert_eq!(usable_size(PixelFormat::Uyvy, &pix(333, 251, 668)), Err("odd width for a 4:2:x format"));
        assert_eq!(usable_size(PixelFormat::Nv12, &pix(332, 251, 332)), Err("odd height for NV12"));
        // The even size the board asks for next, and formats without shared chroma, are fine.
        assert_eq!(usable_size(PixelFormat::Yuyv, &pix(332, 251, 664)), Ok((664, 664 * 251)));
        assert_eq!(usable_size(PixelFormat::Rgb24, &pix(333, 251, 999)), Ok((999, 999 * 251)));
        assert_eq!(usable_size(PixelFormat::Grey, &pix(333, 251, 0)), Ok((333, 333 * 251)));
        assert_eq!(usable_size(PixelFormat::Rgb24, &pix(333, 251, 998)), Err("bad size or stride"));
        // A padded stride: the last row may stop at its last pixel (the runtime's rule).
        assert_eq!(usable_size(PixelFormat::Grey, &pix(333, 251, 384)), Ok((384, 384 * 250 + 333)));
        assert_eq!(usable_size(PixelFormat::Nv12, &pix(332, 250, 384)), Ok((384, 384 * 250 + 384 * 124 + 332)));
    }

    #[test]
    fn c_text_stops_at_nul_and_survives_bad_utf8() {
        assert_eq!(c_text(b"vivid\0\0\0"), "vivid");
        assert_eq!(c_text(b"ab\xffcd\0"), "ab");
        assert_eq!(c_text(b"full"), "full");
    }

    #[test]
    fn missing_camera_waits_and_reports_why() {
        let buf = std::sync::Arc::new(std::sync::Mutex::new(Vec::<u8>::new()));
        struct W(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
        impl io::Write for W {
            fn write(&mut self, b: &[u8]) -> io::Result<usize> {
                self.0.lock().unwrap().extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> io::Result<()> {
                Ok(())
            }
        }
        let t = Telemetry::new(Box::new(W(buf.clone())), false);
        let counters = Arc::new(Counters::default());
        let cfg = CameraConfig {
            device: PathBuf::from("/nonexistent/video-dsn-test"),
            retry: Duration::from_millis(1),
            poll_timeout: Duration::from_millis(1),
            ..CameraConfig::default()
        };
        let mut src = V4l2Source::new(cfg, t, counters.clone()).unwrap();
        let mut f = FrameBuf::with_capacity(0);
        for _ in 0..5 {
            assert_eq!(src.next_frame(&mut f).unwrap(), Next::Idle);
        }
        assert_eq!(counters.state(), SourceState::Waiting);
        let text = String::from_utf8(buf.lock().unwrap().clone()).unwrap();
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        assert_eq!(first["event"], "camera_unavailable");
        assert_eq!(first["errno"], "ENOENT");
        assert_eq!(first["reason"], "open");
    }

    #[test]
    fn a_non_camera_device_is_refused_without_panicking() {
        // /dev/null opens but answers no V4L2 ioctl.
        let cfg = CameraConfig {
            device: PathBuf::from("/dev/null"),
            ..CameraConfig::default()
        };
        let e = Stream::open(&cfg, &mut Refusals::new()).err().expect("must fail");
        assert_eq!(e.during, "querycap");
        assert_eq!(e.errno, "ENOTTY");
    }

    #[test]
    fn nul_in_path_is_a_config_error() {
        let cfg = CameraConfig {
            device: PathBuf::from("/dev/vid\0eo0"),
            ..CameraConfig::default()
        };
        assert!(matches!(
            V4l2Source::new(cfg, Telemetry::discard(), Arc::new(Counters::default())),
            Err(SourceError::Config(_))
        ));
    }
}
