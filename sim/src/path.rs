//! Camera paths through the lumen: smooth advance, advance with jumps, random motion.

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
        }
    }

    /// The pose of frame `i`; call once per frame, in order. Returns the pose and whether a jump
    /// happened at this frame.
    pub fn pose(&mut self, i: u64, tube: &Tube) -> (Pose, bool) {
        let t = i as f64 / self.fps;
        let mut jumped = false;
        let (s, lat_frac, yaw, pitch, roll) = match self.motion {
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

    /// The camera-to-world pose at axial position `s` (mm) with lateral offset `lat` (fractions of
    /// the room to the wall), looking along the centreline turned by `yaw`, `pitch` and `roll`
    /// (radians).
    pub fn assemble(tube: &Tube, s: f64, lat: [f64; 2], yaw: f64, pitch: f64, roll: f64) -> Pose {
        let (c, slope) = tube.centreline(s);
        // Room to the wall: the smallest radius near s (the camera body is a point, but the
        // nearby wall must not pass through it).
        let mut rmin = f64::INFINITY;
        for k in -4..=4 {
            rmin = rmin.min(tube.min_radius(s + k as f64 * 0.5));
        }
        let room = (rmin - WALL_MARGIN_MM).max(0.0);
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
