//! Pinhole intrinsics and rigid camera poses.
//!
//! The rotation maths (quaternions, Shepperd's method, slerp, inverses) is `dsn_runtime::se3`'s,
//! the workspace's one copy: this crate is `std` and may depend on the `no_std` runtime, which
//! depends on nothing of this crate's.

use dsn_runtime::se3::{self, Rigid64};

/// Pinhole intrinsics in pixels, OpenCV convention (pixel centres at integer coordinates).
///
/// Pixel `(u, v)` (column, row) has its centre at `(u, v)`; the ray through it is
/// `((u - cx) / fx, (v - cy) / fy, 1)` in the camera frame (x right, y down, z forward). The values
/// hold at the sequence's image size ([`crate::Dataset::width`] x [`crate::Dataset::height`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, in pixels.
    pub fx: f64,
    /// Focal length along y, in pixels.
    pub fy: f64,
    /// Principal point column, in pixels.
    pub cx: f64,
    /// Principal point row, in pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// Horizontal field of view in degrees, edge to edge across an image `width` pixels wide (from
    /// the left edge of column 0, at `u = -0.5`, to the right edge of the last column).
    pub fn hfov_deg(&self, width: u32) -> f64 {
        let w = width as f64;
        ((self.cx + 0.5) / self.fx).atan().to_degrees()
            + ((w - 0.5 - self.cx) / self.fx).atan().to_degrees()
    }

    /// Vertical field of view in degrees, edge to edge across an image `height` pixels high.
    pub fn vfov_deg(&self, height: u32) -> f64 {
        let h = height as f64;
        ((self.cy + 0.5) / self.fy).atan().to_degrees()
            + ((h - 0.5 - self.cy) / self.fy).atan().to_degrees()
    }

    /// Whether every value is finite and the focal lengths are positive.
    pub fn is_valid(&self) -> bool {
        self.fx.is_finite()
            && self.fy.is_finite()
            && self.cx.is_finite()
            && self.cy.is_finite()
            && self.fx > 0.0
            && self.fy > 0.0
    }
}

/// Camera-to-world rigid pose, OpenCV camera axes (x right, y down, z forward), translation in mm.
///
/// A point `p` in the camera frame (mm) is at `r * p + t_mm` in the world frame (mm). `r` is a
/// rotation matrix (orthonormal, determinant +1), row-major: `r[i][j]` is row `i`, column `j`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation matrix, camera-to-world, row-major (dimensionless).
    pub r: [[f64; 3]; 3],
    /// Position of the camera's optical centre in the world frame, millimetres.
    pub t_mm: [f64; 3],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

/// Spherical linear interpolation between unit quaternions `a` (at `f = 0`) and `b` (at `f = 1`),
/// `[qx, qy, qz, qw]` each, along the shorter arc; the result is normalised (`a` itself when that
/// fails). [`dsn_runtime::se3::quat_slerp`].
pub(crate) fn slerp(a: [f64; 4], b: [f64; 4], f: f64) -> [f64; 4] {
    se3::quat_slerp(a, b, f).unwrap_or(a)
}

impl Pose {
    /// The identity: camera frame equals world frame.
    pub const IDENTITY: Pose = Pose {
        r: se3::MAT3_IDENTITY,
        t_mm: [0.0, 0.0, 0.0],
    };

    /// The same transform as the `f64` rigid transform of the workspace's rotation maths
    /// ([`dsn_runtime::Rigid64`], translation in mm).
    pub fn rigid(&self) -> Rigid64 {
        Rigid64 {
            r: self.r,
            t: self.t_mm,
        }
    }

    /// From a [`dsn_runtime::Rigid64`] (camera-to-world, translation in mm).
    pub fn from_rigid(g: Rigid64) -> Pose {
        Pose { r: g.r, t_mm: g.t }
    }

    /// A pose from a rotation quaternion `q = [qx, qy, qz, qw]` (Hamilton convention, as in TUM
    /// files; normalised here, and a zero or non-finite `q` gives the identity rotation) and a
    /// translation in millimetres ([`dsn_runtime::Rigid64::from_quaternion`]).
    pub fn from_quaternion(q: [f64; 4], t_mm: [f64; 3]) -> Pose {
        Pose::from_rigid(Rigid64::from_quaternion(q, t_mm))
    }

    /// The rotation as a unit quaternion `[qx, qy, qz, qw]` (Hamilton convention) with `qw >= 0`
    /// (Shepperd's method, [`dsn_runtime::se3::matrix_to_quat`]).
    pub fn to_quaternion(&self) -> [f64; 4] {
        se3::matrix_to_quat(&self.r)
    }

    /// The 4x4 homogeneous camera-to-world matrix, row-major, translation in mm in the last column
    /// and `[0, 0, 0, 1]` as the last row.
    pub fn matrix(&self) -> [[f64; 4]; 4] {
        let r = &self.r;
        let t = &self.t_mm;
        [
            [r[0][0], r[0][1], r[0][2], t[0]],
            [r[1][0], r[1][1], r[1][2], t[1]],
            [r[2][0], r[2][1], r[2][2], t[2]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// Maps a point from the camera frame to the world frame (both in mm).
    pub fn transform_point(&self, p_mm: [f64; 3]) -> [f64; 3] {
        self.rigid().transform_point(p_mm)
    }

    /// The inverse transform (world-to-camera when `self` is camera-to-world), translation in mm.
    pub fn inverse(&self) -> Pose {
        Pose::from_rigid(self.rigid().inverse())
    }
}

/// Largest absolute element of `R^T R - I` and the determinant of `R`.
pub(crate) fn rigidity(r: &[[f64; 3]; 3]) -> (f64, f64) {
    let g = Rigid64 { r: *r, t: [0.0; 3] };
    (g.orthonormality_error(), g.determinant())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_round_trip() {
        for q in [
            [0.0, 0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.1, -0.7, 0.3, 0.2],
            [0.5, 0.5, -0.5, -0.5],
        ] {
            let p = Pose::from_quaternion(q, [1.0, 2.0, 3.0]);
            let (off, det) = rigidity(&p.r);
            assert!(off < 1e-12 && (det - 1.0).abs() < 1e-12);
            let back = Pose::from_quaternion(p.to_quaternion(), p.t_mm);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((back.r[i][j] - p.r[i][j]).abs() < 1e-12);
                }
            }
            assert!(p.to_quaternion()[3] >= 0.0);
        }
    }

    #[test]
    fn slerp_halfway_about_z() {
        let a = [0.0, 0.0, 0.0, 1.0];
        let h = 0.5f64; // half of a 1 rad turn about z
        let b = [0.0, 0.0, h.sin(), h.cos()];
        let m = slerp(a, b, 0.5);
        assert!((m[2] - 0.25f64.sin()).abs() < 1e-15);
        assert!((m[3] - 0.25f64.cos()).abs() < 1e-15);
        // The shorter arc is taken when the second is given with the other sign.
        let m2 = slerp(a, [0.0, 0.0, -h.sin(), -h.cos()], 0.5);
        assert!((m2[2] - m[2]).abs() < 1e-15 && (m2[3] - m[3]).abs() < 1e-15);
    }

    #[test]
    fn inverse_and_fov() {
        let p = Pose::from_quaternion([0.2, 0.1, -0.3, 0.9], [10.0, -5.0, 2.0]);
        let x = [1.0, 2.0, 3.0];
        let y = p.inverse().transform_point(p.transform_point(x));
        for k in 0..3 {
            assert!((x[k] - y[k]).abs() < 1e-12);
        }
        let k = Intrinsics {
            fx: 320.0,
            fy: 320.0,
            cx: 319.5,
            cy: 239.5,
        };
        assert!((k.hfov_deg(640) - 90.0).abs() < 1e-12);
        assert!(k.is_valid());
    }
}
