//! Rigid camera poses: a unit quaternion and a translation in millimetres.
//!
//! The rotation maths is `dsn_runtime::se3`'s (the workspace's one copy); this type keeps the
//! simulator's quaternion form, whose bits the renderer's output depends on, and
//! [`Pose::to_runtime`] is the one conversion to the frame pipeline's pose.

use dsn_runtime::se3::{self, Rigid64};

/// A rigid transform `p' = R p + t`: a rotation (unit quaternion, `[qx, qy, qz, qw]`, Hamilton
/// convention, `qw >= 0`) and a translation in millimetres.
///
/// Camera poses in this crate are camera-to-world: `transform_point` maps a point from the camera
/// frame (OpenCV: x right, y down, z forward, mm) to the world frame (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation as a unit quaternion `[qx, qy, qz, qw]` (dimensionless).
    pub q: [f64; 4],
    /// Translation in millimetres.
    pub t: [f64; 3],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        q: se3::QUAT_IDENTITY,
        t: [0.0, 0.0, 0.0],
    };

    /// A pose from a quaternion `[qx, qy, qz, qw]` (normalised here to unit length and `qw >= 0`;
    /// a zero or non-finite one gives the identity rotation) and a translation in mm.
    pub fn new(q: [f64; 4], t: [f64; 3]) -> Self {
        Pose {
            q: se3::quat_normalize(q).unwrap_or(se3::QUAT_IDENTITY),
            t,
        }
    }

    /// A pure rotation of `angle` radians about `axis` (any non-zero length).
    pub fn from_axis_angle(axis: [f64; 3], angle: f64) -> Self {
        Pose {
            q: se3::quat_from_axis_angle(axis, angle),
            t: [0.0; 3],
        }
    }

    /// A pose from a row-major 3x3 rotation matrix (orthonormal, det +1) and a translation in mm
    /// (Shepperd's method, [`se3::matrix_to_quat`]).
    pub fn from_matrix(m: [[f64; 3]; 3], t: [f64; 3]) -> Self {
        Pose {
            q: se3::matrix_to_quat(&m),
            t,
        }
    }

    /// The rotation as a row-major 3x3 matrix. For a camera-to-world pose its columns are the
    /// camera's x, y and z axes in world coordinates.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        se3::quat_to_matrix(self.q)
    }

    /// The same camera-to-world pose as the frame pipeline's [`dsn_runtime::Pose`] (rotation
    /// matrix and translation in mm, `f32`): the quaternion normalised, turned into a matrix in
    /// `f64` ([`Rigid64::from_quaternion`]) and each value rounded once to `f32`
    /// ([`dsn_runtime::Pose::from_f64`]).
    ///
    /// This is the one conversion from the simulator's poses. It is the route a reader of a
    /// written sequence takes too (`dsn_dataset` reads the exact quaternion from
    /// `groundtruth.txt` into a [`Rigid64::from_quaternion`] and rounds it the same way), so a live
    /// simulator and its sequence on disk give the pipeline the same bits. It lives here, in the
    /// crate that owns the quaternion form, because `dsn-sim` depends on `dsn-runtime` (for its
    /// maths) and not the other way round: `dsn-runtime` only dev-depends on `dsn-sim`, for its
    /// integration tests, which link the same `dsn-runtime` library as this crate.
    pub fn to_runtime(&self) -> dsn_runtime::Pose {
        let g = Rigid64::from_quaternion(self.q, self.t);
        dsn_runtime::Pose::from_f64(g.r, g.t)
    }

    /// Rotates a vector (no translation).
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        se3::mat_vec(&self.matrix(), &v)
    }

    /// Applies the transform to a point (mm).
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        [r[0] + self.t[0], r[1] + self.t[1], r[2] + self.t[2]]
    }

    /// `self * other`: first `other`, then `self`. With camera-to-world poses,
    /// `world_from_a.compose(&a_from_b)` is `world_from_b`.
    pub fn compose(&self, other: &Pose) -> Pose {
        let t = self.transform_point(other.t);
        Pose::new(se3::quat_mul(self.q, other.q), t)
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        let qi = [-self.q[0], -self.q[1], -self.q[2], self.q[3]];
        let t = se3::mat_vec(&se3::quat_to_matrix(qi), &self.t);
        Pose::new(qi, [-t[0], -t[1], -t[2]])
    }

    /// The motion from `self` to `next` expressed in `self`'s frame: `self^-1 * next`.
    pub fn relative_to(&self, next: &Pose) -> Pose {
        self.inverse().compose(next)
    }

    /// Rotation angle of this transform in radians, in [0, pi].
    pub fn angle(&self) -> f64 {
        se3::quat_angle(self.q)
    }

    /// Length of the translation in millimetres.
    pub fn translation_norm(&self) -> f64 {
        se3::norm3(&self.t)
    }

    /// Interpolates between `self` (`a = 0`) and `other` (`a = 1`): normalised linear blend of the
    /// quaternions (shortest arc, [`se3::quat_nlerp`]; the identity rotation if that fails) and
    /// linear translation. For the small steps of a motion-blur exposure this equals slerp to well
    /// below a micro-radian.
    pub fn lerp(&self, other: &Pose, a: f64) -> Pose {
        let mut t = [0.0; 3];
        for (k, tk) in t.iter_mut().enumerate() {
            *tk = self.t[k] * (1.0 - a) + other.t[k] * a;
        }
        Pose {
            q: se3::quat_nlerp(self.q, other.q, a).unwrap_or(se3::QUAT_IDENTITY),
            t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
    }

    #[test]
    fn axis_angle_rotates_as_expected() {
        let p = Pose::from_axis_angle([0.0, 0.0, 1.0], core::f64::consts::FRAC_PI_2);
        assert!(close(p.rotate([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-12));
        assert!((p.angle() - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn matrix_round_trip() {
        let p = Pose::from_axis_angle([0.3, -1.0, 2.0], 2.9)
            .compose(&Pose::new([0.0, 0.0, 0.0, 1.0], [1.0, 2.0, 3.0]));
        let back = Pose::from_matrix(p.matrix(), p.t);
        for k in 0..4 {
            assert!((back.q[k] - p.q[k]).abs() < 1e-12);
        }
    }
}
