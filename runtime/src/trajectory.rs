//! The integrated camera trajectory and a bounded history of it.

use heapless::HistoryBuffer;

use crate::se3::Pose;

/// The camera's pose in the world frame, integrated from per-frame relative poses.
///
/// The world frame is the camera frame of the first frame after the last reset (a new *segment*);
/// units mm and radians, OpenCV axes. After each step the rotation is re-orthonormalised
/// ([`Pose::orthonormalized`]) so that rounding does not accumulate into a non-rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trajectory {
    world_cur: Pose,
    steps: u32,
    segment: u32,
}

impl Default for Trajectory {
    fn default() -> Self {
        Trajectory::new()
    }
}

impl Trajectory {
    /// At the identity, segment 0, no steps.
    pub const fn new() -> Self {
        Trajectory {
            world_cur: Pose::IDENTITY,
            steps: 0,
            segment: 0,
        }
    }

    /// Integrates one relative pose `T_prev_cur`: `T_world_cur = T_world_prev * T_prev_cur`, then
    /// re-orthonormalises. A non-finite relative pose is ignored (counted as the identity).
    /// Returns the new `T_world_cur`.
    pub fn step(&mut self, prev_cur: &Pose) -> Pose {
        if prev_cur.is_finite() {
            let next = self.world_cur.compose(prev_cur).orthonormalized();
            if next.is_finite() {
                self.world_cur = next;
            }
        }
        self.steps = self.steps.wrapping_add(1);
        self.world_cur
    }

    /// Starts a new segment: back to the identity, the segment counter advances.
    pub fn restart(&mut self) {
        self.world_cur = Pose::IDENTITY;
        self.steps = 0;
        self.segment = self.segment.wrapping_add(1);
    }

    /// `T_world_cur` (mm, OpenCV axes).
    pub fn pose(&self) -> Pose {
        self.world_cur
    }

    /// Steps integrated in the current segment.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The segment counter: 0 for the first, +1 at each restart.
    pub fn segment(&self) -> u32 {
        self.segment
    }

    /// Puts a trajectory back to a saved state (see [`crate::Pipeline::restore`]).
    pub(crate) fn set(&mut self, world_cur: Pose, steps: u32, segment: u32) {
        self.world_cur = world_cur;
        self.steps = steps;
        self.segment = segment;
    }
}

/// One entry of the pose history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseRecord {
    /// The pipeline's frame counter (frames processed since construction, 0-based).
    pub frame: u32,
    /// The capture sequence number, if the frame carried one.
    pub sequence: Option<u32>,
    /// The capture time in microseconds, if the frame carried one.
    pub timestamp_us: Option<u64>,
    /// The trajectory segment (see [`Trajectory::segment`]).
    pub segment: u32,
    /// `T_world_cur` after this frame (mm, OpenCV axes).
    pub world: Pose,
}

/// The last `N` poses, oldest dropped first. No allocation: `N` records live inline.
#[derive(Clone, Debug)]
pub struct PoseHistory<const N: usize> {
    buf: HistoryBuffer<PoseRecord, N>,
}

impl<const N: usize> Default for PoseHistory<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> PoseHistory<N> {
    /// Empty.
    pub const fn new() -> Self {
        PoseHistory {
            buf: HistoryBuffer::new(),
        }
    }

    /// Appends a record, dropping the oldest when `N` are held.
    pub fn push(&mut self, r: PoseRecord) {
        self.buf.write(r);
    }

    /// Records held (at most `N`).
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// Whether no record is held.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// The capacity `N`.
    pub fn capacity(&self) -> usize {
        N
    }

    /// The newest record.
    pub fn latest(&self) -> Option<&PoseRecord> {
        self.buf.recent()
    }

    /// Records from oldest to newest.
    pub fn iter(&self) -> impl Iterator<Item = &PoseRecord> + '_ {
        self.buf.oldest_ordered()
    }

    /// Forgets every record.
    pub fn clear(&mut self) {
        self.buf.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn ten_thousand_steps_stay_a_rotation_and_track_a_double_reference() {
        // A fixed, awkward relative motion (all three axes), integrated 10,000 times in f32 with
        // re-orthonormalisation, against the same product computed in f64 from the same matrix.
        let rel = Pose::from_euler(0.0123, -0.0371, 0.0517, [0.31, -0.12, 0.57]);
        let mut traj = Trajectory::new();
        let mut r64 = [[1.0f64, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let mut t64 = [0.0f64; 3];
        let a: [[f64; 3]; 3] = rel.r.map(|row| row.map(f64::from));
        let at: [f64; 3] = rel.t.map(f64::from);
        let mut worst_orth = 0.0f32;
        for _ in 0..10_000 {
            let p = traj.step(&rel);
            worst_orth = worst_orth.max(p.orthonormality_error());
            let mut nr = [[0.0f64; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    nr[i][j] = (0..3).map(|k| r64[i][k] * a[k][j]).sum();
                }
                t64[i] += (0..3).map(|k| r64[i][k] * at[k]).sum::<f64>();
            }
            r64 = nr;
        }
        let p = traj.pose();
        assert_eq!(traj.steps(), 10_000);
        assert!(worst_orth < 2e-6, "orthonormality error {worst_orth}");
        assert!((p.determinant() - 1.0).abs() < 2e-6);
        // The f64 reference is not re-orthonormalised but drifts far less; the f32 path stays
        // within a few milliradians after 10,000 steps.
        let mut err = 0.0f64;
        for i in 0..3 {
            for j in 0..3 {
                err = err.max((f64::from(p.r[i][j]) - r64[i][j]).abs());
            }
        }
        assert!(err < 5e-3, "rotation drift {err}");
        let tn = libm::sqrt(t64.iter().map(|v| v * v).sum::<f64>());
        let dt = libm::sqrt(
            (0..3)
                .map(|i| (f64::from(p.t[i]) - t64[i]).powi(2))
                .sum::<f64>(),
        );
        assert!(dt < 1e-2 * tn.max(1.0), "translation drift {dt} of {tn}");
    }

    #[test]
    fn without_orthonormalisation_the_product_drifts() {
        // The control for the test above: plain f32 products lose orthonormality measurably.
        let rel = Pose::from_euler(0.0123, -0.0371, 0.0517, [0.0; 3]);
        let mut p = Pose::IDENTITY;
        for _ in 0..10_000 {
            p = p.compose(&rel);
        }
        let mut q = Trajectory::new();
        for _ in 0..10_000 {
            q.step(&rel);
        }
        assert!(p.orthonormality_error() > q.pose().orthonormality_error());
    }

    #[test]
    fn restart_and_bad_steps() {
        let mut t = Trajectory::new();
        t.step(&Pose::from_euler(0.1, 0.0, 0.0, [1.0, 0.0, 0.0]));
        let before = t.pose();
        let mut bad = Pose::IDENTITY;
        bad.t[0] = f32::INFINITY;
        assert_eq!(t.step(&bad), before);
        t.restart();
        assert_eq!(t.pose(), Pose::IDENTITY);
        assert_eq!(t.segment(), 1);
        assert_eq!(t.steps(), 0);
    }

    #[test]
    fn history_is_bounded_and_ordered() {
        let mut h = PoseHistory::<4>::new();
        assert!(h.is_empty());
        for i in 0..10u32 {
            h.push(PoseRecord {
                frame: i,
                sequence: Some(i * 2),
                timestamp_us: None,
                segment: 0,
                world: Pose::IDENTITY,
            });
        }
        assert_eq!(h.len(), 4);
        assert_eq!(h.capacity(), 4);
        let frames: heapless::Vec<u32, 4> = h.iter().map(|r| r.frame).collect();
        assert_eq!(&frames[..], &[6, 7, 8, 9]);
        assert_eq!(h.latest().unwrap().frame, 9);
        h.clear();
        assert!(h.latest().is_none());
    }
}
