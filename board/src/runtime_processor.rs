//! The depth network: [`dsn_runtime::Pipeline`] behind the board's [`FrameProcessor`] seam.
//!
//! The model blob is loaded once into 64-byte aligned memory that lives for the rest of the
//! process (a blob is read in place, like one in flash). The pipeline is built on the first
//! frame, when the camera's frame size is known; its arena (ConvLSTM state, scratch, depth,
//! model-input image) is allocated then and reused for every frame. If a reopened camera comes
//! back with another frame size, a new pipeline with a new arena is built (the old arena is not
//! reclaimed: the pipeline borrows it for the life of the process).
//!
//! With more than one thread ([`RuntimeProcessor::with_threads`], `--threads` / `DSN_THREADS`),
//! the core's int8 layers are split into row bands run on a [`WorkerPool`] started with the
//! processor: the inference thread and `threads - 1` workers. The outputs are the same bits for
//! any thread count.

use crate::frame::{FrameRef, TruthDepth};
use crate::processor::{fit_size, DepthMap, FrameProcessor, ProcessError, ProcessedView};
use core::fmt::Write as _;
use dsn_core::{as_bytes, as_bytes_mut, blocks_for, Block64, Model};
use dsn_runtime::pool::WorkerPool;
use dsn_runtime::{
    Config, Intrinsics, Parallel, Pipeline, PolicyConfig, ResetReason, Sequential, StdClock,
};
use std::path::Path;

/// Why a model could not be loaded.
#[derive(Debug)]
pub enum ModelError {
    /// The file could not be read.
    Read(std::io::Error),
    /// The blob is not one the core can run (the core's reason).
    Blob(String),
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ModelError::Read(e) => write!(f, "cannot read the model: {e}"),
            ModelError::Blob(s) => write!(f, "cannot load the model: {s}"),
        }
    }
}

impl std::error::Error for ModelError {}

/// Copies `bytes` into aligned memory kept for the rest of the process and parses it.
pub fn load_model_bytes(bytes: &[u8]) -> Result<Model<'static>, ModelError> {
    let mut blocks = vec![Block64([0; 64]); blocks_for(bytes.len())];
    as_bytes_mut(&mut blocks)[..bytes.len()].copy_from_slice(bytes);
    let blocks: &'static [Block64] = Box::leak(blocks.into_boxed_slice());
    let blob = &as_bytes(blocks)[..bytes.len()];
    Model::parse(blob).map_err(|e| ModelError::Blob(format!("{e:?}")))
}

/// Reads and loads a model blob file.
pub fn load_model(path: &Path) -> Result<Model<'static>, ModelError> {
    let bytes = std::fs::read(path).map_err(ModelError::Read)?;
    load_model_bytes(&bytes)
}

/// The model blobs the board looks for when none is named, in order (the quantizer's shipped
/// blobs in the repository's `tests/data`): the int8 edge model that ships on the boxes first, then
/// the f32 ones.
pub fn bundled_model_paths() -> [std::path::PathBuf; 3] {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data");
    [
        data.join("edge-int8.dsn"),
        data.join("edge.dsn"),
        data.join("tiny.dsn"),
    ]
}

/// A camera calibration: intrinsics (pixels, OpenCV convention) at a frame size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// `[fx, fy, cx, cy]` in pixels.
    pub intrinsics: [f32; 4],
    /// The frame size they hold for, pixels.
    pub size: (u32, u32),
}

/// The intrinsics assumed for an uncalibrated camera: the model's field of view, centred, as
/// large as fits in the frame (so the model's view is a centred crop of it).
pub fn assumed_intrinsics(model: &Model<'_>, width: u32, height: u32) -> Intrinsics {
    let m = model.meta();
    let k = dsn_runtime::model_intrinsics(m);
    let (mw, mh) = (m.input_width as f32, m.input_height as f32);
    let s = (width as f32 / mw).min(height as f32 / mh) * 0.999;
    // The model's view, scaled by `s`, centred in the frame: model pixel u samples frame
    // x = ox + u * s with ox = (W - 1) / 2 - (w - 1) / 2 * s, and cx = ox + k.cx * s.
    let ox = (width as f32 - 1.0) / 2.0 - (mw - 1.0) / 2.0 * s;
    let oy = (height as f32 - 1.0) / 2.0 - (mh - 1.0) / 2.0 * s;
    Intrinsics {
        fx: k.fx * s,
        fy: k.fy * s,
        cx: ox + k.cx * s,
        cy: oy + k.cy * s,
    }
}


fn reset_name(r: ResetReason) -> Option<&'static str> {
    match r {
        // The board asked for these itself and has already reported them.
        ResetReason::Start | ResetReason::Requested => None,
        ResetReason::SequenceGap { .. } => Some("gap"),
        ResetReason::SequenceRestart => Some("sequence_restart"),
        ResetReason::SceneCut { .. } => Some("scene_cut"),
        #[allow(unreachable_patterns)]
        _ => Some("runtime"),
    }
}

/// The int8 kernel tier named by the `DSN_TIER` environment variable (`scalar`, `avx2`,
/// `avx512vnni`), if set. Errors: an unknown name, or a tier this CPU cannot run, as a message that
/// lists the tiers it can.
pub fn tier_from_env() -> Result<Option<dsn_core::Tier>, String> {
    let Ok(name) = std::env::var("DSN_TIER") else {
        return Ok(None);
    };
    let usable: Vec<&str> = dsn_core::Tier::ALL
        .iter()
        .filter(|t| t.available())
        .map(|t| t.name())
        .collect();
    match dsn_core::Tier::from_name(&name) {
        Some(t) if t.available() => Ok(Some(t)),
        Some(t) => Err(format!(
            "DSN_TIER={name}: this CPU cannot run the {} tier (it runs: {})",
            t.name(),
            usable.join(", ")
        )),
        None => Err(format!(
            "DSN_TIER={name}: unknown tier (this CPU runs: {})",
            usable.join(", ")
        )),
    }
}

/// Most threads the network runs on (the core splits a layer into at most this many parts).
pub const MAX_THREADS: usize = dsn_core::parallel::MAX_PARTS;

/// The thread count used when neither `--threads` nor `DSN_THREADS` is given: the CPUs this
/// process may use, at most 2.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(2))
}

/// Parses a thread count given by `origin` (`--threads` or `DSN_THREADS`, for the message): a
/// whole number from 1 to [`MAX_THREADS`].
pub fn parse_threads(origin: &str, value: &str) -> Result<usize, String> {
    match value.trim().parse::<usize>() {
        Ok(n) if (1..=MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!(
            "{origin} {value:?}: want a whole number of threads from 1 to {MAX_THREADS} \
             (1 = the inference thread alone)"
        )),
    }
}

/// The thread count: the `--threads` flag's value if given, else `env` (the value of
/// `DSN_THREADS`, if set), else [`default_threads`]. Errors: an unusable value, as a message that
/// names where it came from.
pub fn threads_setting(flag: Option<&str>, env: Option<&str>) -> Result<usize, String> {
    match (flag, env) {
        (Some(v), _) => parse_threads("--threads", v),
        (None, Some(v)) => parse_threads("DSN_THREADS", v),
        (None, None) => Ok(default_threads()),
    }
}

/// [`threads_setting`] with `DSN_THREADS` read from the environment (ignored when the flag is
/// given; a value that is not UTF-8 is an error).
pub fn threads_from_env(flag: Option<&str>) -> Result<usize, String> {
    if flag.is_some() {
        return threads_setting(flag, None);
    }
    match std::env::var("DSN_THREADS") {
        Ok(v) => threads_setting(None, Some(&v)),
        Err(std::env::VarError::NotPresent) => threads_setting(None, None),
        Err(std::env::VarError::NotUnicode(v)) => Err(format!(
            "DSN_THREADS {v:?}: want a whole number of threads from 1 to {MAX_THREADS}"
        )),
    }
}

/// The depth network as a [`FrameProcessor`].
pub struct RuntimeProcessor {
    model: Model<'static>,
    name: &'static str,
    calibration: Option<Calibration>,
    policy: PolicyConfig,
    pipeline: Option<((u32, u32), Pipeline<'static, 'static>)>,
    reset_pending: bool,
    max_image: (u32, u32),
    clock: StdClock,
    tier: Option<dsn_core::Tier>,
    /// Worker threads for the layer parts; `None` runs everything on the inference thread.
    pool: Option<WorkerPool>,
    /// The last camera sequence number and the network-frame count given to the runtime: with
    /// a decimation stride N, a camera step of about N is one network frame, so the runtime's
    /// gap policy counts frames the network missed, not the ones skipped on purpose.
    last_camera_seq: Option<u32>,
    network_seq: u32,
    /// Where the field of view comes from (`None`: the runtime's default, detection).
    fov: Option<dsn_runtime::FovConfig>,
}

impl RuntimeProcessor {
    /// A processor for `model`. `calibration` is the camera's, if known (otherwise
    /// [`assumed_intrinsics`]); `policy` says when the runtime resets its state by itself.
    pub fn new(
        model: Model<'static>,
        calibration: Option<Calibration>,
        policy: PolicyConfig,
    ) -> Self {
        RuntimeProcessor {
            model,
            name: "dsn",
            calibration,
            policy,
            pipeline: None,
            reset_pending: false,
            max_image: (640, 480),
            clock: StdClock::default(),
            tier: None,
            pool: None,
            last_camera_seq: None,
            network_seq: 0,
            fov: None,
        }
    }

    /// Runs the network on `threads` threads (clamped to 1 ..= [`MAX_THREADS`]): the inference
    /// thread and `threads - 1` workers, started here, once. 1 (the default) starts none.
    ///
    /// Errors: the operating system refused to start a thread.
    pub fn with_threads(mut self, threads: usize) -> Result<Self, String> {
        self.pool = None;
        if threads > 1 {
            let pool = WorkerPool::try_new(threads)
                .map_err(|e| format!("cannot start {threads} threads for the network: {e}"))?;
            self.pool = Some(pool);
        }
        Ok(self)
    }

    /// Takes the field of view from `fov` instead of detecting it (`FovConfig::Full`: the whole
    /// picture is valid).
    pub fn with_fov(mut self, fov: dsn_runtime::FovConfig) -> Self {
        self.fov = Some(fov);
        self
    }

    /// Forces the core's int8 kernel tier (default: the fastest this CPU runs). Call
    /// [`tier_from_env`] to honour `DSN_TIER`.
    pub fn with_tier(mut self, tier: Option<dsn_core::Tier>) -> Self {
        self.tier = tier;
        self
    }

    /// The model's input size, `(width, height)` in pixels.
    pub fn input_size(&self) -> (u32, u32) {
        let m = self.model.meta();
        (m.input_width as u32, m.input_height as u32)
    }

    fn build(&mut self, w: u32, h: u32) -> Result<(), ProcessError> {
        let camera = match self.calibration {
            Some(c) if c.size == (w, h) => {
                let [fx, fy, cx, cy] = c.intrinsics;
                Intrinsics { fx, fy, cx, cy }
            }
            _ => assumed_intrinsics(&self.model, w, h),
        };
        let mut cfg = Config::new(camera, w, h);
        cfg.policy = self.policy;
        // One kernel scratch in the arena per band the pool runs at once.
        cfg.parts = self.threads();
        if let Some(f) = self.fov {
            cfg.fov = f;
        }
        let len = Pipeline::arena_len(&self.model, &cfg)
            .map_err(|_| ProcessError::Unsupported("model or configuration"))?;
        let blocks = vec![Block64([0; 64]); blocks_for(len)];
        let arena: &'static mut [Block64] = Box::leak(blocks.into_boxed_slice());
        let arena = as_bytes_mut(arena);
        let mut p = Pipeline::new(&self.model, cfg, arena).map_err(|_| {
            ProcessError::Unsupported("camera cannot be mapped onto the model's view")
        })?;
        if let Some(t) = self.tier {
            p.set_tier(t)
                .map_err(|_| ProcessError::Unsupported("the int8 tier forced by DSN_TIER"))?;
        }
        self.pipeline = Some(((w, h), p));
        Ok(())
    }
}

impl FrameProcessor for RuntimeProcessor {
    fn name(&self) -> &'static str {
        self.name
    }

    fn is_inference(&self) -> bool {
        true
    }

    fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, |p| p.parts())
    }

    fn tier(&self) -> Option<&'static str> {
        let tier = match &self.pipeline {
            Some((_, p)) => p.tier(),
            None => self.tier.unwrap_or_else(dsn_core::Tier::best),
        };
        Some(tier.name())
    }

    fn process(
        &mut self,
        frame: &FrameRef<'_>,
        out: &mut ProcessedView,
    ) -> Result<(), ProcessError> {
        let (w, h) = (frame.width(), frame.height());
        if self.pipeline.as_ref().is_none_or(|(k, _)| *k != (w, h)) {
            self.build(w, h)?;
        }
        let clock = &self.clock;
        let par: &dyn Parallel = match &self.pool {
            Some(pool) => pool,
            None => &Sequential,
        };
        let Some((_, p)) = self.pipeline.as_mut() else {
            return Err(ProcessError::Failed("no pipeline"));
        };
        if self.reset_pending {
            p.request_reset();
            self.reset_pending = false;
            self.last_camera_seq = None;
        }
        let stride = frame.meta().decimation.max(1);
        self.network_seq = match self.last_camera_seq {
            None => 0,
            Some(last) => {
                let step = frame.sequence().wrapping_sub(last);
                // Nearest whole number of strides, at least one (a repeat or a step back is left
                // to the runtime's policy, as a step of 0 or a huge one).
                let frames = if step == 0 || step > u32::MAX / 2 { step } else { ((step + stride / 2) / stride).max(1) };
                self.network_seq.wrapping_add(frames)
            }
        };
        self.last_camera_seq = Some(frame.sequence());
        // The frame's colour encoding (the camera may renegotiate), decoded as the display does.
        if p.config().color != frame.meta().color {
            p.set_color(frame.meta().color);
        }
        let rf = frame
            .runtime()
            .with_sequence(self.network_seq)
        .with_timestamp_us(frame.timestamp_us());
        let o = match p.process_timed_with(&rf, clock, par) {
            Ok(o) => o,
            Err(e) => {
                let mut s = heapless::String::new();
                let _ = write!(s, "runtime: {e}");
                return Err(ProcessError::Detail(s));
            }
        };
        let (dw, dh) = (o.depth.width(), o.depth.height());
        out.depth.set_size(dw, dh);
        for ((d, &v), &m) in out
            .depth
            .values_mut()
            .iter_mut()
            .zip(o.depth.valid())
            .zip(o.depth.depth_mm())
        {
            *d = if v != 0 { m } else { 0.0 };
        }
        out.has_depth = true;
        out.position_mm = Some(o.world.t);
        out.world = Some(o.world);
        out.reset = o.reset.and_then(reset_name);
        out.fov = Some(o.fov);
        out.fov_why = match o.fov_observation {
            None => "configured",
            Some(dsn_runtime::Observation::Found(_)) => "detected",
            Some(dsn_runtime::Observation::NoBorder) => "no border",
            Some(dsn_runtime::Observation::Dark) => "dark",
            Some(dsn_runtime::Observation::Unfit) => "unfit",
            Some(dsn_runtime::Observation::Implausible(why)) => why,
        };
        let (iw, ih) = fit_size(w, h, self.max_image.0, self.max_image.1);
        out.image.set_size(iw, ih);
        frame.to_rgb_scaled(out.image.pixels_mut(), iw, ih);
        Ok(())
    }

    fn reset(&mut self) {
        self.reset_pending = true;
    }

    fn trained_max_stride(&self) -> u32 {
        u32::from(self.model.meta().max_stride_or_default())
    }

    fn network_view(&self, out: &mut [u8]) -> bool {
        let Some((_, p)) = self.pipeline.as_ref() else {
            return false;
        };
        let img = p.input_image();
        if img.len() != out.len() {
            return false;
        }
        out.copy_from_slice(img);
        true
    }

    fn resample_truth(&self, truth: &TruthDepth, out: &mut DepthMap) -> bool {
        let Some(((fw, fh), p)) = self.pipeline.as_ref() else {
            return false;
        };
        if !truth.present || (truth.width, truth.height) != (*fw, *fh) {
            return false;
        }
        let crop = p.crop();
        let (iw, ih) = (crop.input_width(), crop.input_height());
        out.set_size(iw, ih);
        let vals = out.values_mut();
        for v in 0..ih {
            for u in 0..iw {
                let (x, y) = crop.source_of(u as f64, v as f64);
                let (x, y) = (x.round(), y.round());
                vals[(v * iw + u) as usize] =
                    if x >= 0.0 && y >= 0.0 && (x as u32) < *fw && (y as u32) < *fh {
                        truth.depth_mm[y as usize * *fw as usize + x as usize]
                    } else {
                        0.0
                    };
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_counts_from_the_flag_the_environment_or_the_default() {
        assert_eq!(
            threads_setting(Some("3"), Some("2")),
            Ok(3),
            "the flag wins"
        );
        assert_eq!(
            threads_setting(Some("1"), Some("junk")),
            Ok(1),
            "even over a bad variable"
        );
        assert_eq!(threads_setting(None, Some("2")), Ok(2));
        assert_eq!(threads_setting(None, Some(" 4 ")), Ok(4));
        assert_eq!(threads_setting(Some("16"), None), Ok(MAX_THREADS));
        let d = threads_setting(None, None).unwrap();
        assert_eq!(d, default_threads());
        assert!((1..=2).contains(&d));
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert_eq!(d, cpus.min(2));
    }

    #[test]
    fn bad_thread_counts_are_errors_that_name_their_origin() {
        for bad in [
            "0",
            "17",
            "-1",
            "two",
            "",
            "2.5",
            "1e3",
            "99999999999999999999999",
        ] {
            let e = threads_setting(Some(bad), None).unwrap_err();
            assert!(e.starts_with("--threads "), "{e}");
            assert!(e.contains("from 1 to 16"), "{e}");
            let e = threads_setting(None, Some(bad)).unwrap_err();
            assert!(e.starts_with("DSN_THREADS "), "{e}");
            assert!(e.contains(&format!("{bad:?}")), "{e}");
        }
    }
}
