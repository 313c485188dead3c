//! The paper's accuracy metrics: depth (sc-inv, abs-rel, abs-inv, sq-rel, RMSE, RMSE-log, log10,
//! sc-inv per depth range) and trajectory (RPE, ATE, per-axis rotation correlation, and the
//! zero-motion and mean-step baselines). One implementation for the quantizer's verify, the board
//! and the tests, and the same definitions as `reference/metrics.py` (which `reference/evaluate.py`
//! uses); `tests/metrics_parity.rs` holds the two to 1e-6 on a fixture the Python writes. Sums are
//! kept in `f64`.
//!
//! Depth (DenseSLAMNet, Wang/Frahm/Pizer 2018, following Eigen et al. 2014), per frame, over the N
//! valid pixels (mask set, ground truth and prediction finite and > 0; a ground truth of 0 is "no
//! measurement"), depths `p` (prediction) and `g` (ground truth) in mm, `d = log10 p - log10 g`:
//! - `sc_inv   = sqrt(mean(d^2) - mean(d)^2)` (unitless, log10; scale invariant)
//! - `abs_rel  = mean(|p - g| / g)` (unitless)
//! - `abs_inv  = mean(|1/p - 1/g|)` (**1/m**: the depths are converted from mm)
//! - `sq_rel   = mean((p - g)^2 / g)` (mm)
//! - `rmse     = sqrt(mean((p - g)^2))` (mm)
//! - `rmse_log = sqrt(mean(d^2))` (unitless, log10)
//! - `log10    = mean(|d|)` (unitless)
//! - `sc_inv_ln`, `rmse_log_ln`: `sc_inv` and `rmse_log` with `ln` for `log10` (`ln 10 = 2.3026`
//!   times larger), for comparison with ln-based figures.
//!
//! sc-inv per range of true depth ([`ScInvByRange`]): per frame, `d` minus that frame's own mean `d`
//! over all its valid pixels; the centred values are pooled over frames per bin of ground-truth
//! depth ([`DEFAULT_RANGE_EDGES_MM`]: `[0, 10)`, `[10, 20)`, `[20, 40)`, `[40, 80)`, `[80, inf)` mm),
//! and a bin's value is `sqrt(mean of its pooled squared centred d)` (log10, unitless).
//!
//! Trajectory, over poses `T_world_cam` (mm):
//! - [`pose_metrics`], the figures of `reference/evaluate.py`: predicted relative motions
//!   `P_i = T_prev_cur` against the true `G_i = T_{i-1}^-1 T_i`, over the frames with a pose
//!   target (not frame 0, not a frame marked in `no_target`: a reset or cut before it).
//!   RPE: `E_i = G_i^-1 P_i`, the RMS over those frames of `|trans(E_i)|` (mm) and of `angle(E_i)`
//!   (**degrees**). ATE: the predictions chained within each segment (one starts at frame 0 and at
//!   every frame without a target, at the identity, as [`crate::Trajectory`] restarts), each
//!   segment's positions rigidly aligned (rotation and translation, no scale) to the true ones, the
//!   RMS over all frames of the residual (mm). Correlation: Pearson's, over the frames with a
//!   target, of predicted against true rx, ry, rz (the Euler angles, `R = Rz Ry Rx`); `None` with
//!   fewer than two frames or a constant side. Baselines ([`pose_baselines`]): zero motion (the
//!   identity every frame) and the mean step (every frame predicts the mean over the frames with
//!   a target of the true `[rx, ry, rz, tx, ty, tz]`, the oracle constant).
//! - [`ate`]: the estimated positions are aligned to the ground truth by the closed-form
//!   least-squares fit of Horn (1987) (the same optimum as Kabsch/Umeyama 1991):
//!   [`Alignment::Rigid`] (rotation and translation, as [`pose_metrics`]), [`Alignment::Similarity`]
//!   (plus one scale) or [`Alignment::None`]; ATE is the RMSE of the position residuals after it.
//! - [`rpe`] at frame delta `k`: `E_i = (G_i^-1 G_{i+k})^-1 (P_i^-1 P_{i+k})` for every i, over
//!   absolute trajectories; reported as the RMSE and mean of `|trans(E_i)|` (mm) and of
//!   `angle(E_i)` (radians). No alignment (RPE is invariant to a rigid change of world frame). At
//!   `k = 1` on a trajectory chained from the predicted motions, without cuts, this is
//!   [`pose_metrics`]'s RPE (in radians, and up to the chaining's rounding).

use crate::error::RuntimeError;
pub use crate::se3::Rigid64;
use crate::se3::{mat_vec, norm3, quat_to_matrix, Mat3, Pose, Vec3};

/// The depth metrics of one frame (see the module docs for the definitions and units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DepthMetrics {
    /// Scale-invariant log error, `sqrt(mean(d^2) - mean(d)^2)`, `d` in log10; unitless.
    pub sc_inv: f64,
    /// Mean absolute relative error, unitless.
    pub abs_rel: f64,
    /// Mean absolute error of inverse depth, 1/m.
    pub abs_inv: f64,
    /// Mean squared relative error, mm.
    pub sq_rel: f64,
    /// Root mean squared error, mm.
    pub rmse: f64,
    /// Root mean squared error of log10 depth, unitless.
    pub rmse_log: f64,
    /// Mean absolute error of log10 depth, unitless.
    pub log10: f64,
    /// `sc_inv` with natural logarithms (`ln 10` times `sc_inv`), unitless.
    pub sc_inv_ln: f64,
    /// `rmse_log` with natural logarithms (`ln 10` times `rmse_log`), unitless.
    pub rmse_log_ln: f64,
    /// Valid pixels counted.
    pub count: usize,
}

#[derive(Clone, Copy, Default)]
struct Sums {
    n: usize,
    d: f64,
    d2: f64,
    dl: f64,
    dl2: f64,
    abs_rel: f64,
    sq_rel: f64,
    sq: f64,
    log10: f64,
    abs_inv: f64,
}

/// `log10 p - log10 g`.
fn log10_ratio(p: f64, g: f64) -> f64 {
    libm::log10(p) - libm::log10(g)
}

fn sc(sum: f64, sum2: f64, n: usize) -> f64 {
    let n = n as f64;
    let m = sum / n;
    libm::sqrt((sum2 / n - m * m).max(0.0))
}

impl Sums {
    fn add(&mut self, p: f64, g: f64) {
        let d = log10_ratio(p, g);
        let dl = libm::log(p) - libm::log(g);
        self.n += 1;
        self.d += d;
        self.d2 += d * d;
        self.dl += dl;
        self.dl2 += dl * dl;
        let e = p - g;
        self.abs_rel += e.abs() / g;
        self.sq_rel += e * e / g;
        self.sq += e * e;
        self.log10 += d.abs();
        self.abs_inv += (1.0 / p - 1.0 / g).abs();
    }

    fn finish(&self) -> DepthMetrics {
        let n = self.n as f64;
        DepthMetrics {
            sc_inv: sc(self.d, self.d2, self.n),
            abs_rel: self.abs_rel / n,
            // 1/mm to 1/m.
            abs_inv: self.abs_inv / n * 1000.0,
            sq_rel: self.sq_rel / n,
            rmse: libm::sqrt(self.sq / n),
            rmse_log: libm::sqrt(self.d2 / n),
            log10: self.log10 / n,
            sc_inv_ln: sc(self.dl, self.dl2, self.n),
            rmse_log_ln: libm::sqrt(self.dl2 / n),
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

/// Bin edges for [`ScInvByRange`] and [`sc_inv_by_range`], mm of ground-truth depth: `[0, 10)`,
/// `[10, 20)`, `[20, 40)`, `[40, 80)`, `[80, inf)` (`reference/metrics.py`'s `DEPTH_EDGES_MM`).
/// Chosen for colonoscopy and similar scopes, where most tissue sits 5 to 100 mm from the tip.
pub const DEFAULT_RANGE_EDGES_MM: [f32; 6] = [0.0, 10.0, 20.0, 40.0, 80.0, f32::INFINITY];

/// The most bins [`ScInvByRange`] fills.
pub const MAX_RANGES: usize = 16;

/// sc-inv over the pixels whose ground truth falls in one depth range.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RangeMetric {
    /// Lower edge, mm (inclusive).
    pub lo_mm: f32,
    /// Upper edge, mm (exclusive).
    pub hi_mm: f32,
    /// sc-inv of the bin (log10, unitless; see the module docs); `None` when the bin is empty.
    pub sc_inv: Option<f64>,
    /// Valid pixels in the bin, over all frames added.
    pub count: usize,
}

/// sc-inv per ground-truth depth range, pooled over frames: per frame, `d = log10 p - log10 g`
/// minus the frame's mean `d` over all its valid pixels (whichever bin they fall in); the squares
/// of the centred values are summed per bin over all frames; a bin's value is
/// `sqrt(sum / count)`. `reference/metrics.py`'s `ScInvByRange` is the same.
#[derive(Clone, Copy, Debug)]
pub struct ScInvByRange {
    edges: [f32; MAX_RANGES + 1],
    bins: usize,
    sq: [f64; MAX_RANGES],
    count: [usize; MAX_RANGES],
    frames: usize,
}

impl ScInvByRange {
    /// Empty bins. `edges_mm` must be increasing (2 to `MAX_RANGES + 1` values, the last may be
    /// infinite); bin i is `[edges_mm[i], edges_mm[i + 1])`.
    ///
    /// Errors: [`RuntimeError::BadConfig`] (bad edges).
    pub fn new(edges_mm: &[f32]) -> Result<Self, RuntimeError> {
        let bins = edges_mm.len().saturating_sub(1);
        if bins == 0
            || bins > MAX_RANGES
            || edges_mm
                .windows(2)
                .any(|w| w[0].is_nan() || w[1].is_nan() || w[0] >= w[1])
        {
            return Err(RuntimeError::BadConfig);
        }
        let mut edges = [0.0; MAX_RANGES + 1];
        edges[..edges_mm.len()].copy_from_slice(edges_mm);
        Ok(ScInvByRange {
            edges,
            bins,
            sq: [0.0; MAX_RANGES],
            count: [0; MAX_RANGES],
            frames: 0,
        })
    }

    /// Adds one frame (validity and `mask` as [`depth_metrics`]). A frame without a valid pixel
    /// adds nothing.
    ///
    /// Errors: [`RuntimeError::MetricInput`] (mismatched lengths); nothing is added then.
    pub fn add(
        &mut self,
        pred_mm: &[f32],
        gt_mm: &[f32],
        mask: Option<&[u8]>,
    ) -> Result<(), RuntimeError> {
        let (mut n, mut sum) = (0usize, 0.0f64);
        each_valid(pred_mm, gt_mm, mask, |p, g| {
            n += 1;
            sum += log10_ratio(p, g);
        })?;
        if n == 0 {
            return Ok(());
        }
        let mean = sum / n as f64;
        let edges = &self.edges[..=self.bins];
        let (sq, count) = (&mut self.sq, &mut self.count);
        each_valid(pred_mm, gt_mm, mask, |p, g| {
            if let Some(b) = edges
                .windows(2)
                .position(|w| g >= f64::from(w[0]) && g < f64::from(w[1]))
            {
                let c = log10_ratio(p, g) - mean;
                sq[b] += c * c;
                count[b] += 1;
            }
        })?;
        self.frames += 1;
        Ok(())
    }

    /// Frames added (with at least one valid pixel).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The bins so far.
    pub fn result(&self) -> heapless::Vec<RangeMetric, MAX_RANGES> {
        let mut out = heapless::Vec::new();
        for (b, w) in self.edges[..=self.bins].windows(2).enumerate() {
            let n = self.count[b];
            let _ = out.push(RangeMetric {
                lo_mm: w[0],
                hi_mm: w[1],
                sc_inv: (n > 0).then(|| libm::sqrt(self.sq[b] / n as f64)),
                count: n,
            });
        }
        out
    }
}

/// sc-inv per ground-truth depth range of one frame: [`ScInvByRange`] with this frame alone.
/// `edges_mm` as [`ScInvByRange::new`]; validity and `mask` as [`depth_metrics`].
///
/// Errors: [`RuntimeError::MetricInput`] (mismatched lengths), [`RuntimeError::BadConfig`] (bad
/// edges).
pub fn sc_inv_by_range(
    pred_mm: &[f32],
    gt_mm: &[f32],
    mask: Option<&[u8]>,
    edges_mm: &[f32],
) -> Result<heapless::Vec<RangeMetric, MAX_RANGES>, RuntimeError> {
    let mut acc = ScInvByRange::new(edges_mm)?;
    acc.add(pred_mm, gt_mm, mask)?;
    Ok(acc.result())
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
        s.sc_inv_ln += m.sc_inv_ln;
        s.rmse_log_ln += m.rmse_log_ln;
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
            sc_inv_ln: s.sc_inv_ln / n,
            rmse_log_ln: s.rmse_log_ln / n,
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

/// Visits every `(estimate, ground truth)` position pair of a trajectory, once per call.
type PositionPairs<'a> = &'a dyn Fn(&mut dyn FnMut(Vec3, Vec3));

/// Visits every `(x, y)` pair of a correlation, once per call.
type ValuePairs<'a> = &'a dyn Fn(&mut dyn FnMut(f64, f64));

/// Least-squares `gt ~ s R est + t` over the position pairs `(est, gt)` that `pairs` visits (Horn
/// 1987, quaternion form). `pairs` is called once per pass, so the positions need not be stored.
fn align_by(pairs: PositionPairs, how: Alignment) -> (f64, Mat3, Vec3) {
    let ident = crate::se3::MAT3_IDENTITY;
    if how == Alignment::None {
        return (1.0, ident, [0.0; 3]);
    }
    let mut n = 0usize;
    let mut ma = [0.0; 3];
    let mut mb = [0.0; 3];
    pairs(&mut |a, b| {
        n += 1;
        for k in 0..3 {
            ma[k] += a[k];
            mb[k] += b[k];
        }
    });
    if n == 0 {
        return (1.0, ident, [0.0; 3]);
    }
    let nf = n as f64;
    for k in 0..3 {
        ma[k] /= nf;
        mb[k] /= nf;
    }
    let mut s = [[0.0f64; 3]; 3];
    let mut var_a = 0.0;
    pairs(&mut |a, b| {
        let da = [a[0] - ma[0], a[1] - ma[1], a[2] - ma[2]];
        let db = [b[0] - mb[0], b[1] - mb[1], b[2] - mb[2]];
        for i in 0..3 {
            for j in 0..3 {
                s[i][j] += da[i] * db[j];
            }
        }
        var_a += da[0] * da[0] + da[1] * da[1] + da[2] * da[2];
    });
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
    // The eigenvector is `[qw, qx, qy, qz]` (Horn's order).
    let (w, x, y, z) = if qn > 0.0 {
        (q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn)
    } else {
        (1.0, 0.0, 0.0, 0.0)
    };
    let r = quat_to_matrix([x, y, z, w]);
    let scale = if how == Alignment::Similarity && var_a > 0.0 {
        let mut num = 0.0;
        pairs(&mut |a, b| {
            let da = [a[0] - ma[0], a[1] - ma[1], a[2] - ma[2]];
            let db = [b[0] - mb[0], b[1] - mb[1], b[2] - mb[2]];
            let ra = mat_vec(&r, &da);
            num += ra[0] * db[0] + ra[1] * db[1] + ra[2] * db[2];
        });
        num / var_a
    } else {
        1.0
    };
    let rma = mat_vec(&r, &ma);
    let t = [
        mb[0] - scale * rma[0],
        mb[1] - scale * rma[1],
        mb[2] - scale * rma[2],
    ];
    (scale, r, t)
}

/// Residual lengths after `gt ~ s R est + t`, visited.
fn residuals(pairs: PositionPairs, fit: &(f64, Mat3, Vec3), mut f: impl FnMut(f64)) {
    let (scale, r, t) = fit;
    pairs(&mut |a, b| {
        let ra = mat_vec(r, &a);
        let e = [
            scale * ra[0] + t[0] - b[0],
            scale * ra[1] + t[1] - b[1],
            scale * ra[2] + t[2] - b[2],
        ];
        f(norm3(&e));
    });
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
    let pairs = |f: &mut dyn FnMut(Vec3, Vec3)| {
        for (a, b) in est.iter().zip(gt) {
            f(pos(a), pos(b));
        }
    };
    let fit = align_by(&pairs, alignment);
    let mut sq = 0.0;
    let mut sum = 0.0;
    let mut max = 0.0f64;
    residuals(&pairs, &fit, |d| {
        sq += d * d;
        sum += d;
        max = max.max(d);
    });
    let (scale, r, t) = fit;
    let n = est.len() as f64;
    Ok(Ate {
        rmse_mm: libm::sqrt(sq / n),
        mean_mm: sum / n,
        max_mm: max,
        scale,
        alignment: Pose::from_f64(r, t),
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
        let de = Rigid64::from(est[i]).relative(&Rigid64::from(est[i + delta]));
        let dg = Rigid64::from(gt[i]).relative(&Rigid64::from(gt[i + delta]));
        let e = dg.relative(&de);
        let t = norm3(&e.t);
        let a = e.angle();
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

/// The trajectory figures of one sequence, as `reference/metrics.py`'s `pose_metrics` (see the
/// module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseMetrics {
    /// RPE translation: RMS over the frames with a target of `|trans(G^-1 P)|`, mm.
    pub rpe_t_mm: f64,
    /// RPE rotation: RMS over the frames with a target of `angle(G^-1 P)`, degrees.
    pub rpe_r_deg: f64,
    /// ATE: RMS position residual after a rigid alignment per segment, mm.
    pub ate_mm: f64,
    /// Pearson correlation of predicted against true rx, ry, rz over the frames with a target;
    /// `None` with fewer than two such frames or a constant side.
    pub corr: [Option<f64>; 3],
    /// Frames with a pose target (RPE and correlation).
    pub frames: usize,
    /// Poses (ATE).
    pub count: usize,
}

/// The two pose baselines of one sequence (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseBaselines {
    /// The identity every frame.
    pub zero_motion: PoseMetrics,
    /// The per-sequence mean step, [`mean_step`], every frame.
    pub mean_step: PoseMetrics,
}

fn check_poses<G: Copy + Into<Rigid64>>(
    gt: &[G],
    no_target: Option<&[bool]>,
) -> Result<(), RuntimeError> {
    if gt.is_empty()
        || no_target.is_some_and(|m| m.len() != gt.len())
        || gt.iter().any(|&g| !g.into().is_finite())
    {
        return Err(RuntimeError::MetricInput);
    }
    Ok(())
}

/// Whether frame `i` has a pose target.
fn has_target(no_target: Option<&[bool]>, i: usize) -> bool {
    i > 0 && !no_target.is_some_and(|m| m[i])
}

/// Pearson correlation from the visited pairs, two passes; `None` as [`PoseMetrics::corr`].
fn pearson_by(pairs: ValuePairs) -> Option<f64> {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    let (mut first, mut const_x, mut const_y) = (None, true, true);
    pairs(&mut |x, y| {
        n += 1;
        sx += x;
        sy += y;
        match first {
            None => first = Some((x, y)),
            Some((x0, y0)) => {
                const_x &= x == x0;
                const_y &= y == y0;
            }
        }
    });
    if n < 2 || const_x || const_y {
        return None;
    }
    let (mx, my) = (sx / n as f64, sy / n as f64);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    pairs(&mut |x, y| {
        let (cx, cy) = (x - mx, y - my);
        sxy += cx * cy;
        sxx += cx * cx;
        syy += cy * cy;
    });
    let den = libm::sqrt(sxx * syy);
    (den > 0.0).then(|| sxy / den)
}

fn pose_metrics_by(
    n: usize,
    pred: &dyn Fn(usize) -> Rigid64,
    gt: &dyn Fn(usize) -> Rigid64,
    no_target: Option<&[bool]>,
) -> Result<PoseMetrics, RuntimeError> {
    let truth = |i: usize| gt(i - 1).relative(&gt(i));
    let (mut frames, mut t2, mut r2) = (0usize, 0.0, 0.0);
    for i in (1..n).filter(|&i| has_target(no_target, i)) {
        let p = pred(i);
        if !p.is_finite() {
            return Err(RuntimeError::MetricInput);
        }
        let e = truth(i).relative(&p);
        let t = norm3(&e.t);
        let a = e.angle().to_degrees();
        t2 += t * t;
        r2 += a * a;
        frames += 1;
    }
    if frames == 0 {
        return Err(RuntimeError::MetricInput);
    }
    // ATE: segments start at frame 0 and at every frame without a target.
    let mut sq = 0.0;
    let mut a = 0;
    while a < n {
        let b = (a + 1..n).find(|&i| !has_target(no_target, i)).unwrap_or(n);
        let pairs = |f: &mut dyn FnMut(Vec3, Vec3)| {
            let mut cur = Rigid64::IDENTITY;
            for i in a..b {
                if i > a {
                    cur = cur.compose(&pred(i));
                }
                f(cur.t, gt(i).t);
            }
        };
        let fit = align_by(&pairs, Alignment::Rigid);
        residuals(&pairs, &fit, |d| sq += d * d);
        a = b;
    }
    let mut corr = [None; 3];
    for (k, c) in corr.iter_mut().enumerate() {
        *c = pearson_by(&|f: &mut dyn FnMut(f64, f64)| {
            for i in (1..n).filter(|&i| has_target(no_target, i)) {
                f(pred(i).motion()[k], truth(i).motion()[k]);
            }
        });
    }
    Ok(PoseMetrics {
        rpe_t_mm: libm::sqrt(t2 / frames as f64),
        rpe_r_deg: libm::sqrt(r2 / frames as f64),
        ate_mm: libm::sqrt(sq / n as f64),
        corr,
        frames,
        count: n,
    })
}

/// RPE, ATE and per-axis rotation correlation of one sequence (see the module docs):
/// `pred_rel[i]` is the predicted `T_prev_cur` of frame i (its value at frame 0 and at frames
/// without a target is not used), `gt[i]` the true `T_world_cam` (mm); `no_target`: optional, same
/// length, `true` where a frame has no pose target (a reset or cut before it; frame 0 never has
/// one). `reference/metrics.py`'s `pose_metrics` is the same (it reports NaN where this errs and
/// where a correlation is `None`).
///
/// Errors: [`RuntimeError::MetricInput`] (different lengths, no pose, a non-finite true pose or
/// used prediction, no frame with a target).
pub fn pose_metrics<P: Copy + Into<Rigid64>, G: Copy + Into<Rigid64>>(
    pred_rel: &[P],
    gt: &[G],
    no_target: Option<&[bool]>,
) -> Result<PoseMetrics, RuntimeError> {
    check_poses(gt, no_target)?;
    if pred_rel.len() != gt.len() {
        return Err(RuntimeError::MetricInput);
    }
    pose_metrics_by(
        gt.len(),
        &|i| pred_rel[i].into(),
        &|i| gt[i].into(),
        no_target,
    )
}

/// The mean over the frames with a target (as [`pose_metrics`]) of the true relative motions
/// `[rx, ry, rz, tx, ty, tz]` ([`Rigid64::motion`]; radians, mm).
///
/// Errors: [`RuntimeError::MetricInput`] (as [`pose_metrics`]).
pub fn mean_step<G: Copy + Into<Rigid64>>(
    gt: &[G],
    no_target: Option<&[bool]>,
) -> Result<[f64; 6], RuntimeError> {
    check_poses(gt, no_target)?;
    let mut sum = [0.0; 6];
    let mut n = 0usize;
    for i in (1..gt.len()).filter(|&i| has_target(no_target, i)) {
        let m = gt[i - 1].into().relative(&gt[i].into()).motion();
        for (s, v) in sum.iter_mut().zip(m) {
            *s += v;
        }
        n += 1;
    }
    if n == 0 {
        return Err(RuntimeError::MetricInput);
    }
    Ok(sum.map(|s| s / n as f64))
}

/// [`pose_metrics`] of the zero-motion and the mean-step predictions for `gt`.
///
/// Errors: [`RuntimeError::MetricInput`] (as [`pose_metrics`]).
pub fn pose_baselines<G: Copy + Into<Rigid64>>(
    gt: &[G],
    no_target: Option<&[bool]>,
) -> Result<PoseBaselines, RuntimeError> {
    let step = Rigid64::from_motion(mean_step(gt, no_target)?);
    let g = |i: usize| gt[i].into();
    Ok(PoseBaselines {
        zero_motion: pose_metrics_by(gt.len(), &|_| Rigid64::IDENTITY, &g, no_target)?,
        mean_step: pose_metrics_by(gt.len(), &|_| step, &g, no_target)?,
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
        assert!(m.sc_inv.abs() < 1e-12 && m.sc_inv_ln.abs() < 1e-12);
        assert!(near(m.abs_rel, 1.0));
        assert!(near(m.sq_rel, 0.5 * (1.0 / 1.0 + 4.0 / 2.0)));
        assert!(near(m.rmse, libm::sqrt(2.5)));
        assert!(near(m.rmse_log, libm::log10(2.0)));
        assert!(near(m.rmse_log_ln, core::f64::consts::LN_2));
        assert!(near(m.log10, libm::log10(2.0)));
        // |1/2 - 1/1| and |1/4 - 1/2| per mm, mean 0.375 / mm = 375 / m.
        assert!(near(m.abs_inv, 375.0));
        // d = [0, log10 e]: mean(d^2) = (log10 e)^2 / 2, mean(d) = log10 e / 2, sc-inv = log10 e / 2;
        // with ln, d = [0, 1] and sc-inv = 0.5.
        let e = core::f32::consts::E;
        let m = depth_metrics(&[1.0, e], &[1.0, 1.0], None).unwrap();
        let log10e = core::f64::consts::LOG10_E;
        assert!((m.sc_inv - 0.5 * log10e).abs() < 1e-7, "{}", m.sc_inv);
        assert!((m.rmse_log - log10e * libm::sqrt(0.5)).abs() < 1e-7);
        assert!((m.sc_inv_ln - 0.5).abs() < 1e-7, "{}", m.sc_inv_ln);
        assert!((m.rmse_log_ln - libm::sqrt(0.5)).abs() < 1e-7);
        assert!((m.sc_inv_ln / m.sc_inv - core::f64::consts::LN_10).abs() < 1e-6);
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
        // d = [0, 0, log10 2] (log10), centred by the frame's mean m = log10(2) / 3 over all three
        // pixels: bin [0,10) holds -m, bin [10,20) holds -m and 2m, [20, inf) nothing.
        let pred = [5.0, 12.0, 30.0];
        let gt = [5.0, 12.0, 15.0];
        let m = libm::log10(2.0) / 3.0;
        let r = sc_inv_by_range(&pred, &gt, None, &[0.0, 10.0, 20.0, f32::INFINITY]).unwrap();
        assert_eq!(r.len(), 3);
        assert_eq!(r[0].count, 1);
        assert!((r[0].sc_inv.unwrap() - m).abs() < 1e-7);
        assert_eq!(r[1].count, 2);
        assert!((r[1].sc_inv.unwrap() - libm::sqrt(2.5) * m).abs() < 1e-7);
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
    fn per_range_pools_over_frames() {
        // Two frames, each a pure scale in its own right (centred d = 0) plus one pixel off: the
        // per-frame centring removes each frame's scale, the squares pool over both frames.
        let mut acc = ScInvByRange::new(&DEFAULT_RANGE_EDGES_MM).unwrap();
        acc.add(&[10.0, 10.0], &[5.0, 5.0], None).unwrap();
        assert_eq!(acc.result()[0].sc_inv, Some(0.0));
        acc.add(&[1.0, 10.0], &[30.0, 30.0], None).unwrap();
        acc.add(&[1.0], &[0.0], None).unwrap(); // no valid pixel: nothing added
        assert!(acc.add(&[1.0], &[1.0, 2.0], None).is_err());
        assert_eq!(acc.frames(), 2);
        let r = acc.result();
        assert_eq!((r[0].count, r[2].count), (2, 2));
        // Frame 2: d = [log10(1/30), log10(10/30)], centred +-0.5; bin [20, 40) = sqrt(0.25).
        assert!((r[2].sc_inv.unwrap() - 0.5).abs() < 1e-7);
        assert!(ScInvByRange::new(&[1.0]).is_err());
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

    #[test]
    fn pose_metrics_by_hand() {
        // The truth walks 2 mm along z per frame; the prediction 1 mm along z and 0.1 rad about z.
        let gt: [Pose; 5] = core::array::from_fn(|i| Pose {
            r: Pose::IDENTITY.r,
            t: [0.0, 0.0, 2.0 * i as f32],
        });
        let step = Rigid64::from_motion([0.0, 0.0, 0.1, 0.0, 0.0, 1.0]);
        let pred = [step; 5];
        let m = pose_metrics(&pred, &gt, None).unwrap();
        assert_eq!((m.frames, m.count), (4, 5));
        assert!(near(m.rpe_t_mm, 1.0));
        assert!((m.rpe_r_deg - 0.1f64.to_degrees()).abs() < 1e-9);
        // Collinear, evenly spaced positions 1 mm apart against 2 mm apart: the aligned residuals
        // are (k - 2) mm for k = 0..4 about the centre, RMS sqrt(2).
        assert!((m.ate_mm - libm::sqrt(2.0)).abs() < 1e-9, "{}", m.ate_mm);
        // A constant prediction has no correlation.
        assert_eq!(m.corr, [None; 3]);
        // A cut before frame 3: frame 3 is not scored and starts a new segment.
        let cut = [false, false, false, true, false];
        let mut wild = pred;
        wild[3] = Rigid64::from_motion([1.0, 1.0, 1.0, 50.0, 50.0, 50.0]);
        let c = pose_metrics(&wild, &gt, Some(&cut)).unwrap();
        assert_eq!(c.frames, 3);
        assert!(near(c.rpe_t_mm, 1.0));
        // Segments [0, 3) and [3, 5): residuals (k - 1) for k = 0..2 and +-0.5: sqrt(2.5 / 5).
        assert!((c.ate_mm - libm::sqrt(0.5)).abs() < 1e-9, "{}", c.ate_mm);
        // Baselines: zero motion misses 2 mm a frame; the mean step is the truth here.
        let b = pose_baselines(&gt, None).unwrap();
        assert!(near(b.zero_motion.rpe_t_mm, 2.0) && b.zero_motion.rpe_r_deg == 0.0);
        assert!(b.mean_step.rpe_t_mm < 1e-12 && b.mean_step.ate_mm < 1e-9);
        assert_eq!(
            mean_step(&gt, None).unwrap(),
            [0.0, 0.0, 0.0, 0.0, 0.0, 2.0]
        );
        // Errors: lengths, no target, non-finite.
        assert!(pose_metrics(&pred[..4], &gt, None).is_err());
        assert!(pose_metrics(&pred, &gt, Some(&cut[..4])).is_err());
        assert!(pose_metrics(&pred[..1], &gt[..1], None).is_err());
        let mut nan = pred;
        nan[2].t[0] = f64::NAN;
        assert!(pose_metrics(&nan, &gt, None).is_err());
        // ... but a non-finite prediction where there is no target is never used.
        let mut nan = pred;
        nan[0].t[0] = f64::NAN;
        assert!(pose_metrics(&nan, &gt, None).is_ok());
    }

    #[test]
    fn rotation_correlation() {
        // Predicted rx = 2 x true rx + 0.01: correlation 1; rz = -true rz: -1.
        let truth = [0.01, -0.02, 0.03, 0.0, 0.05, -0.01];
        let mut gt = [Rigid64::IDENTITY; 7];
        let mut pred = [Rigid64::IDENTITY; 7];
        for (i, &v) in truth.iter().enumerate() {
            let g = Rigid64::from_motion([v, 0.0, v * v, 1.0, 0.0, 0.0]);
            gt[i + 1] = gt[i].compose(&g);
            pred[i + 1] = Rigid64::from_motion([2.0 * v + 0.01, 0.3, -v * v, 1.0, 0.0, 0.0]);
        }
        let m = pose_metrics(&pred, &gt, None).unwrap();
        assert!((m.corr[0].unwrap() - 1.0).abs() < 1e-6, "{:?}", m.corr);
        assert_eq!(m.corr[1], None);
        assert!((m.corr[2].unwrap() + 1.0).abs() < 1e-6, "{:?}", m.corr);
    }

    #[test]
    fn motion_round_trip() {
        let m = [0.3, -0.2, 0.7, 1.0, -2.0, 3.0];
        let r = Rigid64::from_motion(m);
        for (a, b) in r.motion().iter().zip(m) {
            assert!((a - b).abs() < 1e-12);
        }
        let p = Rigid64::from(Pose::from_euler(0.3, -0.2, 0.7, [1.0, -2.0, 3.0]));
        for (a, b) in p.r.iter().flatten().zip(r.r.iter().flatten()) {
            assert!((a - b).abs() < 1e-6);
        }
        assert!(r.relative(&r.compose(&r)).relative(&r).angle() < 1e-7);
    }
}
