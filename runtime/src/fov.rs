//! The endoscope's round field of view: configured, or found from the black border.
//!
//! Everything here is in model-input pixels (centre convention, see [`crate::resize`]). The field of
//! view is an axis-aligned ellipse (a circle in the camera becomes an ellipse in the model's input
//! when fx and fy are scaled differently).
//!
//! Detection, on the resized RGB image:
//! 1. Each row is scanned inward from both ends for the first pixel whose luma reaches `high`; the
//!    edge is then walked outward while luma stays at or above `low` (spatial hysteresis). The same
//!    is done for each column. Edges that touch the image border are not the border of the field of
//!    view and are dropped.
//! 2. An axis-aligned ellipse `x^2 + k y^2 + c x + d y + e = 0` is fitted to the edge points by
//!    least squares (in `f64`), points with a residual above 2 px are dropped and it is refitted.
//! 3. Temporal hysteresis: the first detection is taken at once; after that a new ellipse replaces
//!    the current one only when it differs by more than `tolerance_px` for `confirm_frames`
//!    consecutive frames. A frame with no pixel above `high` (light off) changes nothing; a frame
//!    lit to every border (no black border) counts towards "no mask".

use crate::color::luma;
use crate::error::RuntimeError;

/// An axis-aligned ellipse in model-input pixels: pixel (u, v) is inside when
/// `((u - cx) / rx)^2 + ((v - cy) / ry)^2 <= 1`; or, with `rect`, the axis-aligned rectangle
/// `|u - cx| <= rx`, `|v - cy| <= ry` (a scope image letterboxed or pillarboxed on the sensor).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FovEllipse {
    /// Centre x, pixels.
    pub cx: f32,
    /// Centre y, pixels.
    pub cy: f32,
    /// Semi-axis along x, pixels (> 0).
    pub rx: f32,
    /// Semi-axis along y, pixels (> 0).
    pub ry: f32,
    /// The region is the rectangle of these half-sizes, not the ellipse.
    pub rect: bool,
}

impl FovEllipse {
    /// Whether pixel (`u`, `v`) is inside.
    pub fn contains(&self, u: f32, v: f32) -> bool {
        let a = (u - self.cx) / self.rx;
        let b = (v - self.cy) / self.ry;
        if self.rect {
            return a.abs() <= 1.0 && b.abs() <= 1.0;
        }
        a * a + b * b <= 1.0
    }

    /// The columns `[x0, x1)` of row `v` that are inside, clamped to `[0, width)`; `(0, 0)` when
    /// none is.
    pub fn span(&self, v: u32, width: u32) -> (u32, u32) {
        let b = (v as f32 - self.cy) / self.ry;
        let q = 1.0 - b * b;
        if q.is_nan() || q < 0.0 {
            return (0, 0);
        }
        let half = if self.rect { self.rx } else { self.rx * libm::sqrtf(q) };
        let lo = libm::ceilf(self.cx - half).max(0.0);
        let hi = (libm::floorf(self.cx + half) + 1.0).min(width as f32);
        if hi.is_nan() || lo.is_nan() || hi <= lo {
            return (0, 0);
        }
        (lo as u32, hi as u32)
    }

    /// The same ellipse shrunk by `margin` pixels on each semi-axis (never below 0.5 px).
    pub fn shrunk(&self, margin: f32) -> FovEllipse {
        FovEllipse {
            rx: (self.rx - margin).max(0.5),
            ry: (self.ry - margin).max(0.5),
            ..*self
        }
    }

    fn valid(&self) -> bool {
        self.cx.is_finite()
            && self.cy.is_finite()
            && self.rx.is_finite()
            && self.ry.is_finite()
            && self.rx > 0.0
            && self.ry > 0.0
    }

    fn distance(&self, o: &FovEllipse) -> f32 {
        if self.rect != o.rect {
            return f32::INFINITY;
        }
        (self.cx - o.cx)
            .abs()
            .max((self.cy - o.cy).abs())
            .max((self.rx - o.rx).abs())
            .max((self.ry - o.ry).abs())
    }
}

/// Settings for detecting the field of view from the black border.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectConfig {
    /// Luma (0..255) at or above which a pixel is surely inside the field of view.
    pub high: u8,
    /// Luma below which a pixel is surely outside; between `low` and `high` a pixel is inside only
    /// when connected to a `high` one along the scan. `low <= high`.
    pub low: u8,
    /// Least number of edge points for a fit (after outlier removal). >= 6.
    pub min_points: u16,
    /// A new ellipse must differ from the current one by more than this (pixels, largest change of
    /// centre or semi-axis) to be considered a change.
    pub tolerance_px: f32,
    /// Consecutive frames a change must persist before it is taken. >= 1.
    pub confirm_frames: u8,
}

impl Default for DetectConfig {
    /// `high` 28, `low` 14, 12 points, 1.5 px, 5 frames.
    fn default() -> Self {
        DetectConfig {
            high: 28,
            low: 14,
            min_points: 12,
            tolerance_px: 1.5,
            confirm_frames: 5,
        }
    }
}

/// Where the field of view comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FovConfig {
    /// The whole input is valid (a scope whose image fills the sensor).
    Full,
    /// A fixed ellipse in model-input pixels.
    Ellipse(FovEllipse),
    /// A fixed circle in camera-frame pixels (centre convention): `(cx, cy, radius)`. The pipeline
    /// maps it into the model's input through the crop/resize.
    CircleInFrame {
        /// Centre x, frame pixels.
        cx: f32,
        /// Centre y, frame pixels.
        cy: f32,
        /// Radius, frame pixels.
        radius: f32,
    },
    /// Found from the black border, frame by frame, with hysteresis.
    Detect(DetectConfig),
}

impl Default for FovConfig {
    fn default() -> Self {
        FovConfig::Detect(DetectConfig::default())
    }
}

/// The mask in force: `None` means the whole input is valid.
pub type FovMask = Option<FovEllipse>;

/// The outcome of one detection, before it is committed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Observation {
    /// No pixel was bright enough: nothing learnt.
    Dark,
    /// Lit but no black border: the whole input looks valid.
    NoBorder,
    /// An ellipse was fitted.
    Found(FovEllipse),
    /// Lit, with edges, but not enough consistent ones to fit.
    Unfit,
    /// An ellipse was fitted but cannot be a scope's field of view (the reason says which test
    /// it failed: `too small`, `centre off the frame`, `one-sided`): the whole input is taken
    /// as valid instead, as for [`Observation::NoBorder`].
    Implausible(&'static str),
}

/// Temporal state of the detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FovDetector {
    config: DetectConfig,
    current: FovMask,
    initialised: bool,
    candidate: FovMask,
    count: u8,
}

impl FovDetector {
    /// A detector with no mask yet.
    ///
    /// Errors: [`RuntimeError::BadConfig`] (`low > high`, `min_points < 6`, `confirm_frames == 0`,
    /// a negative or NaN tolerance).
    pub fn new(config: DetectConfig) -> Result<Self, RuntimeError> {
        if config.low > config.high
            || config.min_points < 6
            || config.confirm_frames == 0
            || config.tolerance_px.is_nan()
            || config.tolerance_px < 0.0
        {
            return Err(RuntimeError::BadConfig);
        }
        Ok(FovDetector {
            config,
            current: None,
            initialised: false,
            candidate: None,
            count: 0,
        })
    }

    /// The mask in force.
    pub fn current(&self) -> FovMask {
        self.current
    }

    /// Looks at an RGB8 image, layout `[height, width, 3]`, rows `3 * width` bytes apart.
    /// Does not change the detector.
    pub fn observe(&self, rgb: &[u8], width: usize, height: usize) -> Observation {
        observe(&self.config, rgb, width, height)
    }

    /// The mask that would be in force after committing `obs`, without committing it.
    pub fn peek(&self, obs: &Observation) -> FovMask {
        let mut d = *self;
        d.commit(obs);
        d.current
    }

    /// Takes an observation into the temporal hysteresis.
    pub fn commit(&mut self, obs: &Observation) {
        let seen: FovMask = match *obs {
            Observation::Dark | Observation::Unfit => return,
            Observation::NoBorder | Observation::Implausible(_) => None,
            Observation::Found(e) => Some(e),
        };
        if !self.initialised {
            self.current = seen;
            self.initialised = true;
            self.count = 0;
            return;
        }
        let same = |a: &FovMask, b: &FovMask, tol: f32| match (a, b) {
            (None, None) => true,
            (Some(x), Some(y)) => x.distance(y) <= tol,
            _ => false,
        };
        if same(&seen, &self.current, self.config.tolerance_px) {
            self.count = 0;
            return;
        }
        if self.count > 0 && same(&seen, &self.candidate, self.config.tolerance_px) {
            self.count = self.count.saturating_add(1);
        } else {
            self.candidate = seen;
            self.count = 1;
        }
        if self.count >= self.config.confirm_frames {
            self.current = seen;
            self.count = 0;
        }
    }
}

fn lum(rgb: &[u8], i: usize) -> u8 {
    match rgb.get(3 * i..3 * i + 3) {
        Some(p) => luma([p[0], p[1], p[2]]),
        None => 0,
    }
}

/// Scans a line of `n` pixels (index -> pixel index via `at`) from both ends; pushes the edges.
/// Returns whether any pixel reached `high`, and whether the lit run touched an end.
fn scan_line(
    cfg: &DetectConfig,
    n: usize,
    lum_at: impl Fn(usize) -> u8,
    mut edge: impl FnMut(f32),
) -> (bool, bool) {
    let first = (0..n).find(|&i| lum_at(i) >= cfg.high);
    let Some(first) = first else {
        return (false, false);
    };
    let last = (0..n)
        .rev()
        .find(|&i| lum_at(i) >= cfg.high)
        .unwrap_or(first);
    let mut a = first;
    while a > 0 && lum_at(a - 1) >= cfg.low {
        a -= 1;
    }
    let mut b = last;
    while b + 1 < n && lum_at(b + 1) >= cfg.low {
        b += 1;
    }
    let mut touched = false;
    if a > 0 {
        edge(a as f32 - 0.5);
    } else {
        touched = true;
    }
    if b + 1 < n {
        edge(b as f32 + 0.5);
    } else {
        touched = true;
    }
    (true, touched)
}

/// Calls `edge(x, y)` for every edge point; returns (any line lit, lit lines, lit lines touching
/// the border).
fn edges(
    cfg: &DetectConfig,
    rgb: &[u8],
    width: usize,
    height: usize,
    mut edge: impl FnMut(f32, f32),
) -> (bool, usize, usize) {
    let mut lit = false;
    let mut touches = 0usize;
    let mut lines = 0usize;
    for y in 0..height {
        let (l, t) = scan_line(
            cfg,
            width,
            |x| lum(rgb, y * width + x),
            |x| edge(x, y as f32),
        );
        lit |= l;
        lines += usize::from(l);
        touches += usize::from(t);
    }
    for x in 0..width {
        let (l, t) = scan_line(
            cfg,
            height,
            |y| lum(rgb, y * width + x),
            |y| edge(x as f32, y),
        );
        lit |= l;
        lines += usize::from(l);
        touches += usize::from(t);
    }
    (lit, lines, touches)
}

fn observe(cfg: &DetectConfig, rgb: &[u8], width: usize, height: usize) -> Observation {
    if width < 4 || height < 4 || rgb.len() < 3 * width * height {
        return Observation::Unfit;
    }
    let mut count = 0usize;
    let (lit, lines, touches) = edges(cfg, rgb, width, height, |_, _| count += 1);
    if !lit {
        return Observation::Dark;
    }
    if count < usize::from(cfg.min_points) {
        // Lit lines reach the image border almost everywhere: no black border to find.
        return if touches * 10 >= lines * 9 {
            Observation::NoBorder
        } else {
            Observation::Unfit
        };
    }
    if let Some(r) = fit_rect(cfg, rgb, width, height) {
        return match implausible_area(&r, width, height) {
            Some(why) => Observation::Implausible(why),
            None => Observation::Found(r),
        };
    }
    let pass = |keep: Option<(FovEllipse, f32)>| {
        let mut acc = Normal::default();
        edges(cfg, rgb, width, height, |x, y| acc.add(x, y, keep));
        acc.solve()
    };
    let Some(mut e) = pass(None) else {
        return Observation::Unfit;
    };
    for _ in 0..2 {
        match pass(Some((e, 2.0))) {
            Some(n) => e = n,
            None => return Observation::Unfit,
        }
    }
    let mut inliers = 0usize;
    edges(cfg, rgb, width, height, |x, y| {
        inliers += usize::from(residual(&e, x, y) <= 2.0)
    });
    if inliers < usize::from(cfg.min_points) {
        return Observation::Unfit;
    }
    if let Some(why) = implausible(cfg, &e, rgb, width, height) {
        return Observation::Implausible(why);
    }
    Observation::Found(e)
}

/// Smallest share of the frame a field of view covers (a fit to a text overlay or a small bright
/// object on black covers less).
const MIN_AREA_SHARE: f32 = 0.15;

/// Why a fitted ellipse cannot be the field of view, if it cannot: its centre is off the frame,
/// it covers less than [`MIN_AREA_SHARE`] of the frame, or its edge points lie on one side of it
/// only (fewer than three of the four quadrants around the centre hold inliers). A circle clipped
/// by the frame's edges, or off-centre, passes all three.
fn implausible(cfg: &DetectConfig, e: &FovEllipse, rgb: &[u8], width: usize, height: usize) -> Option<&'static str> {
    if e.cx < 0.0 || e.cy < 0.0 || e.cx > width as f32 - 1.0 || e.cy > height as f32 - 1.0 {
        return Some("centre off the frame");
    }
    if let Some(why) = implausible_area(e, width, height) {
        return Some(why);
    }
    let mut quadrants = [false; 4];
    edges(cfg, rgb, width, height, |x, y| {
        if residual(e, x, y) <= 2.0 {
            quadrants[usize::from(x >= e.cx) + 2 * usize::from(y >= e.cy)] = true;
        }
    });
    if quadrants.iter().filter(|&&q| q).count() < 3 {
        return Some("one-sided");
    }
    None
}

/// `too small` when the region covers less than [`MIN_AREA_SHARE`] of the frame.
fn implausible_area(e: &FovEllipse, width: usize, height: usize) -> Option<&'static str> {
    let inside: u32 = (0..height as u32)
        .map(|v| {
            let (a, b) = e.span(v, width as u32);
            b - a
        })
        .sum();
    ((inside as f32) < MIN_AREA_SHARE * (width * height) as f32).then_some("too small")
}

/// The lit run of a line: the first and last pixels at or above `high`, widened while `low`
/// holds (as [`scan_line`] finds them); `None` when nothing reaches `high`.
fn line_extent(cfg: &DetectConfig, n: usize, lum_at: impl Fn(usize) -> u8) -> Option<(usize, usize)> {
    let first = (0..n).find(|&i| lum_at(i) >= cfg.high)?;
    let last = (0..n).rev().find(|&i| lum_at(i) >= cfg.high).unwrap_or(first);
    let (mut a, mut b) = (first, last);
    while a > 0 && lum_at(a - 1) >= cfg.low {
        a -= 1;
    }
    while b + 1 < n && lum_at(b + 1) >= cfg.low {
        b += 1;
    }
    Some((a, b))
}

/// Frames wider or taller than this are not scanned for a rectangle (bounds the stack buffers:
/// 5 x 320 `u16`, 3.2 KiB; the presets' inputs are 256 x 192).
const MAX_RECT_LINES: usize = 320;

/// One side of a rectangle from the lit runs' last pixels along it: `Some(Some(pixel))` when at
/// least 90 % of the lines end within one pixel of their median, `Some(None)` when (almost)
/// every line reaches the frame there, `None` when the ends scatter (not a straight side: a
/// circle, a scene). Sorts `ends` in place.
fn side(ends: &mut [u16], lines: usize) -> Option<Option<u16>> {
    if ends.len() * 10 <= lines {
        return Some(None);
    }
    if ends.len() * 2 < lines {
        return None;
    }
    ends.sort_unstable();
    let m = ends[ends.len() / 2];
    let near = ends.iter().filter(|&&v| v.abs_diff(m) <= 1).count();
    (near * 10 >= ends.len() * 9).then_some(Some(m))
}

/// An axis-aligned lit rectangle on black (letterbox, pillarbox, or a rectangular scope image):
/// every row's lit run starts and ends at the same columns and every column's at the same rows,
/// with at least one side inside the frame. `None` when the picture is not such a rectangle.
fn fit_rect(cfg: &DetectConfig, rgb: &[u8], width: usize, height: usize) -> Option<FovEllipse> {
    if width > MAX_RECT_LINES || height > MAX_RECT_LINES {
        return None;
    }
    let mut buf = [[0u16; MAX_RECT_LINES]; 4];
    let [left, right, top, bottom] = &mut buf;
    let (mut nl, mut nr, mut nt, mut nb, mut rows, mut cols) = (0, 0, 0, 0, 0, 0);
    let (mut first_row, mut last_row) = (usize::MAX, 0);
    for y in 0..height {
        if let Some((a, b)) = line_extent(cfg, width, |x| lum(rgb, y * width + x)) {
            rows += 1;
            first_row = first_row.min(y);
            last_row = y;
            if a > 0 {
                left[nl] = a as u16;
                nl += 1;
            }
            if b + 1 < width {
                right[nr] = b as u16;
                nr += 1;
            }
        }
    }
    for x in 0..width {
        if let Some((a, b)) = line_extent(cfg, height, |y| lum(rgb, y * width + x)) {
            cols += 1;
            if a > 0 {
                top[nt] = a as u16;
                nt += 1;
            }
            if b + 1 < height {
                bottom[nb] = b as u16;
                nb += 1;
            }
        }
    }
    if rows == 0 || cols == 0 {
        return None;
    }
    let l = side(&mut left[..nl], rows)?;
    let r = side(&mut right[..nr], rows)?;
    let t = side(&mut top[..nt], cols)?;
    let b = side(&mut bottom[..nb], cols)?;
    if l.is_none() && r.is_none() && t.is_none() && b.is_none() {
        return None;
    }
    // Boundaries between pixels: the first lit pixel's left edge, the last one's right edge.
    let (x0, x1) = (l.map_or(0.0, f32::from) - 0.5, r.map_or(width as f32 - 1.0, f32::from) + 0.5);
    let (y0, y1) = (t.map_or(0.0, f32::from) - 0.5, b.map_or(height as f32 - 1.0, f32::from) + 0.5);
    // The lit rows must fill the rectangle's height (a rectangle, not a shape with straight
    // sides and holes or a ragged top).
    let rect_rows = libm::roundf(y1 - y0) as usize;
    if x1 <= x0 || y1 <= y0 || (last_row + 1 - first_row).abs_diff(rect_rows) > 2 || rows + 2 < rect_rows {
        return None;
    }
    Some(FovEllipse {
        cx: (x0 + x1) / 2.0,
        cy: (y0 + y1) / 2.0,
        rx: (x1 - x0) / 2.0,
        ry: (y1 - y0) / 2.0,
        rect: true,
    })
}

/// Approximate geometric distance of a point from the ellipse, pixels.
fn residual(e: &FovEllipse, x: f32, y: f32) -> f32 {
    let a = (x - e.cx) / e.rx;
    let b = (y - e.cy) / e.ry;
    let r = libm::sqrtf(a * a + b * b);
    (r - 1.0).abs() * e.rx.min(e.ry)
}

/// Normal equations of the least-squares fit of `x^2 + k y^2 + c x + d y + e = 0` (unknowns
/// `[k, c, d, e]`, design row `[y^2, x, y, 1]`, target `-x^2`), in `f64`. Coordinates are taken
/// relative to a fixed origin and scaled by 1/100 for conditioning.
#[derive(Default)]
struct Normal {
    ata: [[f64; 4]; 4],
    atb: [f64; 4],
    n: usize,
}

const FIT_ORIGIN: f64 = 128.0;
const FIT_SCALE: f64 = 100.0;

impl Normal {
    /// Adds a point, unless `keep` names an ellipse it is more than `tol` pixels from.
    fn add(&mut self, px: f32, py: f32, keep: Option<(FovEllipse, f32)>) {
        if let Some((e, tol)) = keep {
            if residual(&e, px, py) > tol {
                return;
            }
        }
        let x = (f64::from(px) - FIT_ORIGIN) / FIT_SCALE;
        let y = (f64::from(py) - FIT_ORIGIN) / FIT_SCALE;
        let row = [y * y, x, y, 1.0];
        let b = -x * x;
        for i in 0..4 {
            for j in 0..4 {
                self.ata[i][j] += row[i] * row[j];
            }
            self.atb[i] += row[i] * b;
        }
        self.n += 1;
    }

    fn solve(&self) -> Option<FovEllipse> {
        if self.n < 6 {
            return None;
        }
        let [k, c, d, e] = solve4(self.ata, self.atb)?;
        if k.is_nan() || k <= 0.0 {
            return None;
        }
        let cx = -c / 2.0;
        let cy = -d / (2.0 * k);
        let rx2 = cx * cx + k * cy * cy - e;
        if rx2.is_nan() || rx2 <= 0.0 {
            return None;
        }
        let rx = libm::sqrt(rx2);
        let ry = libm::sqrt(rx2 / k);
        let out = FovEllipse {
            cx: (cx * FIT_SCALE + FIT_ORIGIN) as f32,
            cy: (cy * FIT_SCALE + FIT_ORIGIN) as f32,
            rx: (rx * FIT_SCALE) as f32,
            ry: (ry * FIT_SCALE) as f32,
            rect: false,
        };
        out.valid().then_some(out)
    }
}

/// Gaussian elimination with partial pivoting; `None` when singular.
#[allow(clippy::needless_range_loop)]
fn solve4(mut a: [[f64; 4]; 4], mut b: [f64; 4]) -> Option<[f64; 4]> {
    for col in 0..4 {
        let mut piv = col;
        for r in col + 1..4 {
            if a[r][col].abs() > a[piv][col].abs() {
                piv = r;
            }
        }
        let p = a[piv][col].abs();
        if p.is_nan() || p <= 1e-12 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..4 {
            let f = a[r][col] / a[col][col];
            for c in col..4 {
                a[r][c] -= f * a[col][c];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = [0.0f64; 4];
    for i in (0..4).rev() {
        let mut v = b[i];
        for j in i + 1..4 {
            v -= a[i][j] * x[j];
        }
        x[i] = v / a[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 128;
    const H: usize = 96;

    /// A lit disc (with dark blobs inside, as a lumen) on black, plus sensor noise.
    fn scope_image(e: &FovEllipse, level: u8) -> [u8; 3 * W * H] {
        let mut img = [0u8; 3 * W * H];
        let mut seed = 12345u32;
        for y in 0..H {
            for x in 0..W {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let noise = (seed >> 29) as u8; // 0..7
                let inside = e.contains(x as f32, y as f32);
                let dx = x as f32 - e.cx;
                let dy = y as f32 - e.cy;
                let lumen = dx * dx + dy * dy < 100.0;
                let v = if inside && !lumen { level } else { 0 } + noise;
                img[3 * (y * W + x)..][..3].copy_from_slice(&[v, v.saturating_sub(10), v / 2 + 20]);
            }
        }
        img
    }

    #[test]
    fn finds_a_circle_and_an_ellipse() {
        for truth in [
            FovEllipse {
                cx: 63.5,
                cy: 47.5,
                rx: 44.0,
                ry: 44.0,
                rect: false,
            },
            FovEllipse {
                cx: 60.0,
                cy: 50.0,
                rx: 50.0,
                ry: 40.0,
                rect: false,
            },
            // Wider than the image: only the top and bottom arcs and the sides are visible.
            FovEllipse {
                cx: 64.0,
                cy: 48.0,
                rx: 70.0,
                ry: 46.0,
                rect: false,
            },
        ] {
            let img = scope_image(&truth, 120);
            let d = FovDetector::new(DetectConfig::default()).unwrap();
            match d.observe(&img, W, H) {
                Observation::Found(e) => {
                    assert!(e.distance(&truth) < 1.0, "{e:?} vs {truth:?}");
                }
                o => panic!("{o:?} for {truth:?}"),
            }
        }
    }

    #[test]
    fn clipped_and_off_centre_fields_are_found() {
        for truth in [
            // Cut flat at the top and bottom by the sensor (a scope on a 16:9 sensor).
            FovEllipse { cx: 63.5, cy: 47.5, rx: 58.0, ry: 58.0, rect: false },
            // Off-centre, wholly inside.
            FovEllipse { cx: 45.0, cy: 40.0, rx: 32.0, ry: 32.0, rect: false },
            // Off-centre and clipped on the right.
            FovEllipse { cx: 90.0, cy: 50.0, rx: 45.0, ry: 45.0, rect: false },
        ] {
            let img = scope_image(&truth, 120);
            let d = FovDetector::new(DetectConfig::default()).unwrap();
            match d.observe(&img, W, H) {
                Observation::Found(e) => assert!(e.distance(&truth) < 1.5, "{e:?} vs {truth:?}"),
                o => panic!("{o:?} for {truth:?}"),
            }
        }
    }

    #[test]
    fn a_text_overlay_or_a_small_blob_is_not_a_field_of_view() {
        // A lit picture to every border (colour bars) with a black box holding white text in
        // the top-left corner, as a test pattern's caption.
        let mut img = [0u8; 3 * W * H];
        for y in 0..H {
            for x in 0..W {
                let v = if x < 36 && y < 14 {
                    if (x / 2 + y / 3) % 3 == 0 && x > 3 && y > 3 && y < 11 { 230 } else { 0 }
                } else {
                    60 + (x as u8 / 16) * 20
                };
                img[3 * (y * W + x)..][..3].copy_from_slice(&[v, v, v]);
            }
        }
        let mut d = FovDetector::new(DetectConfig::default()).unwrap();
        let o = d.observe(&img, W, H);
        assert!(matches!(o, Observation::NoBorder | Observation::Implausible(_) | Observation::Unfit), "{o:?}");
        d.commit(&o);
        assert_eq!(d.current(), None, "the whole picture stays valid");
        // A small lit disc on black (a lamp, a bright instrument tip): too small.
        let blob = scope_image(&FovEllipse { cx: 30.0, cy: 30.0, rx: 12.0, ry: 12.0, rect: false }, 120);
        assert_eq!(d.observe(&blob, W, H), Observation::Implausible("too small"));
        // A lit half-plane: its edge is one line; no ellipse fitted to it is a field of view.
        let mut half = [0u8; 3 * W * H];
        for y in 0..H {
            for x in 0..W {
                let v = if (x as f32) < 40.0 + 0.3 * y as f32 { 120 } else { 0 };
                half[3 * (y * W + x)..][..3].copy_from_slice(&[v, v, v]);
            }
        }
        let o = d.observe(&half, W, H);
        assert!(!matches!(o, Observation::Found(_)), "{o:?}");
    }

    /// A lit rectangle (columns x0..x1, rows y0..y1, pixel centres) on black, with texture.
    fn boxed_image(x0: usize, x1: usize, y0: usize, y1: usize) -> [u8; 3 * W * H] {
        let mut img = [0u8; 3 * W * H];
        for y in y0..=y1 {
            for x in x0..=x1 {
                let v = 60 + ((x * 7 + y * 13) % 90) as u8;
                img[3 * (y * W + x)..][..3].copy_from_slice(&[v, v / 2 + 30, v / 3 + 20]);
            }
        }
        img
    }

    #[test]
    fn rectangles_are_found_and_circles_are_not_taken_for_them() {
        // Pillarbox, letterbox, and a rectangle inside the frame on every side.
        for (x0, x1, y0, y1) in [(16, 111, 0, H - 1), (0, W - 1, 12, 83), (10, 100, 8, 80)] {
            let img = boxed_image(x0, x1, y0, y1);
            let mut d = FovDetector::new(DetectConfig::default()).unwrap();
            let o = d.observe(&img, W, H);
            let Observation::Found(e) = o else { panic!("{o:?} for {x0}..{x1} x {y0}..{y1}") };
            assert!(e.rect, "{e:?}");
            d.commit(&o);
            for y in 0..H {
                for x in 0..W {
                    let inside = (x0..=x1).contains(&x) && (y0..=y1).contains(&y);
                    assert_eq!(e.contains(x as f32, y as f32), inside, "({x}, {y}) for {e:?}");
                    let (a, b) = e.span(y as u32, W as u32);
                    assert_eq!((a as usize..b as usize).contains(&x), inside, "span ({x}, {y}) for {e:?}");
                }
            }
        }
        let circle = FovEllipse { cx: 63.5, cy: 47.5, rx: 44.0, ry: 44.0, rect: false };
        let Observation::Found(e) = FovDetector::new(DetectConfig::default()).unwrap().observe(&scope_image(&circle, 120), W, H) else {
            panic!("the circle")
        };
        assert!(!e.rect && e.distance(&circle) < 1.0, "{e:?}");
    }

    #[test]
    fn dark_and_borderless_frames() {
        let d = FovDetector::new(DetectConfig::default()).unwrap();
        let dark = [3u8; 3 * W * H];
        assert_eq!(d.observe(&dark, W, H), Observation::Dark);
        let lit = [90u8; 3 * W * H];
        assert_eq!(d.observe(&lit, W, H), Observation::NoBorder);
    }

    #[test]
    fn temporal_hysteresis() {
        let a = FovEllipse {
            cx: 63.5,
            cy: 47.5,
            rx: 44.0,
            ry: 44.0,
            rect: false,
        };
        let near = FovEllipse { cx: 64.3, ..a };
        let far = FovEllipse {
            rx: 38.0,
            ry: 38.0,
            ..a
        };
        let mut d = FovDetector::new(DetectConfig {
            confirm_frames: 3,
            ..DetectConfig::default()
        })
        .unwrap();
        d.commit(&Observation::Found(a));
        assert_eq!(d.current(), Some(a));
        // Jitter within tolerance never changes the mask.
        for _ in 0..10 {
            d.commit(&Observation::Found(near));
        }
        assert_eq!(d.current(), Some(a));
        // A real change needs three frames in a row; an interruption restarts the count.
        d.commit(&Observation::Found(far));
        d.commit(&Observation::Found(far));
        d.commit(&Observation::Found(a));
        d.commit(&Observation::Found(far));
        d.commit(&Observation::Found(far));
        assert_eq!(d.current(), Some(a));
        assert_eq!(d.peek(&Observation::Found(far)), Some(far));
        assert_eq!(d.current(), Some(a));
        d.commit(&Observation::Found(far));
        assert_eq!(d.current(), Some(far));
        // Dark frames change nothing, even many.
        for _ in 0..10 {
            d.commit(&Observation::Dark);
        }
        assert_eq!(d.current(), Some(far));
        assert!(FovDetector::new(DetectConfig {
            low: 50,
            high: 40,
            ..DetectConfig::default()
        })
        .is_err());
    }

    #[test]
    fn spans_match_contains() {
        let e = FovEllipse {
            cx: 20.3,
            cy: 11.7,
            rx: 15.2,
            ry: 9.1,
            rect: false,
        };
        for v in 0..24u32 {
            let (a, b) = e.span(v, 40);
            for u in 0..40u32 {
                let inside = u >= a && u < b;
                assert_eq!(inside, e.contains(u as f32, v as f32), "({u}, {v})");
            }
        }
        let s = e.shrunk(2.0);
        assert!((s.rx - 13.2).abs() < 1e-6 && (s.ry - 7.1).abs() < 1e-6);
    }
}
