//! The Linux framebuffer (`/dev/fb0`): the canvas is converted to the framebuffer's pixel
//! layout (any 16, 24 or 32 bits per pixel truecolour layout) and copied into its mapping.

use super::{Sink, SinkError};
use crate::display::Canvas;
use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use std::os::raw::{c_int, c_ulong, c_void};
use std::path::Path;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
struct FbBitfield {
    offset: u32,
    length: u32,
    msb_right: u32,
}

/// `struct fb_var_screeninfo` from `<linux/fb.h>`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
struct FbVarScreeninfo {
    xres: u32,
    yres: u32,
    xres_virtual: u32,
    yres_virtual: u32,
    xoffset: u32,
    yoffset: u32,
    bits_per_pixel: u32,
    grayscale: u32,
    red: FbBitfield,
    green: FbBitfield,
    blue: FbBitfield,
    transp: FbBitfield,
    nonstd: u32,
    activate: u32,
    height: u32,
    width: u32,
    accel_flags: u32,
    pixclock: u32,
    left_margin: u32,
    right_margin: u32,
    upper_margin: u32,
    lower_margin: u32,
    hsync_len: u32,
    vsync_len: u32,
    sync: u32,
    vmode: u32,
    rotate: u32,
    colorspace: u32,
    reserved: [u32; 4],
}

/// `struct fb_fix_screeninfo` from `<linux/fb.h>`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
struct FbFixScreeninfo {
    id: [u8; 16],
    smem_start: c_ulong,
    smem_len: u32,
    type_: u32,
    type_aux: u32,
    visual: u32,
    xpanstep: u16,
    ypanstep: u16,
    ywrapstep: u16,
    line_length: u32,
    mmio_start: c_ulong,
    mmio_len: u32,
    accel: u32,
    capabilities: u16,
    reserved: [u16; 2],
}

const FBIOGET_VSCREENINFO: c_ulong = 0x4600;
const FBIOGET_FSCREENINFO: c_ulong = 0x4602;
const KDSETMODE: c_ulong = 0x4B3A;
const KD_TEXT: c_int = 0;
const KD_GRAPHICS: c_int = 1;

/// How pixels are laid out in a framebuffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FbLayout {
    /// Visible width in pixels.
    pub width: u32,
    /// Visible height in pixels.
    pub height: u32,
    /// Bytes per line.
    pub stride: usize,
    /// Bytes per pixel (2, 3 or 4).
    pub bytes_per_pixel: usize,
    /// Byte offset of the visible area's first pixel (panning).
    pub offset: usize,
    /// Bit offset and length of red, green and blue in a pixel (little-endian value).
    pub rgb: [(u32, u32); 3],
}

impl FbLayout {
    /// XRGB8888, the common layout of DRM fbdev emulation.
    pub fn xrgb8888(width: u32, height: u32) -> Self {
        FbLayout {
            width,
            height,
            stride: width as usize * 4,
            bytes_per_pixel: 4,
            offset: 0,
            rgb: [(16, 8), (8, 8), (0, 8)],
        }
    }

    /// Bytes the layout spans from offset 0.
    pub fn span(&self) -> usize {
        self.offset + self.stride * self.height as usize
    }

    fn is_xrgb8888(&self) -> bool {
        self.bytes_per_pixel == 4 && self.rgb == [(16, 8), (8, 8), (0, 8)]
    }

    /// Converts one `0x00RRGGBB` pixel to this layout's pixel value.
    #[inline]
    pub fn encode(&self, p: u32) -> u32 {
        let mut v = 0u32;
        for (i, &(off, len)) in self.rgb.iter().enumerate() {
            let c = (p >> (16 - 8 * i)) & 0xff;
            let c = if len >= 8 {
                c << (len - 8)
            } else {
                c >> (8 - len)
            };
            v |= c.checked_shl(off).unwrap_or(0);
        }
        v
    }
}

/// Copies `canvas` into a framebuffer `dst` of `layout` (top-left aligned, clipped).
pub fn blit(canvas: &Canvas, layout: &FbLayout, dst: &mut [u8]) {
    if dst.len() < layout.span() {
        return;
    }
    let w = canvas.width().min(layout.width) as usize;
    let h = canvas.height().min(layout.height);
    let bpp = layout.bytes_per_pixel;
    for y in 0..h {
        let src = &canvas.row(y)[..w];
        let start = layout.offset + y as usize * layout.stride;
        let row = &mut dst[start..start + w * bpp];
        if layout.is_xrgb8888() {
            for (o, &p) in row.chunks_exact_mut(4).zip(src) {
                o.copy_from_slice(&p.to_le_bytes());
            }
        } else {
            for (o, &p) in row.chunks_exact_mut(bpp).zip(src) {
                let v = layout.encode(p).to_le_bytes();
                o.copy_from_slice(&v[..bpp]);
            }
        }
    }
}

/// `/dev/fb0` (or another fbdev node), mapped.
pub struct FbDevSink {
    _file: File,
    ptr: *mut u8,
    len: usize,
    layout: FbLayout,
    tty: Option<File>,
}

// SAFETY: the mapping belongs to this sink alone and is only written through `&mut self`;
// moving the sink to the display thread moves that exclusive ownership with it.
unsafe impl Send for FbDevSink {}

impl FbDevSink {
    /// Opens and maps the framebuffer at `path`; with `graphics_tty`, also switches the
    /// console (`/dev/tty0`) to graphics mode so that its text and cursor stay off the picture
    /// (restored on drop; best effort).
    pub fn open(path: &Path, graphics_tty: bool) -> Result<Self, SinkError> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(|e| SinkError::Io("open framebuffer", e))?;
        let fd = file.as_raw_fd();
        let mut var = FbVarScreeninfo::default();
        let mut fix = FbFixScreeninfo::default();
        // SAFETY: FBIOGET_VSCREENINFO and FBIOGET_FSCREENINFO write one `fb_var_screeninfo`
        // and one `fb_fix_screeninfo`; both are `#[repr(C)]` copies of the kernel structs and
        // live for the duration of the calls.
        let r = unsafe {
            let a = libc::ioctl(
                fd,
                FBIOGET_VSCREENINFO as _,
                &mut var as *mut FbVarScreeninfo,
            );
            let b = libc::ioctl(
                fd,
                FBIOGET_FSCREENINFO as _,
                &mut fix as *mut FbFixScreeninfo,
            );
            a.min(b)
        };
        if r < 0 {
            return Err(SinkError::Io(
                "framebuffer info",
                std::io::Error::last_os_error(),
            ));
        }
        let bpp = var.bits_per_pixel as usize / 8;
        if !(2..=4).contains(&bpp) || var.xres == 0 || var.yres == 0 {
            return Err(SinkError::Unusable(format!(
                "framebuffer is {}x{} at {} bits per pixel; need 16, 24 or 32",
                var.xres, var.yres, var.bits_per_pixel
            )));
        }
        let layout = FbLayout {
            width: var.xres,
            height: var.yres,
            stride: fix.line_length as usize,
            bytes_per_pixel: bpp,
            offset: var.yoffset as usize * fix.line_length as usize + var.xoffset as usize * bpp,
            rgb: [
                (var.red.offset, var.red.length),
                (var.green.offset, var.green.length),
                (var.blue.offset, var.blue.length),
            ],
        };
        let len = fix.smem_len as usize;
        if layout.span() > len || layout.stride < var.xres as usize * bpp {
            return Err(SinkError::Unusable(
                "framebuffer memory smaller than its mode".into(),
            ));
        }
        // SAFETY: maps `len` bytes of the framebuffer device at offset 0, the size the driver
        // reports; the result is checked before use and unmapped once in Drop.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            return Err(SinkError::Io(
                "map framebuffer",
                std::io::Error::last_os_error(),
            ));
        }
        let tty = if graphics_tty {
            set_console_mode(KD_GRAPHICS)
        } else {
            None
        };
        Ok(FbDevSink {
            _file: file,
            ptr: ptr as *mut u8,
            len,
            layout,
            tty,
        })
    }

    /// The framebuffer's layout (its visible size is the natural display size).
    pub fn layout(&self) -> FbLayout {
        self.layout
    }
}

fn set_console_mode(mode: c_int) -> Option<File> {
    let tty = OpenOptions::new()
        .read(true)
        .write(true)
        .open("/dev/tty0")
        .ok()?;
    // SAFETY: KDSETMODE takes an integer argument by value; no memory is passed.
    let r = unsafe { libc::ioctl(tty.as_raw_fd(), KDSETMODE as _, mode) };
    (r == 0).then_some(tty)
}

impl Sink for FbDevSink {
    fn name(&self) -> &'static str {
        "fbdev"
    }

    fn wants_idle_frames(&self) -> bool {
        true
    }

    fn write(&mut self, canvas: &Canvas, _index: u64) -> Result<(), SinkError> {
        // SAFETY: `ptr` is a live mapping of `len` bytes owned by this sink (unmapped only in
        // Drop); `&mut self` makes this the only access while the slice exists.
        let dst = unsafe { std::slice::from_raw_parts_mut(self.ptr, self.len) };
        blit(canvas, &self.layout, dst);
        Ok(())
    }
}

impl Drop for FbDevSink {
    fn drop(&mut self) {
        if let Some(tty) = &self.tty {
            // SAFETY: KDSETMODE takes an integer argument by value.
            let _ = unsafe { libc::ioctl(tty.as_raw_fd(), KDSETMODE as _, KD_TEXT) };
        }
        // SAFETY: unmaps the mapping made in `open`, exactly once; no slice of it outlives
        // `write`. A failure cannot be acted on and is ignored.
        let _ = unsafe { libc::munmap(self.ptr as *mut c_void, self.len) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::display::pack;
    use embedded_graphics::prelude::*;
    use embedded_graphics::primitives::Rectangle;

    #[test]
    fn struct_sizes_match_the_kernel() {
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
    fn xrgb_and_rgb565_blits() {
        let mut c = Canvas::new(3, 2);
        c.fill_rect(
            Rectangle::new(Point::new(1, 0), Size::new(1, 1)),
            pack(0xff, 0x80, 0x00),
        );
        let l = FbLayout {
            stride: 16,
            ..FbLayout::xrgb8888(4, 2)
        };
        let mut fb = vec![0xaau8; l.span()];
        blit(&c, &l, &mut fb);
        assert_eq!(&fb[4..8], &[0x00, 0x80, 0xff, 0x00]);
        assert_eq!(&fb[12..16], &[0xaa; 4], "beyond the canvas stays untouched");
        let l565 = FbLayout {
            width: 3,
            height: 2,
            stride: 6,
            bytes_per_pixel: 2,
            offset: 0,
            rgb: [(11, 5), (5, 6), (0, 5)],
        };
        let mut fb = vec![0u8; l565.span()];
        blit(&c, &l565, &mut fb);
        let v = u16::from_le_bytes([fb[2], fb[3]]);
        assert_eq!(v, (0x1f << 11) | (0x20 << 5));
        // A destination smaller than the layout is left alone rather than overrun.
        let mut small = vec![0u8; 3];
        blit(&c, &l565, &mut small);
    }

    #[test]
    fn missing_framebuffer_is_an_error() {
        assert!(matches!(
            FbDevSink::open(Path::new("/nonexistent/fb9"), false),
            Err(SinkError::Io(..))
        ));
        assert!(FbDevSink::open(Path::new("/dev/null"), false).is_err());
    }
}
