//! Rigid transforms (SE(3)) and rotations, the one place of this workspace's rotation maths.
//!
//! [`Pose`] is the frame pipeline's transform in `f32`: a rotation matrix and a translation in
//! millimetres. [`Rigid64`] is the same in `f64`, for the trajectory metrics and for poses read from
//! files; the free functions work on unit quaternions `[qx, qy, qz, qw]` (Hamilton convention,
//! vector part first, as TUM RGB-D files and the simulator write them) and row-major 3x3 rotation
//! matrices in `f64`. The simulator (`dsn-sim`) and the dataset readers (`dsn-dataset`) use these
//! rather than copies of their own.
//!
//! Camera frames are OpenCV's: x right, y down, z forward (depth). A transform `T_a_b` maps a point
//! expressed in frame b into frame a: `p_a = R * p_b + t`. Composition is `T_a_c = T_a_b * T_b_c`
//! ([`Pose::compose`]). Camera poses (`T_world_cam`) are camera-to-world. The network reports
//! `T_prev_cur`, so the trajectory integrates `T_world_cur = T_world_prev * T_prev_cur`. Angles are
//! in radians, translations in mm.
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

    /// From a rotation matrix (row-major) and a translation (mm) held in `f64` (a [`Rigid64`], a
    /// file's, a dataset reader's), each value rounded to the nearest `f32`. ([`Rigid64::from`]
    /// converts back, exactly.)
    pub fn from_f64(r: [[f64; 3]; 3], t: [f64; 3]) -> Pose {
        Pose {
            r: r.map(|row| row.map(|v| v as f32)),
            t: t.map(|v| v as f32),
        }
    }

    /// From a quaternion `[qx, qy, qz, qw]` (normalised here; TUM's order) and a translation in
    /// mm. A zero or non-finite quaternion gives the identity rotation. Computed in `f64`
    /// ([`Rigid64::from_quaternion`]) and rounded once to `f32`.
    pub fn from_quaternion(q: [f32; 4], t: [f32; 3]) -> Pose {
        let g = Rigid64::from_quaternion(q.map(f64::from), t.map(f64::from));
        Pose::from_f64(g.r, g.t)
    }

    /// The rotation as a unit quaternion `[qx, qy, qz, qw]` with `qw >= 0` (TUM's order):
    /// [`matrix_to_quat`] in `f64`, rounded once to `f32`.
    pub fn quaternion(&self) -> [f32; 4] {
        Rigid64::from(*self).quaternion().map(|v| v as f32)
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

/// A row-major 3x3 matrix in `f64`: `m[row][col]` (a rotation: orthonormal, determinant +1).
pub type Mat3 = [[f64; 3]; 3];

/// A 3-vector in `f64` (a point or a translation in mm, or a direction).
pub type Vec3 = [f64; 3];

/// A quaternion `[qx, qy, qz, qw]` in `f64`: vector part first, scalar last (TUM's and the
/// simulator's order), Hamilton convention (`i j = k`). A unit one `q` rotates by angle `a` about
/// the unit axis `u` when `q = [u sin(a/2), cos(a/2)]`.
pub type Quat = [f64; 4];

/// The identity rotation as a quaternion `[qx, qy, qz, qw]`.
pub const QUAT_IDENTITY: Quat = [0.0, 0.0, 0.0, 1.0];

/// The 3x3 identity matrix.
pub const MAT3_IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// The matrix product `a * b`.
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

/// The product `a * v` of a matrix and a column vector.
pub fn mat_vec(a: &Mat3, v: &Vec3) -> Vec3 {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

/// The transpose of `a` (the inverse of a rotation).
pub fn transpose(a: &Mat3) -> Mat3 {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}

/// Euclidean length of `v` (mm for a translation).
pub fn norm3(v: &Vec3) -> f64 {
    libm::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
}

/// The rotation angle of a rotation matrix, radians in [0, pi]: `acos((trace R - 1) / 2)`, the
/// argument clamped to [-1, 1].
pub fn matrix_angle(r: &Mat3) -> f64 {
    let c = 0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0);
    libm::acos(c.clamp(-1.0, 1.0))
}

/// The Hamilton product `a * b` (`[qx, qy, qz, qw]` each): the rotation `b`, then `a`.
pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// `q` (`[qx, qy, qz, qw]`) scaled to unit length and to `qw >= 0`, so that each rotation has one
/// written form; `None` when its norm is zero or not finite.
pub fn quat_normalize(q: Quat) -> Option<Quat> {
    let n = libm::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if n > 0.0 && n.is_finite() {
        let s = if q[3] < 0.0 { -1.0 / n } else { 1.0 / n };
        Some([q[0] * s, q[1] * s, q[2] * s, q[3] * s])
    } else {
        None
    }
}

/// The rotation matrix (row-major) of a unit quaternion `[qx, qy, qz, qw]`, used as given (not
/// normalised here; see [`Rigid64::from_quaternion`] for one that is). For a camera-to-world
/// rotation the matrix's columns are the camera's x, y and z axes in world coordinates.
pub fn quat_to_matrix(q: Quat) -> Mat3 {
    let [x, y, z, w] = q;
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

/// The unit quaternion `[qx, qy, qz, qw]` with `qw >= 0` of a rotation matrix (row-major,
/// orthonormal, determinant +1), by Shepperd's method: the division is by the largest of the four
/// candidates `1 + trace`, `1 + 2 m[i][i] - trace`, so every rotation is stable. A matrix that is
/// not a rotation gives the quaternion of a nearby one; a non-finite one the identity.
pub fn matrix_to_quat(m: &Mat3) -> Quat {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > m[0][0] && tr > m[1][1] && tr > m[2][2] {
        let s = 2.0 * libm::sqrt((1.0 + tr).max(0.0));
        [
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
            0.25 * s,
        ]
    } else if m[0][0] >= m[1][1] && m[0][0] >= m[2][2] {
        let s = 2.0 * libm::sqrt((1.0 + m[0][0] - m[1][1] - m[2][2]).max(0.0));
        [
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[2][1] - m[1][2]) / s,
        ]
    } else if m[1][1] >= m[2][2] {
        let s = 2.0 * libm::sqrt((1.0 + m[1][1] - m[0][0] - m[2][2]).max(0.0));
        [
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
            (m[0][2] - m[2][0]) / s,
        ]
    } else {
        let s = 2.0 * libm::sqrt((1.0 + m[2][2] - m[0][0] - m[1][1]).max(0.0));
        [
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
            (m[1][0] - m[0][1]) / s,
        ]
    };
    quat_normalize(q).unwrap_or(QUAT_IDENTITY)
}

/// The unit quaternion `[qx, qy, qz, qw]` (`qw >= 0`) of a rotation by `angle` radians about
/// `axis` (any non-zero length; right-handed). A zero or non-finite axis gives the identity.
pub fn quat_from_axis_angle(axis: Vec3, angle: f64) -> Quat {
    let n = libm::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    if n == 0.0 || !n.is_finite() {
        return QUAT_IDENTITY;
    }
    let h = 0.5 * angle;
    let s = libm::sin(h) / n;
    quat_normalize([axis[0] * s, axis[1] * s, axis[2] * s, libm::cos(h)]).unwrap_or(QUAT_IDENTITY)
}

/// The rotation angle of a unit quaternion `[qx, qy, qz, qw]`, radians in [0, pi]:
/// `2 atan2(|(qx, qy, qz)|, |qw|)` (accurate for small angles, unlike `acos`).
pub fn quat_angle(q: Quat) -> f64 {
    let v = libm::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    2.0 * libm::atan2(v, q[3].abs())
}

/// The normalised linear blend of unit quaternions `a` (at `f = 0`) and `b` (at `f = 1`) along the
/// shorter arc, with `qw >= 0` ([`quat_normalize`]; `None` when the blend is zero or not finite).
/// For small angles between the two it equals [`quat_slerp`] to well below a micro-radian.
pub fn quat_nlerp(a: Quat, b: Quat, f: f64) -> Option<Quat> {
    let d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    let sgn = if d < 0.0 { -1.0 } else { 1.0 };
    let mut q = [0.0; 4];
    for (k, qk) in q.iter_mut().enumerate() {
        *qk = a[k] * (1.0 - f) + sgn * b[k] * f;
    }
    quat_normalize(q)
}

/// Spherical linear interpolation between unit quaternions `a` (at `f = 0`) and `b` (at `f = 1`),
/// `[qx, qy, qz, qw]` each, along the shorter arc: constant angular speed in `f`. The result is
/// normalised with `qw >= 0` ([`quat_normalize`]; `None` when that fails: a zero or non-finite
/// input).
pub fn quat_slerp(a: Quat, b: Quat, f: f64) -> Option<Quat> {
    let dot: f64 = (0..4).map(|k| a[k] * b[k]).sum();
    let b = if dot < 0.0 {
        [-b[0], -b[1], -b[2], -b[3]]
    } else {
        b
    };
    // The angle between the two as 4-vectors, computed without acos' loss of precision near 1.
    let diff = libm::sqrt((0..4).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum::<f64>());
    let sum = libm::sqrt((0..4).map(|k| (a[k] + b[k]) * (a[k] + b[k])).sum::<f64>());
    let theta = 2.0 * libm::atan2(diff, sum);
    let s = libm::sin(theta);
    let (wa, wb) = if s.abs() < 1e-12 {
        (1.0 - f, f)
    } else {
        (libm::sin((1.0 - f) * theta) / s, libm::sin(f * theta) / s)
    };
    let q = [
        wa * a[0] + wb * b[0],
        wa * a[1] + wb * b[1],
        wa * a[2] + wb * b[2],
        wa * a[3] + wb * b[3],
    ];
    quat_normalize(q)
}

/// A rigid transform in `f64`: rotation `r` (row-major 3x3) and translation `t` (mm);
/// `p_a = R p_b + t` as [`Pose`]. The trajectory metrics work in it ([`crate::metrics`] takes
/// anything that converts into it, [`Pose`] included, exactly: every `f32` is an `f64`), and so do
/// the readers of pose files. [`Pose::from_f64`] rounds one back to `f32`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rigid64 {
    /// Rotation matrix, row-major: `r[row][col]`.
    pub r: Mat3,
    /// Translation, mm.
    pub t: Vec3,
}

impl Default for Rigid64 {
    fn default() -> Self {
        Rigid64::IDENTITY
    }
}

impl From<Pose> for Rigid64 {
    fn from(p: Pose) -> Self {
        Rigid64 {
            r: p.r.map(|r| r.map(f64::from)),
            t: p.t.map(f64::from),
        }
    }
}

impl Rigid64 {
    /// The identity transform.
    pub const IDENTITY: Rigid64 = Rigid64 {
        r: MAT3_IDENTITY,
        t: [0.0; 3],
    };

    /// From a quaternion `[qx, qy, qz, qw]` (normalised here by [`quat_normalize`]; a zero or
    /// non-finite one gives the identity rotation) and a translation in mm.
    pub fn from_quaternion(q: Quat, t: Vec3) -> Rigid64 {
        let r = match quat_normalize(q) {
            Some(q) => quat_to_matrix(q),
            None => MAT3_IDENTITY,
        };
        Rigid64 { r, t }
    }

    /// The rotation as a unit quaternion `[qx, qy, qz, qw]` with `qw >= 0` ([`matrix_to_quat`]).
    pub fn quaternion(&self) -> Quat {
        matrix_to_quat(&self.r)
    }

    /// From the network's six values `[rx, ry, rz, tx, ty, tz]` (radians with `R = Rz Ry Rx`,
    /// mm), as [`Pose::from_network`] but in `f64` (and without its non-finite check).
    pub fn from_motion(m: [f64; 6]) -> Rigid64 {
        let (sx, cx) = (libm::sin(m[0]), libm::cos(m[0]));
        let (sy, cy) = (libm::sin(m[1]), libm::cos(m[1]));
        let (sz, cz) = (libm::sin(m[2]), libm::cos(m[2]));
        let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
        let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
        let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
        Rigid64 {
            r: mat_mul(&mat_mul(&rz, &ry), &rx),
            t: [m[3], m[4], m[5]],
        }
    }

    /// `[rx, ry, rz, tx, ty, tz]`: the Euler angles (radians) with `R = Rz Ry Rx`
    /// (`ry = -asin(r[2][0])`, `rx = atan2(r[2][1], r[2][2])`, `rz = atan2(r[1][0], r[0][0])`, as
    /// `reference/data.py`'s `matrix_to_euler`) and the translation (mm).
    pub fn motion(&self) -> [f64; 6] {
        let r = &self.r;
        let ry = -libm::asin(r[2][0].clamp(-1.0, 1.0));
        let rx = libm::atan2(r[2][1], r[2][2]);
        let rz = libm::atan2(r[1][0], r[0][0]);
        [rx, ry, rz, self.t[0], self.t[1], self.t[2]]
    }

    /// `R * v` (a direction, no translation).
    pub fn rotate(&self, v: Vec3) -> Vec3 {
        mat_vec(&self.r, &v)
    }

    /// `R * p + t` (a point, mm).
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        let v = mat_vec(&self.r, &p);
        [v[0] + self.t[0], v[1] + self.t[1], v[2] + self.t[2]]
    }

    /// `self * other`: apply `other` first.
    pub fn compose(&self, other: &Rigid64) -> Rigid64 {
        let rt = mat_vec(&self.r, &other.t);
        Rigid64 {
            r: mat_mul(&self.r, &other.r),
            t: [rt[0] + self.t[0], rt[1] + self.t[1], rt[2] + self.t[2]],
        }
    }

    /// The inverse of a rigid transform: `R^T`, `-R^T t`.
    pub fn inverse(&self) -> Rigid64 {
        let rt = transpose(&self.r);
        let v = mat_vec(&rt, &self.t);
        Rigid64 {
            r: rt,
            t: [-v[0], -v[1], -v[2]],
        }
    }

    /// `self^-1 * other` for rigid transforms (`R^T`, no general inverse).
    pub fn relative(&self, other: &Rigid64) -> Rigid64 {
        let rt = transpose(&self.r);
        let d = [
            other.t[0] - self.t[0],
            other.t[1] - self.t[1],
            other.t[2] - self.t[2],
        ];
        Rigid64 {
            r: mat_mul(&rt, &other.r),
            t: mat_vec(&rt, &d),
        }
    }

    /// The rotation's angle, radians in [0, pi] ([`matrix_angle`]).
    pub fn angle(&self) -> f64 {
        matrix_angle(&self.r)
    }

    /// The largest element of `|R^T R - I|`: 0 for an exact rotation.
    pub fn orthonormality_error(&self) -> f64 {
        let r = &self.r;
        let mut off = 0.0f64;
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                let e = if i == j { d - 1.0 } else { d };
                off = off.max(e.abs());
            }
        }
        off
    }

    /// Determinant of `R` (+1 for a rotation).
    pub fn determinant(&self) -> f64 {
        let r = &self.r;
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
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

    #[test]
    fn f64_quaternion_maths_agree_with_the_matrices() {
        let axes = [
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.3, -1.0, 2.0],
            [-0.5, 0.5, 0.5],
        ];
        for (k, &axis) in axes.iter().enumerate() {
            // Angles near pi reach each of Shepperd's four branches.
            for angle in [0.2, 1.7, 3.1] {
                let q = quat_from_axis_angle(axis, angle);
                assert!(q[3] >= 0.0 && (quat_angle(q) - angle).abs() < 1e-12);
                let m = quat_to_matrix(q);
                let g = Rigid64 {
                    r: m,
                    t: [1.0, -2.0, 3.0],
                };
                assert!(g.orthonormality_error() < 1e-14 && (g.determinant() - 1.0).abs() < 1e-14);
                let back = matrix_to_quat(&m);
                assert!(
                    (0..4).all(|c| (back[c] - q[c]).abs() < 1e-12),
                    "{axis:?} {angle}"
                );
                assert!((matrix_angle(&m) - angle).abs() < 1e-7);
                // The Hamilton product is the product of the matrices.
                let p = quat_from_axis_angle(axes[(k + 1) % axes.len()], 0.9);
                let pm = mat_mul(&m, &quat_to_matrix(p));
                let qp = quat_to_matrix(quat_mul(q, p));
                assert!((0..3).all(|i| (0..3).all(|j| (pm[i][j] - qp[i][j]).abs() < 1e-12)));
                let id = g.compose(&g.inverse());
                assert!(id.angle() < 1e-7 && norm3(&id.t) < 1e-12);
                assert!(g.relative(&g.compose(&id)).angle() < 1e-7);
            }
        }
        // Slerp halfway about z, the shorter arc for either sign, and nlerp close to it.
        let b = quat_from_axis_angle([0.0, 0.0, 1.0], 1.0);
        let m = quat_slerp(QUAT_IDENTITY, b, 0.5).unwrap();
        assert!((m[2] - libm::sin(0.25)).abs() < 1e-15 && (m[3] - libm::cos(0.25)).abs() < 1e-15);
        let m2 = quat_slerp(QUAT_IDENTITY, b.map(|v| -v), 0.5).unwrap();
        assert!((0..4).all(|c| (m2[c] - m[c]).abs() < 1e-15));
        let n = quat_nlerp(QUAT_IDENTITY, b, 0.5).unwrap();
        assert!((0..4).all(|c| (n[c] - m[c]).abs() < 1e-15));
        assert_eq!(quat_normalize([0.0; 4]), None);
        assert_eq!(
            Rigid64::from_quaternion([0.0; 4], [1.0; 3]).r,
            MAT3_IDENTITY
        );
        // The f32 pose's quaternion goes through the same maths.
        let p = Pose::from_f64(quat_to_matrix(b), [0.0; 3]);
        let qf = p.quaternion();
        assert!((0..4).all(|c| (f64::from(qf[c]) - b[c]).abs() < 1e-7));
    }
}
