//! The Linux framebuffer (`/dev/fb0`): the canvas is converted to the framebuffer's pixel
//! layout (any 16, 24 or 32 bits per pixel truecolour layout) and copied into its mapping.

use super::{Sink, SinkError};
use crate::display::Canvas;
use std::fs::{File, OpenOptions};
use std::os::fd::AsRawFd;
use crate::sys as ffi;
use std::os::raw::c_int;
use std::path::Path;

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
    map: ffi::Mmap,
    _file: File,
    layout: FbLayout,
    tty: Option<File>,
}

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
        let mut var: ffi::FbVarScreeninfo = ffi::zeroed();
        let mut fix: ffi::FbFixScreeninfo = ffi::zeroed();
        let r = ffi::ioctl(fd, ffi::FBIOGET_VSCREENINFO, &mut var)
            .and_then(|()| ffi::ioctl(fd, ffi::FBIOGET_FSCREENINFO, &mut fix));
        if let Err(e) = r {
            return Err(SinkError::Io("framebuffer info", e));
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
        let map = ffi::Mmap::map(fd, len, 0).map_err(|e| SinkError::Io("map framebuffer", e))?;
        let tty = if graphics_tty {
            set_console_mode(KD_GRAPHICS)
        } else {
            None
        };
        Ok(FbDevSink {
            map,
            _file: file,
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
    ffi::set_console_mode(tty.as_raw_fd(), mode).then_some(tty)
}

impl Sink for FbDevSink {
    fn name(&self) -> &'static str {
        "fbdev"
    }

    fn wants_idle_frames(&self) -> bool {
        true
    }

    fn write(&mut self, canvas: &Canvas, _index: u64) -> Result<(), SinkError> {
        blit(canvas, &self.layout, self.map.bytes_mut());
        Ok(())
    }
}

impl Drop for FbDevSink {
    fn drop(&mut self) {
        if let Some(tty) = &self.tty {
            let _ = ffi::set_console_mode(tty.as_raw_fd(), KD_TEXT);
        }
        // The mapping is unmapped when `map` drops.
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::display::pack;
    use embedded_graphics::prelude::*;
    use embedded_graphics::primitives::Rectangle;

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
