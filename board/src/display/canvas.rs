//! An in-memory XRGB8888 canvas that embedded-graphics draws on.

use core::convert::Infallible;
use embedded_graphics::pixelcolor::{Rgb888, RgbColor};
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::Rectangle;

/// Pixels as `0x00RRGGBB`, `[height, width]` row-major; allocated once.
#[derive(Clone, Debug)]
pub struct Canvas {
    width: u32,
    height: u32,
    px: Vec<u32>,
}

/// Packs a colour as `0x00RRGGBB`.
#[inline]
pub const fn pack(r: u8, g: u8, b: u8) -> u32 {
    ((r as u32) << 16) | ((g as u32) << 8) | b as u32
}

impl Canvas {
    /// A black canvas of `width` x `height` pixels.
    pub fn new(width: u32, height: u32) -> Self {
        Canvas {
            width,
            height,
            px: vec![0; width as usize * height as usize],
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// All pixels, `0x00RRGGBB`, row-major.
    pub fn pixels(&self) -> &[u32] {
        &self.px
    }

    /// One row of pixels.
    pub fn row(&self, y: u32) -> &[u32] {
        let w = self.width as usize;
        &self.px[y as usize * w..(y as usize + 1) * w]
    }

    /// The pixel at (`x`, `y`) as `[r, g, b]` (black outside the canvas).
    pub fn rgb(&self, x: u32, y: u32) -> [u8; 3] {
        if x >= self.width || y >= self.height {
            return [0; 3];
        }
        let p = self.px[y as usize * self.width as usize + x as usize];
        [(p >> 16) as u8, (p >> 8) as u8, p as u8]
    }

    /// Sets the pixel at (`x`, `y`) if it is inside.
    #[inline]
    pub fn put(&mut self, x: i32, y: i32, c: u32) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.px[y as usize * self.width as usize + x as usize] = c;
        }
    }

    /// Fills the whole canvas with one colour.
    pub fn clear_to(&mut self, c: u32) {
        self.px.fill(c);
    }

    /// Fills the part of `r` inside the canvas.
    pub fn fill_rect(&mut self, r: Rectangle, c: u32) {
        let Some((x0, y0, x1, y1)) = self.clip(r) else {
            return;
        };
        let w = self.width as usize;
        for y in y0..y1 {
            self.px[y * w + x0..y * w + x1].fill(c);
        }
    }

    fn clip(&self, r: Rectangle) -> Option<(usize, usize, usize, usize)> {
        let x0 = r.top_left.x.max(0) as i64;
        let y0 = r.top_left.y.max(0) as i64;
        let x1 = (r.top_left.x as i64 + r.size.width as i64).min(self.width as i64);
        let y1 = (r.top_left.y as i64 + r.size.height as i64).min(self.height as i64);
        (x1 > x0 && y1 > y0).then_some((x0 as usize, y0 as usize, x1 as usize, y1 as usize))
    }

    /// Draws an RGB888 image (`[ih, iw, 3]`) scaled (nearest neighbour) into `dst`.
    pub fn blit_rgb(&mut self, img: &[u8], iw: u32, ih: u32, dst: Rectangle) {
        if iw == 0 || ih == 0 || img.len() < iw as usize * ih as usize * 3 {
            return;
        }
        let Some((x0, y0, x1, y1)) = self.clip(dst) else {
            return;
        };
        let (dw, dh) = (dst.size.width as i64, dst.size.height as i64);
        let w = self.width as usize;
        for y in y0..y1 {
            let sy = ((y as i64 - dst.top_left.y as i64) * ih as i64 / dh) as usize;
            let src_row = &img[sy * iw as usize * 3..(sy + 1) * iw as usize * 3];
            let out = &mut self.px[y * w + x0..y * w + x1];
            for (i, o) in out.iter_mut().enumerate() {
                let sx = (((x0 + i) as i64 - dst.top_left.x as i64) * iw as i64 / dw) as usize;
                let p = &src_row[sx * 3..sx * 3 + 3];
                *o = pack(p[0], p[1], p[2]);
            }
        }
    }
}

impl OriginDimensions for Canvas {
    fn size(&self) -> Size {
        Size::new(self.width, self.height)
    }
}

impl DrawTarget for Canvas {
    type Color = Rgb888;
    type Error = Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        for Pixel(p, c) in pixels {
            self.put(p.x, p.y, pack(c.r(), c.g(), c.b()));
        }
        Ok(())
    }

    fn fill_solid(&mut self, area: &Rectangle, color: Self::Color) -> Result<(), Self::Error> {
        self.fill_rect(*area, pack(color.r(), color.g(), color.b()));
        Ok(())
    }

    fn clear(&mut self, color: Self::Color) -> Result<(), Self::Error> {
        self.clear_to(pack(color.r(), color.g(), color.b()));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipped_fill_and_put() {
        let mut c = Canvas::new(4, 3);
        c.fill_rect(
            Rectangle::new(Point::new(-2, 1), Size::new(4, 10)),
            pack(1, 2, 3),
        );
        assert_eq!(c.rgb(0, 1), [1, 2, 3]);
        assert_eq!(c.rgb(1, 2), [1, 2, 3]);
        assert_eq!(c.rgb(2, 1), [0, 0, 0]);
        assert_eq!(c.rgb(0, 0), [0, 0, 0]);
        c.put(-1, 0, 5);
        c.put(4, 0, 5);
        c.put(3, 2, pack(9, 9, 9));
        assert_eq!(c.rgb(3, 2), [9, 9, 9]);
    }

    #[test]
    fn blit_scales_nearest() {
        let mut c = Canvas::new(4, 2);
        let img = [255, 0, 0, 0, 0, 255]; // 2x1: red, blue
        c.blit_rgb(&img, 2, 1, Rectangle::new(Point::zero(), Size::new(4, 2)));
        assert_eq!(c.rgb(0, 0), [255, 0, 0]);
        assert_eq!(c.rgb(1, 1), [255, 0, 0]);
        assert_eq!(c.rgb(2, 0), [0, 0, 255]);
        assert_eq!(c.rgb(3, 1), [0, 0, 255]);
    }
}
