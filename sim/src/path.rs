//! Camera paths through the lumen: an endoscopist's piecewise motion (scope), smooth advance,
//! advance with jumps, random motion.

use crate::config::{Motion, SimConfig};
use crate::pose::Pose;
use crate::rng::Rng;
use crate::tube::Tube;
use core::f64::consts::PI;

/// Closest the camera's centre may come to the wall, radially, in millimetres.
pub(crate) const WALL_MARGIN_MM: f64 = 3.0;

/// Generates one camera-to-world pose per frame, in order.
pub(crate) struct PathGen {
    motion: Motion,
    fps: f64,
    speed: f64,
    rng: Rng,
    // Smooth-path parameters: (amplitude, angular frequency rad/s, phase).
    s_wobble: (f64, f64, f64),
    lat: [(f64, f64, f64); 4],
    ang: [(f64, f64, f64); 6],
    roll0: f64,
    // Jumps: accumulated offsets.
    jump_s: f64,
    jump_yaw: f64,
    jump_pitch: f64,
    // Random motion state.
    rs: f64,
    rlat: [f64; 2],
    rang: [f64; 3],
    // Scope motion state.
    scope: ScopePath,
}

fn wave(w: (f64, f64, f64), t: f64) -> f64 {
    w.0 * libm::sin(w.1 * t + w.2)
}

impl PathGen {
    pub fn new(cfg: &SimConfig) -> PathGen {
        let mut rng = Rng::new(cfg.seed, 0x7061_7468); // "path"
        let mut w = |amp: f64, pmin: f64, pmax: f64| {
            (
                amp,
                2.0 * PI / rng.range(pmin, pmax),
                rng.range(0.0, 2.0 * PI),
            )
        };
        let s_w = w(1.0, 1.5, 3.0);
        let lat = [
            w(0.25, 3.0, 7.0),
            w(0.12, 1.0, 2.5),
            w(0.25, 3.0, 7.0),
            w(0.12, 1.0, 2.5),
        ];
        let deg = PI / 180.0;
        let ang = [
            w(7.0 * deg, 2.5, 6.0),
            w(3.0 * deg, 0.8, 2.0),
            w(7.0 * deg, 2.5, 6.0),
            w(3.0 * deg, 0.8, 2.0),
            w(20.0 * deg, 5.0, 12.0),
            w(4.0 * deg, 1.0, 3.0),
        ];
        let roll0 = rng.range(-PI, PI);
        // Speed wobble stays below the mean speed so that smooth paths keep advancing.
        let s_wobble = (0.35 * cfg.speed_mm_s / s_w.1, s_w.1, s_w.2);
        PathGen {
            motion: cfg.motion,
            fps: cfg.fps,
            speed: cfg.speed_mm_s,
            rng: Rng::new(cfg.seed, 0x6a75_6d70), // "jump"
            s_wobble,
            lat,
            ang,
            roll0,
            jump_s: 0.0,
            jump_yaw: 0.0,
            jump_pitch: 0.0,
            rs: 0.0,
            rlat: [0.0; 2],
            rang: [0.0; 3],
            scope: ScopePath::new(cfg),
        }
    }

    /// The pose of frame `i`; call once per frame, in order. Returns the pose and whether a jump
    /// happened at this frame.
    pub fn pose(&mut self, i: u64, tube: &Tube) -> (Pose, bool) {
        let t = i as f64 / self.fps;
        let mut jumped = false;
        let (s, lat_frac, yaw, pitch, roll) = match self.motion {
            Motion::Scope => self.scope.at(i, tube),
            Motion::Smooth | Motion::Jumps => {
                if self.motion == Motion::Jumps && i > 0 {
                    // About one jump every 12 frames, at least one in the first 10.
                    if self.rng.below(12) == 0 || i == 8 && self.jump_s == 0.0 {
                        jumped = true;
                        self.jump_s += self.rng.range(5.0, 25.0)
                            * if self.rng.below(5) == 0 { -0.5 } else { 1.0 };
                        let d = 35.0 * PI / 180.0;
                        self.jump_yaw = (self.jump_yaw + self.rng.sym(d)).clamp(-0.8, 0.8);
                        self.jump_pitch = (self.jump_pitch + self.rng.sym(d)).clamp(-0.8, 0.8);
                    }
                }
                let s = self.speed * t + wave(self.s_wobble, t) - wave(self.s_wobble, 0.0)
                    + self.jump_s;
                let lat = [
                    wave(self.lat[0], t) + wave(self.lat[1], t),
                    wave(self.lat[2], t) + wave(self.lat[3], t),
                ];
                let yaw = wave(self.ang[0], t) + wave(self.ang[1], t) + self.jump_yaw;
                let pitch = wave(self.ang[2], t) + wave(self.ang[3], t) + self.jump_pitch;
                let roll = self.roll0 + wave(self.ang[4], t) + wave(self.ang[5], t);
                (s, lat, yaw, pitch, roll)
            }
            Motion::Random => {
                if i > 0 {
                    let deg = PI / 180.0;
                    self.rs += self.rng.range(-3.0, 7.0);
                    for l in &mut self.rlat {
                        *l = (*l + self.rng.sym(0.35)).clamp(-0.7, 0.7);
                    }
                    for (k, a) in self.rang.iter_mut().enumerate() {
                        let step = if k == 2 { 25.0 } else { 15.0 } * deg;
                        let lim = if k == 2 { PI } else { 70.0 * deg };
                        *a = (*a + self.rng.sym(step)).clamp(-lim, lim);
                    }
                }
                (
                    self.rs,
                    self.rlat,
                    self.rang[0],
                    self.rang[1],
                    self.roll0 + self.rang[2],
                )
            }
        };
        (Self::assemble(tube, s, lat_frac, yaw, pitch, roll), jumped)
    }

    /// Room to the wall at axial position `s` (mm): the smallest radius near `s` less
    /// [`WALL_MARGIN_MM`] (the camera body is a point, but the nearby wall must not pass through
    /// it). The lateral offsets of [`PathGen::assemble`] are fractions of it.
    fn room(tube: &Tube, s: f64) -> f64 {
        let mut rmin = f64::INFINITY;
        for k in -4..=4 {
            rmin = rmin.min(tube.min_radius(s + k as f64 * 0.5));
        }
        (rmin - WALL_MARGIN_MM).max(0.0)
    }

    /// The camera-to-world pose at axial position `s` (mm) with lateral offset `lat` (fractions of
    /// the room to the wall), looking along the centreline turned by `yaw`, `pitch` and `roll`
    /// (radians).
    pub fn assemble(tube: &Tube, s: f64, lat: [f64; 2], yaw: f64, pitch: f64, roll: f64) -> Pose {
        let (c, slope) = tube.centreline(s);
        let room = Self::room(tube, s);
        let mut l = lat;
        let n = (l[0] * l[0] + l[1] * l[1]).sqrt();
        if n > 1.0 {
            l = [l[0] / n, l[1] / n];
        }
        let pos = [c[0] + l[0] * room, c[1] + l[1] * room, s];
        // Rotation taking the camera's z to the centreline tangent (minimal arc).
        let t = [slope[0], slope[1], 1.0];
        let tn = (t[0] * t[0] + t[1] * t[1] + 1.0).sqrt();
        let t = [t[0] / tn, t[1] / tn, t[2] / tn];
        let axis = [-t[1], t[0], 0.0]; // z x t
        let sin_a = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
        let ang = libm::atan2(sin_a, t[2]);
        let r_tan = Pose::from_axis_angle(axis, ang);
        let r_yaw = Pose::from_axis_angle([0.0, 1.0, 0.0], yaw);
        let r_pitch = Pose::from_axis_angle([1.0, 0.0, 0.0], pitch);
        let r_roll = Pose::from_axis_angle([0.0, 0.0, 1.0], roll);
        let r = r_tan.compose(&r_yaw).compose(&r_pitch).compose(&r_roll);
        Pose::new(r.q, pos)
    }
}

// Scope motion: ranges (see `Motion::Scope` and the README for their basis).

/// Shortest and longest segment of scope motion, in seconds.
const SCOPE_SEGMENT_S: (f64, f64) = (0.3, 2.0);
/// Time over which scope velocities ease (smoothstep) from their values at a segment's start to
/// the segment's targets, in seconds. Velocities are continuous; accelerations stay bounded.
const SCOPE_EASE_S: f64 = 0.4;
/// Axial speed of an advance or withdrawal segment, as fractions of `speed_mm_s` (about 4 to
/// 45 mm/s for the presets' 25 to 65 mm/s, 6 to 28 mm/s at the default 40 mm/s).
const SCOPE_AXIAL_FRAC: (f64, f64) = (0.15, 0.7);
/// Rate of a tilt (yaw/pitch look-around) segment, degrees per second.
const SCOPE_TILT_DEG_S: (f64, f64) = (10.0, 40.0);
/// Yaw and pitch each stay within this many degrees of the centreline's tangent (a smooth
/// saturation, so the rate falls to zero at the limit instead of stopping abruptly).
const SCOPE_TILT_LIMIT_DEG: f64 = 30.0;
/// Rate of a roll segment (rotation about the view axis), degrees per second.
const SCOPE_ROLL_DEG_S: (f64, f64) = (10.0, 45.0);
/// Rate of a sideways sweep, fractions of the room to the wall per second (a 15 mm room: 2 to
/// 7.5 mm/s).
const SCOPE_SWEEP_PER_S: (f64, f64) = (0.15, 0.5);
/// Lateral offset limit along each of x and y, as a fraction of the room to the wall (smooth
/// saturation).
const SCOPE_LAT_LIMIT: f64 = 0.6;
/// Tremor, always present: amplitudes (mm axially and sideways) of a fast (5 to 10 Hz) and a
/// slow (1 to 3 Hz) sine.
const SCOPE_TREMOR_MM: (f64, f64) = (0.02, 0.01);
/// Angular tremor: amplitudes (degrees, yaw, pitch and roll) of a fast (5 to 10 Hz) and a slow
/// (1 to 3 Hz) sine.
const SCOPE_TREMOR_DEG: (f64, f64) = (0.05, 0.03);
/// Probability that a segment advances or withdraws (else the tip holds its axial position:
/// a pause, or a sideways sweep).
const SCOPE_P_MOVE: f64 = 0.7;
/// Probability of a sideways sweep in a holding segment and in a moving one.
const SCOPE_P_SWEEP: (f64, f64) = (0.5, 0.25);
/// Probability of a tilt and of a roll in any segment.
const SCOPE_P_TILT: f64 = 0.45;
const SCOPE_P_ROLL: f64 = 0.3;

// Channels of the scope state.
const AX: usize = 0;
const LX: usize = 1;
const LY: usize = 2;
const YAW: usize = 3;
const PITCH: usize = 4;
const ROLL: usize = 5;

/// An endoscopist's piecewise motion: segments of [`SCOPE_SEGMENT_S`] each, every one a
/// combination of advance / withdraw / hold, an optional sideways sweep, tilt and roll, with
/// target velocities that the actual ones ease towards, plus tremor.
struct ScopePath {
    rng: Rng,
    fps: f64,
    speed: f64,
    /// State per channel: axial position (mm), lateral offsets and yaw, pitch before their
    /// saturation (fractions of the room, radians), roll (radians).
    x: [f64; 6],
    /// Velocities at the last frame, at the segment's start and the segment's targets.
    v_last: [f64; 6],
    v0: [f64; 6],
    vt: [f64; 6],
    t_last: f64,
    t0: f64,
    t_end: f64,
    /// Time spent advancing minus time spent withdrawing so far (by the sign of the actual axial
    /// velocity), seconds: steers the direction of the next moving segment so that both are
    /// equally common over a sequence.
    balance: f64,
    roll0: f64,
    tremor: [[(f64, f64, f64); 2]; 6],
}

/// Room to the wall for scope motion at axial position `s` (mm): a lower envelope of the wall's
/// minimum radius whose slope is at most 0.4 (the radius sampled every 0.5 mm on a grid fixed to
/// the lumen, 60 mm either side), averaged over 8 mm, less [`WALL_MARGIN_MM`], and never more
/// than `PathGen::room`. A lateral offset that is a fraction of it keeps the same wall margin and
/// changes smoothly as folds pass.
fn smooth_room(tube: &Tube, s: f64) -> f64 {
    const H: f64 = 0.5; // grid spacing, mm
    const N: usize = 120; // envelope half-window, samples (60 mm: 24 mm of radius at the slope)
    const B: usize = 8; // averaging half-window, samples
    const SLOPE: f64 = 0.4;
    const M: usize = 2 * (N + B) + 2;
    // Grid points g_k = (k0 + k) * H covering [s - (N + B) H, s + (N + B + 1) H].
    let k0 = libm::floor(s / H) - (N + B) as f64;
    let mut r = [0.0; M];
    for (k, rk) in r.iter_mut().enumerate() {
        *rk = tube.min_radius((k0 + k as f64) * H);
    }
    let mut sum = 0.0;
    for j in 0..=2 * B {
        // The envelope at x = s + (j - B) H over the grid points within N H of x, about.
        let x = s + (j as f64 - B as f64) * H;
        let mut env = f64::INFINITY;
        for (k, &rk) in r[j..j + 2 * N + 2].iter().enumerate() {
            let g = (k0 + (j + k) as f64) * H;
            env = env.min(rk + SLOPE * (x - g).abs());
        }
        sum += env;
    }
    // The envelope at s + (j - B) H exceeds the radius at a grid point g within 2 mm (4 H) of s
    // by at most SLOPE |s + (j - B) H - g|, which averages over j to at most SLOPE H times the
    // mean of |4 - (j - B)|; subtracting that keeps the result below the radius at those grid
    // points (and the `min` below the radius between them).
    let excess = (0..=2 * B)
        .map(|j| (4.0 - (j as f64 - B as f64)).abs())
        .sum::<f64>()
        / (2 * B + 1) as f64;
    // A further 0.3 mm allows for the radius between grid points, so that the `min` (which would
    // bring back the kinks) practically never binds.
    let room = sum / (2 * B + 1) as f64 - SLOPE * H * excess - 0.3 - WALL_MARGIN_MM;
    room.min(PathGen::room(tube, s)).max(0.0)
}

fn smoothstep(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// Smooth saturation of `x` to (-lim, lim), slope 1 at 0.
fn saturate(x: f64, lim: f64) -> f64 {
    lim * libm::tanh(x / lim)
}

impl ScopePath {
    fn new(cfg: &SimConfig) -> ScopePath {
        let mut rng = Rng::new(cfg.seed, 0x7363_6f70); // "scop"
        let deg = PI / 180.0;
        let mut tremor = [[(0.0, 0.0, 0.0); 2]; 6];
        for (c, tr) in tremor.iter_mut().enumerate() {
            let (fast, slow) = if c < YAW {
                SCOPE_TREMOR_MM
            } else {
                (SCOPE_TREMOR_DEG.0 * deg, SCOPE_TREMOR_DEG.1 * deg)
            };
            for (k, (amp, pmin, pmax)) in [(fast, 0.1, 0.2), (slow, 1.0 / 3.0, 1.0)]
                .into_iter()
                .enumerate()
            {
                tr[k] = (
                    amp,
                    2.0 * PI / rng.range(pmin, pmax),
                    rng.range(0.0, 2.0 * PI),
                );
            }
        }
        let mut x = [0.0; 6];
        x[LX] = rng.sym(0.15);
        x[LY] = rng.sym(0.15);
        x[YAW] = rng.sym(5.0 * deg);
        x[PITCH] = rng.sym(5.0 * deg);
        let roll0 = rng.range(-PI, PI);
        let mut p = ScopePath {
            rng,
            fps: cfg.fps,
            speed: cfg.speed_mm_s,
            x,
            v_last: [0.0; 6],
            v0: [0.0; 6],
            vt: [0.0; 6],
            t_last: 0.0,
            t0: 0.0,
            t_end: 0.0,
            balance: 0.0,
            roll0,
            tremor,
        };
        p.start_segment(0.0);
        p
    }

    /// Velocities at time `t` of the current segment.
    fn velocity(&self, t: f64) -> [f64; 6] {
        let a = smoothstep((t - self.t0) / SCOPE_EASE_S);
        let mut v = [0.0; 6];
        for (c, vc) in v.iter_mut().enumerate() {
            *vc = self.v0[c] + (self.vt[c] - self.v0[c]) * a;
        }
        v
    }

    /// Starts a segment at time `t`: draws its length, kind and target velocities.
    fn start_segment(&mut self, t: f64) {
        let deg = PI / 180.0;
        let r = &mut self.rng;
        let dur = r.range(SCOPE_SEGMENT_S.0, SCOPE_SEGMENT_S.1);
        let mut vt = [0.0; 6];
        let moving = r.f64() < SCOPE_P_MOVE;
        if moving {
            // Advance or withdraw, equally often: the running imbalance tilts the odds.
            let p_withdraw = (0.5 + 0.4 * self.balance).clamp(0.05, 0.95);
            let dir = if r.f64() < p_withdraw { -1.0 } else { 1.0 };
            vt[AX] = dir * self.speed * r.range(SCOPE_AXIAL_FRAC.0, SCOPE_AXIAL_FRAC.1);
        }
        // A direction in a plane (lateral offset, or yaw/pitch): random, or back towards the
        // centre when far out; components that would run past `lim` within the segment turn.
        let plan = |r: &mut Rng, x: [f64; 2], lim: f64, rate: f64| -> [f64; 2] {
            let cur = [saturate(x[0], lim), saturate(x[1], lim)];
            let far = (cur[0] * cur[0] + cur[1] * cur[1]).sqrt() > 0.5 * lim;
            let phi = if far && r.f64() < 0.7 {
                libm::atan2(-cur[1], -cur[0])
            } else {
                r.range(-PI, PI)
            };
            let mut v = [rate * libm::cos(phi), rate * libm::sin(phi)];
            for k in 0..2 {
                if (x[k] + v[k] * dur).abs() > 1.2 * lim && v[k] * x[k] > 0.0 {
                    v[k] = -v[k];
                }
            }
            v
        };
        let p_sweep = if moving {
            SCOPE_P_SWEEP.1
        } else {
            SCOPE_P_SWEEP.0
        };
        if r.f64() < p_sweep {
            let rate = r.range(SCOPE_SWEEP_PER_S.0, SCOPE_SWEEP_PER_S.1);
            [vt[LX], vt[LY]] = plan(r, [self.x[LX], self.x[LY]], SCOPE_LAT_LIMIT, rate);
        }
        if r.f64() < SCOPE_P_TILT {
            let rate = r.range(SCOPE_TILT_DEG_S.0, SCOPE_TILT_DEG_S.1) * deg;
            let lim = SCOPE_TILT_LIMIT_DEG * deg;
            [vt[YAW], vt[PITCH]] = plan(r, [self.x[YAW], self.x[PITCH]], lim, rate);
        }
        if r.f64() < SCOPE_P_ROLL {
            let rate = r.range(SCOPE_ROLL_DEG_S.0, SCOPE_ROLL_DEG_S.1) * deg;
            vt[ROLL] = if r.below(2) == 0 { rate } else { -rate };
        }
        self.v0 = self.v_last;
        self.vt = vt;
        self.t0 = t;
        self.t_end = t + dur;
    }

    /// Axial position, lateral offset, yaw, pitch and roll of frame `i`; call once per frame, in
    /// order.
    fn at(&mut self, i: u64, tube: &Tube) -> (f64, [f64; 2], f64, f64, f64) {
        let t = i as f64 / self.fps;
        if i > 0 {
            // Trapezoidal integration of the (continuous) velocities between frames.
            let v = self.velocity(t);
            let dt = t - self.t_last;
            for ((x, &vl), &vc) in self.x.iter_mut().zip(&self.v_last).zip(&v) {
                *x += 0.5 * (vl + vc) * dt;
            }
            if v[AX].abs() > 0.5 {
                self.balance += dt * v[AX].signum();
            }
            self.v_last = v;
            self.t_last = t;
            if t >= self.t_end {
                self.start_segment(t);
            }
        }
        let tr = |c: usize| wave(self.tremor[c][0], t) + wave(self.tremor[c][1], t);
        let deg = PI / 180.0;
        let lim = SCOPE_TILT_LIMIT_DEG * deg;
        let s = self.x[AX] + tr(AX);
        // The offsets are fractions of a smoothly varying room (so that they do not swing as a
        // fold passes), rescaled to the fractions of `assemble`'s room, which is never smaller.
        let room = smooth_room(tube, s);
        let room_a = PathGen::room(tube, s);
        let scale = if room_a > 0.0 { room / room_a } else { 0.0 };
        let lat = |c: usize| {
            (saturate(self.x[c], SCOPE_LAT_LIMIT) + tr(c) / room.max(1.0)).clamp(-0.7, 0.7) * scale
        };
        (
            s,
            [lat(LX), lat(LY)],
            saturate(self.x[YAW], lim) + tr(YAW),
            saturate(self.x[PITCH], lim) + tr(PITCH),
            self.roll0 + self.x[ROLL] + tr(ROLL),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Size;

    /// Poses of `frames` frames of `cfg`'s path, without rendering.
    fn poses(cfg: &SimConfig, frames: u64) -> (Tube, Vec<(Pose, bool)>) {
        let tube = Tube::new(cfg);
        let mut path = PathGen::new(cfg);
        let p = (0..frames).map(|i| path.pose(i, &tube)).collect();
        (tube, p)
    }

    /// The camera's distance from the centreline is within the room `assemble` allows.
    fn assert_inside(tube: &Tube, p: &Pose, what: &str) {
        let (c, _) = tube.centreline(p.t[2]);
        let off = ((p.t[0] - c[0]).powi(2) + (p.t[1] - c[1]).powi(2)).sqrt();
        let room = PathGen::room(tube, p.t[2]);
        assert!(
            off <= room + 1e-9,
            "{what}: {off} mm off the axis, room {room} mm"
        );
        assert!(
            tube.min_radius(p.t[2]) - off >= WALL_MARGIN_MM - 1e-9,
            "{what}: too close to the wall"
        );
    }

    #[test]
    fn scope_paths_move_like_an_endoscopist() {
        let mut pauses_total = 0;
        for seed in 0..8u64 {
            let mut cfg = SimConfig::preset(seed, Size::new(64, 64));
            cfg.motion = Motion::Scope;
            let (tube, p) = poses(&cfg, 300);
            let (fps, v) = (cfg.fps, cfg.speed_mm_s);
            // Stated maxima (see `Motion::Scope`): axial 0.7 v plus sideways sweep and tremor;
            // tilt 40 deg/s plus roll 45 deg/s plus tremor.
            let max_step = (SCOPE_AXIAL_FRAC.1 * v + 10.0) / fps;
            let max_turn = (SCOPE_TILT_DEG_S.1 + SCOPE_ROLL_DEG_S.1 + 5.0).to_radians() / fps;
            // Smoothness: an axial reversal at full speed within the ease time (smoothstep peak
            // slope 1.5), plus sideways and tremor terms; rotation likewise.
            let max_accel =
                (1.5 * 2.0 * SCOPE_AXIAL_FRAC.1 * v / SCOPE_EASE_S + 100.0) / (fps * fps);
            let max_ang_accel =
                (1.5 * 2.0 * (SCOPE_TILT_DEG_S.1 + SCOPE_ROLL_DEG_S.1) / SCOPE_EASE_S + 200.0)
                    .to_radians()
                    / (fps * fps);
            let (mut back, mut pauses) = (0, 0);
            for k in 1..p.len() {
                let what = format!("seed {seed} frame {k}");
                let (a, b) = (&p[k - 1].0, &p[k].0);
                assert!(!p[k].1, "{what}: scope motion never jumps");
                assert_inside(&tube, b, &what);
                let rel = a.relative_to(b);
                back += (rel.t[2] < 0.0) as usize;
                pauses += (rel.translation_norm() < 0.1) as usize;
                assert!(
                    rel.translation_norm() <= max_step,
                    "{what}: step {} mm > {max_step}",
                    rel.translation_norm()
                );
                assert!(
                    rel.angle() <= max_turn,
                    "{what}: turn {} deg > {}",
                    rel.angle().to_degrees(),
                    max_turn.to_degrees()
                );
                if k >= 2 {
                    let z = &p[k - 2].0;
                    let acc: f64 = (0..3)
                        .map(|j| (b.t[j] - 2.0 * a.t[j] + z.t[j]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    assert!(acc <= max_accel, "{what}: step changes by {acc} mm");
                    let r0 = Pose::new(z.relative_to(a).q, [0.0; 3]);
                    let r1 = Pose::new(rel.q, [0.0; 3]);
                    let da = r0.relative_to(&r1).angle();
                    assert!(
                        da <= max_ang_accel,
                        "{what}: turn changes by {} deg",
                        da.to_degrees()
                    );
                }
                // The view stays within the tilt limits (both axes) of the lumen's axis.
                let (_, slope) = tube.centreline(b.t[2]);
                let tn = (slope[0] * slope[0] + slope[1] * slope[1] + 1.0).sqrt();
                let ez = b.rotate([0.0, 0.0, 1.0]);
                let cos = (ez[0] * slope[0] + ez[1] * slope[1] + ez[2]) / tn;
                let lim = (SCOPE_TILT_LIMIT_DEG * 2f64.sqrt() + 1.0).to_radians();
                assert!(libm::acos(cos.min(1.0)) <= lim, "{what}: looks too far off");
            }
            let frac = back as f64 / (p.len() - 1) as f64;
            assert!(
                (0.3..=0.7).contains(&frac),
                "seed {seed}: {frac} of the frames move backwards"
            );
            assert!(pauses >= 5, "seed {seed}: only {pauses} still frames");
            pauses_total += pauses;
        }
        // Pauses are common but not the rule.
        let still = pauses_total as f64 / (8.0 * 299.0);
        assert!(
            (0.1..0.5).contains(&still),
            "{still} of the frames are still"
        );
    }

    #[test]
    fn scope_paths_balance_over_long_sequences_and_any_frame_rate() {
        for (seed, fps) in [(3u64, 30.0), (4, 60.0), (5, 15.0)] {
            let mut cfg = SimConfig::new(seed, Size::new(64, 64));
            cfg.motion = Motion::Scope;
            cfg.fps = fps;
            let frames = (60.0 * fps) as u64; // one minute
            let (tube, p) = poses(&cfg, frames);
            let mut back = 0;
            for k in 1..p.len() {
                assert_inside(&tube, &p[k].0, &format!("seed {seed} frame {k}"));
                back += (p[k - 1].0.relative_to(&p[k].0).t[2] < 0.0) as usize;
            }
            let frac = back as f64 / (p.len() - 1) as f64;
            assert!(
                (0.4..=0.6).contains(&frac),
                "seed {seed} at {fps} fps: {frac} backwards"
            );
            // Withdrawal goes behind the start: the lumen is periodic, any s works.
            let s_min = p.iter().map(|q| q.0.t[2]).fold(f64::INFINITY, f64::min);
            let s_max = p.iter().map(|q| q.0.t[2]).fold(f64::NEG_INFINITY, f64::max);
            assert!(
                s_max - s_min > 20.0,
                "seed {seed}: spans only {s_min}..{s_max}"
            );
        }
    }

    #[test]
    fn scope_room_is_smooth_and_never_wider_than_the_margin_allows() {
        for (seed, constriction, folds) in [(1u64, true, 0.45), (2, false, 0.3), (9, true, 0.2)] {
            let mut cfg = SimConfig::preset(seed, Size::new(64, 64));
            cfg.tube.constriction = constriction;
            cfg.tube.fold_depth = folds;
            let tube = Tube::new(&cfg);
            let mut prev = smooth_room(&tube, -300.0);
            for k in 1..=2400 {
                let s = -300.0 + k as f64 * 0.25;
                let r = smooth_room(&tube, s);
                let ra = PathGen::room(&tube, s);
                assert!(r <= ra, "seed {seed} s {s}: {r} > {ra}");
                assert!(
                    (r - prev).abs() <= 0.4 * 0.25 + 1e-9,
                    "seed {seed} s {s}: room changes by {}",
                    r - prev
                );
                prev = r;
            }
        }
        // In the presets' lumens it keeps most of the room.
        let mut ratios = Vec::new();
        for seed in 0..8u64 {
            let tube = Tube::new(&SimConfig::preset(seed, Size::new(64, 64)));
            let (mut sum, mut sum_a) = (0.0, 0.0);
            for k in 0..1000 {
                let s = k as f64 * 0.75;
                sum += smooth_room(&tube, s);
                sum_a += PathGen::room(&tube, s);
            }
            ratios.push(sum / sum_a);
        }
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        assert!(
            ratios.iter().all(|&r| r > 0.4) && mean > 0.6,
            "room kept: {ratios:?}"
        );
    }
}
