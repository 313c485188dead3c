//! The configuration file (TOML). Every key is optional; command-line flags override it, and
//! built-in defaults fill the rest. Example (all keys shown with their defaults):
//!
//! ```toml
//! [camera]
//! device = "/dev/video0"
//! width = 640            # pixels requested; the driver picks the nearest it has
//! height = 480
//! fps = 30               # frames per second requested (0 = driver default)
//! buffers = 4            # mmap buffers
//! formats = ["YUYV", "UYVY", "NV12", "RGB3", "BGR3", "GREY"]   # preference order
//! retry_ms = 500         # delay between attempts to open a missing camera
//! poll_timeout_ms = 200  # longest wait for one frame before checking for a stop
//! intrinsics = [500.0, 500.0, 319.5, 239.5]  # fx, fy, cx, cy at width x height (pixels);
//!                        # absent = assume the model's field of view, centred
//! ycbcr_encoding = "bt601"  # override the camera's Y'CbCr matrix: bt601, bt709, bt2020
//!                        # (absent = what the camera reports; V4L2's rule where it says nothing)
//! quantization = "limited"  # override the camera's range: limited or full (absent = the camera's)
//!
//! [model]
//! path = "model.dsn"     # blob; absent = the bundled model (tests/data/edge-int8.dsn, else edge.dsn or tiny.dsn)
//! processor = "model"    # or "passthrough": camera image only, no depth
//!
//! [display]
//! width = 960            # canvas size when there is no framebuffer to take it from
//! height = 540
//! sinks = ["png"]        # any of "fbdev", "png", "y4m", "none"
//! fb = "/dev/fb0"
//! graphics_tty = true    # switch /dev/tty0 to graphics mode while drawing on fbdev
//! png_dir = "out/board"
//! png_every = 0          # snapshot every N drawn frames (0 = only last.png at the end)
//! y4m_out = "out/board/display.y4m"
//! near_mm = 5.0          # depth colour range
//! far_mm = 120.0
//!
//! [telemetry]
//! path = "-"             # "-" = stdout
//! stats_ms = 1000
//!
//! [run]
//! frames = 0             # stop after N drawn frames (0 = no limit)
//! max_gap = 3            # largest step, in frames the network missed, that keeps the recurrent state
//!                        # (1 = any drop resets); frames skipped on purpose (decimate) do not count
//! decimate = "auto"      # show the network every N-th camera frame ("1", "2", ...), or "auto": the
//!                        # smallest stride at which it keeps up (default: auto for `run` and
//!                        # `sim --realtime`, 1 where every frame is processed)
//! ```

use crate::frame::PixelFormat;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// `[camera]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Device node.
    pub device: Option<PathBuf>,
    /// Requested width in pixels.
    pub width: Option<u32>,
    /// Requested height in pixels.
    pub height: Option<u32>,
    /// Requested frames per second.
    pub fps: Option<u32>,
    /// mmap buffers.
    pub buffers: Option<u32>,
    /// Pixel formats by fourcc, in order of preference.
    pub formats: Option<Vec<String>>,
    /// Delay between open attempts, in ms.
    pub retry_ms: Option<u64>,
    /// Longest wait for a frame per call, in ms.
    pub poll_timeout_ms: Option<u64>,
    /// The camera's calibration at `width` x `height`: `[fx, fy, cx, cy]` in pixels (OpenCV
    /// convention). Without it, the model's field of view is assumed, centred.
    pub intrinsics: Option<[f32; 4]>,
    /// Decode YUV with this Y'CbCr matrix whatever the camera reports: `bt601`, `bt709` or
    /// `bt2020` (default: the camera's, V4L2's rule where it says nothing).
    pub ycbcr_encoding: Option<String>,
    /// Decode with this quantization whatever the camera reports: `limited` or `full` (for YUV,
    /// RGB and grey formats alike; default: the camera's).
    pub quantization: Option<String>,
}

/// `[model]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelSection {
    /// Path of the model blob.
    pub path: Option<PathBuf>,
    /// `model` or `passthrough`.
    pub processor: Option<String>,
}

/// `[display]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DisplaySection {
    /// Canvas width in pixels.
    pub width: Option<u32>,
    /// Canvas height in pixels.
    pub height: Option<u32>,
    /// Sinks by name.
    pub sinks: Option<Vec<String>>,
    /// Framebuffer device.
    pub fb: Option<PathBuf>,
    /// Switch the console to graphics mode while drawing on the framebuffer.
    pub graphics_tty: Option<bool>,
    /// Folder for PNG snapshots.
    pub png_dir: Option<PathBuf>,
    /// Snapshot period in drawn frames (0 = only at the end).
    pub png_every: Option<u64>,
    /// Y4M recording path.
    pub y4m_out: Option<PathBuf>,
    /// Nearest depth of the colour range, mm.
    pub near_mm: Option<f32>,
    /// Farthest depth of the colour range, mm.
    pub far_mm: Option<f32>,
}

/// `[telemetry]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TelemetrySection {
    /// Path, or `-` for stdout.
    pub path: Option<PathBuf>,
    /// Period of `stats` lines, ms.
    pub stats_ms: Option<u64>,
}

/// `[run]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Stop after this many drawn frames (0 = no limit).
    pub frames: Option<u64>,
    /// Largest step between sequence numbers that keeps the recurrent state.
    pub max_gap: Option<u32>,
    /// `auto` or a stride `1` .. `16` (see [`parse_decimation`]).
    pub decimate: Option<String>,
}

/// Parses a decimation setting: `auto`, or a stride from 1 to 16 (every N-th camera frame).
pub fn parse_decimation(s: &str) -> Result<crate::app::Decimation, ConfigError> {
    if s.trim() == "auto" {
        return Ok(crate::app::Decimation::Auto);
    }
    match s.trim().parse::<u32>() {
        Ok(n) if (1..=crate::app::MAX_DECIMATION).contains(&n) => Ok(crate::app::Decimation::Fixed(n)),
        _ => Err(ConfigError::Value(format!(
            "bad decimation {s:?} (want auto or a stride from 1 to {})",
            crate::app::MAX_DECIMATION
        ))),
    }
}

/// The whole file.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    /// Camera settings.
    #[serde(default)]
    pub camera: CameraSection,
    /// Model settings.
    #[serde(default)]
    pub model: ModelSection,
    /// Display and sinks.
    #[serde(default)]
    pub display: DisplaySection,
    /// Telemetry.
    #[serde(default)]
    pub telemetry: TelemetrySection,
    /// Run limits.
    #[serde(default)]
    pub run: RunSection,
}

/// Why the configuration is unusable.
#[derive(Debug)]
pub enum ConfigError {
    /// The file could not be read.
    Read(PathBuf, std::io::Error),
    /// The file is not valid TOML for this schema.
    Parse(PathBuf, String),
    /// A value is not allowed.
    Value(String),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::Read(p, e) => write!(f, "cannot read {}: {e}", p.display()),
            ConfigError::Parse(p, e) => write!(f, "{}: {e}", p.display()),
            ConfigError::Value(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for ConfigError {}

impl ConfigFile {
    /// Parses TOML text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse(origin.to_path_buf(), e.to_string()))
    }

    /// Reads and parses a file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| ConfigError::Read(path.to_path_buf(), e))?;
        Self::parse(&text, path)
    }
}

/// Where the drawn display goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SinkKind {
    /// The Linux framebuffer.
    Fbdev,
    /// PNG snapshots.
    Png,
    /// A Y4M recording.
    Y4m,
}

/// Parses sink names; `none` alone means no sink.
pub fn parse_sinks(names: &[String]) -> Result<Vec<SinkKind>, ConfigError> {
    let mut out = Vec::new();
    for n in names {
        for part in n.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let k = match part {
                "fbdev" | "fb" => SinkKind::Fbdev,
                "png" => SinkKind::Png,
                "y4m" => SinkKind::Y4m,
                "none" => continue,
                other => {
                    return Err(ConfigError::Value(format!(
                        "unknown sink {other:?} (use fbdev, png, y4m or none)"
                    )))
                }
            };
            if !out.contains(&k) {
                out.push(k);
            }
        }
    }
    Ok(out)
}

/// Parses pixel formats by fourcc (`YUYV`, `UYVY`, `NV12`, `RGB3` or `RGB24`, `BGR3` or
/// `BGR24`, `GREY`).
pub fn parse_formats(names: &[String]) -> Result<Vec<PixelFormat>, ConfigError> {
    names
        .iter()
        .map(|n| {
            let code = match n.to_ascii_uppercase().as_str() {
                "RGB24" => *b"RGB3",
                "BGR24" => *b"BGR3",
                s if s.len() == 4 => {
                    let b = s.as_bytes();
                    [b[0], b[1], b[2], b[3]]
                }
                _ => [0; 4],
            };
            crate::capture::formats::from_fourcc(code)
                .ok_or_else(|| ConfigError::Value(format!("unsupported pixel format {n:?}")))
        })
        .collect()
}

/// The largest width or height, in pixels, that a size given on the command line or in the file
/// may have (a display, a simulated or a pattern frame: all are drawn or rendered by the board).
/// Frames from a camera or a file may be up to the runtime's [`crate::frame::MAX_FRAME_DIM`].
pub const MAX_REQUESTED_SIZE: u32 = 8192;

/// Parses `WIDTHxHEIGHT`, each within 1..=[`MAX_REQUESTED_SIZE`].
pub fn parse_size(s: &str) -> Result<(u32, u32), ConfigError> {
    let bad = || ConfigError::Value(format!("bad size {s:?} (want e.g. 960x540)"));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        h.trim().parse().map_err(|_| bad())?,
    );
    if w == 0 || h == 0 || w > MAX_REQUESTED_SIZE || h > MAX_REQUESTED_SIZE {
        return Err(bad());
    }
    Ok((w, h))
}

/// Parses intrinsics `FX,FY,CX,CY` (pixels): four finite numbers, focal lengths positive.
pub fn parse_intrinsics(s: &str) -> Result<[f32; 4], ConfigError> {
    let bad = || {
        ConfigError::Value(format!(
            "bad intrinsics {s:?} (want FX,FY,CX,CY in pixels, e.g. 525,525,319.5,239.5)"
        ))
    };
    let v: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let [fx, fy, cx, cy] = <[f32; 4]>::try_from(v).map_err(|_| bad())?;
    if !(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite() && cx.is_finite() && cy.is_finite()) {
        return Err(bad());
    }
    Ok([fx, fy, cx, cy])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_parse_or_say_why_not() {
        assert_eq!(parse_intrinsics("525, 525,319.5,239.5").unwrap(), [525.0, 525.0, 319.5, 239.5]);
        for bad in ["", "1,2,3", "1,2,3,4,5", "0,1,2,3", "1,-1,2,3", "a,1,2,3", "1,1,nan,3"] {
            assert!(parse_intrinsics(bad).unwrap_err().to_string().contains("FX,FY,CX,CY"), "{bad}");
        }
    }

    #[test]
    fn parses_the_documented_example() {
        let doc = include_str!("config.rs");
        let toml_text: String = doc
            .lines()
            .skip_while(|l| !l.starts_with("//! ```toml"))
            .skip(1)
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| l.trim_start_matches("//!").trim_start_matches(' '))
            .collect::<Vec<_>>()
            .join("\n");
        let c = ConfigFile::parse(&toml_text, Path::new("doc")).unwrap();
        assert_eq!(c.camera.device.as_deref(), Some(Path::new("/dev/video0")));
        assert_eq!(c.camera.fps, Some(30));
        assert_eq!(c.display.sinks, Some(vec!["png".to_string()]));
        assert_eq!(c.model.processor.as_deref(), Some("model"));
        assert_eq!(
            parse_formats(c.camera.formats.as_ref().unwrap())
                .unwrap()
                .len(),
            6
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_are_errors() {
        assert!(ConfigFile::parse("[camera]\ndevcie = \"/dev/video0\"\n", Path::new("x")).is_err());
        assert!(ConfigFile::parse("[camera]\nfps = \"fast\"\n", Path::new("x")).is_err());
        assert_eq!(
            ConfigFile::parse("", Path::new("x")).unwrap(),
            ConfigFile::default()
        );
        assert!(parse_sinks(&["hdmi".into()]).is_err());
        assert_eq!(
            parse_sinks(&["png,y4m".into(), "png".into()]).unwrap(),
            vec![SinkKind::Png, SinkKind::Y4m]
        );
        assert!(parse_sinks(&["none".into()]).unwrap().is_empty());
        assert!(parse_formats(&["MJPG".into()]).is_err());
        assert_eq!(parse_size("320x180").unwrap(), (320, 180));
        assert!(parse_size("0x5").is_err());
        assert!(ConfigFile::load(Path::new("/nonexistent/dsn.toml")).is_err());
    }
}
