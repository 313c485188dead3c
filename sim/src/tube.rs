//! The lumen: a generalised cylinder around a smooth centreline, periodic along its length.
//!
//! The world z axis runs along the lumen; the centreline is `(X(s), Y(s), s)` for `s = z` (mm).
//! The wall at height `s` and angle `theta` around the centreline (in the x-y plane, from +x
//! towards +y) lies at radial distance
//!
//! `R(s, theta, t) = R0(s) * H(s, theta) * D(s, t) * C(s, theta, t)`
//!
//! where `R0` carries the slow radius variation and the ring folds,
//! `H = 1 + sum_k (a_k cos(k theta) + b_k sin(k theta))` (k = 1..3) the elliptic, triangular and
//! one-sided (semilunar fold) shape of the cross section, `D` the deformation (breathing and a peristaltic wave) and `C` the slit-shaped
//! constriction. All fields of `s` are sampled every [`DS`] mm over one period of [`PERIOD_MM`] and
//! blended with a uniform quadratic B-spline, so the surface and its normal are smooth.
//! Everything is evaluated with IEEE arithmetic and the `libm` crate only, so it is the same on
//! every machine.

use crate::config::SimConfig;
use crate::rng::Rng;
use core::f64::consts::PI;

/// Length of one period of the tube along its axis, in millimetres. The lumen repeats after this.
pub const PERIOD_MM: f64 = 2048.0;
/// Spacing of the tube's samples along its axis, in millimetres.
pub const DS: f64 = 0.25;
const N: usize = (PERIOD_MM / DS) as usize;
const MASK: i32 = N as i32 - 1;
const NF: usize = 13;
/// Fields padded to a multiple of four lanes.
const NP: usize = 16;

// Field indices.
const FX: usize = 0;
const FY: usize = 1;
const FR0: usize = 2;
const FA1: usize = 3;
const FB1: usize = 4;
const FA2: usize = 5;
const FB2: usize = 6;
const FA3: usize = 7;
const FB3: usize = 8;
const FPS: usize = 9;
const FPC: usize = 10;
const FCO: usize = 11;
const FL: usize = 12;

/// Time-dependent scalars of the deformation, fixed for one rendered instant.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Deform {
    /// Uniform breathing term added to 1 in `D`.
    g0: f32,
    /// Peristalsis: coefficient of `sin(k s)`.
    g1: f32,
    /// Peristalsis: coefficient of `cos(k s)`.
    g2: f32,
    /// Constriction closure, isotropic part.
    q0: f32,
    /// Constriction closure, `cos(2 theta)` part (slit shape).
    q1: f32,
}

/// The result of evaluating the wall function at a point.
#[derive(Clone, Copy, Debug)]
#[cfg(test)]
pub(crate) struct WallEval {
    /// Signed radial distance to the wall, `r - R`, mm (negative inside the lumen).
    pub f: f32,
    /// Gradient of `f` with respect to the point (dimensionless; points outwards).
    pub grad: [f32; 3],
    /// Texture coordinate along the wall at the point's `s`, mm.
    pub arc: f32,
}

/// A tube generated from a seed and the tube settings.
pub(crate) struct Tube {
    /// Per segment `i` (between samples `i + 0.5` and `i + 1.5`), the quadratic B-spline of every
    /// field as polynomial coefficients `k0 + k1 t + k2 t^2`, padded to `NP` lanes.
    seg: Vec<[[f32; NP]; 3]>,
    /// Mean slope of the texture's axial coordinate against `s`.
    arc_slope: f32,
    /// Largest fraction by which deformation can shrink the radius.
    deform_max: f64,
    deforming: bool,
}

/// `floor` for values well inside the i32 range, without a library call.
#[inline]
pub(crate) fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x {
        i - 1
    } else {
        i
    }
}

fn bump(x: f64) -> f64 {
    // Smooth compact bump on [-1, 1], 1 at 0.
    if x.abs() >= 1.0 {
        0.0
    } else {
        let a = 1.0 - x * x;
        a * a * a
    }
}

/// A smooth periodic random function: sum of sinusoids whose wavelengths divide the period and lie
/// between `lmin` and `lmax` mm, normalised to amplitude about 1.
struct Wave {
    terms: Vec<(f64, f64, f64)>, // (wavenumber rad/mm, amplitude, phase)
}

impl Wave {
    fn new(rng: &mut Rng, lmin: f64, lmax: f64, count: usize) -> Wave {
        let nmin = (PERIOD_MM / lmax).ceil().max(1.0) as u64;
        let nmax = (PERIOD_MM / lmin).floor().max(nmin as f64) as u64;
        let mut terms = Vec::with_capacity(count);
        let mut total = 0.0;
        for _ in 0..count {
            let n = nmin + rng.below(nmax - nmin + 1);
            let amp = rng.range(0.5, 1.0);
            total += amp;
            terms.push((
                2.0 * PI * n as f64 / PERIOD_MM,
                amp,
                rng.range(0.0, 2.0 * PI),
            ));
        }
        for t in &mut terms {
            t.1 /= total.max(1e-9);
        }
        Wave { terms }
    }

    fn at(&self, s: f64) -> f64 {
        self.terms
            .iter()
            .map(|&(k, a, p)| a * libm::sin(k * s + p))
            .sum()
    }
}

impl Tube {
    /// Builds the tube for `cfg` (already validated).
    pub fn new(cfg: &SimConfig) -> Tube {
        let tc = &cfg.tube;
        let mut rng = Rng::new(cfg.seed, 0x7475_6265); // "tube"
        let bend_x = Wave::new(&mut rng, 250.0, 700.0, 3);
        let bend_y = Wave::new(&mut rng, 250.0, 700.0, 3);
        let slow = Wave::new(&mut rng, 60.0, 300.0, 4);
        let ell_a = Wave::new(&mut rng, 40.0, 200.0, 3);
        let ell_b = Wave::new(&mut rng, 40.0, 200.0, 3);
        let tri_a = Wave::new(&mut rng, 40.0, 200.0, 3);
        let tri_b = Wave::new(&mut rng, 40.0, 200.0, 3);
        let one_a = Wave::new(&mut rng, 80.0, 300.0, 2);
        let one_b = Wave::new(&mut rng, 80.0, 300.0, 2);
        let r = tc.mean_radius_mm;
        let var = tc.radius_variation;

        // Constrictions: the first 60 to 140 mm ahead of the start, then one per 1024 mm period.
        let cons_period = PERIOD_MM / 2.0;
        let cons0 = rng.range(60.0, 140.0);
        let cons_half_width = 5.0 + 0.15 * r;

        // Folds: positions jittered around the spacing, each with a height, half-width and a side
        // where it is deepest (haustral folds are semilunar).
        let mut folds: Vec<(f64, f64, f64, f64)> = Vec::new();
        let mut s = rng.range(0.0, tc.fold_spacing_mm);
        while s < PERIOD_MM {
            let h = rng.range(0.45, 1.0);
            let w = tc.fold_spacing_mm * rng.range(0.06, 0.14) + 1.5;
            let side = rng.range(0.0, 2.0 * PI);
            folds.push((s, h, w, side));
            s += tc.fold_spacing_mm * rng.range(0.7, 1.3);
        }
        let kp = 2.0 * PI * (PERIOD_MM / 90.0).round() / PERIOD_MM;

        let mut fields = vec![[0f32; NF]; N];
        for (i, f) in fields.iter_mut().enumerate() {
            let s = i as f64 * DS;
            // Distance to the nearest constriction (periodic).
            let dc = {
                let x = (s - cons0).rem_euclid(cons_period);
                x.min(cons_period - x)
            };
            let cons_prof = if tc.constriction {
                bump(dc / cons_half_width)
            } else {
                0.0
            };
            // Folds fade out near a constriction.
            let fold_fade = if tc.constriction {
                1.0 - bump(dc / (3.0 * cons_half_width))
            } else {
                1.0
            };
            let mut fold = 0.0;
            let mut one_c = 0.0;
            let mut one_s = 0.0;
            // Folds near s (also across the period's seam).
            for &(fs, h, w, side) in &folds {
                let mut d = s - fs;
                if d > PERIOD_MM / 2.0 {
                    d -= PERIOD_MM;
                } else if d < -PERIOD_MM / 2.0 {
                    d += PERIOD_MM;
                }
                if d.abs() < w {
                    let b = h * bump(d / w) * fold_fade * tc.fold_depth;
                    fold += b;
                    one_c += b * libm::cos(side);
                    one_s += b * libm::sin(side);
                }
            }
            let base = r * (1.0 + var * slow.at(s));
            let r0 = base * (1.0 - fold);
            let k1 = 0.8 / (1.0 - fold);
            f[FX] = (tc.bend_mm * bend_x.at(s)) as f32;
            f[FY] = (tc.bend_mm * bend_y.at(s)) as f32;
            f[FR0] = r0 as f32;
            f[FA1] = (0.3 * var * one_a.at(s) - one_c * k1) as f32;
            f[FB1] = (0.3 * var * one_b.at(s) - one_s * k1) as f32;
            f[FA2] = (0.5 * var * ell_a.at(s)) as f32;
            f[FB2] = (0.5 * var * ell_b.at(s)) as f32;
            f[FA3] = (0.35 * var * tri_a.at(s)) as f32;
            f[FB3] = (0.35 * var * tri_b.at(s)) as f32;
            f[FPS] = libm::sin(kp * s) as f32;
            f[FPC] = libm::cos(kp * s) as f32;
            // Strength such that the fully closed slit keeps about 4 mm across.
            let strength = (1.0 - 4.0 / base).clamp(0.0, 0.85);
            f[FCO] = (strength * cons_prof) as f32;
        }
        // Texture coordinate along the wall: arc length of the radius profile, so that fold faces
        // (where the radius changes fast) are not stretched. Scaled so that one period holds a
        // whole number of texture tiles, and stored minus its mean slope so that it is periodic.
        let mut arc = vec![0f64; N + 1];
        for i in 0..N {
            let dr = (fields[(i + 1) % N][FR0] - fields[i][FR0]) as f64;
            arc[i + 1] = arc[i] + (DS * DS + dr * dr).sqrt();
        }
        let tile = crate::texture::TILE_MM;
        let total = (arc[N] / tile).round().max(1.0) * tile;
        let k = total / arc[N];
        let alpha = total / PERIOD_MM;
        for (i, f) in fields.iter_mut().enumerate() {
            f[FL] = (arc[i] * k - alpha * i as f64 * DS) as f32;
        }
        Tube {
            seg: Self::segments(&fields),
            arc_slope: alpha as f32,
            deform_max: if cfg.deforming {
                cfg.deform_amplitude
            } else {
                0.0
            },
            deforming: cfg.deforming,
        }
    }

    /// Polynomial coefficients of the uniform quadratic B-spline through the samples.
    fn segments(fields: &[[f32; NF]]) -> Vec<[[f32; NP]; 3]> {
        (0..N)
            .map(|i| {
                let a = &fields[i];
                let b = &fields[(i + 1) % N];
                let c = &fields[(i + 2) % N];
                let mut k = [[0f32; NP]; 3];
                for f in 0..NF {
                    k[0][f] = 0.5 * (a[f] + b[f]);
                    k[1][f] = b[f] - a[f];
                    k[2][f] = 0.5 * a[f] - b[f] + 0.5 * c[f];
                }
                k
            })
            .collect()
    }

    /// Deformation scalars at time `t_s` seconds for a deforming tube with amplitude `amp`.
    pub fn deform_at(&self, t_s: f64, amp: f64, seed: u64) -> Deform {
        let mut rng = Rng::new(seed, 0x0064_6566); // "def"
        let tb = rng.range(3.0, 5.0); // breathing period, s
        let tp = rng.range(2.0, 4.0); // peristalsis period, s
        let tc = rng.range(1.2, 2.5); // constriction open/close period, s
        let (pb, pp, pc) = (
            rng.range(0.0, 2.0 * PI),
            rng.range(0.0, 2.0 * PI),
            rng.range(0.0, 2.0 * PI),
        );
        let close = if self.deforming {
            let g0 = 0.6 * amp * libm::sin(2.0 * PI * t_s / tb + pb);
            let w = 2.0 * PI * t_s / tp + pp;
            let a = 0.4 * amp;
            let c = 0.55 + 0.4 * (0.5 + 0.5 * libm::sin(2.0 * PI * t_s / tc + pc));
            return Deform {
                g0: g0 as f32,
                g1: (a * libm::cos(w)) as f32,
                g2: (-a * libm::sin(w)) as f32,
                q0: (0.7 * c) as f32,
                q1: (0.3 * c) as f32,
            };
        } else {
            0.8
        };
        Deform {
            g0: 0.0,
            g1: 0.0,
            g2: 0.0,
            q0: (0.7 * close) as f32,
            q1: (0.3 * close) as f32,
        }
    }

    #[inline(always)]
    fn locate(s: f32) -> (usize, f32) {
        let x = s * (1.0 / DS as f32) - 0.5;
        let i = floor_i32(x);
        ((i & MASK) as usize, x - i as f32)
    }

    /// Blended fields at `s` (mm) and their derivatives with respect to `s` (per mm).
    #[inline(always)]
    fn blend(&self, s: f32) -> ([f32; NP], [f32; NP]) {
        let (i, t) = Self::locate(s);
        let k = &self.seg[i];
        let inv = 1.0 / DS as f32;
        let mut v = [0f32; NP];
        let mut d = [0f32; NP];
        for f in 0..NP {
            v[f] = k[0][f] + t * (k[1][f] + t * k[2][f]);
            d[f] = (k[1][f] + 2.0 * t * k[2][f]) * inv;
        }
        (v, d)
    }

    /// Blended fields at `s` (mm), values only.
    #[inline(always)]
    fn blend_values(&self, s: f32) -> [f32; NP] {
        let (i, t) = Self::locate(s);
        let k = &self.seg[i];
        let mut v = [0f32; NP];
        for f in 0..NP {
            v[f] = k[0][f] + t * (k[1][f] + t * k[2][f]);
        }
        v
    }

    /// The centreline point `(X, Y)` and slope `(dX/ds, dY/ds)` at `s` mm, in f64 for the path.
    pub fn centreline(&self, s: f64) -> ([f64; 2], [f64; 2]) {
        let sl = s.rem_euclid(PERIOD_MM) as f32;
        let (v, d) = self.blend(sl);
        ([v[FX] as f64, v[FY] as f64], [d[FX] as f64, d[FY] as f64])
    }

    /// A lower bound of the wall's distance from the centreline at `s` (mm), over all angles and
    /// all times.
    pub fn min_radius(&self, s: f64) -> f64 {
        let sl = s.rem_euclid(PERIOD_MM) as f32;
        let v = self.blend_values(sl);
        let h = 1.0
            - (v[FA1].abs()
                + v[FB1].abs()
                + v[FA2].abs()
                + v[FB2].abs()
                + v[FA3].abs()
                + v[FB3].abs()) as f64;
        let d = 1.0 - self.deform_max;
        let c = 1.0 - v[FCO] as f64;
        (v[FR0] as f64 * h * d * c).max(0.0)
    }

    /// Radius of the wall at `s` (mm) in the direction `(c1, s1) = (cos theta, sin theta)`, and the
    /// centreline `(X, Y)` there: one mesh vertex.
    #[inline]
    pub fn ring_point(v: &[f32; NP], trig: &[f32; 6], def: &Deform) -> f32 {
        let [c1, s1, c2, s2, c3, s3] = *trig;
        let h =
            1.0 + v[FA1] * c1 + v[FB1] * s1 + v[FA2] * c2 + v[FB2] * s2 + v[FA3] * c3 + v[FB3] * s3;
        let d = 1.0 + def.g0 + v[FPS] * def.g1 + v[FPC] * def.g2;
        let c = 1.0 - v[FCO] * (def.q0 + def.q1 * c2);
        v[FR0] * h * d * c
    }

    /// Fields at the ring `s` (mm) for [`Tube::ring_point`], with the centreline at `[FX]`, `[FY]`.
    #[inline]
    pub fn ring(&self, s: f32) -> ([f32; NP], f32, f32) {
        let v = self.blend_values(s);
        (v, v[FX], v[FY])
    }

    /// Evaluates the wall function `r - R` and its gradient at the point `p` (mm, tube frame with
    /// `p[2]` the local axial coordinate).
    #[cfg(test)]
    pub fn eval(&self, p: [f32; 3], def: &Deform) -> WallEval {
        let (v, d) = self.blend(p[2]);
        let u = p[0] - v[FX];
        let w = p[1] - v[FY];
        let r = (u * u + w * w).sqrt().max(1e-6);
        let inv_r = 1.0 / r;
        let c1 = u * inv_r;
        let s1 = w * inv_r;
        let c2 = c1 * c1 - s1 * s1;
        let s2 = 2.0 * c1 * s1;
        let c3 = c1 * c2 - s1 * s2;
        let s3 = s1 * c2 + c1 * s2;
        let h =
            1.0 + v[FA1] * c1 + v[FB1] * s1 + v[FA2] * c2 + v[FB2] * s2 + v[FA3] * c3 + v[FB3] * s3;
        let h_th = -v[FA1] * s1 + v[FB1] * c1 - 2.0 * v[FA2] * s2 + 2.0 * v[FB2] * c2
            - 3.0 * v[FA3] * s3
            + 3.0 * v[FB3] * c3;
        let h_s = d[FA1] * c1 + d[FB1] * s1 + d[FA2] * c2 + d[FB2] * s2 + d[FA3] * c3 + d[FB3] * s3;
        let dd = 1.0 + def.g0 + v[FPS] * def.g1 + v[FPC] * def.g2;
        let dd_s = d[FPS] * def.g1 + d[FPC] * def.g2;
        let k = def.q0 + def.q1 * c2;
        let cc = 1.0 - v[FCO] * k;
        let cc_th = 2.0 * v[FCO] * def.q1 * s2;
        let cc_s = -d[FCO] * k;
        let r0 = v[FR0];
        let hdc = h * dd * cc;
        let big_r = r0 * hdc;
        let r_th = r0 * dd * (h_th * cc + h * cc_th);
        let r_s = d[FR0] * hdc + r0 * (h_s * dd * cc + h * dd_s * cc + h * dd * cc_s);
        let xs = d[FX];
        let ys = d[FY];
        let a = r_th * inv_r;
        let grad = [
            c1 + a * s1,
            s1 - a * c1,
            -(c1 * xs + s1 * ys) - r_s - a * (s1 * xs - c1 * ys),
        ];
        WallEval {
            f: r - big_r,
            grad,
            arc: self.arc_slope * p[2] + v[FL],
        }
    }
}

/// Pixels evaluated together by [`Tube::eval_batch`] (structure-of-arrays, so that the arithmetic
/// vectorises).
pub(crate) const BATCH: usize = 64;

/// [`WallEval`] for a batch of points, one array per quantity.
pub(crate) struct WallBatch {
    /// `r - R`, mm.
    pub f: [f32; BATCH],
    /// Gradient of `f`, x component.
    pub gx: [f32; BATCH],
    /// Gradient of `f`, y component.
    pub gy: [f32; BATCH],
    /// Gradient of `f`, z component.
    pub gz: [f32; BATCH],
    /// Offset from the centreline in x, mm.
    pub u: [f32; BATCH],
    /// Offset from the centreline in y, mm.
    pub v: [f32; BATCH],
    /// Cosine of the angle around the centreline.
    pub cos: [f32; BATCH],
    /// Sine of the angle around the centreline.
    pub sin: [f32; BATCH],
    /// Texture coordinate along the wall, mm.
    pub arc: [f32; BATCH],
    fv: [[f32; BATCH]; NP],
    fd: [[f32; BATCH]; NP],
}

impl WallBatch {
    pub fn new() -> Box<WallBatch> {
        Box::new(WallBatch {
            f: [0.0; BATCH],
            gx: [0.0; BATCH],
            gy: [0.0; BATCH],
            gz: [0.0; BATCH],
            u: [0.0; BATCH],
            v: [0.0; BATCH],
            cos: [0.0; BATCH],
            sin: [0.0; BATCH],
            arc: [0.0; BATCH],
            fv: [[0.0; BATCH]; NP],
            fd: [[0.0; BATCH]; NP],
        })
    }
}

impl Tube {
    /// Evaluates the wall function at the first `n` points `(px, py, pz)` into `out`: the same
    /// arithmetic as [`Tube::eval`], in the same order, so the results are bit-identical.
    #[inline(never)]
    #[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
    pub fn eval_batch(
        &self,
        n: usize,
        px: &[f32; BATCH],
        py: &[f32; BATCH],
        pz: &[f32; BATCH],
        def: &Deform,
        out: &mut WallBatch,
    ) {
        let n = n.min(BATCH);
        // Gather the fields (scalar), transposing to one array per field.
        for k in 0..n {
            let (v, d) = self.blend(pz[k]);
            for f in 0..NP {
                out.fv[f][k] = v[f];
                out.fd[f][k] = d[f];
            }
        }
        let fv = &out.fv;
        let fd = &out.fd;
        let def = *def;
        let arc_slope = self.arc_slope;
        for k in 0..BATCH {
            let u = px[k] - fv[FX][k];
            let w = py[k] - fv[FY][k];
            let r = (u * u + w * w).sqrt().max(1e-6);
            let inv_r = 1.0 / r;
            let c1 = u * inv_r;
            let s1 = w * inv_r;
            let c2 = c1 * c1 - s1 * s1;
            let s2 = 2.0 * c1 * s1;
            let c3 = c1 * c2 - s1 * s2;
            let s3 = s1 * c2 + c1 * s2;
            let h = 1.0
                + fv[FA1][k] * c1
                + fv[FB1][k] * s1
                + fv[FA2][k] * c2
                + fv[FB2][k] * s2
                + fv[FA3][k] * c3
                + fv[FB3][k] * s3;
            let h_th = -fv[FA1][k] * s1 + fv[FB1][k] * c1 - 2.0 * fv[FA2][k] * s2
                + 2.0 * fv[FB2][k] * c2
                - 3.0 * fv[FA3][k] * s3
                + 3.0 * fv[FB3][k] * c3;
            let h_s = fd[FA1][k] * c1
                + fd[FB1][k] * s1
                + fd[FA2][k] * c2
                + fd[FB2][k] * s2
                + fd[FA3][k] * c3
                + fd[FB3][k] * s3;
            let dd = 1.0 + def.g0 + fv[FPS][k] * def.g1 + fv[FPC][k] * def.g2;
            let dd_s = fd[FPS][k] * def.g1 + fd[FPC][k] * def.g2;
            let kq = def.q0 + def.q1 * c2;
            let cc = 1.0 - fv[FCO][k] * kq;
            let cc_th = 2.0 * fv[FCO][k] * def.q1 * s2;
            let cc_s = -fd[FCO][k] * kq;
            let r0 = fv[FR0][k];
            let hdc = h * dd * cc;
            let big_r = r0 * hdc;
            let r_th = r0 * dd * (h_th * cc + h * cc_th);
            let r_s = fd[FR0][k] * hdc + r0 * (h_s * dd * cc + h * dd_s * cc + h * dd * cc_s);
            let xs = fd[FX][k];
            let ys = fd[FY][k];
            let a = r_th * inv_r;
            out.gx[k] = c1 + a * s1;
            out.gy[k] = s1 - a * c1;
            out.gz[k] = -(c1 * xs + s1 * ys) - r_s - a * (s1 * xs - c1 * ys);
            out.f[k] = r - big_r;
            out.u[k] = u;
            out.v[k] = w;
            out.cos[k] = c1;
            out.sin[k] = s1;
            out.arc[k] = arc_slope * pz[k] + fv[FL][k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{SimConfig, Size};

    #[test]
    fn gradient_matches_finite_differences() {
        let mut cfg = SimConfig::new(3, Size::new(64, 64));
        cfg.deforming = true;
        let tube = Tube::new(&cfg);
        let def = tube.deform_at(0.7, 0.1, 3);
        let mut rng = Rng::new(9, 9);
        for _ in 0..200 {
            let s = rng.range(10.0, 2000.0) as f32;
            let (c, _) = tube.centreline(s as f64);
            let p = [
                c[0] as f32 + rng.sym(10.0) as f32,
                c[1] as f32 + rng.sym(10.0) as f32,
                s,
            ];
            let e = tube.eval(p, &def);
            let h = 1e-2f32;
            for k in 0..3 {
                let mut a = p;
                let mut b = p;
                a[k] -= h;
                b[k] += h;
                let fd = (tube.eval(b, &def).f - tube.eval(a, &def).f) / (2.0 * h);
                assert!(
                    (fd - e.grad[k]).abs() < 0.05 * (1.0 + fd.abs()),
                    "component {k}: analytic {} vs numeric {fd} at {p:?}",
                    e.grad[k]
                );
            }
        }
    }

    #[test]
    fn batch_matches_scalar_bit_for_bit() {
        let mut cfg = SimConfig::new(5, Size::new(64, 64));
        cfg.deforming = true;
        let tube = Tube::new(&cfg);
        let def = tube.deform_at(1.3, 0.1, 5);
        let mut rng = Rng::new(4, 4);
        let mut out = WallBatch::new();
        let (mut px, mut py, mut pz) = ([0f32; BATCH], [0f32; BATCH], [0f32; BATCH]);
        for k in 0..BATCH {
            pz[k] = rng.range(-50.0, 2100.0) as f32;
            px[k] = rng.sym(30.0) as f32;
            py[k] = rng.sym(30.0) as f32;
        }
        tube.eval_batch(BATCH, &px, &py, &pz, &def, &mut out);
        for k in 0..BATCH {
            let e = tube.eval([px[k], py[k], pz[k]], &def);
            assert_eq!(e.f.to_bits(), out.f[k].to_bits());
            assert_eq!(e.grad[0].to_bits(), out.gx[k].to_bits());
            assert_eq!(e.grad[1].to_bits(), out.gy[k].to_bits());
            assert_eq!(e.grad[2].to_bits(), out.gz[k].to_bits());
            assert_eq!(e.arc.to_bits(), out.arc[k].to_bits());
        }
    }

    #[test]
    fn min_radius_is_a_lower_bound() {
        let mut cfg = SimConfig::new(11, Size::new(64, 64));
        cfg.deforming = true;
        cfg.deform_amplitude = 0.2;
        let tube = Tube::new(&cfg);
        let mut rng = Rng::new(1, 2);
        for n in 0..300 {
            let s = rng.range(0.0, PERIOD_MM);
            let def = tube.deform_at(n as f64 * 0.037, cfg.deform_amplitude, cfg.seed);
            let (v, _, _) = tube.ring(s as f32);
            let th = rng.range(0.0, 2.0 * PI);
            let trig = [
                libm::cos(th) as f32,
                libm::sin(th) as f32,
                libm::cos(2.0 * th) as f32,
                libm::sin(2.0 * th) as f32,
                libm::cos(3.0 * th) as f32,
                libm::sin(3.0 * th) as f32,
            ];
            let r = Tube::ring_point(&v, &trig, &def) as f64;
            assert!(
                r + 1e-3 >= tube.min_radius(s),
                "s {s}: {r} < {}",
                tube.min_radius(s)
            );
            assert!(r > 2.0, "wall too close to the axis: {r} mm at s {s}");
        }
    }
}
