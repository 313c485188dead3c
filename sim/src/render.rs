//! The renderer: rasterise a mesh of the visible lumen for a first guess of every pixel's depth,
//! refine it with a Newton step on the exact wall function, then shade with a tip light.

use crate::config::SimConfig;
use crate::error::SimError;
use crate::path::PathGen;
use crate::pose::Pose;
use crate::rng::Rng;
use crate::texture::{Texture, DS_TEX, TW};
use crate::tube::{floor_i32, Deform, Tube, WallBatch, BATCH, PERIOD_MM};
use core::f32::consts::PI;

/// Segments around each mesh ring.
const NSEG: usize = 40;
/// Near clipping distance of the rasteriser, mm.
const NEAR_MM: f32 = 0.5;
/// Entries of the tone-mapping table (indexed by the square root of linear radiance).
const LUT_N: usize = 4096;
/// Largest linear radiance the tone table covers.
const LUT_MAX: f32 = 4.0;
/// Light power: a wall facing the tip 15 mm away gets linear irradiance about 0.45 at exposure 1.
const LIGHT: f32 = 320.0;

/// What [`Simulator::render_next`] says about the frame it rendered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameInfo {
    /// Frame index, from 0.
    pub index: u64,
    /// Timestamp in seconds, `index / fps`.
    pub timestamp_s: f64,
    /// Camera-to-world pose (OpenCV camera axes, translation in mm).
    pub pose: Pose,
    /// Whether the camera jumped (a discontinuity of the path) just before this frame.
    pub jumped: bool,
}

#[derive(Clone, Copy, Default)]
struct CamVert {
    x: f32,
    y: f32,
    z: f32,
}

/// Per-batch working arrays of [`Simulator::shade`].
struct ShadeBatch {
    rx: [f32; BATCH],
    ry: [f32; BATCH],
    rinv: [f32; BATCH],
    gain: [f32; BATCH],
    iz: [f32; BATCH],
    z0: [f32; BATCH],
    z1: [f32; BATCH],
    dwx: [f32; BATCH],
    dwy: [f32; BATCH],
    dwz: [f32; BATCH],
    px: [f32; BATCH],
    py: [f32; BATCH],
    pz: [f32; BATCH],
    /// 1 where the pixel has a valid depth, else 0.
    valid: [f32; BATCH],
    tx: [f32; BATCH],
    ty: [f32; BATCH],
    arc: [f32; BATCH],
    nx: [f32; BATCH],
    ny: [f32; BATCH],
    nz: [f32; BATCH],
    irr: [f32; BATCH],
    alb: [[f32; BATCH]; 4],
    bump: [[f32; BATCH]; 2],
    lin: [[f32; BATCH]; 3],
}

impl ShadeBatch {
    fn new() -> Box<ShadeBatch> {
        let z = [0f32; BATCH];
        Box::new(ShadeBatch {
            rx: z,
            ry: z,
            rinv: z,
            gain: z,
            // 1 keeps stale lanes finite.
            iz: [1.0; BATCH],
            z0: z,
            z1: z,
            dwx: z,
            dwy: z,
            dwz: z,
            px: z,
            py: z,
            pz: z,
            valid: z,
            tx: z,
            ty: z,
            arc: z,
            nx: z,
            ny: z,
            nz: z,
            irr: z,
            alb: [z; 4],
            bump: [z; 2],
            lin: [z; 3],
        })
    }
}

/// Stage C of [`Simulator::shade`]: one Newton step along each ray, the texture coordinates' inputs
/// and the geometric normal. A function of its own so that the batches are known not to alias and
/// the loop vectorises.
#[inline(never)]
fn stage_newton(wb: &WallBatch, sb: &mut ShadeBatch, iz_far: f32, max_depth: f32, light: f32) {
    for k in 0..BATCH {
        let (dwx, dwy, dwz) = (sb.dwx[k], sb.dwy[k], sb.dwz[k]);
        let z0 = sb.z0[k];
        let slope = wb.gx[k] * dwx + wb.gy[k] * dwy + wb.gz[k] * dwz;
        let step = -wb.f[k] / slope;
        let dz = if (slope > 1e-3) & (step.abs() <= 0.05 * z0 + 0.2) {
            step
        } else {
            0.0
        };
        let z1 = z0 + dz;
        let valid = (sb.iz[k] > iz_far) & (z1 < max_depth);
        sb.valid[k] = if valid { 1.0 } else { 0.0 };
        sb.z1[k] = if valid { z1 } else { 0.0 };
        let iz1 = 1.0 / z1;
        sb.tx[k] = wb.u[k] + dz * dwx;
        sb.ty[k] = wb.v[k] + dz * dwy;
        sb.arc[k] = wb.arc[k] + dz * dwz;
        let inv_gl = 1.0
            / (wb.gx[k] * wb.gx[k] + wb.gy[k] * wb.gy[k] + wb.gz[k] * wb.gz[k])
                .sqrt()
                .max(1e-6);
        sb.nx[k] = -wb.gx[k] * inv_gl;
        sb.ny[k] = -wb.gy[k] * inv_gl;
        sb.nz[k] = -wb.gz[k] * inv_gl;
        let rinv = sb.rinv[k];
        sb.irr[k] = light * sb.gain[k] * rinv * rinv * iz1 * iz1;
    }
}

/// Stage E of [`Simulator::shade`]: lighting by a point light at the tip, so the light direction is
/// the reversed view ray (rinv = 1 / |ray|). Tangent around the lumen is (-sin, cos, 0), along it
/// (0, 0, 1).
#[inline(never)]
fn stage_light(wb: &WallBatch, sb: &mut ShadeBatch) {
    let kb = 0.6;
    for k in 0..BATCH {
        let b0 = kb * sb.bump[0][k];
        let nx = sb.nx[k] - b0 * wb.sin[k];
        let ny = sb.ny[k] + b0 * wb.cos[k];
        let nz = sb.nz[k] + kb * sb.bump[1][k];
        let inv_nl = 1.0 / (nx * nx + ny * ny + nz * nz).sqrt().max(1e-6);
        let ndl = (-(nx * sb.dwx[k] + ny * sb.dwy[k] + nz * sb.dwz[k]) * (sb.rinv[k] * inv_nl))
            .clamp(0.0, 1.0);
        let irr = sb.irr[k];
        let diff = irr * (0.85 * ndl + 0.15);
        let n2 = ndl * ndl;
        let n4 = n2 * n2;
        let n8 = n4 * n4;
        let n16 = n8 * n8;
        let n32 = n16 * n16;
        let n64 = n32 * n32;
        let spec = irr * sb.alb[3][k] * (1.6 * n64 + 0.08 * n8);
        // Pixels without a hit get no light (the mask is 1 or 0; values are finite).
        let m = sb.valid[k];
        sb.lin[0][k] = m * (sb.alb[0][k] * diff + spec);
        sb.lin[1][k] = m * (sb.alb[1][k] * diff + 0.96 * spec);
        sb.lin[2][k] = m * (sb.alb[2][k] * diff + 0.93 * spec);
    }
}

/// Stream label of the sensor noise ("nois").
const NOISE_STREAM: u64 = 0x6e6f_6973_0000_0000;

/// Tone mapping and sensor noise of one pixel.
struct ToneMap<'a> {
    lut: &'a [f32],
    sigma: &'a [f32],
    noisy: bool,
    scale: f32,
}

impl<'a> ToneMap<'a> {
    fn new(lut: &'a [f32], sigma: &'a [f32], noisy: bool) -> Self {
        ToneMap {
            lut,
            sigma,
            noisy,
            scale: (LUT_N - 1) as f32 / LUT_MAX.sqrt(),
        }
    }

    /// Standard-normal noise for one pixel's three channels (drawn only when noise is on).
    #[inline(always)]
    fn noise(&self, rng: &mut Rng) -> [f32; 3] {
        if self.noisy {
            rng.gauss3()
        } else {
            [0.0; 3]
        }
    }

    /// Linear radiance to 8-bit RGB with signal-dependent noise `g` (standard normal).
    #[inline(always)]
    fn apply(&self, lin: [f32; 3], g: [f32; 3]) -> [u8; 3] {
        let mut out = [0u8; 3];
        for c in 0..3 {
            let idx = ((lin[c].max(0.0).sqrt() * self.scale) as usize).min(LUT_N - 1);
            let v = self.lut[idx];
            let s = self.sigma[(v as usize).min(255)];
            out[c] = (v + s * g[c] + 0.5).clamp(0.0, 255.0) as u8;
        }
        out
    }
}

/// The camera of one rendered instant, in the tube's local frame.
#[derive(Clone, Copy)]
struct View {
    /// Camera centre, mm.
    cam: [f32; 3],
    /// Camera x, y and z axes in the tube frame.
    ex: [f32; 3],
    ey: [f32; 3],
    ez: [f32; 3],
    /// Deformation at this instant.
    def: Deform,
}

#[derive(Clone, Copy, Default)]
struct ScreenVert {
    x: f32,
    y: f32,
    iz: f32,
}

/// A simulated endoscope: call [`Simulator::render_next`] once per frame.
pub struct Simulator {
    cfg: SimConfig,
    tube: Tube,
    tex: Texture,
    path: PathGen,
    next: u64,
    prev_pose: Option<Pose>,
    /// Per pixel: ray x (camera frame, z = 1).
    ray_x: Vec<f32>,
    /// Per pixel: ray y (camera frame, z = 1).
    ray_y: Vec<f32>,
    /// Per pixel: 1 / ray length.
    ray_inv: Vec<f32>,
    /// Per pixel: light gain (spot, vignetting, soft edge; 0 outside the field of view).
    ray_gain: Vec<f32>,
    wall: Box<WallBatch>,
    batch: Box<ShadeBatch>,
    /// Per row: first and last column inside the round field of view (empty when first > last).
    spans: Vec<(i32, i32)>,
    first_row: i32,
    last_row: i32,
    inv_z: Vec<f32>,
    accum: Vec<f32>,
    depth_tmp: Vec<f32>,
    ring_trig: Vec<[f32; 6]>,
    verts: Vec<CamVert>,
    sverts: Vec<ScreenVert>,
    ring_s: Vec<f32>,
    /// Farthest axial distance from the camera at which the wall can be visible, mm.
    reach: f32,
    outcode: Vec<u8>,
    lut: Vec<f32>,
    sigma: Vec<f32>,
}

/// Fast atan2 in radians, `[-pi, pi]`, max error about 1e-5 rad; plain arithmetic only and no
/// branches, so that it vectorises. `atan2(0, 0)` is 0.
#[inline(always)]
pub(crate) fn atan2_approx(y: f32, x: f32) -> f32 {
    let ax = x.abs();
    let ay = y.abs();
    let mx = ax.max(ay).max(1e-30);
    let a = ax.min(ay) / mx;
    let s = a * a;
    // Minimax polynomial for atan on [0, 1].
    let p = ((((-0.004_054_058 * s + 0.021_856_2) * s - 0.055_909_887) * s + 0.096_420_05) * s
        - 0.139_289_82)
        * s
        + 0.199_668_53;
    let r = ((p * s - 0.333_329_5) * s) * a + a;
    let r = if ay > ax { 0.5 * PI - r } else { r };
    let r = if x < 0.0 { PI - r } else { r };
    if y < 0.0 {
        -r
    } else {
        r
    }
}

fn tone(x: f64) -> f64 {
    // Soft shoulder, then display gamma.
    let y = 1.0 - libm::exp(-1.4 * x);
    255.0 * libm::pow(y.max(0.0), 1.0 / 2.2)
}

impl Simulator {
    /// A simulator for `cfg` (validated here). Builds the lumen and its texture; no frame is
    /// rendered yet.
    pub fn new(cfg: SimConfig) -> Result<Simulator, SimError> {
        cfg.validate()?;
        let tube = Tube::new(&cfg);
        Ok(Self::with_tube(cfg, tube))
    }

    fn with_tube(cfg: SimConfig, tube: Tube) -> Simulator {
        let (h, w) = (cfg.size.height as usize, cfg.size.width as usize);
        let k = cfg.intrinsics;
        let r_fov = cfg.fov_circle * 0.5 * cfg.size.width as f64;
        let (ccx, ccy) = (
            0.5 * (cfg.size.width as f64 - 1.0),
            0.5 * (cfg.size.height as f64 - 1.0),
        );
        let mut ray_x = vec![0f32; h * w];
        let mut ray_y = vec![0f32; h * w];
        let mut ray_inv = vec![0f32; h * w];
        let mut ray_gain = vec![0f32; h * w];
        let mut spans = vec![(0i32, -1i32); h];
        let (mut first_row, mut last_row) = (h as i32, -1i32);
        let mut max_len = 1.0f64;
        for v in 0..h {
            for u in 0..w {
                let x = (u as f64 - k.cx) / k.fx;
                let y = (v as f64 - k.cy) / k.fy;
                let dn = (x * x + y * y + 1.0).sqrt();
                let inv_dn = 1.0 / dn;
                let du = u as f64 - ccx;
                let dv = v as f64 - ccy;
                let rho = (du * du + dv * dv).sqrt();
                let inside = rho <= r_fov;
                let gain = if inside {
                    // Spot falloff of the light guide (cos^3 off the axis), lens vignetting
                    // towards the rim, and a one-pixel soft edge of the round field of view.
                    let cos_a = 1.0 / dn;
                    let spot = cos_a * cos_a * cos_a;
                    let q = rho / r_fov;
                    let vig = 1.0 - 0.35 * q * q;
                    let edge = (r_fov - rho + 0.5).clamp(0.0, 1.0);
                    spot * vig * edge
                } else {
                    0.0
                };
                ray_x[v * w + u] = x as f32;
                ray_y[v * w + u] = y as f32;
                ray_inv[v * w + u] = inv_dn as f32;
                ray_gain[v * w + u] = gain as f32;
                if inside {
                    max_len = max_len.max(dn);
                    let sp = &mut spans[v];
                    if sp.0 > sp.1 {
                        *sp = (u as i32, u as i32);
                    } else {
                        sp.1 = u as i32;
                    }
                    first_row = first_row.min(v as i32);
                    last_row = last_row.max(v as i32);
                }
            }
        }
        let ring_trig = (0..NSEG)
            .map(|j| {
                let th = 2.0 * core::f64::consts::PI * j as f64 / NSEG as f64;
                [
                    libm::cos(th) as f32,
                    libm::sin(th) as f32,
                    libm::cos(2.0 * th) as f32,
                    libm::sin(2.0 * th) as f32,
                    libm::cos(3.0 * th) as f32,
                    libm::sin(3.0 * th) as f32,
                ]
            })
            .collect();
        let lut = (0..LUT_N)
            .map(|i| {
                let q = i as f64 / (LUT_N - 1) as f64;
                tone(q * q * LUT_MAX as f64) as f32
            })
            .collect();
        // Noise: shot noise growing with the square root of the signal plus a read-noise floor,
        // `noise` levels at mid grey.
        let sigma = (0..256)
            .map(|v| (cfg.noise * libm::sqrt((v as f64 + 12.0) / (128.0 + 12.0))) as f32)
            .collect();
        Simulator {
            tex: Texture::new(cfg.seed),
            path: PathGen::new(&cfg),
            tube,
            next: 0,
            prev_pose: None,
            ray_x,
            ray_y,
            ray_inv,
            ray_gain,
            wall: WallBatch::new(),
            batch: ShadeBatch::new(),
            spans,
            first_row,
            last_row,
            inv_z: vec![0.0; h * w],
            accum: vec![0.0; 3 * h * w],
            depth_tmp: vec![0.0; h * w],
            ring_trig,
            verts: Vec::new(),
            sverts: Vec::new(),
            ring_s: Vec::new(),
            reach: (cfg.max_depth_mm * max_len + 5.0) as f32,
            outcode: Vec::new(),
            lut,
            sigma,
            cfg,
        }
    }

    /// The settings this simulator was made with.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Index of the frame the next [`Simulator::render_next`] call renders.
    pub fn next_index(&self) -> u64 {
        self.next
    }

    /// Renders the next frame into caller buffers: `rgb` is RGB8 interleaved `[H, W, 3]`
    /// row-major (`3 * H * W` bytes) and `depth_mm` is `[H, W]` depth (z in the camera frame) in
    /// millimetres, 0 where invalid (outside the round field of view, or lumen farther than
    /// `max_depth_mm`). No allocation, no disk access.
    pub fn render_next(
        &mut self,
        rgb: &mut [u8],
        depth_mm: &mut [f32],
    ) -> Result<FrameInfo, SimError> {
        self.check_buffers(rgb, depth_mm)?;
        let i = self.next;
        let t = i as f64 / self.cfg.fps;
        let (pose, jumped) = self.path.pose(i, &self.tube);
        let samples = self.cfg.motion_blur.max(1);
        let blur_from = match self.prev_pose {
            Some(p) if samples > 1 && !jumped => Some(p),
            _ => None,
        };
        match blur_from {
            Some(prev) => {
                self.accum.fill(0.0);
                // Exposure over the last half frame interval; the last sample is the frame's own
                // pose, whose depth is returned.
                let wgt = 1.0 / samples as f32;
                let dt = 1.0 / self.cfg.fps;
                for k in 0..samples {
                    let a = 0.5 + 0.5 * (k + 1) as f64 / samples as f64;
                    let p = prev.lerp(&pose, a);
                    let ts = t - (1.0 - a) * dt;
                    let last = k + 1 == samples;
                    self.render_view_linear(&p, ts, wgt, last, None);
                }
                self.finish(i, rgb, depth_mm);
            }
            None => self.render_view_linear(&pose, t, 1.0, true, Some((rgb, depth_mm, i))),
        }
        self.prev_pose = Some(pose);
        self.next += 1;
        Ok(FrameInfo {
            index: i,
            timestamp_s: t,
            pose,
            jumped,
        })
    }

    /// Renders the view from an arbitrary camera-to-world `pose` (mm) at time `t_s` seconds into
    /// caller buffers (same layout as [`Simulator::render_next`]), without motion blur and without
    /// advancing the sequence. Sensor noise is drawn as for frame `noise_index`.
    pub fn render_view(
        &mut self,
        pose: &Pose,
        t_s: f64,
        noise_index: u64,
        rgb: &mut [u8],
        depth_mm: &mut [f32],
    ) -> Result<(), SimError> {
        self.check_buffers(rgb, depth_mm)?;
        if !(t_s.is_finite()
            && pose.t.iter().all(|v| v.is_finite())
            && pose.q.iter().all(|v| v.is_finite()))
        {
            return Err(SimError::InvalidConfig(
                "pose and time must be finite".into(),
            ));
        }
        self.render_view_linear(pose, t_s, 1.0, true, Some((rgb, depth_mm, noise_index)));
        Ok(())
    }

    fn check_buffers(&self, rgb: &[u8], depth: &[f32]) -> Result<(), SimError> {
        let n = self.cfg.size.pixels();
        if rgb.len() != 3 * n {
            return Err(SimError::BufferSize {
                what: "rgb",
                expected: 3 * n,
                got: rgb.len(),
            });
        }
        if depth.len() != n {
            return Err(SimError::BufferSize {
                what: "depth_mm",
                expected: n,
                got: depth.len(),
            });
        }
        Ok(())
    }

    /// Tone-maps the accumulated radiance, adds sensor noise and writes the caller buffers (used
    /// with motion blur, where several views are accumulated first).
    fn finish(&mut self, index: u64, rgb: &mut [u8], depth_mm: &mut [f32]) {
        let mut rng = Rng::new(self.cfg.seed, NOISE_STREAM ^ index);
        self.clear_outside(rgb, depth_mm);
        let tone = ToneMap::new(&self.lut, &self.sigma, self.cfg.noise > 0.0);
        let w = self.cfg.size.width as usize;
        for row in self.first_row.max(0)..=self.last_row {
            let (lo, hi) = self.spans[row as usize];
            for colm in lo..=hi {
                let p = row as usize * w + colm as usize;
                depth_mm[p] = self.depth_tmp[p];
                let a = &self.accum[3 * p..3 * p + 3];
                let g = tone.noise(&mut rng);
                rgb[3 * p..3 * p + 3].copy_from_slice(&tone.apply([a[0], a[1], a[2]], g));
            }
        }
    }

    /// Renders the view from `pose` at time `t_s`: into the caller buffers `out` when given,
    /// otherwise adding `weight` times the linear radiance into `accum` (and the depth into
    /// `depth_tmp` when `keep_depth`).
    fn render_view_linear(
        &mut self,
        pose: &Pose,
        t_s: f64,
        weight: f32,
        keep_depth: bool,
        out: Option<(&mut [u8], &mut [f32], u64)>,
    ) {
        let cfg = self.cfg;
        let def: Deform = self.tube.deform_at(t_s, cfg.deform_amplitude, cfg.seed);
        // Work in the tube's local frame: shift z by whole periods so that f32 keeps precision.
        let shift = PERIOD_MM * (pose.t[2] / PERIOD_MM).floor();
        let m = pose.matrix();
        let cam = [
            pose.t[0] as f32,
            pose.t[1] as f32,
            (pose.t[2] - shift) as f32,
        ];
        // Columns of the camera-to-world rotation: camera x, y, z axes in the world.
        let col = |j: usize| [m[0][j] as f32, m[1][j] as f32, m[2][j] as f32];
        let view = View {
            cam,
            ex: col(0),
            ey: col(1),
            ez: col(2),
            def,
        };
        let nr = self.build_mesh(&view);
        self.rasterise_mesh(nr);
        self.shade(&view, weight, keep_depth, out);
    }

    /// Builds the mesh rings (camera-frame vertices in `verts`) over the stretch of lumen the
    /// camera can see, finer near the camera. Returns the number of rings.
    #[inline(never)]
    fn build_mesh(&mut self, view: &View) -> usize {
        let View {
            cam,
            ex,
            ey,
            ez,
            def,
        } = *view;
        // A visible point is at most max_depth * |ray| from the camera.
        let reach = self.reach;
        let s_cam = cam[2];
        let mut ring_s = std::mem::take(&mut self.ring_s);
        ring_s.clear();
        let mut s = ((s_cam - reach) / 8.0).floor() * 8.0;
        while s <= s_cam + reach {
            ring_s.push(s);
            let d = (s - s_cam).abs();
            let step = if d < 12.0 {
                0.5
            } else if d < 32.0 {
                1.0
            } else if d < 70.0 {
                2.0
            } else if d < 140.0 {
                4.0
            } else {
                8.0
            };
            s = ((s / step).floor() + 1.0) * step;
        }
        let nr = ring_s.len();
        self.verts.clear();
        for &s in &ring_s {
            let (v, x0, y0) = self.tube.ring(s);
            for trig in &self.ring_trig {
                let r = Tube::ring_point(&v, trig, &def);
                let d = [
                    x0 + r * trig[0] - cam[0],
                    y0 + r * trig[1] - cam[1],
                    s - cam[2],
                ];
                self.verts.push(CamVert {
                    x: d[0] * ex[0] + d[1] * ex[1] + d[2] * ex[2],
                    y: d[0] * ey[0] + d[1] * ey[1] + d[2] * ey[2],
                    z: d[0] * ez[0] + d[1] * ez[1] + d[2] * ez[2],
                });
            }
        }
        self.ring_s = ring_s;
        nr
    }

    /// Rasterises the mesh's inverse depth into `inv_z`, clipping at the near plane.
    #[inline(never)]
    fn rasterise_mesh(&mut self, nr: usize) {
        let k = self.cfg.intrinsics;
        let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
        let iz_far = 1.0 / self.cfg.max_depth_mm as f32;
        self.inv_z.fill(iz_far);
        let proj = |p: CamVert| ScreenVert {
            x: fx * p.x / p.z + cx,
            y: fy * p.y / p.z + cy,
            iz: 1.0 / p.z,
        };
        // Project every vertex once, with an out-code: 1 behind the near plane, 2/4/8/16 beyond
        // the left/right/top/bottom edge of the picture.
        let (wmax, hmax) = (self.cfg.size.width as f32, self.cfg.size.height as f32);
        self.sverts.clear();
        self.outcode.clear();
        for v in &self.verts {
            if v.z >= NEAR_MM {
                let sv = proj(*v);
                let mut oc = 0u8;
                if sv.x < -1.0 {
                    oc |= 2;
                }
                if sv.x > wmax {
                    oc |= 4;
                }
                if sv.y < -1.0 {
                    oc |= 8;
                }
                if sv.y > hmax {
                    oc |= 16;
                }
                self.sverts.push(sv);
                self.outcode.push(oc);
            } else {
                self.sverts.push(ScreenVert::default());
                self.outcode.push(1);
            }
        }
        for r in 0..nr.saturating_sub(1) {
            for j in 0..NSEG {
                let j1 = (j + 1) % NSEG;
                let ia = r * NSEG + j;
                let ib = r * NSEG + j1;
                let ic = (r + 1) * NSEG + j1;
                let id = (r + 1) * NSEG + j;
                let oc = [
                    self.outcode[ia],
                    self.outcode[ib],
                    self.outcode[ic],
                    self.outcode[id],
                ];
                if oc[0] & oc[1] & oc[2] & oc[3] != 0 {
                    continue;
                }
                if (oc[0] | oc[1] | oc[2] | oc[3]) & 1 == 0 {
                    let (a, b, c, d) = (
                        self.sverts[ia],
                        self.sverts[ib],
                        self.sverts[ic],
                        self.sverts[id],
                    );
                    self.raster(a, b, c);
                    self.raster(a, c, d);
                    continue;
                }
                let a = self.verts[ia];
                let b = self.verts[ib];
                let c = self.verts[ic];
                let d = self.verts[id];
                for tri in [[a, b, c], [a, c, d]] {
                    let near = tri.iter().filter(|v| v.z >= NEAR_MM).count();
                    if near == 3 {
                        self.raster(proj(tri[0]), proj(tri[1]), proj(tri[2]));
                    } else if near > 0 {
                        // Clip against the near plane (Sutherland-Hodgman, one plane).
                        let mut poly = [CamVert::default(); 4];
                        let mut n = 0;
                        for e in 0..3 {
                            let p = tri[e];
                            let q = tri[(e + 1) % 3];
                            let pin = p.z >= NEAR_MM;
                            let qin = q.z >= NEAR_MM;
                            if pin {
                                poly[n] = p;
                                n += 1;
                            }
                            if pin != qin {
                                let t = (NEAR_MM - p.z) / (q.z - p.z);
                                poly[n] = CamVert {
                                    x: p.x + t * (q.x - p.x),
                                    y: p.y + t * (q.y - p.y),
                                    z: NEAR_MM,
                                };
                                n += 1;
                            }
                        }
                        for f in 1..n.saturating_sub(1) {
                            self.raster(proj(poly[0]), proj(poly[f]), proj(poly[f + 1]));
                        }
                    }
                }
            }
        }
    }

    /// Refines every covered pixel's depth with a Newton step on the exact wall and shades it,
    /// in batches of up to [`BATCH`] pixels of a row (structure-of-arrays, so that the arithmetic
    /// vectorises; the results do not depend on the batching). With `out` (the caller's RGB and
    /// depth buffers and the frame index for the noise) the pixels are tone-mapped and written
    /// there directly; without it, `weight` times the linear radiance is added into `accum` and,
    /// when `keep_depth`, the depth goes to `depth_tmp`.
    #[inline(never)]
    #[allow(clippy::needless_range_loop)]
    fn shade(
        &mut self,
        view: &View,
        weight: f32,
        keep_depth: bool,
        mut out: Option<(&mut [u8], &mut [f32], u64)>,
    ) {
        let cfg = self.cfg;
        let View {
            cam,
            ex,
            ey,
            ez,
            def,
        } = *view;
        let max_depth = cfg.max_depth_mm as f32;
        let iz_far = 1.0 / max_depth;
        let w = cfg.size.width as usize;
        let tex_x = TW as f32 / (2.0 * PI);
        let tex_y = 1.0 / DS_TEX;
        let light = LIGHT * cfg.exposure as f32;
        let mut rng = Rng::new(cfg.seed, NOISE_STREAM ^ out.as_ref().map_or(0, |o| o.2));
        if let Some((rgb, depth, _)) = out.as_mut() {
            self.clear_outside(rgb, depth);
        }
        let tone = ToneMap::new(&self.lut, &self.sigma, cfg.noise > 0.0);
        let wb = &mut *self.wall;
        let sb = &mut *self.batch;
        let tube = &self.tube;
        let tex = &self.tex;
        for row in self.first_row.max(0)..=self.last_row {
            let (lo, hi) = self.spans[row as usize];
            let mut start = lo;
            while start <= hi {
                let n = ((hi - start + 1) as usize).min(BATCH);
                let p0 = row as usize * w + start as usize;
                start += n as i32;
                // A. Inputs and the mesh's first guess of the hit point.
                sb.rx[..n].copy_from_slice(&self.ray_x[p0..p0 + n]);
                sb.ry[..n].copy_from_slice(&self.ray_y[p0..p0 + n]);
                sb.rinv[..n].copy_from_slice(&self.ray_inv[p0..p0 + n]);
                sb.gain[..n].copy_from_slice(&self.ray_gain[p0..p0 + n]);
                sb.iz[..n].copy_from_slice(&self.inv_z[p0..p0 + n]);
                for k in 0..BATCH {
                    let iz = sb.iz[k];
                    let z0 = 1.0 / iz;
                    let (rx, ry) = (sb.rx[k], sb.ry[k]);
                    let dwx = rx * ex[0] + ry * ey[0] + ez[0];
                    let dwy = rx * ex[1] + ry * ey[1] + ez[1];
                    let dwz = rx * ex[2] + ry * ey[2] + ez[2];
                    sb.z0[k] = z0;
                    sb.dwx[k] = dwx;
                    sb.dwy[k] = dwy;
                    sb.dwz[k] = dwz;
                    sb.px[k] = cam[0] + z0 * dwx;
                    sb.py[k] = cam[1] + z0 * dwy;
                    sb.pz[k] = cam[2] + z0 * dwz;
                }
                // B. The exact wall at the guess.
                tube.eval_batch(n, &sb.px, &sb.py, &sb.pz, &def, wb);
                stage_newton(wb, sb, iz_far, max_depth, light);
                for k in 0..BATCH {
                    let (u1, v1) = (sb.tx[k], sb.ty[k]);
                    sb.tx[k] = atan2_approx(v1, u1) * tex_x;
                    sb.ty[k] = sb.arc[k] * tex_y;
                }
                // D. Texture lookups.
                for k in 0..n {
                    let (alb, bump) = tex.sample(sb.tx[k], sb.ty[k]);
                    sb.alb[0][k] = alb[0];
                    sb.alb[1][k] = alb[1];
                    sb.alb[2][k] = alb[2];
                    sb.alb[3][k] = alb[3];
                    sb.bump[0][k] = bump[0];
                    sb.bump[1][k] = bump[1];
                }
                stage_light(wb, sb);
                // F. Output.
                match out.as_mut() {
                    Some((rgb, depth, _)) => {
                        depth[p0..p0 + n].copy_from_slice(&sb.z1[..n]);
                        for k in 0..n {
                            let g = tone.noise(&mut rng);
                            let lin = [sb.lin[0][k], sb.lin[1][k], sb.lin[2][k]];
                            let q = 3 * (p0 + k);
                            rgb[q..q + 3].copy_from_slice(&tone.apply(lin, g));
                        }
                    }
                    None => {
                        if keep_depth {
                            self.depth_tmp[p0..p0 + n].copy_from_slice(&sb.z1[..n]);
                        }
                        for k in 0..n {
                            if sb.valid[k] < 0.5 {
                                continue;
                            }
                            let q = 3 * (p0 + k);
                            let acc = &mut self.accum[q..q + 3];
                            acc[0] += weight * sb.lin[0][k];
                            acc[1] += weight * sb.lin[1][k];
                            acc[2] += weight * sb.lin[2][k];
                        }
                    }
                }
            }
        }
    }

    /// Zeroes the pixels outside the round field of view.
    fn clear_outside(&self, rgb: &mut [u8], depth: &mut [f32]) {
        let w = self.cfg.size.width as usize;
        for (row, &(lo, hi)) in self.spans.iter().enumerate() {
            let (a, b) = if lo > hi {
                (w, w)
            } else {
                (lo as usize, hi as usize + 1)
            };
            let base = row * w;
            depth[base..base + a].fill(0.0);
            depth[base + b..base + w].fill(0.0);
            rgb[3 * base..3 * (base + a)].fill(0);
            rgb[3 * (base + b)..3 * (base + w)].fill(0);
        }
    }

    /// Rasterises one triangle's inverse depth into `inv_z` (nearest wins). Triangles facing away
    /// (the far side of folds) are skipped.
    #[inline]
    fn raster(&mut self, a: ScreenVert, b: ScreenVert, c: ScreenVert) {
        let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        if area.is_nan() || area <= 0.0 {
            return;
        }
        // Bounding box in whole pixels, clamped to the field of view (also keeps the integer
        // conversions in range).
        let lim = |v: f32, lo: f32, hi: f32| v.max(lo).min(hi);
        let ymin = -floor_i32(-lim(a.y.min(b.y).min(c.y), -2.0, 1e5)) as f32;
        let ymin = ymin.max(self.first_row as f32);
        let ymax =
            (floor_i32(lim(a.y.max(b.y).max(c.y), -2.0, 1e5)) as f32).min(self.last_row as f32);
        if ymin > ymax {
            return;
        }
        let xmin = (-floor_i32(-lim(a.x.min(b.x).min(c.x), -2.0, 1e5)) as f32).max(0.0);
        let xmax = floor_i32(lim(a.x.max(b.x).max(c.x), -2.0, 1e5)) as f32;
        let inv_area = 1.0 / area;
        let eps = -1e-5 * area;
        let w = self.cfg.size.width as usize;
        for y in ymin as i32..=ymax as i32 {
            let (lo, hi) = self.spans[y as usize];
            let x0 = xmin.max(lo as f32);
            let x1 = xmax.min(hi as f32);
            if x0 > x1 {
                continue;
            }
            let py = y as f32;
            // Edge functions at the first pixel of the row, then stepped along it.
            let mut e0 = (c.x - b.x) * (py - b.y) - (c.y - b.y) * (x0 - b.x);
            let mut e1 = (a.x - c.x) * (py - c.y) - (a.y - c.y) * (x0 - c.x);
            let mut e2 = (b.x - a.x) * (py - a.y) - (b.y - a.y) * (x0 - a.x);
            let (d0, d1, d2) = (-(c.y - b.y), -(a.y - c.y), -(b.y - a.y));
            let row = y as usize * w;
            for x in x0 as i32..=x1 as i32 {
                if e0 >= eps && e1 >= eps && e2 >= eps {
                    let iz = (e0 * a.iz + e1 * b.iz + e2 * c.iz) * inv_area;
                    let dst = &mut self.inv_z[row + x as usize];
                    if iz > *dst {
                        *dst = iz;
                    }
                }
                e0 += d0;
                e1 += d1;
                e2 += d2;
            }
        }
    }
}
