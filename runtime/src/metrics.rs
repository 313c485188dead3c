//! The paper's accuracy metrics: depth (sc-inv, abs-rel, abs-inv, sq-rel, RMSE, RMSE-log, log10,
//! sc-inv per depth range) and trajectory (ATE, RPE). One implementation for the quantizer's verify,
//! the board and the tests. Sums are kept in `f64`.
//!
//! Depth definitions, over the N valid pixels (mask set, ground truth and prediction finite and
//! > 0), depths `p` (prediction) and `g` (ground truth) in mm:
//! - `abs_rel  = mean(|p - g| / g)` (unitless)
//! - `sq_rel   = mean((p - g)^2 / g)` (mm)
//! - `rmse     = sqrt(mean((p - g)^2))` (mm)
//! - `rmse_log = sqrt(mean((ln p - ln g)^2))`
//! - `log10    = mean(|log10 p - log10 g|)`
//! - `abs_inv  = mean(|1/p - 1/g|)` (1/mm)
//! - `sc_inv   = sqrt(mean(d^2) - mean(d)^2)`, `d = ln p - ln g` (scale invariant: Eigen et al. 2014,
//!   as used by DeMoN and DenseSLAMNet)
//!
//! Trajectory definitions, over poses `T_world_cam` (mm):
//! - ATE: the estimated positions are aligned to the ground truth by the closed-form least-squares
//!   fit of Horn (1987) (the same optimum as Umeyama 1991): [`Alignment::Rigid`] (rotation and
//!   translation), [`Alignment::Similarity`] (plus one scale) or [`Alignment::None`]; ATE is the
//!   RMSE of the position residuals after it.
//! - RPE at frame delta `k`: `E_i = (G_i^-1 G_{i+k})^-1 (P_i^-1 P_{i+k})` for every i; reported as
//!   the RMSE and mean of `|trans(E_i)|` (mm) and of `angle(E_i)` (rad). No alignment (RPE is
//!   invariant to a rigid change of world frame).

use crate::error::RuntimeError;
use crate::se3::Pose;

/// The depth metrics of one frame (see the module docs for the definitions and units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DepthMetrics {
    /// Scale-invariant log error, unitless.
    pub sc_inv: f64,
    /// Mean absolute relative error, unitless.
    pub abs_rel: f64,
    /// Mean absolute error of inverse depth, 1/mm.
    pub abs_inv: f64,
    /// Mean squared relative error, mm.
    pub sq_rel: f64,
    /// Root mean squared error, mm.
    pub rmse: f64,
    /// Root mean squared error of ln depth, unitless.
    pub rmse_log: f64,
    /// Mean absolute error of log10 depth, unitless.
    pub log10: f64,
    /// Valid pixels counted.
    pub count: usize,
}

#[derive(Clone, Copy, Default)]
struct Sums {
    n: usize,
    d: f64,
    d2: f64,
    abs_rel: f64,
    sq_rel: f64,
    sq: f64,
    log10: f64,
    abs_inv: f64,
}

impl Sums {
    fn add(&mut self, p: f64, g: f64) {
        let d = libm::log(p) - libm::log(g);
        self.n += 1;
        self.d += d;
        self.d2 += d * d;
        let e = p - g;
        self.abs_rel += e.abs() / g;
        self.sq_rel += e * e / g;
        self.sq += e * e;
        self.log10 += (libm::log10(p) - libm::log10(g)).abs();
        self.abs_inv += (1.0 / p - 1.0 / g).abs();
    }

    fn sc_inv(&self) -> f64 {
        let n = self.n as f64;
        let m = self.d / n;
        libm::sqrt((self.d2 / n - m * m).max(0.0))
    }

    fn finish(&self) -> DepthMetrics {
        let n = self.n as f64;
        DepthMetrics {
            sc_inv: self.sc_inv(),
            abs_rel: self.abs_rel / n,
            abs_inv: self.abs_inv / n,
            sq_rel: self.sq_rel / n,
            rmse: libm::sqrt(self.sq / n),
            rmse_log: libm::sqrt(self.d2 / n),
            log10: self.log10 / n,
            count: self.n,
        }
    }
}

fn valid(p: f32, g: f32) -> bool {
    p.is_finite() && g.is_finite() && p > 0.0 && g > 0.0
}

fn each_valid(
    pred_mm: &[f32],
    gt_mm: &[f32],
    mask: Option<&[u8]>,
    mut f: impl FnMut(f64, f64),
) -> Result<(), RuntimeError> {
    if pred_mm.len() != gt_mm.len() || mask.is_some_and(|m| m.len() != pred_mm.len()) {
        return Err(RuntimeError::MetricInput);
    }
    for (i, (&p, &g)) in pred_mm.iter().zip(gt_mm.iter()).enumerate() {
        let keep = mask.is_none_or(|m| m[i] != 0);
        if keep && valid(p, g) {
            f(f64::from(p), f64::from(g));
        }
    }
    Ok(())
}

/// Depth metrics of one frame. `pred_mm`, `gt_mm`: depths in mm, same layout (any; usually
/// `[H, W]`); `mask`: optional, same length, nonzero = use the pixel. Pixels whose prediction or
/// ground truth is not finite and > 0 are skipped (a 0 ground truth is "no measurement").
///
/// Errors: [`RuntimeError::MetricInput`] for mismatched lengths or no valid pixel.
pub fn depth_metrics(
    pred_mm: &[f32],
    gt_mm: &[f32],
    mask: Option<&[u8]>,
) -> Result<DepthMetrics, RuntimeError> {
    let mut s = Sums::default();
    each_valid(pred_mm, gt_mm, mask, |p, g| s.add(p, g))?;
    if s.n == 0 {
        return Err(RuntimeError::MetricInput);
    }
    Ok(s.finish())
}

/// Bin edges for [`sc_inv_by_range`], mm of ground-truth depth: `[0, 10)`, `[10, 20)`, `[20, 40)`,
/// `[40, 80)`, `[80, inf)`. Chosen for colonoscopy and similar scopes, where most tissue sits 5 to
/// 100 mm from the tip.
pub const DEFAULT_RANGE_EDGES_MM: [f32; 6] = [0.0, 10.0, 20.0, 40.0, 80.0, f32::INFINITY];

/// The most bins [`sc_inv_by_range`] fills.
pub const MAX_RANGES: usize = 16;

/// sc-inv over the pixels whose ground truth falls in one depth range.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RangeMetric {
    /// Lower edge, mm (inclusive).
    pub lo_mm: f32,
    /// Upper edge, mm (exclusive).
    pub hi_mm: f32,
    /// sc-inv of the bin; `None` when the bin is empty.
    pub sc_inv: Option<f64>,
    /// Valid pixels in the bin.
    pub count: usize,
}

/// sc-inv per ground-truth depth range. `edges_mm` must be increasing (2 to `MAX_RANGES + 1`
/// values); bin i is `[edges_mm[i], edges_mm[i + 1])`. Validity and `mask` as [`depth_metrics`].
///
/// Errors: [`RuntimeError::MetricInput`] (mismatched lengths), [`RuntimeError::BadConfig`] (bad
/// edges).
pub fn sc_inv_by_range(
    pred_mm: &[f32],
    gt_mm: &[f32],
    mask: Option<&[u8]>,
    edges_mm: &[f32],
) -> Result<heapless::Vec<RangeMetric, MAX_RANGES>, RuntimeError> {
    let bins = edges_mm.len().saturating_sub(1);
    if bins == 0
        || bins > MAX_RANGES
        || edges_mm
            .windows(2)
            .any(|w| w[0].is_nan() || w[1].is_nan() || w[0] >= w[1])
    {
        return Err(RuntimeError::BadConfig);
    }
    let mut sums = [Sums::default(); MAX_RANGES];
    each_valid(pred_mm, gt_mm, mask, |p, g| {
        if let Some(b) = edges_mm
            .windows(2)
            .position(|w| g >= f64::from(w[0]) && g < f64::from(w[1]))
        {
            sums[b].add(p, g);
        }
    })?;
    let mut out = heapless::Vec::new();
    for (b, w) in edges_mm.windows(2).enumerate() {
        let s = &sums[b];
        let _ = out.push(RangeMetric {
            lo_mm: w[0],
            hi_mm: w[1],
            sc_inv: (s.n > 0).then(|| s.sc_inv()),
            count: s.n,
        });
    }
    Ok(out)
}

/// The mean of per-frame [`DepthMetrics`] over a sequence (each frame weighs the same, as DeMoN
/// and DenseSLAMNet report them).
#[derive(Clone, Copy, Debug, Default)]
pub struct DepthMetricsMean {
    sum: DepthMetrics,
    frames: usize,
}

impl DepthMetricsMean {
    /// Adds one frame's metrics.
    pub fn add(&mut self, m: &DepthMetrics) {
        let s = &mut self.sum;
        s.sc_inv += m.sc_inv;
        s.abs_rel += m.abs_rel;
        s.abs_inv += m.abs_inv;
        s.sq_rel += m.sq_rel;
        s.rmse += m.rmse;
        s.rmse_log += m.rmse_log;
        s.log10 += m.log10;
        s.count += m.count;
        self.frames += 1;
    }

    /// Frames added.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The per-frame mean; `count` is the total of valid pixels. `None` before any frame.
    pub fn mean(&self) -> Option<DepthMetrics> {
        if self.frames == 0 {
            return None;
        }
        let n = self.frames as f64;
        let s = &self.sum;
        Some(DepthMetrics {
            sc_inv: s.sc_inv / n,
            abs_rel: s.abs_rel / n,
            abs_inv: s.abs_inv / n,
            sq_rel: s.sq_rel / n,
            rmse: s.rmse / n,
            rmse_log: s.rmse_log / n,
            log10: s.log10 / n,
            count: s.count,
        })
    }
}

/// How the estimated trajectory is aligned to the ground truth before ATE.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Alignment {
    /// No alignment: both trajectories are in the same world frame.
    None,
    /// Rotation and translation (SE(3)), least squares over positions.
    Rigid,
    /// Rotation, translation and one scale (Sim(3)), least squares over positions.
    Similarity,
}

/// Absolute trajectory error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ate {
    /// RMSE of the aligned position residuals, mm.
    pub rmse_mm: f64,
    /// Mean residual length, mm.
    pub mean_mm: f64,
    /// Largest residual length, mm.
    pub max_mm: f64,
    /// The scale applied to the estimate (1 unless [`Alignment::Similarity`]).
    pub scale: f64,
    /// The rotation and translation applied to the (scaled) estimate: `gt ~ s R p + t`, mm.
    pub alignment: Pose,
    /// Poses compared.
    pub count: usize,
}

type M3 = [[f64; 3]; 3];
type V3 = [f64; 3];

fn m3(p: &Pose) -> (M3, V3) {
    (p.r.map(|r| r.map(f64::from)), p.t.map(f64::from))
}

fn mul(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

fn mv(a: &M3, v: &V3) -> V3 {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

fn tr(a: &M3) -> M3 {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}

/// `a^-1 * b` for rigid transforms.
fn rel(a: &(M3, V3), b: &(M3, V3)) -> (M3, V3) {
    let rt = tr(&a.0);
    let d = [b.1[0] - a.1[0], b.1[1] - a.1[1], b.1[2] - a.1[2]];
    (mul(&rt, &b.0), mv(&rt, &d))
}

fn norm(v: &V3) -> f64 {
    libm::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
}

fn angle(r: &M3) -> f64 {
    let c = 0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0);
    libm::acos(c.clamp(-1.0, 1.0))
}

/// Largest-eigenvalue eigenvector of a symmetric 4x4 matrix (cyclic Jacobi).
#[allow(clippy::needless_range_loop)]
fn top_eigenvector(mut a: [[f64; 4]; 4]) -> [f64; 4] {
    let mut v = [[0.0f64; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..64 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .filter(|(i, j)| i != j)
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        let scale: f64 = (0..4).map(|i| a[i][i] * a[i][i]).sum::<f64>() + off;
        if off <= 1e-30 * scale.max(1e-300) {
            break;
        }
        for p in 0..4 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + libm::sqrt(theta * theta + 1.0));
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / libm::sqrt(t * t + 1.0);
                let s = t * c;
                for k in 0..4 {
                    let akp = a[k][p];
                    let akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let apk = a[p][k];
                    let aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let vp = row[p];
                    let vq = row[q];
                    row[p] = c * vp - s * vq;
                    row[q] = s * vp + c * vq;
                }
            }
        }
    }
    let mut best = 0;
    for i in 1..4 {
        if a[i][i] > a[best][best] {
            best = i;
        }
    }
    [v[0][best], v[1][best], v[2][best], v[3][best]]
}

/// Least-squares `gt ~ s R est + t` over positions (Horn 1987, quaternion form).
fn align(est: &[Pose], gt: &[Pose], how: Alignment) -> (f64, M3, V3) {
    let pos = |p: &Pose| p.t.map(f64::from);
    let ident = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    if how == Alignment::None {
        return (1.0, ident, [0.0; 3]);
    }
    let n = est.len() as f64;
    let mut ma = [0.0; 3];
    let mut mb = [0.0; 3];
    for (a, b) in est.iter().map(pos).zip(gt.iter().map(pos)) {
        for k in 0..3 {
            ma[k] += a[k] / n;
            mb[k] += b[k] / n;
        }
    }
    let mut s = [[0.0f64; 3]; 3];
    let mut var_a = 0.0;
    for (a, b) in est.iter().map(pos).zip(gt.iter().map(pos)) {
        let da = [a[0] - ma[0], a[1] - ma[1], a[2] - ma[2]];
        let db = [b[0] - mb[0], b[1] - mb[1], b[2] - mb[2]];
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] += da[i] * db[j];
            }
        }
        var_a += da[0] * da[0] + da[1] * da[1] + da[2] * da[2];
    }
    let (sxx, sxy, sxz) = (s[0][0], s[0][1], s[0][2]);
    let (syx, syy, syz) = (s[1][0], s[1][1], s[1][2]);
    let (szx, szy, szz) = (s[2][0], s[2][1], s[2][2]);
    let nm = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let q = top_eigenvector(nm);
    let qn = libm::sqrt(q.iter().map(|v| v * v).sum::<f64>());
    let (w, x, y, z) = if qn > 0.0 {
        (q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn)
    } else {
        (1.0, 0.0, 0.0, 0.0)
    };
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let scale = if how == Alignment::Similarity && var_a > 0.0 {
        let mut num = 0.0;
        for (a, b) in est.iter().map(pos).zip(gt.iter().map(pos)) {
            let da = [a[0] - ma[0], a[1] - ma[1], a[2] - ma[2]];
            let db = [b[0] - mb[0], b[1] - mb[1], b[2] - mb[2]];
            let ra = mv(&r, &da);
            num += ra[0] * db[0] + ra[1] * db[1] + ra[2] * db[2];
        }
        num / var_a
    } else {
        1.0
    };
    let rma = mv(&r, &ma);
    let t = [
        mb[0] - scale * rma[0],
        mb[1] - scale * rma[1],
        mb[2] - scale * rma[2],
    ];
    (scale, r, t)
}

/// Absolute trajectory error of `est` against `gt` (same length, pose i of each at the same
/// time; `T_world_cam`, mm), after `alignment`.
///
/// Errors: [`RuntimeError::MetricInput`] (different lengths, none, or a non-finite pose).
pub fn ate(est: &[Pose], gt: &[Pose], alignment: Alignment) -> Result<Ate, RuntimeError> {
    if est.len() != gt.len() || est.is_empty() || est.iter().chain(gt).any(|p| !p.is_finite()) {
        return Err(RuntimeError::MetricInput);
    }
    // Passes over the poses keep the memory bounded without copying: the alignment needs means
    // and a covariance, the residuals need the alignment.
    let pos = |p: &Pose| p.t.map(f64::from);
    let (scale, r, t) = align(est, gt, alignment);
    let mut sq = 0.0;
    let mut sum = 0.0;
    let mut max = 0.0f64;
    for (a, b) in est.iter().zip(gt) {
        let ra = mv(&r, &pos(a));
        let e = [
            scale * ra[0] + t[0] - f64::from(b.t[0]),
            scale * ra[1] + t[1] - f64::from(b.t[1]),
            scale * ra[2] + t[2] - f64::from(b.t[2]),
        ];
        let d = norm(&e);
        sq += d * d;
        sum += d;
        max = max.max(d);
    }
    let n = est.len() as f64;
    Ok(Ate {
        rmse_mm: libm::sqrt(sq / n),
        mean_mm: sum / n,
        max_mm: max,
        scale,
        alignment: Pose {
            r: r.map(|row| row.map(|v| v as f32)),
            t: t.map(|v| v as f32),
        },
        count: est.len(),
    })
}

/// Relative pose error.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rpe {
    /// RMSE of the translational error, mm.
    pub trans_rmse_mm: f64,
    /// Mean translational error, mm.
    pub trans_mean_mm: f64,
    /// RMSE of the rotational error angle, radians.
    pub rot_rmse_rad: f64,
    /// Mean rotational error angle, radians.
    pub rot_mean_rad: f64,
    /// The frame delta used.
    pub delta: usize,
    /// Pairs compared.
    pub count: usize,
}

/// Relative pose error at frame delta `delta` (>= 1) of `est` against `gt` (same length,
/// `T_world_cam`, mm).
///
/// Errors: [`RuntimeError::MetricInput`] (different lengths, `delta` 0 or not below the length,
/// a non-finite pose).
pub fn rpe(est: &[Pose], gt: &[Pose], delta: usize) -> Result<Rpe, RuntimeError> {
    if est.len() != gt.len()
        || delta == 0
        || delta >= est.len()
        || est.iter().chain(gt).any(|p| !p.is_finite())
    {
        return Err(RuntimeError::MetricInput);
    }
    let (mut t2, mut t1, mut r2, mut r1) = (0.0, 0.0, 0.0, 0.0);
    let n = est.len() - delta;
    for i in 0..n {
        let de = rel(&m3(&est[i]), &m3(&est[i + delta]));
        let dg = rel(&m3(&gt[i]), &m3(&gt[i + delta]));
        let e = rel(&dg, &de);
        let t = norm(&e.1);
        let a = angle(&e.0);
        t2 += t * t;
        t1 += t;
        r2 += a * a;
        r1 += a;
    }
    let nf = n as f64;
    Ok(Rpe {
        trans_rmse_mm: libm::sqrt(t2 / nf),
        trans_mean_mm: t1 / nf,
        rot_rmse_rad: libm::sqrt(r2 / nf),
        rot_mean_rad: r1 / nf,
        delta,
        count: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn near(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * b.abs().max(1.0)
    }

    #[test]
    fn depth_metrics_by_hand() {
        // Prediction twice the truth everywhere: sc-inv 0 (pure scale).
        let m = depth_metrics(&[2.0, 4.0], &[1.0, 2.0], None).unwrap();
        assert_eq!(m.count, 2);
        assert!(m.sc_inv.abs() < 1e-12);
        assert!(near(m.abs_rel, 1.0));
        assert!(near(m.sq_rel, 0.5 * (1.0 / 1.0 + 4.0 / 2.0)));
        assert!(near(m.rmse, libm::sqrt(2.5)));
        assert!(near(m.rmse_log, core::f64::consts::LN_2));
        assert!(near(m.log10, libm::log10(2.0)));
        assert!(near(m.abs_inv, 0.5 * (0.5 + 0.25)));
        // d = [0, 1]: mean(d^2) = 0.5, mean(d) = 0.5, sc-inv = sqrt(0.25) = 0.5.
        let e = core::f32::consts::E;
        let m = depth_metrics(&[1.0, e], &[1.0, 1.0], None).unwrap();
        assert!((m.sc_inv - 0.5).abs() < 1e-7, "{}", m.sc_inv);
        assert!((m.rmse_log - libm::sqrt(0.5)).abs() < 1e-7);
    }

    #[test]
    fn masks_and_invalid_pixels_are_skipped() {
        let pred = [1.0, 100.0, 3.0, f32::NAN, 5.0];
        let gt = [1.0, 1.0, 3.0, 4.0, 0.0];
        // Pixel 1 masked out, pixel 3 NaN prediction, pixel 4 no ground truth.
        let m = depth_metrics(&pred, &gt, Some(&[1, 0, 1, 1, 1])).unwrap();
        assert_eq!(m.count, 2);
        assert!(m.rmse.abs() < 1e-12);
        let m = depth_metrics(&pred, &gt, None).unwrap();
        assert_eq!(m.count, 3);
        assert!(near(m.rmse, libm::sqrt(99.0 * 99.0 / 3.0)));
        assert_eq!(
            depth_metrics(&pred, &gt[..4], None),
            Err(RuntimeError::MetricInput)
        );
        assert_eq!(
            depth_metrics(&[1.0], &[0.0], None),
            Err(RuntimeError::MetricInput)
        );
        assert!(depth_metrics(&pred, &gt, Some(&[1, 1])).is_err());
    }

    #[test]
    fn per_range_bins() {
        // Bin [0,10): exact; bin [10,20): d = [0, ln 2]; [20, inf): empty.
        let pred = [5.0, 12.0, 30.0];
        let gt = [5.0, 12.0, 15.0];
        let r = sc_inv_by_range(&pred, &gt, None, &[0.0, 10.0, 20.0, f32::INFINITY]).unwrap();
        assert_eq!(r.len(), 3);
        assert_eq!(r[0].count, 1);
        assert!(r[0].sc_inv.unwrap().abs() < 1e-12);
        assert_eq!(r[1].count, 2);
        assert!((r[1].sc_inv.unwrap() - 0.5 * core::f64::consts::LN_2).abs() < 1e-7);
        assert_eq!(r[2].count, 0);
        assert_eq!(r[2].sc_inv, None);
        assert_eq!(
            sc_inv_by_range(&pred, &gt, None, &[0.0, 0.0, 1.0]),
            Err(RuntimeError::BadConfig)
        );
        let d = sc_inv_by_range(&pred, &gt, None, &DEFAULT_RANGE_EDGES_MM).unwrap();
        assert_eq!(d.len(), 5);
        assert_eq!(d.iter().map(|b| b.count).sum::<usize>(), 3);
    }

    #[test]
    fn mean_over_frames() {
        let mut acc = DepthMetricsMean::default();
        assert!(acc.mean().is_none());
        acc.add(&depth_metrics(&[2.0], &[1.0], None).unwrap());
        acc.add(&depth_metrics(&[1.0, 1.0, 1.0], &[1.0, 1.0, 1.0], None).unwrap());
        let m = acc.mean().unwrap();
        assert_eq!(acc.frames(), 2);
        assert_eq!(m.count, 4);
        // Frames weigh equally: abs-rel (1 + 0) / 2.
        assert!(near(m.abs_rel, 0.5));
    }

    fn square() -> [Pose; 4] {
        [
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [10.0, 10.0, 0.0],
            [0.0, 10.0, 5.0],
        ]
        .map(|t| Pose {
            r: Pose::IDENTITY.r,
            t,
        })
    }

    #[test]
    fn ate_by_hand() {
        let gt = square();
        // One point off by 4 mm: without alignment, RMSE = sqrt(16 / 4) = 2, mean 1, max 4.
        let mut est = gt;
        est[2].t[0] += 4.0;
        let a = ate(&est, &gt, Alignment::None).unwrap();
        assert!(near(a.rmse_mm, 2.0) && near(a.mean_mm, 1.0) && near(a.max_mm, 4.0));
        // A constant offset disappears under rigid alignment, not without.
        let shifted = gt.map(|p| Pose {
            t: [p.t[0] + 3.0, p.t[1] - 1.0, p.t[2] + 2.0],
            ..p
        });
        assert!(near(
            ate(&shifted, &gt, Alignment::None).unwrap().rmse_mm,
            libm::sqrt(14.0)
        ));
        assert!(ate(&shifted, &gt, Alignment::Rigid).unwrap().rmse_mm < 1e-5);
    }

    #[test]
    fn ate_recovers_a_similarity() {
        let gt = square();
        let g = Pose::from_euler(0.3, -0.7, 1.9, [5.0, -20.0, 7.0]);
        let s = 0.25f32;
        // est = g^-1 applied to gt / s, so that gt = s * R est + t for some R, t.
        let inv = g.inverse();
        let est = gt.map(|p| Pose {
            r: p.r,
            t: inv.transform_point(p.t).map(|v| v / s),
        });
        let sim = ate(&est, &gt, Alignment::Similarity).unwrap();
        assert!(sim.rmse_mm < 1e-4, "{}", sim.rmse_mm);
        assert!((sim.scale - 0.25).abs() < 1e-6);
        let rigid = ate(&est, &gt, Alignment::Rigid).unwrap();
        assert!(rigid.rmse_mm > 1.0);
        assert!(ate(&est, &gt[..3], Alignment::Rigid).is_err());
        assert!(ate(&[], &[], Alignment::Rigid).is_err());
    }

    #[test]
    fn rpe_by_hand() {
        // Ground truth at rest; the estimate walks 1 mm along x and turns 0.1 rad about z per frame.
        let gt = [Pose::IDENTITY; 5];
        let step = Pose::from_euler(0.0, 0.0, 0.1, [1.0, 0.0, 0.0]);
        let mut est = [Pose::IDENTITY; 5];
        for i in 1..5 {
            est[i] = est[i - 1].compose(&step);
        }
        let r = rpe(&est, &gt, 1).unwrap();
        assert_eq!(r.count, 4);
        assert!((r.trans_rmse_mm - 1.0).abs() < 1e-6);
        assert!((r.trans_mean_mm - 1.0).abs() < 1e-6);
        assert!((r.rot_rmse_rad - 0.1).abs() < 1e-6);
        let r2 = rpe(&est, &gt, 2).unwrap();
        assert_eq!(r2.count, 3);
        assert!((r2.rot_mean_rad - 0.2).abs() < 1e-6);
        // Two steps: |t| = |(1, 0, 0) + Rz(0.1) (1, 0, 0)| = 2 cos(0.05).
        assert!((r2.trans_mean_mm - 2.0 * libm::cos(0.05)).abs() < 1e-5);
        // Identical trajectories: zero, whatever the world frame.
        let moved = est.map(|p| Pose::from_euler(1.0, 0.5, 0.2, [9.0, 9.0, 9.0]).compose(&p));
        let z = rpe(&moved, &est, 1).unwrap();
        assert!(z.trans_rmse_mm < 1e-5 && z.rot_rmse_rad < 1e-3);
        assert!(rpe(&est, &gt, 0).is_err());
        assert!(rpe(&est, &gt, 5).is_err());
    }
}
