//! `dsn-board score DIR`: a recording's predictions against the truth it holds, computed from its
//! files alone (what `--record` wrote), so any tool reading the same files can be compared.
//!
//! - Depth: the predicted depth against `gt_depth` per frame (`dsn_runtime::metrics`), the mean
//!   over the frames that have both.
//! - Trajectory, per segment (the frames between `# reset` marks, where the recurrent state and
//!   the integrated trajectory start again): ATE after a rigid (Umeyama SE(3)) and a similarity
//!   alignment of the predicted positions onto the true ones (RMSE, mm), and the RPE at a delta of
//!   one frame (RMSE of the relative translation error in mm and of the relative rotation angle).
//!   These are the definitions of TUM's benchmark tools and of evo (`evo_ape tum -a` / `-as`,
//!   `evo_rpe tum --delta 1 --delta_unit f`). The top-level trajectory figures are those of the
//!   longest segment; every segment is listed.
//! - Where the depth error comes from: per frame, its abs-rel, sc-inv and global scale
//!   (median predicted over median true depth), and the same figures grouped by the frame's age,
//!   the frames since the recurrent state was last reset ([`AGE_GROUPS`]). A scale far from 1 in
//!   every group is a bias of the whole picture (a camera unlike the training one, say); an error
//!   that falls with age is the state still filling after a reset.

use dsn_dataset::{Dataset, Layout};
use dsn_runtime::metrics::{ate, depth_metrics, rpe, Alignment, DepthMetricsMean};
use dsn_runtime::Pose;
use serde::Serialize;

/// One segment's trajectory figures.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentScore {
    /// Index of the segment's first frame in the recording.
    pub first_frame: usize,
    /// Poses compared (frames with both a predicted and a true pose).
    pub poses: usize,
    /// ATE RMSE after a rigid alignment, mm.
    pub ate_rigid_mm: f64,
    /// ATE RMSE after a similarity alignment, mm.
    pub ate_sim3_mm: f64,
    /// RPE (delta one frame) translation RMSE, mm.
    pub rpe_trans_rmse_mm: f64,
    /// RPE (delta one frame) rotation RMSE, degrees.
    pub rpe_rot_rmse_deg: f64,
}

/// One frame's depth figures.
#[derive(Clone, Debug, Serialize)]
pub struct FrameDepth {
    /// Index of the frame in the recording.
    pub frame: usize,
    /// Frames since the state's last reset (0 on the frame of the reset itself).
    pub age: usize,
    /// abs-rel of the frame.
    pub abs_rel: f64,
    /// sc-inv of the frame (log10).
    pub sc_inv: f64,
    /// Median predicted depth over median true depth, over the pixels compared.
    pub scale: f64,
}

/// Ages (frames since the state's last reset) grouped for [`AgeDepth`]: first and last age of
/// each group, both inclusive (`usize::MAX`: and older).
pub const AGE_GROUPS: [(usize, usize); 5] = [(0, 0), (1, 4), (5, 9), (10, 19), (20, usize::MAX)];

/// The depth figures of the frames of one age group.
#[derive(Clone, Debug, Serialize)]
pub struct AgeDepth {
    /// The group's first age.
    pub first_age: usize,
    /// The group's last age (inclusive); `None`: and older.
    pub last_age: Option<usize>,
    /// Frames in the group.
    pub frames: usize,
    /// Mean abs-rel over the group's frames.
    pub abs_rel: f64,
    /// Mean sc-inv (log10).
    pub sc_inv: f64,
    /// Median of the frames' scales ([`FrameDepth::scale`]).
    pub scale: f64,
}

/// What `score` prints.
#[derive(Clone, Debug, Serialize)]
pub struct Score {
    /// The recording's frames.
    pub frames: usize,
    /// Frames whose predicted depth was compared with true depth.
    pub depth_frames: usize,
    /// Mean per-frame abs-rel, when any frame was compared.
    pub depth_abs_rel: Option<f64>,
    /// Mean per-frame RMSE, mm.
    pub depth_rmse_mm: Option<f64>,
    /// Mean per-frame sc-inv (log10, the paper's definition).
    pub depth_sc_inv: Option<f64>,
    /// Every compared frame's depth figures, in order.
    pub depth_per_frame: Vec<FrameDepth>,
    /// The same grouped by age ([`AGE_GROUPS`]; groups without frames left out).
    pub depth_by_age: Vec<AgeDepth>,
    /// Segments with at least three poses.
    pub segments: Vec<SegmentScore>,
    /// The longest segment's figures (as `segments`), when there is one.
    pub ate_rigid_mm: Option<f64>,
    /// See `ate_rigid_mm`.
    pub ate_sim3_mm: Option<f64>,
    /// See `ate_rigid_mm`.
    pub rpe_trans_rmse_mm: Option<f64>,
    /// See `ate_rigid_mm`.
    pub rpe_rot_rmse_deg: Option<f64>,
}

/// Scores a recording (a [`Layout::Recording`] dataset). Errors name the file at fault.
pub fn score(ds: &Dataset) -> Result<Score, String> {
    if ds.layout != Layout::Recording {
        return Err(format!(
            "{}: is a {} sequence, not a recording (score reads what `dsn-board --record` writes)",
            ds.dir.display(),
            ds.layout
        ));
    }
    let mut depth = DepthMetricsMean::default();
    let mut per_frame = vec![];
    let mut age = 0;
    for i in 0..ds.frames.len() {
        age = if ds.frames[i].reset_before { 0 } else { age + 1 };
        let (Some(p), Some(g)) = (
            ds.load_predicted_depth_mm(i).map_err(|e| e.to_string())?,
            ds.load_depth_mm(i).map_err(|e| e.to_string())?,
        ) else {
            continue;
        };
        if let Ok(m) = depth_metrics(&p, &g, None) {
            depth.add(&m);
            per_frame.push(FrameDepth { frame: i, age, abs_rel: m.abs_rel, sc_inv: m.sc_inv, scale: median_ratio(&p, &g) });
        }
    }
    let depth_by_age = by_age(&per_frame);
    let mut segments = vec![];
    let mut est: Vec<Pose> = vec![];
    let mut gt: Vec<Pose> = vec![];
    let mut first = 0;
    let mut flush = |first: usize, est: &mut Vec<Pose>, gt: &mut Vec<Pose>| {
        if est.len() >= 3 {
            let a = ate(est, gt, Alignment::Rigid).ok();
            let s = ate(est, gt, Alignment::Similarity).ok();
            let r = rpe(est, gt, 1).ok();
            if let (Some(a), Some(s), Some(r)) = (a, s, r) {
                segments.push(SegmentScore {
                    first_frame: first,
                    poses: est.len(),
                    ate_rigid_mm: a.rmse_mm,
                    ate_sim3_mm: s.rmse_mm,
                    rpe_trans_rmse_mm: r.trans_rmse_mm,
                    rpe_rot_rmse_deg: r.rot_rmse_rad.to_degrees(),
                });
            }
        }
        est.clear();
        gt.clear();
    };
    for (i, f) in ds.frames.iter().enumerate() {
        if f.reset_before && i > 0 {
            flush(first, &mut est, &mut gt);
            first = i;
        }
        if let (Some(p), Some(g)) = (&f.predicted_pose, &f.pose) {
            est.push(Pose::from_f64(p.r, p.t_mm));
            gt.push(Pose::from_f64(g.r, g.t_mm));
        }
    }
    flush(first, &mut est, &mut gt);
    let longest = segments.iter().max_by_key(|s| s.poses).cloned();
    let m = depth.mean();
    Ok(Score {
        frames: ds.frames.len(),
        depth_frames: depth.frames(),
        depth_abs_rel: m.map(|m| m.abs_rel),
        depth_rmse_mm: m.map(|m| m.rmse),
        depth_sc_inv: m.map(|m| m.sc_inv),
        ate_rigid_mm: longest.as_ref().map(|s| s.ate_rigid_mm),
        ate_sim3_mm: longest.as_ref().map(|s| s.ate_sim3_mm),
        rpe_trans_rmse_mm: longest.as_ref().map(|s| s.rpe_trans_rmse_mm),
        rpe_rot_rmse_deg: longest.as_ref().map(|s| s.rpe_rot_rmse_deg),
        depth_per_frame: per_frame,
        depth_by_age,
        segments,
    })
}

/// The median of `v` (NaN when empty); sorts `v`.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Median predicted over median true depth, over the pixels where both are finite and positive.
fn median_ratio(pred_mm: &[f32], gt_mm: &[f32]) -> f64 {
    let (mut p, mut g): (Vec<f64>, Vec<f64>) = pred_mm
        .iter()
        .zip(gt_mm)
        .filter(|(p, g)| p.is_finite() && g.is_finite() && **p > 0.0 && **g > 0.0)
        .map(|(&p, &g)| (p as f64, g as f64))
        .unzip();
    median(&mut p) / median(&mut g)
}

/// The frames grouped by [`AGE_GROUPS`].
fn by_age(frames: &[FrameDepth]) -> Vec<AgeDepth> {
    AGE_GROUPS
        .iter()
        .filter_map(|&(lo, hi)| {
            let f: Vec<&FrameDepth> = frames.iter().filter(|f| f.age >= lo && f.age <= hi).collect();
            if f.is_empty() {
                return None;
            }
            let n = f.len() as f64;
            let mut scales: Vec<f64> = f.iter().map(|f| f.scale).collect();
            Some(AgeDepth {
                first_age: lo,
                last_age: (hi != usize::MAX).then_some(hi),
                frames: f.len(),
                abs_rel: f.iter().map(|f| f.abs_rel).sum::<f64>() / n,
                sc_inv: f.iter().map(|f| f.sc_inv).sum::<f64>() / n,
                scale: median(&mut scales),
            })
        })
        .collect()
}

/// The per-frame depth figures for a person (`score --per-frame`).
pub fn write_per_frame(out: &mut dyn std::io::Write, s: &Score) -> std::io::Result<()> {
    writeln!(out, "frame  age  abs-rel  sc-inv  scale")?;
    for f in &s.depth_per_frame {
        writeln!(out, "{:5} {:4}  {:.4}  {:.4}  {:.3}", f.frame, f.age, f.abs_rel, f.sc_inv, f.scale)?;
    }
    Ok(())
}

/// The score for a person.
pub fn write_score(out: &mut dyn std::io::Write, s: &Score) -> std::io::Result<()> {
    writeln!(out, "{} frames", s.frames)?;
    match (s.depth_abs_rel, s.depth_rmse_mm, s.depth_sc_inv) {
        (Some(a), Some(r), Some(sc)) => writeln!(
            out,
            "depth (mean over {} frames): abs-rel {a:.4}, RMSE {r:.2} mm, sc-inv {sc:.4}",
            s.depth_frames
        )?,
        _ => writeln!(out, "depth: not scored (no frame has both predicted and true depth)")?,
    }
    for a in &s.depth_by_age {
        let ages = match a.last_age {
            Some(l) if l == a.first_age => format!("{l}"),
            Some(l) => format!("{}-{l}", a.first_age),
            None => format!("{}+", a.first_age),
        };
        writeln!(
            out,
            "  {ages:>5} frames since a reset ({} frames): abs-rel {:.4}, sc-inv {:.4}, scale {:.3}",
            a.frames, a.abs_rel, a.sc_inv, a.scale
        )?;
    }
    if s.segments.is_empty() {
        writeln!(out, "trajectory: not scored (no segment of three frames with predicted and true poses)")?;
    }
    for g in &s.segments {
        writeln!(
            out,
            "segment from frame {} ({} poses): ATE {:.3} mm rigid, {:.3} mm with scale; RPE {:.4} mm, {:.4} deg",
            g.first_frame, g.poses, g.ate_rigid_mm, g.ate_sim3_mm, g.rpe_trans_rmse_mm, g.rpe_rot_rmse_deg
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(frame: usize, age: usize, abs_rel: f64, scale: f64) -> FrameDepth {
        FrameDepth { frame, age, abs_rel, sc_inv: abs_rel / 2.0, scale }
    }

    #[test]
    fn the_scale_is_the_ratio_of_the_medians_over_pixels_both_have() {
        let gt = [10.0, 20.0, 30.0, 0.0, 40.0, f32::NAN];
        let pred = [12.0, 24.0, 36.0, 99.0, f32::INFINITY, 5.0];
        assert!((median_ratio(&pred, &gt) - 1.2).abs() < 1e-12);
        let mut even = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(median(&mut even), 2.5);
        assert!(median_ratio(&[0.0], &[1.0]).is_nan());
    }

    #[test]
    fn frames_are_grouped_by_their_age() {
        let frames = [frame(0, 0, 0.3, 1.5), frame(1, 1, 0.2, 1.2), frame(2, 4, 0.1, 1.0), frame(3, 0, 0.5, 2.0), frame(9, 25, 0.05, 0.9)];
        let g = by_age(&frames);
        let firsts: Vec<_> = g.iter().map(|a| (a.first_age, a.last_age, a.frames)).collect();
        assert_eq!(firsts, [(0, Some(0), 2), (1, Some(4), 2), (20, None, 1)]);
        assert!((g[0].abs_rel - 0.4).abs() < 1e-12 && (g[0].scale - 1.75).abs() < 1e-12);
        assert!((g[1].sc_inv - 0.075).abs() < 1e-12 && (g[1].scale - 1.1).abs() < 1e-12);
    }
}
