//! Rigid transforms (SE(3)) in `f32`: a rotation matrix and a translation in millimetres.
//!
//! Camera frames are OpenCV's: x right, y down, z forward (depth). A [`Pose`] `T_a_b` maps a point
//! expressed in frame b into frame a: `p_a = R * p_b + t`. Composition is `T_a_c = T_a_b * T_b_c`
//! ([`Pose::compose`]). The network reports `T_prev_cur`, so the trajectory integrates
//! `T_world_cur = T_world_prev * T_prev_cur`.
//!
//! Transcendentals go through `libm`, so results are the same bits on every target.

/// A rigid transform: rotation `r` (row-major 3x3, orthonormal, det +1) and translation `t` (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation matrix, row-major: `r[row][col]`.
    pub r: [[f32; 3]; 3],
    /// Translation, millimetres.
    pub t: [f32; 3],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn normalized(a: [f32; 3]) -> [f32; 3] {
    let n = libm::sqrtf(dot(a, a));
    if n > 0.0 && n.is_finite() {
        scale(a, 1.0 / n)
    } else {
        a
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0, 0.0, 0.0],
    };

    /// From Euler angles in radians with `R = Rz(rz) * Ry(ry) * Rx(rx)` (x applied first) and a
    /// translation in mm. This is the network's pose convention.
    pub fn from_euler(rx: f32, ry: f32, rz: f32, t: [f32; 3]) -> Pose {
        let (sx, cx) = (libm::sinf(rx), libm::cosf(rx));
        let (sy, cy) = (libm::sinf(ry), libm::cosf(ry));
        let (sz, cz) = (libm::sinf(rz), libm::cosf(rz));
        Pose {
            r: [
                [cy * cz, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                [cy * sz, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                [-sy, cy * sx, cy * cx],
            ],
            t,
        }
    }

    /// From the network's six outputs `[rx, ry, rz, tx, ty, tz]` (radians, mm), see
    /// [`Pose::from_euler`]. Non-finite inputs give the identity.
    pub fn from_network(p: [f32; 6]) -> Pose {
        if p.iter().any(|v| !v.is_finite()) {
            return Pose::IDENTITY;
        }
        Pose::from_euler(p[0], p[1], p[2], [p[3], p[4], p[5]])
    }

    /// Euler angles `[rx, ry, rz]` in radians such that `R = Rz * Ry * Rx`, with ry in
    /// [-pi/2, pi/2] and rx, rz in (-pi, pi].
    pub fn euler(&self) -> [f32; 3] {
        let r = &self.r;
        let ry = libm::asinf((-r[2][0]).clamp(-1.0, 1.0));
        let rx = libm::atan2f(r[2][1], r[2][2]);
        let rz = libm::atan2f(r[1][0], r[0][0]);
        [rx, ry, rz]
    }

    /// From a rotation matrix and a translation (mm) held in `f64` (a file's, a dataset reader's),
    /// each value rounded to the nearest `f32`. ([`crate::metrics::Rigid64`] converts back,
    /// exactly.)
    pub fn from_f64(r: [[f64; 3]; 3], t: [f64; 3]) -> Pose {
        Pose {
            r: r.map(|row| row.map(|v| v as f32)),
            t: t.map(|v| v as f32),
        }
    }

    /// From a unit quaternion `[qx, qy, qz, qw]` (normalised here; TUM's order) and a translation
    /// in mm. A zero quaternion gives the identity rotation.
    pub fn from_quaternion(q: [f32; 4], t: [f32; 3]) -> Pose {
        let n = libm::sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        if !(n > 0.0 && n.is_finite()) {
            return Pose {
                r: Pose::IDENTITY.r,
                t,
            };
        }
        let (x, y, z, w) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
        Pose {
            r: [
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
            ],
            t,
        }
    }

    /// The rotation as a unit quaternion `[qx, qy, qz, qw]` with `qw >= 0` (TUM's order).
    pub fn quaternion(&self) -> [f32; 4] {
        let r = &self.r;
        let tr = r[0][0] + r[1][1] + r[2][2];
        let q = if tr > 0.0 {
            let s = libm::sqrtf(tr + 1.0) * 2.0;
            [
                (r[2][1] - r[1][2]) / s,
                (r[0][2] - r[2][0]) / s,
                (r[1][0] - r[0][1]) / s,
                0.25 * s,
            ]
        } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
            let s = libm::sqrtf(1.0 + r[0][0] - r[1][1] - r[2][2]) * 2.0;
            [
                0.25 * s,
                (r[0][1] + r[1][0]) / s,
                (r[0][2] + r[2][0]) / s,
                (r[2][1] - r[1][2]) / s,
            ]
        } else if r[1][1] > r[2][2] {
            let s = libm::sqrtf(1.0 + r[1][1] - r[0][0] - r[2][2]) * 2.0;
            [
                (r[0][1] + r[1][0]) / s,
                0.25 * s,
                (r[1][2] + r[2][1]) / s,
                (r[0][2] - r[2][0]) / s,
            ]
        } else {
            let s = libm::sqrtf(1.0 + r[2][2] - r[0][0] - r[1][1]) * 2.0;
            [
                (r[0][2] + r[2][0]) / s,
                (r[1][2] + r[2][1]) / s,
                0.25 * s,
                (r[1][0] - r[0][1]) / s,
            ]
        };
        if q[3] < 0.0 {
            q.map(|v| -v)
        } else {
            q
        }
    }

    /// `self * other`: apply `other` first, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        let a = &self.r;
        let b = &other.r;
        let mut r = [[0.0f32; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
            }
        }
        let rt = self.rotate(other.t);
        Pose {
            r,
            t: [rt[0] + self.t[0], rt[1] + self.t[1], rt[2] + self.t[2]],
        }
    }

    /// The inverse transform: `R^T`, `-R^T t`.
    pub fn inverse(&self) -> Pose {
        let r = &self.r;
        let rt = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let t = self.t;
        Pose {
            r: rt,
            t: [
                -(rt[0][0] * t[0] + rt[0][1] * t[1] + rt[0][2] * t[2]),
                -(rt[1][0] * t[0] + rt[1][1] * t[1] + rt[1][2] * t[2]),
                -(rt[2][0] * t[0] + rt[2][1] * t[1] + rt[2][2] * t[2]),
            ],
        }
    }

    /// `R * v` (a direction, no translation).
    pub fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        [dot(self.r[0], v), dot(self.r[1], v), dot(self.r[2], v)]
    }

    /// `R * p + t` (a point, mm).
    pub fn transform_point(&self, p: [f32; 3]) -> [f32; 3] {
        let v = self.rotate(p);
        [v[0] + self.t[0], v[1] + self.t[1], v[2] + self.t[2]]
    }

    /// The rotation's angle in radians, in [0, pi].
    pub fn rotation_angle(&self) -> f32 {
        let c = 0.5 * (self.r[0][0] + self.r[1][1] + self.r[2][2] - 1.0);
        libm::acosf(c.clamp(-1.0, 1.0))
    }

    /// Length of the translation, mm.
    pub fn translation_norm(&self) -> f32 {
        libm::sqrtf(dot(self.t, self.t))
    }

    /// The largest element of `|R^T R - I|`: 0 for an exact rotation.
    pub fn orthonormality_error(&self) -> f32 {
        let mut worst = 0.0f32;
        for i in 0..3 {
            for j in 0..3 {
                let c = [self.r[0][i], self.r[1][i], self.r[2][i]];
                let d = [self.r[0][j], self.r[1][j], self.r[2][j]];
                let want = if i == j { 1.0 } else { 0.0 };
                worst = worst.max((dot(c, d) - want).abs());
            }
        }
        worst
    }

    /// Determinant of `R` (+1 for a rotation).
    pub fn determinant(&self) -> f32 {
        dot(self.r[0], cross(self.r[1], self.r[2]))
    }

    /// The nearest-in-practice rotation: rows 0 and 1 share their non-orthogonality equally
    /// (`x' = x - e/2 y`, `y' = y - e/2 x`, `e = x . y`), row 2 is `x' x y'`, each row is then
    /// normalised. Exact for an already orthonormal matrix up to one rounding; translation unchanged.
    pub fn orthonormalized(&self) -> Pose {
        let x = self.r[0];
        let y = self.r[1];
        let e = dot(x, y);
        let x2 = normalized(sub(x, scale(y, 0.5 * e)));
        let y2 = normalized(sub(y, scale(x, 0.5 * e)));
        let z2 = normalized(cross(x2, y2));
        Pose {
            r: [x2, y2, z2],
            t: self.t,
        }
    }

    /// Whether every element is finite.
    pub fn is_finite(&self) -> bool {
        self.r.iter().flatten().all(|v| v.is_finite()) && self.t.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Pose, b: &Pose, tol: f32) -> bool {
        a.r.iter()
            .flatten()
            .zip(b.r.iter().flatten())
            .all(|(x, y)| (x - y).abs() <= tol)
            && a.t
                .iter()
                .zip(b.t.iter())
                .all(|(x, y)| (x - y).abs() <= tol * 100.0)
    }

    #[test]
    fn euler_order_is_z_y_x() {
        // A pure rotation of +90 degrees about z sends x to y.
        let p = Pose::from_euler(0.0, 0.0, core::f32::consts::FRAC_PI_2, [0.0; 3]);
        let v = p.rotate([1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-6 && (v[1] - 1.0).abs() < 1e-6);
        // Rz * Ry * Rx applied to a vector is Rz(Ry(Rx v)).
        let (rx, ry, rz) = (0.3f32, -0.2f32, 0.7f32);
        let all = Pose::from_euler(rx, ry, rz, [0.0; 3]);
        let x = Pose::from_euler(rx, 0.0, 0.0, [0.0; 3]);
        let y = Pose::from_euler(0.0, ry, 0.0, [0.0; 3]);
        let z = Pose::from_euler(0.0, 0.0, rz, [0.0; 3]);
        assert!(close(&all, &z.compose(&y).compose(&x), 1e-6));
        let e = all.euler();
        assert!((e[0] - rx).abs() < 1e-5 && (e[1] - ry).abs() < 1e-5 && (e[2] - rz).abs() < 1e-5);
    }

    #[test]
    fn compose_with_inverse_round_trips() {
        let a = Pose::from_euler(0.4, -1.1, 2.5, [12.0, -3.5, 40.0]);
        let b = Pose::from_euler(-0.9, 0.2, -0.3, [-1.0, 7.0, 2.0]);
        assert!(close(&a.compose(&a.inverse()), &Pose::IDENTITY, 1e-6));
        assert!(close(&a.inverse().compose(&a), &Pose::IDENTITY, 1e-6));
        // (a b) b^-1 = a, and points travel consistently.
        assert!(close(&a.compose(&b).compose(&b.inverse()), &a, 1e-5));
        let p = [3.0, -2.0, 50.0];
        let q1 = a.compose(&b).transform_point(p);
        let q2 = a.transform_point(b.transform_point(p));
        for k in 0..3 {
            assert!((q1[k] - q2[k]).abs() < 1e-4);
        }
    }

    #[test]
    fn quaternion_round_trips_in_every_branch() {
        for &(rx, ry, rz) in &[
            (0.1f32, 0.2f32, 0.3f32),
            (3.0, 0.1, 0.0),
            (0.0, 0.1, 3.0),
            (1.5, 1.2, -2.9),
            (0.0, 3.1, 0.0),
        ] {
            let p = Pose::from_euler(rx, ry, rz, [1.0, 2.0, 3.0]);
            let q = p.quaternion();
            assert!(q[3] >= 0.0);
            let back = Pose::from_quaternion(q, p.t);
            assert!(close(&p, &back, 1e-5), "{rx} {ry} {rz}");
        }
    }

    #[test]
    fn orthonormalisation_repairs_a_perturbed_rotation() {
        let mut p = Pose::from_euler(0.3, 0.5, -0.8, [1.0, 2.0, 3.0]);
        p.r[0][1] += 1e-3;
        p.r[2][2] -= 2e-3;
        assert!(p.orthonormality_error() > 1e-4);
        let q = p.orthonormalized();
        assert!(q.orthonormality_error() < 1e-6);
        assert!((q.determinant() - 1.0).abs() < 1e-6);
        assert_eq!(q.t, p.t);
        let exact = Pose::from_euler(0.3, 0.5, -0.8, [1.0, 2.0, 3.0]);
        assert!(close(&exact.orthonormalized(), &exact, 1e-6));
    }

    #[test]
    fn angles_and_non_finite_network_output() {
        let p = Pose::from_euler(0.0, 0.25, 0.0, [3.0, 4.0, 0.0]);
        assert!((p.rotation_angle() - 0.25).abs() < 1e-5);
        assert!((p.translation_norm() - 5.0).abs() < 1e-6);
        assert_eq!(
            Pose::from_network([f32::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]),
            Pose::IDENTITY
        );
    }
}
