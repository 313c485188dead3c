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
    for i in 0..ds.frames.len() {
        let (Some(p), Some(g)) = (
            ds.load_predicted_depth_mm(i).map_err(|e| e.to_string())?,
            ds.load_depth_mm(i).map_err(|e| e.to_string())?,
        ) else {
            continue;
        };
        if let Ok(m) = depth_metrics(&p, &g, None) {
            depth.add(&m);
        }
    }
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
        segments,
    })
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
