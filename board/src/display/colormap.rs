//! The depth colour map: a 256-entry table of the "turbo" map (polynomial approximation),
//! near = warm, far = cold.

use super::canvas::pack;

/// 256 colours, index 0 = near, 255 = far, as `0x00RRGGBB`.
#[derive(Clone, Debug)]
pub struct ColorMap {
    lut: [u32; 256],
}

impl Default for ColorMap {
    fn default() -> Self {
        Self::turbo()
    }
}

fn turbo_rgb(x: f64) -> [u8; 3] {
    // Polynomial fit of the turbo colour map, x in [0, 1] (0 = dark blue, 1 = dark red).
    let x = x.clamp(0.0, 1.0);
    let poly = |c: [f64; 6]| c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * c[5]))));
    let r = poly([
        0.13572138,
        4.61539260,
        -42.66032258,
        132.13108234,
        -152.94239396,
        59.28637943,
    ]);
    let g = poly([
        0.09140261,
        2.19418839,
        4.84296658,
        -14.18503333,
        4.27729857,
        2.82956604,
    ]);
    let b = poly([
        0.10667330,
        12.64194608,
        -60.58204836,
        110.36276771,
        -89.90310912,
        27.34824973,
    ]);
    let q = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(r), q(g), q(b)]
}

impl ColorMap {
    /// The turbo map, reversed so that near is warm.
    pub fn turbo() -> Self {
        let mut lut = [0u32; 256];
        for (i, v) in lut.iter_mut().enumerate() {
            let [r, g, b] = turbo_rgb(1.0 - i as f64 / 255.0);
            *v = pack(r, g, b);
        }
        ColorMap { lut }
    }

    /// The colour of depth `mm` in the range `near_mm..far_mm` (clamped); `invalid` for a
    /// value `<= 0` or not finite.
    #[inline]
    pub fn depth(&self, mm: f32, near_mm: f32, far_mm: f32, invalid: u32) -> u32 {
        if mm.is_nan() || mm <= 0.0 || !mm.is_finite() {
            return invalid;
        }
        let t = ((mm - near_mm) / (far_mm - near_mm).max(1e-6)).clamp(0.0, 1.0);
        self.lut[(t * 255.0 + 0.5) as usize]
    }

    /// The colour at position `i` of 256 (0 = near).
    pub fn at(&self, i: u8) -> u32 {
        self.lut[i as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_is_warm_far_is_cold_invalid_is_marked() {
        let m = ColorMap::turbo();
        let near = m.depth(10.0, 10.0, 100.0, 0);
        let far = m.depth(82.0, 10.0, 100.0, 0);
        let (nr, nb) = (near >> 16, near & 0xff);
        let (fr, fb) = (far >> 16, far & 0xff);
        assert!(nr > nb, "near {near:06x}");
        assert!(fb > fr, "far {far:06x}");
        assert_eq!(m.depth(0.0, 10.0, 100.0, 7), 7);
        assert_eq!(m.depth(f32::NAN, 10.0, 100.0, 7), 7);
        assert_eq!(
            m.depth(1000.0, 10.0, 100.0, 7),
            m.depth(100.0, 10.0, 100.0, 7)
        );
    }
}
