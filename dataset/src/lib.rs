//! dsn-dataset: readers of published RGB-D sequence layouts, so that the same evaluation and
//! calibration code can run on dsn-sim sequences, on a camera board's recordings, on TUM RGB-D
//! and on Microsoft 7-Scenes.
//!
//! [`open`] reads a sequence folder's lists and poses (the images stay on disk) into a
//! [`Dataset`]: per frame, the colour image's path and timestamp, the true depth map and true pose
//! where the layout has them, whether pose continuity breaks before it, and for a recording the
//! predicted depth and pose. [`Dataset::load_rgb`] and [`Dataset::load_depth_mm`] decode one
//! frame's images.
//!
//! Conventions, whatever the layout stores:
//!
//! - poses are camera-to-world ([`Pose`]), OpenCV camera axes (x right, y down, z forward),
//!   translations in millimetres;
//! - depth is in millimetres (z in the camera frame, as every layout read here stores it), 0 where
//!   invalid;
//! - intrinsics are pinhole, in pixels at the sequence's image size, pixel centres at integer
//!   coordinates ([`Intrinsics`]);
//! - timestamps are in seconds;
//! - images are RGB8 `[H, W, 3]` row-major ([`Image`]).
//!
//! The layouts and their own units are described in the modules [`dsn_sim`], [`recording`],
//! [`tum`] and [`seven_scenes`]. No input, however malformed, makes the crate panic: every problem
//! is a [`DatasetError`] that names the file (and the line) at fault.

#![forbid(unsafe_code)]

pub mod dsn_sim;
mod error;
mod geometry;
mod image;
pub mod recording;
pub mod seven_scenes;
mod text;
pub mod tum;
mod write;

pub use error::DatasetError;
pub use geometry::{Intrinsics, Pose};
pub use image::{decode_image, encode_depth_png, encode_rgb_png, Image, MAX_SIDE};
pub use write::{tum_list_line, tum_pose_line, TumPose, RESET_MARK};

use error::{file_err, io_err};
use std::fs;
use std::path::{Path, PathBuf};

/// The on-disk layouts read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Layout {
    /// A dsn-sim sequence (see [`dsn_sim`]): detected by `settings.txt` + `depth_scale.txt` +
    /// `groundtruth.txt`.
    DsnSim,
    /// A camera board's recording (see [`recording`]): detected by `recording.txt`.
    Recording,
    /// TUM RGB-D as published (see [`tum`]): detected by `rgb.txt` + `depth.txt` without
    /// `settings.txt` or `recording.txt`.
    Tum,
    /// Microsoft 7-Scenes (see [`seven_scenes`]): detected by `frame-000000.pose.txt`.
    SevenScenes,
}

impl Layout {
    /// A short name: `dsn-sim`, `recording`, `tum`, `7-scenes`.
    pub fn name(&self) -> &'static str {
        match self {
            Layout::DsnSim => "dsn-sim",
            Layout::Recording => "recording",
            Layout::Tum => "tum",
            Layout::SevenScenes => "7-scenes",
        }
    }
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One frame of a sequence. Paths are the sequence folder joined with the names its lists give.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The colour frame's timestamp, in seconds (7-Scenes: frame index / 30).
    pub timestamp_s: f64,
    /// The colour image (PNG or JPEG).
    pub rgb: PathBuf,
    /// The true depth map associated with this frame (16-bit PNG, [`Dataset::depth_units_per_mm`]
    /// units per mm), if any; a recording's predicted depth is [`Frame::predicted_depth`].
    pub depth: Option<PathBuf>,
    /// The true camera-to-world pose at the frame's time (mm), if any.
    pub pose: Option<Pose>,
    /// No pose continuity with the previous frame: the first frame, a frame listed in dsn-sim's
    /// `jumps.txt`, a recording's frame after a `# reset` mark.
    pub reset_before: bool,
    /// The predicted depth map (16-bit PNG, same scale as the true depth); Recording layout only.
    pub predicted_depth: Option<PathBuf>,
    /// The predicted camera-to-world pose (mm); Recording layout only.
    pub predicted_pose: Option<Pose>,
}

/// A sequence read by [`open`]: its lists and poses; the images stay on disk.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// The sequence folder, as given.
    pub dir: PathBuf,
    /// Its layout.
    pub layout: Layout,
    /// Image width in pixels; every colour and depth image is checked against it when loaded.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Pinhole intrinsics in pixels at `width` x `height`.
    pub intrinsics: Intrinsics,
    /// Depth PNG units per millimetre (dsn-sim 100, TUM 5, 7-Scenes 1, a recording as written).
    pub depth_units_per_mm: f64,
    /// A raw depth PNG value besides 0 that means "no depth" (7-Scenes: 65535), if any.
    pub depth_invalid_raw: Option<u16>,
    /// The frames in time order.
    pub frames: Vec<Frame>,
    /// What a user should know about how the sequence was read: unmatched entries, frames without
    /// depth or pose, which intrinsics were used and their caveats.
    pub notes: Vec<String>,
    /// The `key = value` lines the sequence describes itself with (dsn-sim `settings.txt`, a
    /// recording's `recording.txt`), in file order; empty for the other layouts.
    pub properties: Vec<(String, String)>,
}

/// Options of [`open`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Intrinsics (pixels, at the images' size) for a layout whose folder lacks them: TUM without
    /// `intrinsics.txt`, and 7-Scenes (instead of the published values). Ignored, with a note,
    /// where the folder has an `intrinsics.txt`.
    pub intrinsics: Option<Intrinsics>,
    /// TUM association: the largest difference, in seconds, between an rgb and a depth timestamp
    /// that may be paired (strictly less than this). Default 0.02 s, as TUM's `associate.py`;
    /// must be in (0, 1].
    pub max_difference_s: f64,
    /// Read the folder as this layout instead of detecting it.
    pub layout: Option<Layout>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            intrinsics: None,
            max_difference_s: 0.02,
            layout: None,
        }
    }
}

impl Options {
    fn validate(&self) -> Result<(), DatasetError> {
        let d = self.max_difference_s;
        if !(d.is_finite() && d > 0.0 && d <= 1.0) {
            return Err(DatasetError::InvalidOption {
                msg: format!("max_difference_s must be in (0, 1] seconds, got {d}"),
            });
        }
        if let Some(k) = self.intrinsics {
            if !k.is_valid() {
                return Err(DatasetError::InvalidOption {
                    msg: format!(
                        "intrinsics must be finite with positive focal lengths, got fx {} fy {} cx {} cy {}",
                        k.fx, k.fy, k.cx, k.cy
                    ),
                });
            }
        }
        Ok(())
    }
}

/// Which layout the folder `dir` holds, from the files present (see [`Layout`]'s variants; checked
/// in the order Recording, DsnSim, Tum, SevenScenes).
pub fn detect(dir: &Path) -> Result<Layout, DatasetError> {
    let meta = fs::metadata(dir).map_err(|e| io_err("open folder", dir, e))?;
    if !meta.is_dir() {
        return Err(file_err(dir, "is not a folder; point at a sequence folder"));
    }
    let has = |name: &str| dir.join(name).is_file();
    if has("recording.txt") {
        Ok(Layout::Recording)
    } else if has("settings.txt") && has("depth_scale.txt") && has("groundtruth.txt") {
        Ok(Layout::DsnSim)
    } else if has("rgb.txt") && has("depth.txt") && !has("settings.txt") {
        Ok(Layout::Tum)
    } else if has("frame-000000.pose.txt") {
        Ok(Layout::SevenScenes)
    } else {
        Err(DatasetError::UnknownLayout {
            dir: dir.to_path_buf(),
        })
    }
}

/// Reads the sequence in `dir`: detects its layout (or takes [`Options::layout`]), reads and checks
/// its lists, poses and intrinsics, associates and interpolates as the layout needs. Images are not
/// decoded, except the first colour image where the layout gives no image size (TUM, 7-Scenes).
pub fn open(dir: &Path, opts: &Options) -> Result<Dataset, DatasetError> {
    opts.validate()?;
    let layout = match opts.layout {
        Some(l) => l,
        None => detect(dir)?,
    };
    match layout {
        Layout::DsnSim => dsn_sim::open(dir, opts),
        Layout::Recording => recording::open(dir, opts),
        Layout::Tum => tum::open(dir, opts),
        Layout::SevenScenes => seven_scenes::open(dir, opts),
    }
}

/// The sequence folders under `root`: `root` itself if it is a sequence, else its immediate
/// subfolders that are (hidden ones, starting with `.`, skipped), sorted by name. An error if
/// there is none.
pub fn sequence_dirs(root: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    match detect(root) {
        Ok(_) => return Ok(vec![root.to_path_buf()]),
        Err(DatasetError::UnknownLayout { .. }) => {}
        Err(e) => return Err(e),
    }
    let mut out = Vec::new();
    for entry in fs::read_dir(root).map_err(|e| io_err("list", root, e))? {
        let entry = entry.map_err(|e| io_err("list", root, e))?;
        if entry.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let p = entry.path();
        if p.is_dir() && detect(&p).is_ok() {
            out.push(p);
        }
    }
    if out.is_empty() {
        return Err(DatasetError::NoSequence {
            dir: root.to_path_buf(),
        });
    }
    out.sort();
    Ok(out)
}

/// Opens every sequence of [`sequence_dirs`]`(root)`: the ones that read, and for each one that
/// does not, its folder and error (a root without sequences is one error for `root`).
pub fn open_many(root: &Path, opts: &Options) -> (Vec<Dataset>, Vec<(PathBuf, DatasetError)>) {
    let dirs = match sequence_dirs(root) {
        Ok(d) => d,
        Err(e) => return (Vec::new(), vec![(root.to_path_buf(), e)]),
    };
    let mut good = Vec::new();
    let mut bad = Vec::new();
    for d in dirs {
        match open(&d, opts) {
            Ok(ds) => good.push(ds),
            Err(e) => bad.push((d, e)),
        }
    }
    (good, bad)
}

/// Largest image file read, in bytes.
const MAX_IMAGE_FILE: u64 = 1 << 30;

pub(crate) fn read_image_file(path: &Path) -> Result<Vec<u8>, DatasetError> {
    let meta = fs::metadata(path).map_err(|e| io_err("read", path, e))?;
    if meta.len() > MAX_IMAGE_FILE {
        return Err(file_err(
            path,
            format!(
                "is {} bytes, more than an image of a sequence may have ({MAX_IMAGE_FILE}); is it the right file?",
                meta.len()
            ),
        ));
    }
    fs::read(path).map_err(|e| io_err("read", path, e))
}

impl Dataset {
    fn frame(&self, i: usize) -> Result<&Frame, DatasetError> {
        self.frames.get(i).ok_or(DatasetError::NoSuchFrame {
            dir: self.dir.clone(),
            index: i,
            count: self.frames.len(),
        })
    }

    /// Decodes frame `i`'s colour image to RGB8 (see [`decode_image`]), checked to be
    /// `width` x `height`.
    pub fn load_rgb(&self, i: usize) -> Result<Image, DatasetError> {
        let f = self.frame(i)?;
        let bytes = read_image_file(&f.rgb)?;
        image::decode_image_sized(&f.rgb, &bytes, Some((self.width, self.height)))
    }

    /// Decodes a 16-bit grey depth PNG to millimetres, `[H, W]` row-major.
    fn load_depth_file(&self, path: &Path) -> Result<Vec<f32>, DatasetError> {
        let bytes = read_image_file(path)?;
        let raw = image::decode_depth_raw(path, &bytes, (self.width, self.height))?;
        let upm = self.depth_units_per_mm;
        Ok(raw
            .into_iter()
            .map(|v| {
                if v == 0 || Some(v) == self.depth_invalid_raw {
                    0.0
                } else {
                    (v as f64 / upm) as f32
                }
            })
            .collect())
    }

    /// Frame `i`'s true depth in millimetres, `[H, W]` row-major, 0 where invalid (`None` if the
    /// frame has no depth map). The PNG must be 16-bit grey of `width` x `height`; the value is
    /// `raw / depth_units_per_mm`, and raw 0 (and [`Dataset::depth_invalid_raw`]) is 0.
    pub fn load_depth_mm(&self, i: usize) -> Result<Option<Vec<f32>>, DatasetError> {
        let f = self.frame(i)?;
        f.depth
            .as_deref()
            .map(|p| self.load_depth_file(p))
            .transpose()
    }

    /// Frame `i`'s predicted depth in millimetres (Recording layout), as [`Dataset::load_depth_mm`];
    /// `None` if the frame has none.
    pub fn load_predicted_depth_mm(&self, i: usize) -> Result<Option<Vec<f32>>, DatasetError> {
        let f = self.frame(i)?;
        f.predicted_depth
            .as_deref()
            .map(|p| self.load_depth_file(p))
            .transpose()
    }
}
