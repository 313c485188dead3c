//! A contact sheet: frames and colour-mapped depth maps of a few sequences in one picture.

use crate::config::{Motion, SimConfig, Size};
use crate::error::SimError;
use crate::io::encode_rgb_png;
use crate::render::Simulator;

/// A picture: RGB8 interleaved `[H, W, 3]` row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ContactSheet {
    /// Size in pixels.
    pub size: Size,
    /// RGB8 `[H, W, 3]`.
    pub rgb: Vec<u8>,
}

impl ContactSheet {
    /// The picture as PNG bytes.
    pub fn to_png(&self) -> Result<Vec<u8>, SimError> {
        encode_rgb_png(&self.rgb, self.size)
    }
}

fn turbo(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = 0.135_721_4
        + t * (4.615_392_6
            + t * (-42.660_323 + t * (132.131_08 + t * (-152.942_39 + t * 59.286_38))));
    let g = 0.091_402_61
        + t * (2.194_188_4
            + t * (4.842_966_6 + t * (-14.185_033 + t * (4.277_298_5 + t * 2.829_566))));
    let b = 0.106_673_3
        + t * (12.641_946 + t * (-60.582_05 + t * (110.362_77 + t * (-89.903_11 + t * 27.348_25))));
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    [q(r), q(g), q(b)]
}

/// Colour-maps a depth map in mm `[H, W]` to RGB8 `[H, W, 3]`: log depth from 3 mm (red) to
/// `max_mm` (dark blue) on the turbo scale; invalid (0) depth is black.
pub fn depth_colormap(depth_mm: &[f32], max_mm: f32) -> Vec<u8> {
    let lo = libm::logf(3.0);
    let hi = libm::logf(max_mm.max(4.0));
    let mut out = vec![0u8; 3 * depth_mm.len()];
    for (o, &d) in out.chunks_exact_mut(3).zip(depth_mm) {
        if d > 0.0 {
            let t = (libm::logf(d.max(1e-3)) - lo) / (hi - lo);
            o.copy_from_slice(&turbo(1.0 - t));
        }
    }
    out
}

/// The sequences shown by the committed contact sheet: a smooth colon, a deforming lumen with
/// a constriction, a sequence with jumps, a throat-like tube and random motion.
pub fn default_contact_configs(size: Size) -> Vec<SimConfig> {
    let mut v = Vec::new();
    let mut a = SimConfig::new(1, size);
    a.tube.constriction = false;
    v.push(a);
    let mut b = SimConfig::new(2, size);
    b.deforming = true;
    b.deform_amplitude = 0.15;
    b.speed_mm_s = 60.0;
    v.push(b);
    let mut c = SimConfig::preset(3, size);
    c.motion = Motion::Jumps;
    v.push(c);
    let mut d = SimConfig::preset(4, size);
    d.tube.mean_radius_mm = 11.0;
    d.tube.fold_depth = 0.08;
    d.tube.fold_spacing_mm = 9.0;
    d.tube.constriction = true;
    d.deforming = true;
    d.motion = Motion::Smooth;
    v.push(d);
    let mut e = SimConfig::preset(5, size);
    e.motion = Motion::Random;
    v.push(e);
    v
}

/// Renders each of `configs` up to the largest of `frames` and lays out, one row per sequence,
/// the listed frames each followed by its colour-mapped depth, with 2-pixel gaps.
pub fn contact_sheet(configs: &[SimConfig], frames: &[u64]) -> Result<ContactSheet, SimError> {
    let first = configs.first().ok_or_else(|| {
        SimError::InvalidConfig("contact sheet needs at least one sequence".into())
    })?;
    if frames.is_empty() {
        return Err(SimError::InvalidConfig(
            "contact sheet needs at least one frame index".into(),
        ));
    }
    let tile = first.size;
    if configs.iter().any(|c| c.size != tile) {
        return Err(SimError::InvalidConfig(
            "contact sheet sequences must share one size".into(),
        ));
    }
    let gap = 2usize;
    let (th, tw) = (tile.height as usize, tile.width as usize);
    let cols = 2 * frames.len();
    let width = cols * tw + (cols + 1) * gap;
    let height = configs.len() * th + (configs.len() + 1) * gap;
    let mut img = vec![40u8; 3 * width * height];
    let last = *frames.iter().max().unwrap_or(&0);
    let mut rgb = vec![0u8; 3 * tile.pixels()];
    let mut depth = vec![0f32; tile.pixels()];
    for (row, cfg) in configs.iter().enumerate() {
        let mut sim = Simulator::new(*cfg)?;
        for i in 0..=last {
            sim.render_next(&mut rgb, &mut depth)?;
            if let Some(k) = frames.iter().position(|&f| f == i) {
                let dc = depth_colormap(&depth, cfg.max_depth_mm as f32);
                for (n, src) in [(2 * k, &rgb), (2 * k + 1, &dc)] {
                    let x0 = gap + n * (tw + gap);
                    let y0 = gap + row * (th + gap);
                    for y in 0..th {
                        let d = 3 * ((y0 + y) * width + x0);
                        img[d..d + 3 * tw].copy_from_slice(&src[3 * y * tw..3 * (y + 1) * tw]);
                    }
                }
            }
        }
    }
    Ok(ContactSheet {
        size: Size::new(height as u32, width as u32),
        rgb: img,
    })
}
