//! What the box shows: the camera view, the depth map in a colour map with a millimetre scale
//! bar, and a HUD (fps, latency, dropped frames, depth at the centre, a sketch of the
//! trajectory), drawn with embedded-graphics into a [`Canvas`]. Rendering allocates nothing.

pub mod canvas;
pub mod colormap;

pub use canvas::{pack, Canvas};
pub use colormap::ColorMap;

use crate::processor::{fit_size, ProcessedView};
use crate::stats::SourceState;
use core::fmt::Write as _;
use embedded_graphics::mono_font::{ascii, MonoFont, MonoTextStyle};
use embedded_graphics::pixelcolor::Rgb888;
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::{Circle, Line, PrimitiveStyle, Rectangle};
use embedded_graphics::text::{Alignment, Baseline, Text, TextStyleBuilder};
use heapless::HistoryBuffer;

/// Background colour.
pub const BG: u32 = pack(0x10, 0x14, 0x18);
/// Panel colour (behind the HUD and title).
pub const PANEL: u32 = pack(0x22, 0x2a, 0x33);
/// Colour of invalid depth pixels.
pub const INVALID: u32 = pack(0x30, 0x30, 0x30);
const LABEL: Rgb888 = Rgb888::new(0x7f, 0xd8, 0xff);
const VALUE: Rgb888 = Rgb888::new(0xff, 0xff, 0xff);
const WARN: Rgb888 = Rgb888::new(0xff, 0xb0, 0x40);

/// Figures the HUD shows that do not come from the frame itself.
#[derive(Clone, Copy, Debug)]
pub struct HudInfo<'a> {
    /// Frames drawn per second (recent).
    pub fps: f64,
    /// Receipt-to-display latency in ms (recent mean).
    pub latency_ms: f64,
    /// Frames lost by the camera so far (sequence gaps).
    pub dropped: u64,
    /// Error buffers so far.
    pub errors: u64,
    /// Camera state.
    pub state: SourceState,
    /// Processor name.
    pub processor: &'a str,
    /// True when the processor runs the depth network.
    pub inference: bool,
    /// Stream restarts plus reconnects so far.
    pub recoveries: u32,
}

/// Where each part of the screen is, for a canvas size.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    /// Title bar.
    pub title: Rectangle,
    /// Area for the camera view.
    pub camera: Rectangle,
    /// Area for the depth map.
    pub depth: Rectangle,
    /// Colour scale bar under the depth map.
    pub scale: Rectangle,
    /// HUD panel at the bottom.
    pub hud: Rectangle,
    /// Trajectory sketch, inside the HUD panel at the right.
    pub trajectory: Rectangle,
}

impl Layout {
    /// The layout for a `width` x `height` canvas with text in `font`.
    pub fn new(width: u32, height: u32, font: &MonoFont<'_>) -> Self {
        let m = 8i32;
        let fh = font.character_size.height as i32;
        let (w, h) = (width as i32, height as i32);
        let title_h = fh + 8;
        let hud_h = (fh + 4) * 3 + 8;
        let scale_h = 12 + fh + 2;
        let title = Rectangle::new(Point::zero(), Size::new(width, title_h as u32));
        let hud_top = (h - hud_h).max(title_h);
        let hud = Rectangle::new(
            Point::new(0, hud_top),
            Size::new(width, (h - hud_top).max(0) as u32),
        );
        let mid_top = title_h + m;
        let mid_h = (hud_top - m - mid_top - scale_h).max(1);
        let panel_w = ((w - 3 * m) / 2).max(1);
        let camera = Rectangle::new(
            Point::new(m, mid_top),
            Size::new(panel_w as u32, mid_h as u32),
        );
        let depth = Rectangle::new(
            Point::new(2 * m + panel_w, mid_top),
            Size::new(panel_w as u32, mid_h as u32),
        );
        let scale = Rectangle::new(
            Point::new(depth.top_left.x, mid_top + mid_h + 2),
            Size::new(panel_w as u32, (scale_h - 2) as u32),
        );
        let side = (hud_h - 8).max(1) as u32;
        let trajectory = Rectangle::new(
            Point::new(w - m - side as i32 * 2, hud_top + 4),
            Size::new(side * 2, side),
        );
        Layout {
            title,
            camera,
            depth,
            scale,
            hud,
            trajectory,
        }
    }
}

/// One label the HUD draws at a fixed place with fixed text (the VM test looks for these
/// in a screen dump).
#[derive(Clone, Copy, Debug)]
pub struct StaticLabel {
    /// The text.
    pub text: &'static str,
    /// Top-left corner of the text.
    pub at: Point,
}

/// The display: a canvas plus what it remembers between frames (the trajectory).
pub struct Display {
    canvas: Canvas,
    layout: Layout,
    font: &'static MonoFont<'static>,
    small: &'static MonoFont<'static>,
    cmap: ColorMap,
    near_mm: f32,
    far_mm: f32,
    track: HistoryBuffer<[f32; 3], 512>,
    epoch: u32,
}

impl Display {
    /// A display of `width` x `height` pixels showing depth from `near_mm` to `far_mm`.
    pub fn new(width: u32, height: u32, near_mm: f32, far_mm: f32) -> Self {
        let (font, small) = if width >= 800 {
            (&ascii::FONT_10X20, &ascii::FONT_7X13)
        } else {
            (&ascii::FONT_6X10, &ascii::FONT_5X8)
        };
        let far_mm = if far_mm > near_mm {
            far_mm
        } else {
            near_mm + 1.0
        };
        Display {
            canvas: Canvas::new(width, height),
            layout: Layout::new(width, height, font),
            font,
            small,
            cmap: ColorMap::turbo(),
            near_mm,
            far_mm,
            track: HistoryBuffer::new(),
            epoch: u32::MAX,
        }
    }

    /// The canvas as last drawn.
    pub fn canvas(&self) -> &Canvas {
        &self.canvas
    }

    /// The layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Labels drawn every frame with the same text at the same place.
    pub fn static_labels(&self) -> [StaticLabel; 6] {
        let (x, y0) = self.hud_origin();
        let step = self.font.character_size.height as i32 + 4;
        let cw = self.font.character_size.width as i32 + self.font.character_spacing as i32;
        [
            StaticLabel {
                text: "dsn-board",
                at: Point::new(8, 4),
            },
            StaticLabel {
                text: "FPS",
                at: Point::new(x, y0),
            },
            StaticLabel {
                text: "LAT",
                at: Point::new(x + 16 * cw, y0),
            },
            StaticLabel {
                text: "DROP",
                at: Point::new(x, y0 + step),
            },
            StaticLabel {
                text: "ERR",
                at: Point::new(x + 16 * cw, y0 + step),
            },
            StaticLabel {
                text: "CENTRE",
                at: Point::new(x, y0 + 2 * step),
            },
        ]
    }

    /// The size of a label's text box in pixels.
    pub fn label_size(&self, label: &StaticLabel) -> Size {
        let cw = self.font.character_size.width + self.font.character_spacing;
        Size::new(
            cw * label.text.len() as u32,
            self.font.character_size.height,
        )
    }

    fn hud_origin(&self) -> (i32, i32) {
        (8, self.layout.hud.top_left.y + 4)
    }

    fn text(&mut self, s: &str, at: Point, color: Rgb888, small: bool) {
        let font = if small { self.small } else { self.font };
        let style = MonoTextStyle::new(font, color);
        let _ = Text::with_baseline(s, at, style, Baseline::Top).draw(&mut self.canvas);
    }

    fn text_centered(&mut self, s: &str, centre: Point, color: Rgb888) {
        let style = MonoTextStyle::new(self.font, color);
        let ts = TextStyleBuilder::new()
            .alignment(Alignment::Center)
            .baseline(Baseline::Middle)
            .build();
        let _ = Text::with_text_style(s, centre, style, ts).draw(&mut self.canvas);
    }

    /// Draws one frame: `view` (or only the HUD when `view` is `None`, e.g. while the camera
    /// is gone) and `hud`.
    pub fn render(&mut self, view: Option<&ProcessedView>, hud: &HudInfo<'_>) {
        self.canvas.clear_to(BG);
        let l = self.layout;
        self.canvas.fill_rect(l.title, PANEL);
        self.canvas.fill_rect(l.hud, PANEL);

        // Title: name, processor, camera state.
        let mut s: heapless::String<96> = heapless::String::new();
        self.text("dsn-board", Point::new(8, 4), VALUE, false);
        let cw = (self.font.character_size.width + self.font.character_spacing) as i32;
        let _ = write!(
            s,
            "{}{}",
            hud.processor,
            if hud.inference {
                ""
            } else {
                " (camera only, no depth)"
            }
        );
        self.text(
            &s,
            Point::new(8 + 11 * cw, 4),
            if hud.inference { LABEL } else { WARN },
            false,
        );
        let state = hud.state.label();
        let sx = l.title.size.width as i32 - 8 - cw * state.len() as i32;
        let state_colour = if hud.state == SourceState::Streaming {
            VALUE
        } else {
            WARN
        };
        self.text(state, Point::new(sx, 4), state_colour, false);

        // Camera view and depth.
        match view {
            Some(v) => {
                if v.meta.epoch != self.epoch {
                    self.track.clear();
                    self.epoch = v.meta.epoch;
                }
                if let Some(p) = v.position_mm {
                    self.track.write(p);
                }
                let (iw, ih) = (v.image.width, v.image.height);
                if iw > 0 && ih > 0 {
                    let r = fit_into(l.camera, iw, ih);
                    self.canvas.blit_rgb(v.image.pixels(), iw, ih, r);
                }
                if v.has_depth && v.depth.width > 0 && v.depth.height > 0 {
                    self.draw_depth(v);
                } else {
                    self.canvas.fill_rect(l.depth, INVALID);
                    let c = l.depth.center();
                    let msg = if hud.inference {
                        "NO DEPTH YET"
                    } else {
                        "NO DEPTH"
                    };
                    self.text_centered(msg, c, WARN);
                }
            }
            None => {
                self.canvas.fill_rect(l.camera, INVALID);
                self.canvas.fill_rect(l.depth, INVALID);
                self.text_centered(hud.state.label(), l.camera.center(), WARN);
            }
        }
        self.draw_scale();
        self.draw_hud(view, hud);
        self.draw_trajectory();
    }

    fn draw_depth(&mut self, v: &ProcessedView) {
        let (dw, dh) = (v.depth.width, v.depth.height);
        let r = fit_into(self.layout.depth, dw, dh);
        let Some((x0, y0)) = (r.top_left.x >= 0 && r.top_left.y >= 0)
            .then_some((r.top_left.x as u32, r.top_left.y as u32))
        else {
            return;
        };
        let vals = v.depth.values();
        for y in 0..r.size.height {
            let sy = (y as u64 * dh as u64 / r.size.height as u64) as usize;
            for x in 0..r.size.width {
                let sx = (x as u64 * dw as u64 / r.size.width as u64) as usize;
                let d = vals[sy * dw as usize + sx];
                let c = self.cmap.depth(d, self.near_mm, self.far_mm, INVALID);
                self.canvas.put((x0 + x) as i32, (y0 + y) as i32, c);
            }
        }
        // Cross-hair at the centre, where the HUD reads the depth.
        let c = r.center();
        let style = PrimitiveStyle::with_stroke(VALUE, 1);
        let _ = Line::new(c - Point::new(6, 0), c + Point::new(6, 0))
            .into_styled(style)
            .draw(&mut self.canvas);
        let _ = Line::new(c - Point::new(0, 6), c + Point::new(0, 6))
            .into_styled(style)
            .draw(&mut self.canvas);
    }

    fn draw_scale(&mut self) {
        let s = self.layout.scale;
        let bar_h = 10u32;
        let w = s.size.width.max(1);
        for x in 0..w {
            let c = self
                .cmap
                .at((x * 255 / w.max(2).saturating_sub(1).max(1)).min(255) as u8);
            self.canvas.fill_rect(
                Rectangle::new(
                    Point::new(s.top_left.x + x as i32, s.top_left.y),
                    Size::new(1, bar_h),
                ),
                c,
            );
        }
        // Ticks and millimetre labels at near, middle and far.
        let y = s.top_left.y + bar_h as i32 + 1;
        let cw = (self.small.character_size.width + self.small.character_spacing) as i32;
        for (i, frac) in [0.0f32, 0.5, 1.0].into_iter().enumerate() {
            let mm = self.near_mm + frac * (self.far_mm - self.near_mm);
            let mut t: heapless::String<16> = heapless::String::new();
            let _ = write!(t, "{mm:.0} mm");
            let x = s.top_left.x + (frac * (w as f32 - 1.0)) as i32;
            let tx = match i {
                0 => x,
                1 => x - cw * t.len() as i32 / 2,
                _ => x - cw * t.len() as i32,
            };
            self.canvas.fill_rect(
                Rectangle::new(Point::new(x, s.top_left.y), Size::new(1, bar_h + 2)),
                pack(255, 255, 255),
            );
            self.text(&t, Point::new(tx, y + 1), VALUE, true);
        }
    }

    fn draw_hud(&mut self, view: Option<&ProcessedView>, hud: &HudInfo<'_>) {
        let labels = self.static_labels();
        let cw = (self.font.character_size.width + self.font.character_spacing) as i32;
        for l in &labels[1..] {
            self.text(l.text, l.at, LABEL, false);
        }
        let val = |l: &StaticLabel| l.at + Point::new(cw * (l.text.len() as i32 + 1), 0);
        let mut s: heapless::String<48> = heapless::String::new();
        let _ = write!(s, "{:.1}", hud.fps);
        self.text(&s, val(&labels[1]), VALUE, false);
        s.clear();
        let _ = write!(s, "{:.0} ms", hud.latency_ms);
        self.text(&s, val(&labels[2]), VALUE, false);
        s.clear();
        let _ = write!(s, "{}", hud.dropped);
        self.text(
            &s,
            val(&labels[3]),
            if hud.dropped > 0 { WARN } else { VALUE },
            false,
        );
        s.clear();
        let _ = write!(s, "{} / {} rec", hud.errors, hud.recoveries);
        self.text(
            &s,
            val(&labels[4]),
            if hud.errors > 0 { WARN } else { VALUE },
            false,
        );
        s.clear();
        match view.and_then(|v| v.has_depth.then(|| v.depth.centre_mm()).flatten()) {
            Some(mm) => {
                let _ = write!(s, "{mm:.1} mm");
            }
            None => {
                let _ = write!(s, "--");
            }
        }
        self.text(&s, val(&labels[5]), VALUE, false);
        if let Some(v) = view {
            s.clear();
            let _ = write!(
                s,
                "SEQ {}  EPOCH {}  {}x{} {}",
                v.meta.sequence,
                v.meta.epoch,
                v.meta.width,
                v.meta.height,
                crate::capture::formats::name(v.meta.format)
            );
            let at = labels[5].at + Point::new(16 * cw, 0);
            self.text(&s, at, LABEL, true);
        }
    }

    fn draw_trajectory(&mut self) {
        let r = self.layout.trajectory;
        self.canvas.fill_rect(r, BG);
        let border = PrimitiveStyle::with_stroke(LABEL, 1);
        let _ = r.into_styled(border).draw(&mut self.canvas);
        self.text("TRAJ x-z", r.top_left + Point::new(3, 2), LABEL, true);
        if self.track.len() < 2 {
            return;
        }
        // Top-down view: x to the right, z (forward) up; scaled to the largest extent.
        let (mut minx, mut maxx, mut minz, mut maxz) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for p in self.track.oldest_ordered() {
            minx = minx.min(p[0]);
            maxx = maxx.max(p[0]);
            minz = minz.min(p[2]);
            maxz = maxz.max(p[2]);
        }
        let ext = (maxx - minx).max(maxz - minz).max(1.0);
        let (cx, cz) = ((minx + maxx) / 2.0, (minz + maxz) / 2.0);
        let c = r.center();
        let half = (r.size.height as f32 / 2.0 - 6.0).max(1.0);
        let map = |p: &[f32; 3]| {
            Point::new(
                c.x + ((p[0] - cx) / ext * 2.0 * half) as i32,
                c.y - ((p[2] - cz) / ext * 2.0 * half) as i32,
            )
        };
        let line = PrimitiveStyle::with_stroke(VALUE, 1);
        let mut prev: Option<Point> = None;
        for p in self.track.oldest_ordered() {
            let q = map(p);
            if let Some(a) = prev {
                let _ = Line::new(a, q).into_styled(line).draw(&mut self.canvas);
            }
            prev = Some(q);
        }
        if let Some(q) = prev {
            let _ = Circle::with_center(q, 5)
                .into_styled(PrimitiveStyle::with_fill(WARN))
                .draw(&mut self.canvas);
        }
        let mut s: heapless::String<24> = heapless::String::new();
        let _ = write!(s, "{ext:.0} mm");
        let at = Point::new(
            r.top_left.x + 3,
            r.top_left.y + r.size.height as i32 - 2 - self.small.character_size.height as i32,
        );
        self.text(&s, at, LABEL, true);
    }
}

/// The largest rectangle of aspect `w:h` centred in `area`.
fn fit_into(area: Rectangle, w: u32, h: u32) -> Rectangle {
    let (fw, fh) = fit_size_up(w, h, area.size.width, area.size.height);
    let x = area.top_left.x + (area.size.width as i32 - fw as i32) / 2;
    let y = area.top_left.y + (area.size.height as i32 - fh as i32) / 2;
    Rectangle::new(Point::new(x, y), Size::new(fw, fh))
}

/// Like [`fit_size`] but also scales up.
fn fit_size_up(w: u32, h: u32, max_w: u32, max_h: u32) -> (u32, u32) {
    if w == 0 || h == 0 {
        return (0, 0);
    }
    let s = (max_w as f64 / w as f64).min(max_h as f64 / h as f64);
    let (a, b) = (
        ((w as f64 * s) as u32).max(1),
        ((h as f64 * s) as u32).max(1),
    );
    let _ = fit_size;
    (a.min(max_w), b.min(max_h))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{FrameMeta, PixelFormat};

    fn hud() -> HudInfo<'static> {
        HudInfo {
            fps: 29.97,
            latency_ms: 12.0,
            dropped: 3,
            errors: 1,
            state: SourceState::Streaming,
            processor: "passthrough",
            inference: false,
            recoveries: 0,
        }
    }

    fn view(has_depth: bool) -> ProcessedView {
        let mut v = ProcessedView::new(FrameMeta::new(PixelFormat::Rgb24, 4, 2));
        v.image.set_size(4, 2);
        v.image.pixels_mut().fill(200);
        v.has_depth = has_depth;
        v.depth.set_size(4, 2);
        v.depth
            .values_mut()
            .copy_from_slice(&[10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 0.0]);
        v.position_mm = Some([0.0, 0.0, 0.0]);
        v
    }

    #[test]
    fn camera_and_depth_panels_are_drawn() {
        let mut d = Display::new(640, 360, 10.0, 70.0);
        let mut v = view(true);
        d.render(Some(&v), &hud());
        let l = *d.layout();
        let c = d
            .canvas()
            .rgb(l.camera.center().x as u32, l.camera.center().y as u32);
        assert_eq!(c, [200, 200, 200]);
        // Depth 10 mm (top-left) is drawn warm, 60 mm (bottom row, second column) cold.
        let dr = fit_into(l.depth, 4, 2);
        let at = |cx: u32, cy: u32| {
            let x = dr.top_left.x as u32 + dr.size.width * (2 * cx + 1) / 8;
            let y = dr.top_left.y as u32 + dr.size.height * (2 * cy + 1) / 4;
            d.canvas().rgb(x, y)
        };
        let near = at(0, 0);
        let far = at(1, 1);
        assert!(near[0] > near[2], "{near:?}");
        assert!(far[2] > far[0], "{far:?}");
        assert_eq!(at(3, 1), [0x30, 0x30, 0x30], "invalid depth");
        // Trajectory: a second position draws a track.
        v.position_mm = Some([10.0, 0.0, 20.0]);
        d.render(Some(&v), &hud());
        assert_eq!(d.track.len(), 2);
        // A new epoch clears the track.
        v.meta.epoch += 1;
        d.render(Some(&v), &hud());
        assert_eq!(d.track.len(), 1);
    }

    #[test]
    fn static_labels_are_drawn_in_place() {
        let mut d = Display::new(1024, 768, 10.0, 100.0);
        d.render(Some(&view(false)), &hud());
        for l in d.static_labels() {
            let sz = d.label_size(&l);
            let mut lit = 0;
            for y in 0..sz.height {
                for x in 0..sz.width {
                    let p = d.canvas().rgb(l.at.x as u32 + x, l.at.y as u32 + y);
                    if p != [0x22, 0x2a, 0x33] {
                        lit += 1;
                    }
                }
            }
            assert!(lit > 10, "label {} has {lit} lit pixels", l.text);
        }
    }

    #[test]
    fn renders_without_a_view_and_at_tiny_sizes() {
        let mut d = Display::new(64, 48, 10.0, 100.0);
        d.render(None, &hud());
        d.render(Some(&view(true)), &hud());
        let mut d = Display::new(1, 1, 10.0, 10.0);
        d.render(Some(&view(true)), &hud());
    }
}
