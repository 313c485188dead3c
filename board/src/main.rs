//! dsn-board: capture from a V4L2 camera (`run`), the simulated endoscope (`sim`, the default)
//! or a Y4M file (`replay`), estimate depth and motion, draw the result, write telemetry.
//! `ctl` lists and sets V4L2 controls (maintenance and tests).

#![deny(unsafe_code)]

use clap::{Args, Parser, Subcommand};
use dsn_board::app::{self, RunOptions};
use dsn_board::capture::pattern::PatternSource;
use dsn_board::capture::sim::SimSource;
use dsn_board::capture::v4l2::{CameraConfig, V4l2Source};
use dsn_board::capture::y4m::Y4mSource;
use dsn_board::capture::FrameSource;
use dsn_board::config::{self, ConfigError, ConfigFile, SinkKind};
use dsn_board::capture::formats::PREFERRED_FORMATS;
use dsn_board::processor::{FrameProcessor, Passthrough};
use dsn_board::capture::dataset::DatasetSource;
use dsn_board::record::{RecordConfig, Recorder};
use dsn_board::runtime_processor::{
    bundled_model_paths, load_model, threads_from_env, tier_from_env, Calibration, RuntimeProcessor,
};
use dsn_board::sinks::fbdev::FbDevSink;
use dsn_board::sinks::png::PngSink;
use dsn_board::sinks::y4m::Y4mSink;
use dsn_board::sinks::Sink;
use dsn_board::stats::Counters;
use dsn_board::telemetry::Telemetry;
use dsn_board::{ctl, signals};
use dsn_runtime::PolicyConfig;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(
    name = "dsn-board",
    version,
    about = "Dense depth and camera motion on an endoscope box"
)]
struct Cli {
    /// Configuration file (TOML); flags override it.
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    /// Model blob (.dsn); default: the bundled model.
    #[arg(long, global = true)]
    model: Option<PathBuf>,
    /// `model` runs the depth network; `passthrough` shows the camera image and no depth.
    #[arg(long, global = true)]
    processor: Option<String>,
    /// Sinks for the drawn display: fbdev, png, y4m, none (repeat or comma-separate).
    #[arg(long = "sink", global = true)]
    sinks: Vec<String>,
    /// Framebuffer device for the fbdev sink.
    #[arg(long, global = true)]
    fb: Option<PathBuf>,
    /// Folder for PNG snapshots (and `last.png`).
    #[arg(long, global = true)]
    png_dir: Option<PathBuf>,
    /// Write a PNG snapshot every N drawn frames (0 = only at the end).
    #[arg(long, global = true)]
    png_every: Option<u64>,
    /// Y4M recording path for the y4m sink.
    #[arg(long, global = true)]
    y4m_out: Option<PathBuf>,
    /// Display size WIDTHxHEIGHT when not drawing on a framebuffer.
    #[arg(long, global = true)]
    display: Option<String>,
    /// Telemetry JSON lines: a path, or `-` for stdout.
    #[arg(long, global = true)]
    telemetry: Option<PathBuf>,
    /// Period of `stats` telemetry lines, in ms.
    #[arg(long, global = true)]
    stats_ms: Option<u64>,
    /// Stop after N drawn frames.
    #[arg(long, global = true)]
    frames: Option<u64>,
    /// Threads the network runs on, 1 to 16: the inference thread and N - 1 workers (1 = no
    /// workers). Overrides DSN_THREADS; default: the CPUs available, at most 2.
    #[arg(long, global = true, value_name = "N")]
    threads: Option<String>,
    /// The scope's field of view: `detect` (from the black border, the default) or `full` (the
    /// whole picture is valid: a camera without a round field of view).
    #[arg(long, global = true, value_name = "detect|full")]
    fov: Option<String>,
    /// Show the network every N-th camera frame, or `auto`: the smallest stride at which it
    /// keeps up with the camera (default: auto for `run` and `sim --realtime`, else 1).
    #[arg(long, global = true, value_name = "N|auto")]
    decimate: Option<String>,
    /// Record the network-view frames, the predicted depth and trajectory (and the truth, when
    /// the source has it) into this new folder, as a TUM RGB-D sequence (see board/README.md).
    #[arg(long, global = true, value_name = "DIR")]
    record: Option<PathBuf>,
    /// Frames in flight to the recording's disk at most; beyond that frames are not recorded
    /// (counted), inference never waits.
    #[arg(long, global = true, value_name = "N", default_value_t = dsn_board::record::DEFAULT_QUEUE)]
    record_queue: usize,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Capture from a V4L2 camera.
    Run(RunArgs),
    /// Use the simulated endoscope as the camera (the default command).
    Sim(SimArgs),
    /// Play a recorded sequence as the camera: a Y4M file, or a sequence folder (a dsn-sim
    /// sequence, a `--record` recording, TUM RGB-D or 7-Scenes).
    Replay(ReplayArgs),
    /// Score a `--record` recording's predictions against the truth it holds (depth, ATE, RPE).
    Score(ScoreArgs),
    /// Use moving colour bars as the camera (no depth truth; for checking a display).
    Pattern(PatternArgs),
    /// List or set V4L2 controls by name.
    Ctl(CtlArgs),
    /// Print the V4L2 ABI facts this build relies on (struct sizes, field offsets, constants,
    /// ioctl numbers), one `kind name value` line each, for comparison with what
    /// board/v4l2-sys/abi_probe.c prints when compiled against the board's kernel headers.
    Abi,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// Camera device node.
    #[arg(long)]
    device: Option<PathBuf>,
    /// Requested width in pixels.
    #[arg(long)]
    width: Option<u32>,
    /// Requested height in pixels.
    #[arg(long)]
    height: Option<u32>,
    /// Requested frames per second.
    #[arg(long)]
    fps: Option<u32>,
    /// mmap buffers.
    #[arg(long)]
    buffers: Option<u32>,
    /// Pixel formats in order of preference (fourcc, comma-separated).
    #[arg(long)]
    formats: Option<String>,
    /// Delay between attempts to open a missing camera, in ms.
    #[arg(long)]
    retry_ms: Option<u64>,
}

/// The simulated scope's default horizontal field of view (degrees): the bundled models' training
/// view (reference/model.py INTRINSICS, reference/make_data.sh `--hfov 90`).
const SIM_HFOV_DEG: f64 = 90.0;

#[derive(Args, Debug)]
struct SimArgs {
    /// Frames per second to render at (0 = as fast as possible).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Seed of the simulated scene (dsn-sim's presets vary with it).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frame size WIDTHxHEIGHT.
    #[arg(long, default_value = "320x240")]
    size: String,
    /// The simulated scope's horizontal field of view, degrees. The default is the view the
    /// bundled models were trained on (90: fx = 128 at 256 columns); any other is cropped and
    /// scaled onto it like a real camera's, and costs accuracy where the picture's vignetting
    /// and round mask then differ from training (docs/results.md; dsn-sim's own default is 100).
    #[arg(long, default_value_t = SIM_HFOV_DEG)]
    hfov: f64,
    /// Frames to simulate (the run then ends); 0 = endless.
    #[arg(long, default_value_t = 100)]
    length: u64,
    /// Run like a live camera at `--fps`: frames the network cannot keep up with are
    /// superseded. Without it, each frame waits for the network (lockstep), so every frame is
    /// processed and measured.
    #[arg(long)]
    realtime: bool,
}

#[derive(Args, Debug)]
struct ReplayArgs {
    /// The Y4M file or sequence folder.
    path: PathBuf,
    /// Frames per second (default: the file's or the sequence's; 0 = as fast as possible).
    #[arg(long)]
    fps: Option<f64>,
    /// The camera's intrinsics `FX,FY,CX,CY` in pixels at the frame size, for a sequence whose
    /// folder lacks them (TUM without intrinsics.txt; 7-Scenes instead of the published values).
    #[arg(long, value_name = "FX,FY,CX,CY")]
    intrinsics: Option<String>,
    /// Start again at the end of the file.
    #[arg(long = "loop")]
    looping: bool,
}

#[derive(Args, Debug)]
struct ScoreArgs {
    /// The recording folder.
    dir: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Also print every frame's depth figures (age since the last reset, abs-rel, sc-inv, scale).
    #[arg(long)]
    per_frame: bool,
}

#[derive(Args, Debug)]
struct PatternArgs {
    /// Pixel format of the pattern.
    #[arg(long, default_value = "YUYV")]
    format: String,
    /// Size WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480")]
    size: String,
    /// Frames per second (0 = as fast as possible).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
}

#[derive(Args, Debug)]
struct CtlArgs {
    /// Device node.
    #[arg(long, default_value = "/dev/video0")]
    device: PathBuf,
    #[command(subcommand)]
    action: CtlAction,
}

#[derive(Subcommand, Debug)]
enum CtlAction {
    /// List the controls.
    List,
    /// Set controls: `NAME=VALUE` (or `NAME` alone for a button).
    Set {
        /// Keep the device open this many ms after setting (a driver may act on the last
        /// close: vivid brings a disconnected device back only then).
        #[arg(long, default_value_t = 0)]
        hold_ms: u64,
        /// Assignments, applied in order.
        assignments: Vec<String>,
    },
}

/// A failure that stops the board before or instead of running.
#[derive(Debug)]
enum BoardError {
    Config(ConfigError),
    Setup(String),
}

impl From<ConfigError> for BoardError {
    fn from(e: ConfigError) -> Self {
        BoardError::Config(e)
    }
}

impl core::fmt::Display for BoardError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BoardError::Config(e) => write!(f, "configuration: {e}"),
            BoardError::Setup(s) => write!(f, "{s}"),
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match real_main(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("dsn-board: {e}");
            ExitCode::from(2)
        }
    }
}

fn real_main(cli: Cli) -> Result<ExitCode, BoardError> {
    match &cli.command {
        Some(Command::Ctl(args)) => return Ok(run_ctl(args)),
        Some(Command::Score(a)) => return run_score(a),
        Some(Command::Abi) => {
            print!("{}", dsn_board::v4l2_abi::render());
            return Ok(ExitCode::SUCCESS);
        }
        _ => {}
    }
    let file = match &cli.config {
        Some(p) => ConfigFile::load(p)?,
        None => ConfigFile::default(),
    };
    // Checked before anything is opened, whichever processor runs.
    let threads = threads_from_env(cli.threads.as_deref()).map_err(BoardError::Setup)?;
    signals::install()
        .map_err(|e| BoardError::Setup(format!("cannot install signal handlers: {e}")))?;
    let counters = Arc::new(Counters::default());
    let mode = mode_name(&cli.command);
    let png_dir = cli
        .png_dir
        .clone()
        .or(file.display.png_dir.clone())
        .unwrap_or_else(|| PathBuf::from("out/board"));
    check_record_folder(&cli, &file)?;
    let tpath = telemetry_path(&cli, &file, mode, &png_dir);
    let telemetry = open_telemetry(&tpath)?;
    let (sinks, display) = open_sinks(&cli, &file, mode, &png_dir, &telemetry)?;
    let source = open_source(&cli, &file, &telemetry, &counters)?;
    let (processor, recorder) = open_processor(&cli, &file, mode, threads, &source, &telemetry)?;
    let opts = RunOptions {
        mode,
        max_frames: cli.frames.or(file.run.frames).filter(|&n| n > 0),
        stats_every: Duration::from_millis(
            cli.stats_ms
                .or(file.telemetry.stats_ms)
                .unwrap_or(1000)
                .max(10),
        ),
        display,
        depth_range_mm: (
            file.display.near_mm.unwrap_or(5.0),
            file.display.far_mm.unwrap_or(120.0),
        ),
        print_summary: true,
        summary_on_stderr: tpath == Path::new("-"),
        lockstep: source.lockstep,
        recorder,
        decimation: decimation(&cli, &file, source.lockstep)?,
        ..RunOptions::default()
    };
    let summary = app::run(source.source, processor, sinks, telemetry, counters, opts);
    Ok(if summary.reason == "error" {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// The run's mode name for telemetry (`run`, `replay`, `pattern` or `sim`).
fn mode_name(command: &Option<Command>) -> &'static str {
    match command {
        Some(Command::Run(_)) => "run",
        Some(Command::Replay(_)) => "replay",
        Some(Command::Pattern(_)) => "pattern",
        Some(Command::Sim(_)) | None => "sim",
        Some(Command::Ctl(_)) | Some(Command::Abi) | Some(Command::Score(_)) => {
            unreachable!("handled before a run")
        }
    }
}

/// With `--record`: the processor must compute something and the folder must be new.
fn check_record_folder(cli: &Cli, file: &ConfigFile) -> Result<(), BoardError> {
    let Some(dir) = &cli.record else {
        return Ok(());
    };
    let choice = cli.processor.as_deref().or(file.model.processor.as_deref());
    if choice == Some("passthrough") {
        return Err(BoardError::Setup(
            "--record needs the depth network (--processor model): passthrough computes nothing to record".into(),
        ));
    }
    dsn_board::record::check_new_folder(dir).map_err(|e| BoardError::Setup(format!("--record: {e}")))
}

/// Where telemetry goes: the flag, the file, else beside a recording, stdout for `run`, or
/// the output folder.
fn telemetry_path(cli: &Cli, file: &ConfigFile, mode: &str, png_dir: &Path) -> PathBuf {
    // A recording keeps its telemetry beside it, unless a path is given.
    let default_telemetry = if let Some(dir) = &cli.record {
        dir.join(dsn_board::record::TELEMETRY_FILE)
    } else if mode == "run" {
        PathBuf::from("-")
    } else {
        png_dir.join("telemetry.jsonl")
    };
    cli.telemetry
        .clone()
        .or(file.telemetry.path.clone())
        .unwrap_or(default_telemetry)
}

/// The display's sinks, in the order they are written.
type Sinks = Vec<Box<dyn Sink>>;

/// Opens the sinks; returns them and the display size (the framebuffer's, if one is drawn
/// on and no size is given).
fn open_sinks(
    cli: &Cli,
    file: &ConfigFile,
    mode: &str,
    png_dir: &Path,
    telemetry: &Telemetry,
) -> Result<(Sinks, (u32, u32)), BoardError> {
    let sink_names = if !cli.sinks.is_empty() {
        cli.sinks.clone()
    } else if let Some(s) = &file.display.sinks {
        s.clone()
    } else if mode == "run" {
        vec!["fbdev".to_string()]
    } else {
        vec!["png".to_string()]
    };
    let kinds = config::parse_sinks(&sink_names)?;
    let mut display = match cli.display.as_deref() {
        Some(s) => Some(config::parse_size(s)?),
        None => match (file.display.width, file.display.height) {
            (Some(w), Some(h)) => Some((w, h)),
            _ => None,
        },
    };
    let mut sinks: Sinks = Vec::new();
    if kinds.contains(&SinkKind::Fbdev) {
        let fb = cli
            .fb
            .clone()
            .or(file.display.fb.clone())
            .unwrap_or_else(|| PathBuf::from("/dev/fb0"));
        let s = FbDevSink::open(&fb, file.display.graphics_tty.unwrap_or(true))
            .map_err(|e| BoardError::Setup(format!("framebuffer {}: {e}", fb.display())))?;
        let l = s.layout();
        display.get_or_insert((l.width, l.height));
        sinks.push(Box::new(s));
    }
    let (dw, dh) = display.unwrap_or((960, 540));
    if kinds.contains(&SinkKind::Png) {
        let every = cli.png_every.or(file.display.png_every).unwrap_or(0);
        let s = PngSink::new(png_dir, every, telemetry.clone())
            .map_err(|e| BoardError::Setup(format!("png sink: {e}")))?;
        sinks.push(Box::new(s));
    }
    if kinds.contains(&SinkKind::Y4m) {
        let p = cli
            .y4m_out
            .clone()
            .or(file.display.y4m_out.clone())
            .unwrap_or_else(|| png_dir.join("display.y4m"));
        let s = Y4mSink::create(&p, dw, dh, 30)
            .map_err(|e| BoardError::Setup(format!("y4m sink: {e}")))?;
        sinks.push(Box::new(s));
    }
    Ok((sinks, (dw, dh)))
}

/// The opened frame source and what it says about how to run it.
struct OpenedSource {
    source: Box<dyn FrameSource>,
    /// The camera's intrinsics at its frame size, when known.
    calibration: Option<Calibration>,
    /// Every frame waits for the network (a simulated or recorded source).
    lockstep: bool,
}

impl OpenedSource {
    fn free(source: Box<dyn FrameSource>, calibration: Option<Calibration>) -> Self {
        OpenedSource {
            source,
            calibration,
            lockstep: false,
        }
    }
}

/// Opens the source the command names.
fn open_source(
    cli: &Cli,
    file: &ConfigFile,
    telemetry: &Telemetry,
    counters: &Arc<Counters>,
) -> Result<OpenedSource, BoardError> {
    match &cli.command {
        Some(Command::Run(a)) => camera_source(a, file, telemetry, counters),
        Some(Command::Replay(a)) if a.path.is_dir() => dataset_source(a),
        Some(Command::Replay(a)) => Ok(OpenedSource::free(
            Box::new(
                Y4mSource::open(&a.path, a.fps, a.looping)
                    .map_err(|e| BoardError::Setup(format!("{}: {e}", a.path.display())))?,
            ),
            None,
        )),
        Some(Command::Pattern(a)) => {
            let f = config::parse_formats(std::slice::from_ref(&a.format))?;
            let (w, h) = config::parse_size(&a.size)?;
            Ok(OpenedSource::free(Box::new(PatternSource::new(f[0], w, h, None, a.fps)), None))
        }
        Some(Command::Sim(a)) => sim_source(a),
        None => sim_source(&SimArgs {
            fps: 30.0,
            seed: 1,
            size: "320x240".into(),
            hfov: SIM_HFOV_DEG,
            length: 100,
            realtime: false,
        }),
        Some(Command::Ctl(_)) | Some(Command::Abi) | Some(Command::Score(_)) => {
            unreachable!("handled before a run")
        }
    }
}

/// A V4L2 camera, configured from the flags over the `[camera]` table.
fn camera_source(
    a: &RunArgs,
    file: &ConfigFile,
    telemetry: &Telemetry,
    counters: &Arc<Counters>,
) -> Result<OpenedSource, BoardError> {
    let cam = &file.camera;
    let formats = match a.formats.as_ref().map(|s| vec![s.clone()]).or(cam.formats.clone()) {
        Some(f) => config::parse_formats(&split_list(&f))?,
        None => PREFERRED_FORMATS.to_vec(),
    };
    let (width, height) = (a.width.or(cam.width).unwrap_or(640), a.height.or(cam.height).unwrap_or(480));
    let calibration = cam.intrinsics.map(|k| Calibration {
        intrinsics: k,
        size: (width, height),
    });
    let cfg = CameraConfig {
        device: a
            .device
            .clone()
            .or(cam.device.clone())
            .unwrap_or_else(|| PathBuf::from("/dev/video0")),
        width,
        height,
        fps: a.fps.or(cam.fps).unwrap_or(30),
        buffers: a.buffers.or(cam.buffers).unwrap_or(4),
        formats,
        poll_timeout: Duration::from_millis(cam.poll_timeout_ms.unwrap_or(200).clamp(10, 1000)),
        retry: Duration::from_millis(a.retry_ms.or(cam.retry_ms).unwrap_or(500)),
        stall_after: Duration::from_secs(2),
        matrix_override: match cam.ycbcr_encoding.as_deref() {
            None => None,
            Some(n) => Some(dsn_runtime::YcbcrMatrix::from_name(n).ok_or_else(|| {
                BoardError::Setup(format!("[camera] ycbcr_encoding = {n:?}: want bt601, bt709 or bt2020"))
            })?),
        },
        quantization_override: match cam.quantization.as_deref() {
            None => None,
            Some(n @ ("limited" | "full")) => dsn_runtime::Quantization::from_name(n),
            Some(n) => {
                return Err(BoardError::Setup(format!("[camera] quantization = {n:?}: want limited or full")))
            }
        },
    };
    let source = V4l2Source::new(cfg, telemetry.clone(), counters.clone())
        .map_err(|e| BoardError::Setup(e.to_string()))?;
    Ok(OpenedSource::free(Box::new(source), calibration))
}

/// A recorded sequence folder, every frame processed (lockstep).
fn dataset_source(a: &ReplayArgs) -> Result<OpenedSource, BoardError> {
    let mut opts = dsn_dataset::Options::default();
    if let Some(k) = &a.intrinsics {
        let v = config::parse_intrinsics(k)?;
        opts.intrinsics = Some(dsn_dataset::Intrinsics {
            fx: f64::from(v[0]),
            fy: f64::from(v[1]),
            cx: f64::from(v[2]),
            cy: f64::from(v[3]),
        });
    }
    let src = DatasetSource::open(&a.path, a.fps, a.looping, &opts)
        .map_err(|e| BoardError::Setup(format!("{}: {e}", a.path.display())))?;
    let ds = src.dataset();
    eprintln!(
        "dsn-board: replaying {} ({} layout, {} frames, {}x{}){}",
        a.path.display(),
        ds.layout,
        ds.frames.len(),
        ds.width,
        ds.height,
        ds.notes.iter().map(|n| format!("\n  note: {n}")).collect::<String>()
    );
    let calibration = Some(Calibration {
        intrinsics: src.intrinsics(),
        size: (ds.width, ds.height),
    });
    // Every frame of a recorded sequence is processed, as in `sim` without `--realtime`.
    Ok(OpenedSource {
        source: Box::new(src),
        calibration,
        lockstep: true,
    })
}

/// The simulated endoscope: lockstep unless `--realtime`.
fn sim_source(a: &SimArgs) -> Result<OpenedSource, BoardError> {
    let (w, h) = config::parse_size(&a.size)?;
    let fps = if a.realtime { a.fps } else { 0.0 };
    let src = SimSource::new(a.seed, w, h, a.hfov, fps, (a.length > 0).then_some(a.length))
        .map_err(|e| BoardError::Setup(e.to_string()))?;
    let calibration = Some(Calibration {
        intrinsics: src.intrinsics(),
        size: (w, h),
    });
    Ok(OpenedSource {
        source: Box::new(src),
        calibration,
        lockstep: !a.realtime,
    })
}

/// Builds the processor the flags and file choose, and the recorder when `--record` is given.
fn open_processor(
    cli: &Cli,
    file: &ConfigFile,
    mode: &'static str,
    threads: usize,
    source: &OpenedSource,
    telemetry: &Telemetry,
) -> Result<(Box<dyn FrameProcessor>, Option<Recorder>), BoardError> {
    let choice = cli
        .processor
        .clone()
        .or(file.model.processor.clone())
        .unwrap_or_else(|| "model".into());
    match choice.as_str() {
        "passthrough" => Ok((Box::new(Passthrough::new(640, 480)), None)),
        "model" => model_processor(cli, file, mode, threads, source, telemetry),
        other => Err(BoardError::Setup(format!(
            "unknown processor {other:?} (model or passthrough)"
        ))),
    }
}

/// The depth network from `--model`, the file, or the bundled blob.
fn model_processor(
    cli: &Cli,
    file: &ConfigFile,
    mode: &'static str,
    threads: usize,
    source: &OpenedSource,
    telemetry: &Telemetry,
) -> Result<(Box<dyn FrameProcessor>, Option<Recorder>), BoardError> {
    let path = match cli.model.clone().or(file.model.path.clone()) {
        Some(p) => p,
        None => bundled_model_paths().into_iter().find(|p| p.is_file()).ok_or_else(|| {
            let looked: Vec<String> = bundled_model_paths().iter().map(|p| p.display().to_string()).collect();
            BoardError::Setup(format!(
                "no model: pass --model FILE.dsn (no bundled blob found at {}), or --processor passthrough to show the camera without depth",
                looked.join(" or ")
            ))
        })?,
    };
    let model = load_model(&path).map_err(|e| BoardError::Setup(format!("{}: {e}", path.display())))?;
    let mut policy = PolicyConfig::default();
    if let Some(g) = file.run.max_gap {
        policy.max_sequence_gap = g.max(1);
    }
    let tier = tier_from_env().map_err(BoardError::Setup)?;
    let recorder = match &cli.record {
        Some(dir) => Some(start_recorder(cli, dir, mode, &path, model.meta(), source, telemetry)?),
        None => None,
    };
    let mut rp = RuntimeProcessor::new(model, source.calibration, policy);
    match cli.fov.as_deref() {
        None | Some("detect") => {}
        Some("full") => rp = rp.with_fov(dsn_runtime::FovConfig::Full),
        Some(other) => return Err(BoardError::Setup(format!("--fov {other:?}: want detect or full"))),
    }
    let rp = rp.with_tier(tier).with_threads(threads).map_err(BoardError::Setup)?;
    Ok((Box::new(rp), recorder))
}

/// Starts the recorder for `--record DIR` at the model's input size and intrinsics.
fn start_recorder(
    cli: &Cli,
    dir: &Path,
    mode: &'static str,
    model_path: &Path,
    m: &dsn_core::Meta,
    source: &OpenedSource,
    telemetry: &Telemetry,
) -> Result<Recorder, BoardError> {
    let k = dsn_runtime::model_intrinsics(m);
    let cfg = RecordConfig {
        dir: dir.to_path_buf(),
        queue: cli.record_queue.max(1),
        width: u32::from(m.input_width),
        height: u32::from(m.input_height),
        intrinsics: [k.fx, k.fy, k.cx, k.cy],
        notes: vec![
            ("recorder".into(), format!("dsn-board {}", env!("CARGO_PKG_VERSION"))),
            ("mode".into(), mode.into()),
            ("model".into(), model_path.display().to_string()),
            ("source".into(), source.source.name().into()),
        ],
    };
    Recorder::start(cfg, telemetry.clone()).map_err(|e| BoardError::Setup(format!("--record: {e}")))
}

/// The decimation: the flag or file, else 1 for a lockstep source and automatic otherwise.
fn decimation(cli: &Cli, file: &ConfigFile, lockstep: bool) -> Result<app::Decimation, BoardError> {
    Ok(match cli.decimate.as_deref().or(file.run.decimate.as_deref()) {
        Some(s) => config::parse_decimation(s)?,
        None if lockstep => app::Decimation::Fixed(1),
        None => app::Decimation::Auto,
    })
}

fn run_score(a: &ScoreArgs) -> Result<ExitCode, BoardError> {
    let ds = dsn_dataset::open(&a.dir, &dsn_dataset::Options::default())
        .map_err(|e| BoardError::Setup(e.to_string()))?;
    let s = dsn_board::score::score(&ds).map_err(BoardError::Setup)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&s).map_err(|e| BoardError::Setup(e.to_string()))?
        );
    } else {
        let _ = dsn_board::score::write_score(&mut std::io::stdout(), &s);
        if a.per_frame {
            let _ = dsn_board::score::write_per_frame(&mut std::io::stdout(), &s);
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn split_list(items: &[String]) -> Vec<String> {
    items
        .iter()
        .flat_map(|s| s.split(','))
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

fn open_telemetry(path: &Path) -> Result<Telemetry, BoardError> {
    if path == Path::new("-") {
        return Ok(Telemetry::new(Box::new(std::io::stdout()), false));
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| BoardError::Setup(format!("telemetry folder {}: {e}", dir.display())))?;
    }
    let f = std::fs::File::create(path)
        .map_err(|e| BoardError::Setup(format!("telemetry {}: {e}", path.display())))?;
    Ok(Telemetry::new(Box::new(f), true))
}

fn run_ctl(args: &CtlArgs) -> ExitCode {
    match &args.action {
        CtlAction::List => match ctl::list(&args.device) {
            Ok(list) => {
                for c in list {
                    println!(
                        "{:#010x} {:<40} {:?} min {} max {} default {}",
                        c.id, c.name, c.kind, c.minimum, c.maximum, c.default
                    );
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("dsn-board ctl: {}: {e}", args.device.display());
                ExitCode::from(1)
            }
        },
        CtlAction::Set {
            hold_ms,
            assignments,
        } => {
            // Held open for the whole command, so that `--hold-ms` delays the last close.
            let hold = std::fs::File::open(&args.device).ok();
            for a in assignments {
                let res = ctl::parse_assignment(a)
                    .and_then(|(n, v)| ctl::set(&args.device, n, v).map(|c| (c, v)));
                match res {
                    Ok((c, v)) => println!("set {:?} = {v}", c.name),
                    Err(e) => {
                        eprintln!("dsn-board ctl: {}: {a}: {e}", args.device.display());
                        return ExitCode::from(1);
                    }
                }
            }
            if *hold_ms > 0 {
                std::thread::sleep(Duration::from_millis(*hold_ms));
            }
            drop(hold);
            ExitCode::SUCCESS
        }
    }
}
