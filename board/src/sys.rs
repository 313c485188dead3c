//! The board's whole foreign-function boundary: ioctls, memory mappings, `poll`, signal
//! dispositions, and reads of the kernel structs' unions. Every `unsafe` block of the crate is
//! here, each with the reason it is sound; the rest of the crate is `#![deny(unsafe_code)]`
//! and uses only the safe functions and types below.
//!
//! Soundness of the ioctls rests on [`Request`]: a request number can only be named together
//! with the struct type the kernel reads and writes for it (the constants below), so a safe
//! caller cannot hand the kernel a buffer of the wrong size.

use std::io;
use std::marker::PhantomData;
use std::os::raw::{c_int, c_void};
use v4l::v4l2;
use v4l::v4l2::vidioc;
use v4l::v4l_sys as v4l2_sys;

/// A C struct for which all-zero bytes are a valid value (integers, arrays and unions of
/// those, raw pointers), as the kernel's ABI structs are.
///
/// # Safety
///
/// Implement only for `#[repr(C)]` plain-data types whose every field accepts the all-zero bit
/// pattern and every bit pattern the kernel may write.
pub unsafe trait Plain: Copy {}

// SAFETY: these are the bindgen copies of the kernel's V4L2 structs: integers, byte arrays,
// unions of those and raw pointers, all valid for zero and for any bytes the kernel writes.
unsafe impl Plain for v4l2_sys::v4l2_capability {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_fmtdesc {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_format {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_pix_format {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_streamparm {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_requestbuffers {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_buffer {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_queryctrl {}
// SAFETY: as above.
unsafe impl Plain for v4l2_sys::v4l2_control {}
// SAFETY: a C `int`: any bits are a value.
unsafe impl Plain for c_int {}
// SAFETY: `#[repr(C)]` copies of `<linux/fb.h>` structs, integers and integer arrays only.
unsafe impl Plain for FbVarScreeninfo {}
// SAFETY: as above.
unsafe impl Plain for FbFixScreeninfo {}

/// A zeroed kernel struct: the value the V4L2 and fbdev APIs expect in fields a caller leaves
/// unset.
pub fn zeroed<T: Plain>() -> T {
    // SAFETY: `T: Plain` promises all-zero bytes are a valid `T`.
    unsafe { std::mem::zeroed() }
}

/// An ioctl request number paired with the struct type the kernel reads and writes for it.
#[derive(Debug)]
pub struct Request<T> {
    nr: vidioc::_IOC_TYPE,
    _arg: PhantomData<fn(&mut T)>,
}

impl<T> Clone for Request<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Request<T> {}

const fn request<T>(nr: vidioc::_IOC_TYPE) -> Request<T> {
    Request {
        nr,
        _arg: PhantomData,
    }
}

/// `VIDIOC_QUERYCAP`: the driver's capabilities.
pub const VIDIOC_QUERYCAP: Request<v4l2_sys::v4l2_capability> = request(vidioc::VIDIOC_QUERYCAP);
/// `VIDIOC_ENUM_FMT`: one offered pixel format, by index.
pub const VIDIOC_ENUM_FMT: Request<v4l2_sys::v4l2_fmtdesc> = request(vidioc::VIDIOC_ENUM_FMT);
/// `VIDIOC_S_FMT`: ask for a format; the driver answers with the one it set.
pub const VIDIOC_S_FMT: Request<v4l2_sys::v4l2_format> = request(vidioc::VIDIOC_S_FMT);
/// `VIDIOC_S_PARM`: ask for a frame interval.
pub const VIDIOC_S_PARM: Request<v4l2_sys::v4l2_streamparm> = request(vidioc::VIDIOC_S_PARM);
/// `VIDIOC_G_PARM`: the frame interval in force.
pub const VIDIOC_G_PARM: Request<v4l2_sys::v4l2_streamparm> = request(vidioc::VIDIOC_G_PARM);
/// `VIDIOC_REQBUFS`: allocate (or, with count 0, free) the buffer queue.
pub const VIDIOC_REQBUFS: Request<v4l2_sys::v4l2_requestbuffers> = request(vidioc::VIDIOC_REQBUFS);
/// `VIDIOC_QUERYBUF`: one buffer's length and mmap offset.
pub const VIDIOC_QUERYBUF: Request<v4l2_sys::v4l2_buffer> = request(vidioc::VIDIOC_QUERYBUF);
/// `VIDIOC_QBUF`: hand a buffer to the driver.
pub const VIDIOC_QBUF: Request<v4l2_sys::v4l2_buffer> = request(vidioc::VIDIOC_QBUF);
/// `VIDIOC_DQBUF`: take a filled buffer from the driver.
pub const VIDIOC_DQBUF: Request<v4l2_sys::v4l2_buffer> = request(vidioc::VIDIOC_DQBUF);
/// `VIDIOC_STREAMON`: start streaming (the argument is the buffer type).
pub const VIDIOC_STREAMON: Request<c_int> = request(vidioc::VIDIOC_STREAMON);
/// `VIDIOC_STREAMOFF`: stop streaming (the argument is the buffer type).
pub const VIDIOC_STREAMOFF: Request<c_int> = request(vidioc::VIDIOC_STREAMOFF);
/// `VIDIOC_QUERYCTRL`: one control's description.
pub const VIDIOC_QUERYCTRL: Request<v4l2_sys::v4l2_queryctrl> = request(vidioc::VIDIOC_QUERYCTRL);
/// `VIDIOC_S_CTRL`: set one control's value.
pub const VIDIOC_S_CTRL: Request<v4l2_sys::v4l2_control> = request(vidioc::VIDIOC_S_CTRL);
/// `FBIOGET_VSCREENINFO`: the framebuffer's variable screen information.
pub const FBIOGET_VSCREENINFO: Request<FbVarScreeninfo> = request(0x4600);
/// `FBIOGET_FSCREENINFO`: the framebuffer's fixed screen information.
pub const FBIOGET_FSCREENINFO: Request<FbFixScreeninfo> = request(0x4602);

/// The one ioctl wrapper: `request` on `fd` with `arg`; `Err` carries the OS error.
pub fn ioctl<T: Plain>(fd: c_int, request: Request<T>, arg: &mut T) -> io::Result<()> {
    // SAFETY: `Request<T>` values exist only for the request numbers whose argument is a `T`
    // (the constants above), so the kernel reads and writes exactly one `T`, which `arg`
    // borrows exclusively for the duration of the call.
    unsafe { v4l2::ioctl(fd, request.nr, arg as *mut T as *mut c_void) }
}

/// `KDSETMODE` on a console `fd`: `KD_TEXT` (0) or `KD_GRAPHICS` (1). True on success.
pub fn set_console_mode(fd: c_int, mode: c_int) -> bool {
    const KDSETMODE: libc::c_ulong = 0x4B3A;
    // SAFETY: KDSETMODE takes an integer argument by value; no memory is passed.
    unsafe { libc::ioctl(fd, KDSETMODE as _, mode) == 0 }
}

/// The `pix` member of a `v4l2_format`, the one a VIDEO_CAPTURE format uses.
pub fn format_pix(f: &v4l2_sys::v4l2_format) -> v4l2_sys::v4l2_pix_format {
    // SAFETY: every member of the union is plain integers; any bytes are a valid
    // `v4l2_pix_format` (the kernel fills `pix` for a VIDEO_CAPTURE format).
    unsafe { f.fmt.pix }
}

/// The `ycbcr_enc` member of a `v4l2_pix_format`'s encoding union (`hsv_enc` shares it).
pub fn pix_ycbcr_enc(p: &v4l2_sys::v4l2_pix_format) -> u32 {
    // SAFETY: both members of this union are plain `u32`s, valid for any bit pattern.
    unsafe { p.__bindgen_anon_1.ycbcr_enc }
}

/// The capture frame interval of a `v4l2_streamparm`, as `[numerator, denominator]` seconds.
pub fn capture_interval(p: &v4l2_sys::v4l2_streamparm) -> [u32; 2] {
    // SAFETY: the union's members are plain integers; the kernel fills `capture` for a
    // VIDEO_CAPTURE stream.
    let t = unsafe { p.parm.capture.timeperframe };
    [t.numerator, t.denominator]
}

/// The mmap offset of a `v4l2_buffer` (the `m.offset` member, filled for MMAP buffers).
pub fn buffer_offset(b: &v4l2_sys::v4l2_buffer) -> u32 {
    // SAFETY: the union's members are integers and a pointer; reading `offset` reads plain bits.
    unsafe { b.m.offset }
}

/// Waits up to `timeout_ms` for `events` on `fd`; returns `revents` (0 on timeout).
pub fn poll(fd: c_int, events: i16, timeout_ms: c_int) -> io::Result<i16> {
    let mut p = [libc::pollfd {
        fd,
        events,
        revents: 0,
    }];
    // SAFETY: `p` is a valid array of one pollfd for the duration of the call.
    let r = unsafe { libc::poll(p.as_mut_ptr(), 1, timeout_ms) };
    if r < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(if r == 0 { 0 } else { p[0].revents })
}

/// A shared, read-write memory mapping of a device (a V4L2 buffer, a framebuffer), unmapped
/// on drop (or by [`Mmap::unmap`], which reports the error).
///
/// The device may write the memory (a V4L2 buffer the driver owns): callers read a mapping
/// only while the device protocol gives it to them (a dequeued buffer). The bytes are `u8`, so
/// whatever the device writes is a valid value.
#[derive(Debug)]
pub struct Mmap {
    ptr: *mut u8,
    len: usize,
}

// SAFETY: the mapping is process memory owned by this value alone; it is only accessed
// through `&self` / `&mut self`, so moving it to another thread moves that ownership.
unsafe impl Send for Mmap {}

impl Mmap {
    /// Maps `len` bytes of `fd` at byte `offset`, shared, for reading and writing.
    pub fn map(fd: c_int, len: usize, offset: libc::off_t) -> io::Result<Mmap> {
        if len == 0 {
            return Err(io::Error::from_raw_os_error(libc::EINVAL));
        }
        // SAFETY: a fresh mapping at an address the kernel picks: no existing memory is
        // affected; the result is checked before use.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                offset,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(io::Error::last_os_error());
        }
        Ok(Mmap {
            ptr: ptr as *mut u8,
            len,
        })
    }

    /// The mapped length in bytes.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a mapping holds at least one byte.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The first `bytes.min(len)` bytes of the mapping.
    pub fn bytes(&self, bytes: usize) -> &[u8] {
        // SAFETY: `ptr` is a live mapping of `len` bytes (unmapped only by `unmap` or drop,
        // which take the value); the slice borrows `self`, so it cannot outlive it.
        unsafe { std::slice::from_raw_parts(self.ptr, bytes.min(self.len)) }
    }

    /// The whole mapping, writable.
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: as in `bytes`; `&mut self` makes this the only access while it lives.
        unsafe { std::slice::from_raw_parts_mut(self.ptr, self.len) }
    }

    /// Unmaps now, reporting a failure (the mapping is gone either way).
    pub fn unmap(self) -> io::Result<()> {
        let m = std::mem::ManuallyDrop::new(self);
        // SAFETY: `m` came from a successful mmap of `len` bytes and is unmapped exactly once
        // (ManuallyDrop keeps Drop from doing it again); no borrow of it outlives `self`.
        let r = unsafe { libc::munmap(m.ptr as *mut c_void, m.len) };
        if r != 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(())
    }
}

impl Drop for Mmap {
    fn drop(&mut self) {
        // SAFETY: unmaps the mapping made in `map`, exactly once; no borrow of it outlives
        // `&mut self`. A failure cannot be acted on and is ignored.
        let _ = unsafe { libc::munmap(self.ptr as *mut c_void, self.len) };
    }
}

/// Installs `handler` for `sig` (no flags, empty mask). The handler must do only
/// async-signal-safe work (atomic stores).
pub fn set_signal_handler(sig: c_int, handler: extern "C" fn(c_int)) -> io::Result<()> {
    // SAFETY: a zeroed sigaction is a valid "no flags, empty mask" value; the handler is an
    // `extern "C" fn(c_int)`; `sigemptyset` and `sigaction` get valid pointers to locals.
    let r = unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = handler as libc::sighandler_t;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(sig, &sa, std::ptr::null_mut())
    };
    if r != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Ignores `sig` (`SIG_IGN`), e.g. SIGPIPE so that a closed pipe is an error, not a kill.
pub fn ignore_signal(sig: c_int) {
    // SAFETY: setting a disposition to SIG_IGN passes no memory and no handler code.
    unsafe { libc::signal(sig, libc::SIG_IGN) };
}

/// Sends `sig` to this process (`raise`); tests use it to play a user's Ctrl-C.
pub fn raise(sig: c_int) -> io::Result<()> {
    // SAFETY: `raise` takes a signal number by value and touches no memory of ours.
    if unsafe { libc::raise(sig) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// `struct fb_bitfield` from `<linux/fb.h>`: where one colour sits in a pixel.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct FbBitfield {
    /// Bit offset from the least significant bit.
    pub offset: u32,
    /// Length in bits.
    pub length: u32,
    /// Nonzero when the most significant bit is on the right.
    pub msb_right: u32,
}

/// `struct fb_var_screeninfo` from `<linux/fb.h>` (sizes in pixels, times in picoseconds).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(missing_docs)]
pub struct FbVarScreeninfo {
    pub xres: u32,
    pub yres: u32,
    pub xres_virtual: u32,
    pub yres_virtual: u32,
    pub xoffset: u32,
    pub yoffset: u32,
    pub bits_per_pixel: u32,
    pub grayscale: u32,
    pub red: FbBitfield,
    pub green: FbBitfield,
    pub blue: FbBitfield,
    pub transp: FbBitfield,
    pub nonstd: u32,
    pub activate: u32,
    pub height: u32,
    pub width: u32,
    pub accel_flags: u32,
    pub pixclock: u32,
    pub left_margin: u32,
    pub right_margin: u32,
    pub upper_margin: u32,
    pub lower_margin: u32,
    pub hsync_len: u32,
    pub vsync_len: u32,
    pub sync: u32,
    pub vmode: u32,
    pub rotate: u32,
    pub colorspace: u32,
    pub reserved: [u32; 4],
}

/// `struct fb_fix_screeninfo` from `<linux/fb.h>` (lengths in bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(missing_docs)]
pub struct FbFixScreeninfo {
    pub id: [u8; 16],
    pub smem_start: std::os::raw::c_ulong,
    pub smem_len: u32,
    pub type_: u32,
    pub type_aux: u32,
    pub visual: u32,
    pub xpanstep: u16,
    pub ypanstep: u16,
    pub ywrapstep: u16,
    pub line_length: u32,
    pub mmio_start: std::os::raw::c_ulong,
    pub mmio_len: u32,
    pub accel: u32,
    pub capabilities: u16,
    pub reserved: [u16; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framebuffer_struct_sizes_match_the_kernel() {
        assert_eq!(std::mem::size_of::<FbVarScreeninfo>(), 160);
        assert_eq!(
            std::mem::size_of::<FbFixScreeninfo>(),
            if cfg!(target_pointer_width = "64") {
                80
            } else {
                68
            }
        );
    }

    #[test]
    fn ioctl_errors_are_os_errors() {
        let f = std::fs::File::open("/dev/null").unwrap();
        use std::os::fd::AsRawFd;
        let mut cap: v4l2_sys::v4l2_capability = zeroed();
        let e = ioctl(f.as_raw_fd(), VIDIOC_QUERYCAP, &mut cap).unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::ENOTTY));
        assert!(Mmap::map(f.as_raw_fd(), 0, 0).is_err());
    }
}
