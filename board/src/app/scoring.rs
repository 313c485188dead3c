//! Accuracy against the source's truth while the board runs: per-frame depth metrics and the
//! trajectory error of the current segment, both computed by [`dsn_runtime::metrics`].

use dsn_runtime::metrics::{ate, depth_metrics, Alignment, DepthMetrics, DepthMetricsMean};
use dsn_runtime::Pose;

/// Poses kept for the trajectory error (allocated once; later poses are not compared).
pub const MAX_TRACK: usize = 100_000;

/// The trajectory error of one segment.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackScore {
    /// ATE RMSE in mm after a rigid alignment, when at least 3 poses were paired.
    pub ate_rigid_mm: Option<f64>,
    /// ATE RMSE in mm after a similarity (scale) alignment, when at least 3 poses were paired.
    pub ate_sim3_mm: Option<f64>,
    /// Poses paired in the segment (0 when fewer than 3).
    pub frames: u64,
}

/// Depth metrics over the run and the pose pairs of the current segment (since the last state
/// reset). Storage is reserved up front; adding allocates nothing.
#[derive(Debug)]
pub struct Scoring {
    depth: DepthMetricsMean,
    est: Vec<Pose>,
    truth: Vec<Pose>,
}

impl Default for Scoring {
    fn default() -> Self {
        Scoring {
            depth: DepthMetricsMean::default(),
            est: Vec::with_capacity(MAX_TRACK),
            truth: Vec::with_capacity(MAX_TRACK),
        }
    }
}

impl Scoring {
    /// Starts a new trajectory segment (the recurrent state was reset): earlier poses are
    /// forgotten, the depth means are kept.
    pub fn restart_track(&mut self) {
        self.est.clear();
        self.truth.clear();
    }

    /// Compares a predicted depth map with the truth (both in mm, same size, row-major); adds
    /// the frame to the means and returns its abs-rel, or `None` when nothing comparable.
    pub fn add_depth(&mut self, predicted_mm: &[f32], truth_mm: &[f32]) -> Option<f32> {
        let m = depth_metrics(predicted_mm, truth_mm, None).ok()?;
        self.depth.add(&m);
        Some(m.abs_rel as f32)
    }

    /// Pairs an estimated camera-to-world pose with the true one (mm); beyond [`MAX_TRACK`]
    /// pairs, further ones are not kept.
    pub fn add_pose(&mut self, estimated: Pose, truth: Pose) {
        if self.est.len() < MAX_TRACK {
            self.est.push(estimated);
            self.truth.push(truth);
        }
    }

    /// The mean depth metrics over every compared frame, if any.
    pub fn depth_mean(&self) -> Option<DepthMetrics> {
        self.depth.mean()
    }

    /// Frames whose depth was compared.
    pub fn depth_frames(&self) -> u64 {
        self.depth.frames() as u64
    }

    /// The trajectory error of the current segment (none below 3 pose pairs).
    pub fn track(&self) -> TrackScore {
        if self.est.len() < 3 {
            return TrackScore::default();
        }
        TrackScore {
            ate_rigid_mm: ate(&self.est, &self.truth, Alignment::Rigid).ok().map(|a| a.rmse_mm),
            ate_sim3_mm: ate(&self.est, &self.truth, Alignment::Similarity).ok().map(|a| a.rmse_mm),
            frames: self.est.len() as u64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_segment_needs_three_poses_and_restarts_clear_it() {
        let mut s = Scoring::default();
        let i = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let p = |t: [f64; 3]| Pose::from_f64(i, t);
        s.add_pose(p([0.0, 0.0, 0.0]), p([0.0, 0.0, 0.0]));
        s.add_pose(p([10.0, 0.0, 0.0]), p([10.0, 0.0, 0.0]));
        assert_eq!(s.track(), TrackScore::default());
        s.add_pose(p([0.0, 10.0, 0.0]), p([0.0, 10.0, 0.0]));
        assert_eq!(s.track().frames, 3);
        s.add_pose(p([0.0, 0.0, 10.0]), p([0.0, 0.0, 10.0]));
        let t = s.track();
        assert_eq!(t.frames, 4);
        assert!(t.ate_rigid_mm.unwrap() < 1e-6 && t.ate_sim3_mm.unwrap() < 1e-6, "{t:?}");
        s.restart_track();
        assert_eq!(s.track().frames, 0);
    }

    #[test]
    fn depth_means_count_compared_frames() {
        let mut s = Scoring::default();
        assert!(s.depth_mean().is_none());
        let a = s.add_depth(&[10.0, 20.0], &[10.0, 20.0]).unwrap();
        assert!(a.abs() < 1e-6);
        assert_eq!(s.depth_frames(), 1);
        assert!(s.add_depth(&[10.0], &[0.0]).is_none());
        assert_eq!(s.depth_frames(), 1);
    }
}
