//! Rigid camera poses: a unit quaternion and a translation in millimetres.

/// A rigid transform `p' = R p + t`: a rotation (unit quaternion, `[qx, qy, qz, qw]`, Hamilton
/// convention) and a translation in millimetres.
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

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn qnormalize(q: [f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 && n.is_finite() {
        // Keep qw >= 0 so that each rotation has one written form.
        let s = if q[3] < 0.0 { -1.0 / n } else { 1.0 / n };
        [q[0] * s, q[1] * s, q[2] * s, q[3] * s]
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        q: [0.0, 0.0, 0.0, 1.0],
        t: [0.0, 0.0, 0.0],
    };

    /// A pose from a quaternion `[qx, qy, qz, qw]` (normalised here) and a translation in mm.
    pub fn new(q: [f64; 4], t: [f64; 3]) -> Self {
        Pose {
            q: qnormalize(q),
            t,
        }
    }

    /// A pure rotation of `angle` radians about `axis` (any non-zero length).
    pub fn from_axis_angle(axis: [f64; 3], angle: f64) -> Self {
        let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        if n == 0.0 || !n.is_finite() {
            return Pose::IDENTITY;
        }
        let h = 0.5 * angle;
        let s = libm::sin(h) / n;
        Pose::new(
            [axis[0] * s, axis[1] * s, axis[2] * s, libm::cos(h)],
            [0.0; 3],
        )
    }

    /// A pose from a row-major 3x3 rotation matrix (orthonormal, det +1) and a translation in mm.
    pub fn from_matrix(m: [[f64; 3]; 3], t: [f64; 3]) -> Self {
        // Shepperd's method: pick the largest diagonal combination for stability.
        let tr = m[0][0] + m[1][1] + m[2][2];
        let q = if tr > 0.0 {
            let s = (tr + 1.0).sqrt() * 2.0;
            [
                (m[2][1] - m[1][2]) / s,
                (m[0][2] - m[2][0]) / s,
                (m[1][0] - m[0][1]) / s,
                0.25 * s,
            ]
        } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
            let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
            [
                0.25 * s,
                (m[0][1] + m[1][0]) / s,
                (m[0][2] + m[2][0]) / s,
                (m[2][1] - m[1][2]) / s,
            ]
        } else if m[1][1] > m[2][2] {
            let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
            [
                (m[0][1] + m[1][0]) / s,
                0.25 * s,
                (m[1][2] + m[2][1]) / s,
                (m[0][2] - m[2][0]) / s,
            ]
        } else {
            let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
            [
                (m[0][2] + m[2][0]) / s,
                (m[1][2] + m[2][1]) / s,
                0.25 * s,
                (m[1][0] - m[0][1]) / s,
            ]
        };
        Pose::new(q, t)
    }

    /// The rotation as a row-major 3x3 matrix. For a camera-to-world pose its columns are the
    /// camera's x, y and z axes in world coordinates.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let [x, y, z, w] = self.q;
        [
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
        ]
    }

    /// Rotates a vector (no translation).
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let m = self.matrix();
        [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ]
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
        Pose::new(qmul(self.q, other.q), t)
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        let qi = [-self.q[0], -self.q[1], -self.q[2], self.q[3]];
        let inv_r = Pose { q: qi, t: [0.0; 3] };
        let t = inv_r.rotate(self.t);
        Pose::new(qi, [-t[0], -t[1], -t[2]])
    }

    /// The motion from `self` to `next` expressed in `self`'s frame: `self^-1 * next`.
    pub fn relative_to(&self, next: &Pose) -> Pose {
        self.inverse().compose(next)
    }

    /// Rotation angle of this transform in radians, in [0, pi].
    pub fn angle(&self) -> f64 {
        let v = (self.q[0] * self.q[0] + self.q[1] * self.q[1] + self.q[2] * self.q[2]).sqrt();
        2.0 * libm::atan2(v, self.q[3].abs())
    }

    /// Length of the translation in millimetres.
    pub fn translation_norm(&self) -> f64 {
        (self.t[0] * self.t[0] + self.t[1] * self.t[1] + self.t[2] * self.t[2]).sqrt()
    }

    /// Interpolates between `self` (`a = 0`) and `other` (`a = 1`): normalised linear blend of the
    /// quaternions (shortest arc) and linear translation. For the small steps of a motion-blur
    /// exposure this equals slerp to well below a micro-radian.
    pub fn lerp(&self, other: &Pose, a: f64) -> Pose {
        let d = self.q[0] * other.q[0]
            + self.q[1] * other.q[1]
            + self.q[2] * other.q[2]
            + self.q[3] * other.q[3];
        let sgn = if d < 0.0 { -1.0 } else { 1.0 };
        let mut q = [0.0; 4];
        for (k, qk) in q.iter_mut().enumerate() {
            *qk = self.q[k] * (1.0 - a) + sgn * other.q[k] * a;
        }
        let mut t = [0.0; 3];
        for (k, tk) in t.iter_mut().enumerate() {
            *tk = self.t[k] * (1.0 - a) + other.t[k] * a;
        }
        Pose::new(q, t)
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
