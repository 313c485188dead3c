//! Pinhole intrinsics and rigid camera poses.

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

/// Normalises a quaternion `[x, y, z, w]`; `None` when its norm is zero or not finite.
pub(crate) fn normalize_quat(q: [f64; 4]) -> Option<[f64; 4]> {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if n > 0.0 && n.is_finite() {
        Some([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
    } else {
        None
    }
}

/// Spherical linear interpolation between unit quaternions `a` (at `f = 0`) and `b` (at `f = 1`)
/// along the shorter arc; the result is normalised.
pub(crate) fn slerp(a: [f64; 4], b: [f64; 4], f: f64) -> [f64; 4] {
    let dot: f64 = (0..4).map(|k| a[k] * b[k]).sum();
    let b = if dot < 0.0 {
        [-b[0], -b[1], -b[2], -b[3]]
    } else {
        b
    };
    // The angle between the two as 4-vectors, computed without acos' loss of precision near 1.
    let diff = ((0..4).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>()).sqrt();
    let sum = ((0..4).map(|k| (a[k] + b[k]).powi(2)).sum::<f64>()).sqrt();
    let theta = 2.0 * diff.atan2(sum);
    let s = theta.sin();
    let (wa, wb) = if s.abs() < 1e-12 {
        (1.0 - f, f)
    } else {
        (((1.0 - f) * theta).sin() / s, (f * theta).sin() / s)
    };
    let q = [
        wa * a[0] + wb * b[0],
        wa * a[1] + wb * b[1],
        wa * a[2] + wb * b[2],
        wa * a[3] + wb * b[3],
    ];
    normalize_quat(q).unwrap_or(a)
}

impl Pose {
    /// The identity: camera frame equals world frame.
    pub const IDENTITY: Pose = Pose {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t_mm: [0.0, 0.0, 0.0],
    };

    /// A pose from a rotation quaternion `q = [qx, qy, qz, qw]` (Hamilton convention, as in TUM
    /// files; normalised here, and a zero or non-finite `q` gives the identity rotation) and a
    /// translation in millimetres.
    pub fn from_quaternion(q: [f64; 4], t_mm: [f64; 3]) -> Pose {
        let Some([x, y, z, w]) = normalize_quat(q) else {
            return Pose {
                r: Pose::IDENTITY.r,
                t_mm,
            };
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
        Pose { r, t_mm }
    }

    /// The rotation as a unit quaternion `[qx, qy, qz, qw]` (Hamilton convention) with `qw >= 0`.
    pub fn to_quaternion(&self) -> [f64; 4] {
        let m = &self.r;
        let tr = m[0][0] + m[1][1] + m[2][2];
        // Shepperd's method: divide by the largest of the four candidates.
        let q = if tr > m[0][0] && tr > m[1][1] && tr > m[2][2] {
            let s = 2.0 * (1.0 + tr).max(0.0).sqrt();
            [
                (m[2][1] - m[1][2]) / s,
                (m[0][2] - m[2][0]) / s,
                (m[1][0] - m[0][1]) / s,
                0.25 * s,
            ]
        } else if m[0][0] >= m[1][1] && m[0][0] >= m[2][2] {
            let s = 2.0 * (1.0 + m[0][0] - m[1][1] - m[2][2]).max(0.0).sqrt();
            [
                0.25 * s,
                (m[0][1] + m[1][0]) / s,
                (m[0][2] + m[2][0]) / s,
                (m[2][1] - m[1][2]) / s,
            ]
        } else if m[1][1] >= m[2][2] {
            let s = 2.0 * (1.0 + m[1][1] - m[0][0] - m[2][2]).max(0.0).sqrt();
            [
                (m[0][1] + m[1][0]) / s,
                0.25 * s,
                (m[1][2] + m[2][1]) / s,
                (m[0][2] - m[2][0]) / s,
            ]
        } else {
            let s = 2.0 * (1.0 + m[2][2] - m[0][0] - m[1][1]).max(0.0).sqrt();
            [
                (m[0][2] + m[2][0]) / s,
                (m[1][2] + m[2][1]) / s,
                0.25 * s,
                (m[1][0] - m[0][1]) / s,
            ]
        };
        let q = normalize_quat(q).unwrap_or([0.0, 0.0, 0.0, 1.0]);
        if q[3] < 0.0 {
            [-q[0], -q[1], -q[2], -q[3]]
        } else {
            q
        }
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
        let r = &self.r;
        let t = &self.t_mm;
        [
            r[0][0] * p_mm[0] + r[0][1] * p_mm[1] + r[0][2] * p_mm[2] + t[0],
            r[1][0] * p_mm[0] + r[1][1] * p_mm[1] + r[1][2] * p_mm[2] + t[1],
            r[2][0] * p_mm[0] + r[2][1] * p_mm[1] + r[2][2] * p_mm[2] + t[2],
        ]
    }

    /// The inverse transform (world-to-camera when `self` is camera-to-world), translation in mm.
    pub fn inverse(&self) -> Pose {
        let r = &self.r;
        let rt = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let t = &self.t_mm;
        let ti = [
            -(rt[0][0] * t[0] + rt[0][1] * t[1] + rt[0][2] * t[2]),
            -(rt[1][0] * t[0] + rt[1][1] * t[1] + rt[1][2] * t[2]),
            -(rt[2][0] * t[0] + rt[2][1] * t[1] + rt[2][2] * t[2]),
        ];
        Pose { r: rt, t_mm: ti }
    }
}

/// Largest absolute element of `R^T R - I` and the determinant of `R`.
pub(crate) fn rigidity(r: &[[f64; 3]; 3]) -> (f64, f64) {
    let mut off = 0.0f64;
    for i in 0..3 {
        for j in 0..3 {
            let d: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
            let e = if i == j { d - 1.0 } else { d };
            off = off.max(e.abs());
        }
    }
    let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
    (off, det)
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
