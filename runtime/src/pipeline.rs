//! [`Pipeline`]: the per-frame work between the camera and the network, and back.
//!
//! One call, [`Pipeline::process`], takes a camera [`Frame`] to an [`Output`]:
//! 1. crop and resize (bilinear, fixed point) so that the camera's intrinsics become the model's
//!    ([`CropResize`]), converting the pixel format to RGB8 on the way;
//! 2. the field-of-view mask (configured, or detected from the black border) blacks out everything
//!    outside the scope's round image; a thumbnail feeds the reset policy;
//! 3. the RGB8 rows go into the core's input tensor (the core quantises them to the blob's
//!    precision);
//! 4. the reset policy may zero the ConvLSTM state, then the core runs one time step;
//! 5. disparity (1/mm) becomes depth (mm) with a validity mask; the relative pose is integrated
//!    into the trajectory and the pose history.
//!
//! No allocation: the caller provides one 64-byte aligned arena of [`Pipeline::arena_len`] bytes,
//! which the pipeline splits into the core's arena and its own buffers.
//!
//! No threads of its own: [`Pipeline::process_with`] hands the parts of the int8 layers to a
//! caller's [`dsn_core::Parallel`] (on a hosted target, `pool::WorkerPool` with the `std`
//! feature: threads started once); the outputs are the same bits as [`Pipeline::process`]'s.

use dsn_core::{ExecError, Executor, Meta, Model, Parallel, Sequential};

use crate::color::ColorEncoding;
use crate::error::RuntimeError;
use crate::fov::{FovConfig, FovDetector, FovEllipse, FovMask, Observation};
use crate::frame::Frame;
use crate::policy::{PolicyConfig, ResetReason, StatePolicy, Thumbnail, THUMB_H, THUMB_W};
use crate::resize::{CropResize, Intrinsics};
use crate::se3::Pose;
use crate::timing::{Clock, NoClock, StageTimings, Stopwatch};
use crate::trajectory::{PoseHistory, PoseRecord, Trajectory};

/// The largest model input width or height served, pixels.
pub const MAX_INPUT_DIM: usize = 4096;

/// Poses kept by the pipeline's history (the newest [`POSE_HISTORY_LEN`] frames).
pub const POSE_HISTORY_LEN: usize = 256;

/// Alignment of the arena and of every buffer carved from it, bytes.
pub const ARENA_ALIGN: usize = 64;

const fn align_up(n: usize) -> usize {
    n.div_ceil(ARENA_ALIGN).saturating_mul(ARENA_ALIGN)
}

/// Settings of a [`Pipeline`]. Build with [`Config::new`] and adjust fields.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// The camera's intrinsics at the frame size, pixels, OpenCV convention (pixel centres at
    /// integer coordinates: a centred principal point of a 640-wide frame is 319.5).
    pub camera: Intrinsics,
    /// Frame width the camera delivers, pixels. Frames of another size are refused.
    pub frame_width: u32,
    /// Frame height the camera delivers, pixels.
    pub frame_height: u32,
    /// How the camera encodes colour: the Y'CbCr matrix of YUV formats and the quantization of
    /// every format (default: BT.601, limited range for YUV and full for RGB and grey, V4L2's rule
    /// for a camera that says nothing). Can be changed between frames with
    /// [`Pipeline::set_color`].
    pub color: ColorEncoding,
    /// Where the scope's round field of view comes from.
    pub fov: FovConfig,
    /// The mask is shrunk by this many model-input pixels on each semi-axis, so that the dim rim of
    /// the field of view counts as outside. >= 0.
    pub fov_margin_px: f32,
    /// When to reset the ConvLSTM state.
    pub policy: PolicyConfig,
    /// Depths below this are marked invalid, mm. >= 0.
    pub min_depth_mm: f32,
    /// Depths above this are marked invalid, mm. > `min_depth_mm`; may be infinite.
    pub max_depth_mm: f32,
    /// The most parts of a layer the [`dsn_core::Parallel`] given to [`Pipeline::process_with`]
    /// runs at once (its `parts()`; 1 by default). The arena holds one kernel scratch per part
    /// ([`Model::arena_len_for`]); a `Parallel` with more parts splits layers into this many.
    pub parts: usize,
}

impl Config {
    /// A configuration for a `frame_width` x `frame_height` camera with intrinsics `camera`
    /// (pixels, OpenCV convention), with defaults: limited-range YUV, field of view detected from
    /// the black border with a 2 px margin, [`PolicyConfig::default`], depths valid in
    /// [1 mm, 500 mm].
    pub fn new(camera: Intrinsics, frame_width: u32, frame_height: u32) -> Self {
        Config {
            camera,
            frame_width,
            frame_height,
            color: ColorEncoding::DEFAULT,
            fov: FovConfig::default(),
            fov_margin_px: 2.0,
            policy: PolicyConfig::default(),
            min_depth_mm: 1.0,
            max_depth_mm: 500.0,
            parts: 1,
        }
    }

    fn validate(&self) -> Result<(), RuntimeError> {
        self.policy.validate()?;
        let depth_ok = self.min_depth_mm >= 0.0
            && self.min_depth_mm.is_finite()
            && self.max_depth_mm > self.min_depth_mm;
        let margin_ok = self.fov_margin_px >= 0.0 && self.fov_margin_px.is_finite();
        if !depth_ok || !margin_ok {
            return Err(RuntimeError::BadConfig);
        }
        Ok(())
    }
}

/// The model's training intrinsics in the OpenCV convention used throughout this crate.
///
/// The blob states them in the same convention (pixel centres at integer coordinates, so a centred
/// principal point of a 256-wide input is 127.5), so they are passed through unchanged.
pub fn model_intrinsics(meta: &Meta) -> Intrinsics {
    let k = meta.intrinsics;
    Intrinsics {
        fx: k.fx,
        fy: k.fy,
        cx: k.cx,
        cy: k.cy,
    }
}

/// Byte sizes of the pieces the arena is split into, each rounded up to [`ARENA_ALIGN`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArenaLayout {
    /// The core's arena ([`Model::arena_len_for`] the configuration's parts).
    pub core: usize,
    /// Depth in mm, `f32` `[H, W]`.
    pub depth: usize,
    /// The masked RGB8 input image, `[H, W, 3]`.
    pub image: usize,
    /// The validity mask, one byte per pixel, `[H, W]`.
    pub valid: usize,
}

impl ArenaLayout {
    /// The layout for a core arena of `core_arena_len` bytes and an `input_width` x `input_height`
    /// model input (pixels). `const`, so firmware can size a `static` from the quantizer's constants.
    pub const fn new(core_arena_len: usize, input_width: usize, input_height: usize) -> Self {
        let px = input_width * input_height;
        ArenaLayout {
            core: align_up(core_arena_len),
            depth: align_up(4 * px),
            image: align_up(3 * px),
            valid: align_up(px),
        }
    }

    /// Total bytes (saturating: a total of `usize::MAX` cannot be allocated and is refused).
    pub const fn total(&self) -> usize {
        self.core
            .saturating_add(self.depth)
            .saturating_add(self.image)
            .saturating_add(self.valid)
    }
}

fn check_model(meta: &Meta) -> Result<(usize, usize), RuntimeError> {
    let (w, h) = (meta.input_width as usize, meta.input_height as usize);
    if w < THUMB_W
        || h < THUMB_H
        || w > MAX_INPUT_DIM
        || h > MAX_INPUT_DIM
        || meta.input_channels != 3
    {
        return Err(RuntimeError::UnsupportedModel);
    }
    let k = model_intrinsics(meta);
    let ok = [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) && k.fx > 0.0 && k.fy > 0.0;
    if !ok {
        return Err(RuntimeError::UnsupportedModel);
    }
    Ok((w, h))
}

/// The depth output of one frame: a view over the pipeline's arena.
#[derive(Clone, Copy, Debug)]
pub struct DepthMap<'p> {
    width: u32,
    height: u32,
    depth_mm: &'p [f32],
    valid: &'p [u8],
}

impl<'p> DepthMap<'p> {
    /// Width, model-input pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, model-input pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Depth (z along the optical axis, not range) in mm, `[H, W]` row-major at the model's input
    /// size and intrinsics ([`Pipeline::model_intrinsics`]). Invalid pixels hold 0.0.
    pub fn depth_mm(&self) -> &'p [f32] {
        self.depth_mm
    }

    /// Validity, `[H, W]`: 1 where the pixel is inside the field of view and its depth is finite and
    /// within [`Config::min_depth_mm`], [`Config::max_depth_mm`]; 0 elsewhere.
    pub fn valid(&self) -> &'p [u8] {
        self.valid
    }

    /// The depth at column `x`, row `y` in mm, or `None` if invalid or outside.
    pub fn get(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y * self.width + x) as usize;
        match self.valid.get(i) {
            Some(&1) => self.depth_mm.get(i).copied(),
            _ => None,
        }
    }

    /// Number of valid pixels.
    pub fn valid_count(&self) -> usize {
        self.valid.iter().filter(|&&v| v != 0).count()
    }
}

/// What [`Pipeline::process`] returns for one frame.
#[derive(Clone, Copy, Debug)]
pub struct Output<'p> {
    /// The pipeline's frame counter (0 for the first frame processed).
    pub frame: u32,
    /// The frame's capture sequence number, if it carried one.
    pub sequence: Option<u32>,
    /// The frame's capture time, microseconds, if it carried one.
    pub timestamp_us: Option<u64>,
    /// Depth in mm and its validity mask.
    pub depth: DepthMap<'p>,
    /// The masked RGB8 image the network saw, `[H, W, 3]` at the model's input size.
    pub input_rgb: &'p [u8],
    /// `T_prev_cur`: this camera in the previous camera's frame (mm, OpenCV axes). The identity on
    /// a frame that reset the state (there is no previous frame to move from).
    pub relative: Pose,
    /// `T_world_cur`: this camera in the world frame of the current segment (mm, OpenCV axes).
    pub world: Pose,
    /// The trajectory segment: 0 from the first frame, +1 at every later reset (the world frame
    /// restarts at the identity).
    pub segment: u32,
    /// Why the state was reset before this frame, if it was.
    pub reset: Option<ResetReason>,
    /// The field-of-view mask applied (model-input pixels); `None` = the whole input.
    pub fov: FovMask,
    /// What this frame's field-of-view detection saw (`None` with a configured field of view):
    /// why the mask is what it is (e.g. [`Observation::Implausible`] with its reason when the
    /// whole input is used because the fit could not be a scope's).
    pub fov_observation: Option<Observation>,
    /// Per-stage timings, microseconds (zero without a clock).
    pub timings: StageTimings,
}

/// Bytes of a snapshot header: magic, version, total length, model CRC, state length, CRC.
const SNAP_HEADER: usize = 8 + 4 * 5;
const SNAP_MAGIC: [u8; 8] = *b"DSNSNAP\0";
const SNAP_VERSION: u32 = 1;
/// frames, trajectory (9 + 3 f32, steps, segment), policy flags and sequence, thumbnail.
const SNAP_BODY: usize = 4 + (12 * 4 + 4 + 4) + (4 + 4) + THUMB_W * THUMB_H;

/// The per-frame runtime around a [`dsn_core::Executor`]. See the module docs.
pub struct Pipeline<'m, 'a> {
    exec: Executor<'m, 'a>,
    model_crc: u32,
    depth: &'a mut [f32],
    image: &'a mut [u8],
    valid: &'a mut [u8],
    width: usize,
    height: usize,
    config: Config,
    model_k: Intrinsics,
    crop: CropResize,
    fixed_mask: FovMask,
    detector: Option<FovDetector>,
    policy: StatePolicy,
    trajectory: Trajectory,
    history: PoseHistory<POSE_HISTORY_LEN>,
    frames: u32,
}

impl<'m, 'a> Pipeline<'m, 'a> {
    /// Bytes of arena a pipeline for `model` and `config` needs (see [`ArenaLayout`]).
    ///
    /// Errors: [`RuntimeError::UnsupportedModel`] (input smaller than 32 x 24 or larger than
    /// [`MAX_INPUT_DIM`], not 3 channels, unusable intrinsics), [`RuntimeError::BadConfig`].
    pub fn arena_len(model: &Model<'_>, config: &Config) -> Result<usize, RuntimeError> {
        Ok(Self::layout(model, config)?.total())
    }

    fn layout(model: &Model<'_>, config: &Config) -> Result<ArenaLayout, RuntimeError> {
        config.validate()?;
        let (w, h) = check_model(model.meta())?;
        Ok(ArenaLayout::new(model.arena_len_for(config.parts), w, h))
    }

    /// Binds `model` to `arena` (64-byte aligned, at least [`Pipeline::arena_len`] bytes; the rest
    /// is unused) with the ConvLSTM state zeroed. The first processed frame resets
    /// ([`ResetReason::Start`]).
    ///
    /// Errors: those of [`Pipeline::arena_len`]; [`RuntimeError::ArenaTooSmall`],
    /// [`RuntimeError::ArenaMisaligned`]; [`RuntimeError::BadIntrinsics`],
    /// [`RuntimeError::FrameSize`], [`RuntimeError::CannotCover`] (the camera cannot be mapped onto
    /// the model's intrinsics); [`RuntimeError::BadConfig`] (field-of-view settings).
    pub fn new(
        model: &Model<'m>,
        config: Config,
        arena: &'a mut [u8],
    ) -> Result<Self, RuntimeError> {
        let layout = Self::layout(model, &config)?;
        let meta = *model.meta();
        let (w, h) = (meta.input_width as usize, meta.input_height as usize);
        if arena.len() < layout.total() {
            return Err(RuntimeError::ArenaTooSmall {
                needed: layout.total(),
                got: arena.len(),
            });
        }
        if !(arena.as_ptr() as usize).is_multiple_of(ARENA_ALIGN) {
            return Err(RuntimeError::ArenaMisaligned);
        }
        let model_k = model_intrinsics(&meta);
        let crop = CropResize::new(
            config.camera,
            config.frame_width,
            config.frame_height,
            model_k,
            w as u32,
            h as u32,
        )?;
        let (fixed_mask, detector) = match config.fov {
            FovConfig::Full => (None, None),
            FovConfig::Ellipse(e) => {
                if !(e.rx > 0.0 && e.ry > 0.0 && e.cx.is_finite() && e.cy.is_finite()) {
                    return Err(RuntimeError::BadConfig);
                }
                (Some(e), None)
            }
            FovConfig::CircleInFrame { cx, cy, radius } => {
                (Some(circle_to_input(&crop, cx, cy, radius)?), None)
            }
            FovConfig::Detect(d) => (None, Some(FovDetector::new(d)?)),
        };
        let policy = StatePolicy::new(config.policy)?;

        let (core, rest) = arena.split_at_mut(layout.core);
        let (depth, rest) = rest.split_at_mut(layout.depth);
        let (image, rest) = rest.split_at_mut(layout.image);
        let valid = &mut rest[..layout.valid];
        let depth: &mut [f32] =
            bytemuck::try_cast_slice_mut(depth).map_err(|_| RuntimeError::ArenaMisaligned)?;
        let exec = Executor::new(model, core).map_err(RuntimeError::Core)?;
        let px = w * h;
        let depth = &mut depth[..px];
        let image = &mut image[..3 * px];
        let valid = &mut valid[..px];
        depth.fill(0.0);
        image.fill(0);
        valid.fill(0);
        Ok(Pipeline {
            exec,
            model_crc: model.header().crc32,
            depth,
            image,
            valid,
            width: w,
            height: h,
            config,
            model_k,
            crop,
            fixed_mask,
            detector,
            policy,
            trajectory: Trajectory::new(),
            history: PoseHistory::new(),
            frames: 0,
        })
    }

    /// Processes one frame without timing (every timing reads 0), every layer on the calling
    /// thread. See [`Pipeline::process_timed`].
    pub fn process(&mut self, frame: &Frame<'_>) -> Result<Output<'_>, RuntimeError> {
        self.process_timed_with(frame, &NoClock, &Sequential)
    }

    /// Processes one frame without timing, running the parts of the int8 layers through `par`
    /// (e.g. a `pool::WorkerPool`, with the `std` feature). The outputs are the same bits as
    /// [`Pipeline::process`]'s for any [`Parallel`]. See [`Pipeline::process_timed_with`].
    pub fn process_with(
        &mut self,
        frame: &Frame<'_>,
        par: &dyn Parallel,
    ) -> Result<Output<'_>, RuntimeError> {
        self.process_timed_with(frame, &NoClock, par)
    }

    /// Processes one frame, timing each stage on `clock`, every layer on the calling thread.
    /// See [`Pipeline::process_timed_with`].
    pub fn process_timed<C: Clock + ?Sized>(
        &mut self,
        frame: &Frame<'_>,
        clock: &C,
    ) -> Result<Output<'_>, RuntimeError> {
        self.process_timed_with(frame, clock, &Sequential)
    }

    /// Processes one frame, timing each stage on `clock`; the core's int8 layers are split into
    /// `par.parts()` bands of rows run through `par` (`dsn_core::Executor::run_with`), float
    /// layers and the pipeline's own stages run on the calling thread. The outputs (depth,
    /// validity, poses, state) are the same bits for any [`Parallel`]; nothing is allocated.
    ///
    /// Errors, with nothing changed (state, trajectory, history, policy, mask, frame counter):
    /// [`RuntimeError::FrameGeometry`] (the frame is not the configured size). A frame whose bytes
    /// disagree with its format cannot reach this call: [`Frame::new`] refuses it.
    ///
    /// [`RuntimeError::Core`] (the core refused the input or the step): the trajectory, history,
    /// mask and frame counter are unchanged, but the core may have updated part of its state, so a
    /// reset is scheduled for the next frame ([`ResetReason::Requested`]).
    pub fn process_timed_with<C: Clock + ?Sized>(
        &mut self,
        frame: &Frame<'_>,
        clock: &C,
        par: &dyn Parallel,
    ) -> Result<Output<'_>, RuntimeError> {
        self.crop.check_frame(frame)?;
        let mut sw = Stopwatch::start(clock);
        let (w, h) = (self.width, self.height);
        let row = 3 * w;

        for (y, out) in self.image.chunks_exact_mut(row).enumerate() {
            self.crop
                .resize_row(frame, self.config.color, y as u32, out)?;
        }
        let resize_us = sw.lap();

        let (obs, mask): (Option<Observation>, FovMask) = match &self.detector {
            Some(d) => {
                let o = d.observe(self.image, w, h);
                (Some(o), d.peek(&o))
            }
            None => (None, self.fixed_mask),
        };
        let mask = mask.map(|e| e.shrunk(self.config.fov_margin_px));
        for (y, out) in self.image.chunks_exact_mut(row).enumerate() {
            let (a, b) = span(&mask, y, w);
            out[..3 * a].fill(0);
            out[3 * b..].fill(0);
        }
        let thumb = Thumbnail::from_rgb(self.image, w, h)?;
        let reset = self.policy.decide(frame.sequence(), &thumb);
        let mask_us = sw.lap();

        for (y, rgb) in self.image.chunks_exact(row).enumerate() {
            if let Err(e) = self.exec.write_input_row(y, rgb) {
                return Err(RuntimeError::Core(e));
            }
        }
        let quantize_us = sw.lap();

        if reset.is_some() {
            self.exec.reset_state();
        }
        if let Err(e) = self.exec.run_with(par) {
            self.policy.request_reset();
            return Err(RuntimeError::Core(e));
        }
        let net_pose = match self.exec.pose() {
            Ok(p) => p,
            Err(e) => {
                self.policy.request_reset();
                return Err(RuntimeError::Core(e));
            }
        };
        let infer_us = sw.lap();

        if let Err(e) = self.write_depth(&mask) {
            self.policy.request_reset();
            return Err(RuntimeError::Core(e));
        }
        // Commit: nothing below can fail.
        let relative = if reset.is_some() {
            if self.policy.started() {
                self.trajectory.restart();
            }
            Pose::IDENTITY
        } else {
            Pose::from_network(net_pose)
        };
        let world = if reset.is_some() {
            self.trajectory.pose()
        } else {
            self.trajectory.step(&relative)
        };
        self.policy.commit(frame.sequence(), &thumb);
        if let (Some(d), Some(o)) = (self.detector.as_mut(), obs.as_ref()) {
            d.commit(o);
        }
        let index = self.frames;
        self.frames = self.frames.wrapping_add(1);
        self.history.push(PoseRecord {
            frame: index,
            sequence: frame.sequence(),
            timestamp_us: frame.timestamp_us(),
            segment: self.trajectory.segment(),
            world,
        });
        let post_us = sw.lap();
        Ok(Output {
            frame: index,
            sequence: frame.sequence(),
            timestamp_us: frame.timestamp_us(),
            depth: DepthMap {
                width: w as u32,
                height: h as u32,
                depth_mm: self.depth,
                valid: self.valid,
            },
            input_rgb: self.image,
            relative,
            world,
            segment: self.trajectory.segment(),
            reset,
            fov: mask,
            fov_observation: obs,
            timings: StageTimings {
                resize_us,
                mask_us,
                quantize_us,
                infer_us,
                post_us,
                total_us: sw.total(),
            },
        })
    }

    /// Disparity (1/mm) to depth (mm) and validity, row by row through the mask.
    fn write_depth(&mut self, mask: &FovMask) -> Result<(), ExecError> {
        let w = self.width;
        let (lo, hi) = (self.config.min_depth_mm, self.config.max_depth_mm);
        let disp = self.exec.disparity()?;
        if disp.len() != w * self.height {
            return Err(ExecError::Internal("disparity size"));
        }
        let fast = disp.as_f32();
        for (y, (drow, vrow)) in self
            .depth
            .chunks_exact_mut(w)
            .zip(self.valid.chunks_exact_mut(w))
            .enumerate()
        {
            let (a, b) = span(mask, y, w);
            for (x, (d, v)) in drow.iter_mut().zip(vrow.iter_mut()).enumerate() {
                let i = y * w + x;
                let q = match fast {
                    Some(s) => s.get(i).copied(),
                    None => disp.get(i),
                }
                .unwrap_or(f32::NAN);
                let z = 1.0 / q;
                let ok = x >= a && x < b && q > 0.0 && z.is_finite() && z >= lo && z <= hi;
                *d = if ok { z } else { 0.0 };
                *v = u8::from(ok);
            }
        }
        Ok(())
    }

    /// The int8 kernel tier the core runs (see `dsn_core::Tier`; it decides speed, never bits).
    pub fn tier(&self) -> dsn_core::Tier {
        self.exec.tier()
    }

    /// Forces the core's int8 kernel tier, e.g. from the `DSN_TIER` environment variable on a
    /// hosted target. Every tier returns the same bits.
    ///
    /// Errors: `dsn_core::TierUnavailable` when this CPU cannot run the tier (nothing changes).
    pub fn set_tier(&mut self, tier: dsn_core::Tier) -> Result<(), dsn_core::TierUnavailable> {
        self.exec.set_tier(tier)
    }

    /// Asks for a state reset before the next frame (trajectory restarts, [`ResetReason::Requested`]).
    pub fn request_reset(&mut self) {
        self.policy.request_reset();
    }

    /// Bytes a snapshot takes: a 28-byte header, the runtime's own state (frame counter, trajectory,
    /// reset-policy memory) and the core's ConvLSTM state ([`dsn_core::Executor::state_len`]).
    pub fn snapshot_len(&self) -> usize {
        SNAP_HEADER + SNAP_BODY + self.exec.state_len()
    }

    /// Writes a snapshot into `out[..snapshot_len()]` and returns its length. With
    /// [`Pipeline::restore`] this gives freeze-frame review: snapshot, look around, restore, and the
    /// next frame continues as if nothing happened. The field-of-view mask and the pose history are
    /// not part of it (a property of the scope, and a log).
    ///
    /// Errors: [`RuntimeError::SnapshotBufferTooSmall`].
    pub fn snapshot(&self, out: &mut [u8]) -> Result<usize, RuntimeError> {
        let n = self.snapshot_len();
        let got = out.len();
        let out = out
            .get_mut(..n)
            .ok_or(RuntimeError::SnapshotBufferTooSmall { needed: n, got })?;
        let (head, rest) = out.split_at_mut(SNAP_HEADER);
        let (body, state) = rest.split_at_mut(SNAP_BODY);
        let mut wr = Writer { buf: body, at: 0 };
        wr.u32(self.frames);
        let p = self.trajectory.pose();
        for v in p.r.iter().flatten().chain(p.t.iter()) {
            wr.u32(v.to_bits());
        }
        wr.u32(self.trajectory.steps());
        wr.u32(self.trajectory.segment());
        let flags = u32::from(self.policy.started())
            | (u32::from(self.policy.last_sequence().is_some()) << 1)
            | (u32::from(self.policy.previous().is_some()) << 2);
        wr.u32(flags);
        wr.u32(self.policy.last_sequence().unwrap_or(0));
        let thumb = self.policy.previous().copied().unwrap_or_default();
        wr.bytes(&thumb.cells);
        self.exec
            .snapshot_state(state)
            .map_err(RuntimeError::Core)?;
        let crc = dsn_core::crc32::update(dsn_core::crc32::crc32(body), state);
        let mut hw = Writer { buf: head, at: 0 };
        hw.bytes(&SNAP_MAGIC);
        hw.u32(SNAP_VERSION);
        hw.u32(n as u32);
        hw.u32(self.model_crc);
        hw.u32(self.exec.state_len() as u32);
        hw.u32(crc);
        Ok(n)
    }

    /// Restores a snapshot taken by [`Pipeline::snapshot`] of a pipeline running the same model.
    /// Everything is checked before anything changes.
    ///
    /// Errors: [`RuntimeError::BadSnapshot`] (wrong magic, version, length, model or checksum), with
    /// the pipeline unchanged.
    pub fn restore(&mut self, snap: &[u8]) -> Result<(), RuntimeError> {
        let n = self.snapshot_len();
        if snap.len() != n {
            return Err(RuntimeError::BadSnapshot);
        }
        let (head, rest) = snap.split_at(SNAP_HEADER);
        let (body, state) = rest.split_at(SNAP_BODY);
        let mut hr = Reader { buf: head, at: 0 };
        let magic_ok = hr.bytes(8) == SNAP_MAGIC;
        let ok = magic_ok
            && hr.u32() == SNAP_VERSION
            && hr.u32() as usize == n
            && hr.u32() == self.model_crc
            && hr.u32() as usize == self.exec.state_len()
            && hr.u32() == dsn_core::crc32::update(dsn_core::crc32::crc32(body), state);
        if !ok {
            return Err(RuntimeError::BadSnapshot);
        }
        let mut rd = Reader { buf: body, at: 0 };
        let frames = rd.u32();
        let mut vals = [0.0f32; 12];
        for v in vals.iter_mut() {
            *v = f32::from_bits(rd.u32());
        }
        let world = Pose {
            r: [
                [vals[0], vals[1], vals[2]],
                [vals[3], vals[4], vals[5]],
                [vals[6], vals[7], vals[8]],
            ],
            t: [vals[9], vals[10], vals[11]],
        };
        let steps = rd.u32();
        let segment = rd.u32();
        let flags = rd.u32();
        let seq = rd.u32();
        let mut thumb = Thumbnail::default();
        let cells = rd.bytes(THUMB_W * THUMB_H);
        if cells.len() != thumb.cells.len() || !world.is_finite() || flags > 7 {
            return Err(RuntimeError::BadSnapshot);
        }
        thumb.cells.copy_from_slice(cells);
        if world.orthonormality_error() > 1e-3 {
            return Err(RuntimeError::BadSnapshot);
        }
        self.exec
            .restore_state(state)
            .map_err(|_| RuntimeError::BadSnapshot)?;
        self.frames = frames;
        self.trajectory.set(world, steps, segment);
        self.policy.set_memory(
            flags & 1 != 0,
            (flags & 2 != 0).then_some(seq),
            (flags & 4 != 0).then_some(thumb),
        );
        Ok(())
    }

    /// The model input size `(width, height)`, pixels.
    pub fn input_size(&self) -> (u32, u32) {
        (self.width as u32, self.height as u32)
    }

    /// The model's training intrinsics (OpenCV convention, model-input pixels): the intrinsics of
    /// every depth map this pipeline returns.
    pub fn model_intrinsics(&self) -> Intrinsics {
        self.model_k
    }

    /// The crop/resize from the camera frame to the model input.
    pub fn crop(&self) -> &CropResize {
        &self.crop
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Decodes the following frames' colour as `color` says (a camera renegotiated, or a
    /// configuration override). The state is kept: the scene has not changed.
    pub fn set_color(&mut self, color: ColorEncoding) {
        self.config.color = color;
    }

    /// The masked RGB8 image of the last processed frame as the network saw it, `[H, W, 3]`.
    pub fn input_image(&self) -> &[u8] {
        self.image
    }

    /// The field-of-view mask in force (detected or configured), before the margin.
    pub fn fov(&self) -> FovMask {
        match &self.detector {
            Some(d) => d.current(),
            None => self.fixed_mask,
        }
    }

    /// The integrated trajectory.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The newest [`POSE_HISTORY_LEN`] poses.
    pub fn history(&self) -> &PoseHistory<POSE_HISTORY_LEN> {
        &self.history
    }

    /// Frames processed successfully.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// The core's executor, read-only (for diagnostics: state tensors, raw outputs).
    pub fn executor(&self) -> &Executor<'m, 'a> {
        &self.exec
    }
}

/// The columns `[a, b)` of input row `y` inside `mask` (the whole row when there is none).
fn span(mask: &FovMask, y: usize, w: usize) -> (usize, usize) {
    match mask {
        None => (0, w),
        Some(e) => {
            let (a, b) = e.span(y as u32, w as u32);
            (a as usize, b as usize)
        }
    }
}

/// A circle in frame pixels to an ellipse in input pixels, through the crop's scale and offset.
fn circle_to_input(
    crop: &CropResize,
    cx: f32,
    cy: f32,
    radius: f32,
) -> Result<FovEllipse, RuntimeError> {
    if !(cx.is_finite() && cy.is_finite() && radius > 0.0 && radius.is_finite()) {
        return Err(RuntimeError::BadConfig);
    }
    // Source position of input pixel u is s0 + u * step, so u = (x - s0) / step.
    let (x0, y0) = crop.source_of(0.0, 0.0);
    let (x1, y1) = crop.source_of(1.0, 1.0);
    let (sx, sy) = (x1 - x0, y1 - y0);
    Ok(FovEllipse {
        cx: ((f64::from(cx) - x0) / sx) as f32,
        cy: ((f64::from(cy) - y0) / sy) as f32,
        rx: (f64::from(radius) / sx) as f32,
        ry: (f64::from(radius) / sy) as f32,
        rect: false,
    })
}

struct Writer<'b> {
    buf: &'b mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) {
        if let Some(d) = self.buf.get_mut(self.at..self.at + b.len()) {
            d.copy_from_slice(b);
        }
        self.at += b.len();
    }

    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
}

struct Reader<'b> {
    buf: &'b [u8],
    at: usize,
}

impl<'b> Reader<'b> {
    fn bytes(&mut self, n: usize) -> &'b [u8] {
        let s = self.buf.get(self.at..self.at + n).unwrap_or(&[]);
        self.at += n;
        s
    }

    fn u32(&mut self) -> u32 {
        let b = self.bytes(4);
        if b.len() == 4 {
            u32::from_le_bytes([b[0], b[1], b[2], b[3]])
        } else {
            0
        }
    }
}
