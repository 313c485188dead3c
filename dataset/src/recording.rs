//! The Recording layout: what a camera board records, a dsn-sim-like TUM sequence of the frames
//! the network saw and what it predicted.
//!
//! ```text
//! rgb/ + rgb.txt            the network-view frames (PNG or JPEG), `timestamp filename`
//! depth/ + depth.txt        the PREDICTED depth: 16-bit grey PNG, depth_scale units per mm, 0 = none
//! depth_scale.txt           depth PNG units per millimetre (for depth/ and gt_depth/)
//! trajectory.txt            the PREDICTED poses, TUM `t tx ty tz qx qy qz qw`, camera-to-world, mm;
//!                           a comment line `# reset` before the first pose of each new segment
//! intrinsics.txt            `width height fx fy cx cy`, pixels, at the network-view size
//! groundtruth.txt           optional: TRUE poses, same format and units as trajectory.txt
//! gt_depth/ + gt_depth.txt  optional: TRUE depth, same format and scale as depth/
//! recording.txt             `key = value` lines, free content (Dataset::properties)
//! ```
//!
//! Units and conventions: timestamps in seconds (written with 6 decimals); translations in mm;
//! camera axes OpenCV (x right, y down, z forward); depth is z in the camera frame. `rgb.txt` lists
//! the frames; every other list is matched to it by exact timestamp, and may lack frames (the
//! recorder may drop predictions; trajectory entries exist only for frames with a pose), but may
//! not name a timestamp that `rgb.txt` lacks. `Frame::depth` is the `gt_depth` entry, `Frame::pose`
//! the `groundtruth` entry, `Frame::predicted_*` the `depth`/`trajectory` entries;
//! `reset_before` is set on the first frame and on each frame whose pose follows a `# reset` mark.
//!
//! [`crate::encode_rgb_png`], [`crate::encode_depth_png`], [`crate::tum_pose_line`],
//! [`crate::tum_list_line`] and [`crate::RESET_MARK`] write the files this module reads.

use crate::dsn_sim::file_name;
use crate::error::{file_err, line_err, DatasetError};
use crate::geometry::Pose;
use crate::text::{
    read_depth_scale, read_intrinsics, read_key_values, read_list, read_poses, read_text,
};
use crate::{Dataset, Frame, Layout, Options};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Map from a timestamp's bits to its frame index (`-0.0` folded onto `0.0`).
struct Index(HashMap<u64, usize>);

impl Index {
    fn key(t: f64) -> u64 {
        (t + 0.0).to_bits()
    }

    fn find(&self, path: &Path, line: usize, t: f64) -> Result<usize, DatasetError> {
        self.0.get(&Index::key(t)).copied().ok_or_else(|| {
            line_err(
                path,
                line,
                format!(
                    "timestamp {t:.6} is not in rgb.txt; every entry of {} must be for a frame \
                     rgb.txt lists, at exactly its timestamp",
                    file_name(path)
                ),
            )
        })
    }
}

/// Reads a recording folder (see the module docs).
pub(crate) fn open(dir: &Path, opts: &Options) -> Result<Dataset, DatasetError> {
    let mut notes = Vec::new();
    let rec_path = dir.join("recording.txt");
    let rec = read_text(&rec_path)?;
    let (kv, other) = read_key_values(&rec);
    for (n, l) in other {
        notes.push(format!("recording.txt:{n}: not `key = value`: {l}"));
    }
    let (width, height, intrinsics, _) = read_intrinsics(&dir.join("intrinsics.txt"))?;
    if opts.intrinsics.is_some() {
        notes.push("the intrinsics given in the options are not used: intrinsics.txt gives the recording's own".into());
    }
    let depth_units_per_mm = read_depth_scale(&dir.join("depth_scale.txt"))?;
    let (rgb_path, rgb) = read_list(dir, "rgb.txt")?;
    if rgb.is_empty() {
        return Err(file_err(
            &rgb_path,
            "lists no frames; a recording needs at least one `timestamp filename` line",
        ));
    }
    let index = Index(
        rgb.iter()
            .enumerate()
            .map(|(i, e)| (Index::key(e.t), i))
            .collect(),
    );
    let mut frames: Vec<Frame> = rgb
        .into_iter()
        .enumerate()
        .map(|(i, e)| Frame {
            timestamp_s: e.t,
            rgb: e.path,
            depth: None,
            pose: None,
            reset_before: i == 0,
            predicted_depth: None,
            predicted_pose: None,
        })
        .collect();
    let n = frames.len();

    let (depth_path, depth) = read_list(dir, "depth.txt")?;
    for e in depth {
        let i = index.find(&depth_path, e.line, e.t)?;
        frames[i].predicted_depth = Some(e.path);
    }
    let traj_path = dir.join("trajectory.txt");
    for p in read_poses(&traj_path, 1.0)? {
        let i = index.find(&traj_path, p.line, p.t)?;
        frames[i].predicted_pose = Some(Pose::from_quaternion(p.q, p.t_mm));
        frames[i].reset_before |= p.reset_before;
    }
    let gt_path = dir.join("groundtruth.txt");
    if gt_path.is_file() {
        for p in read_poses(&gt_path, 1.0)? {
            let i = index.find(&gt_path, p.line, p.t)?;
            frames[i].pose = Some(Pose::from_quaternion(p.q, p.t_mm));
        }
    } else {
        notes.push("no groundtruth.txt: no true poses".into());
    }
    if dir.join("gt_depth.txt").is_file() {
        let (gd_path, gd): (PathBuf, _) = read_list(dir, "gt_depth.txt")?;
        for e in gd {
            let i = index.find(&gd_path, e.line, e.t)?;
            frames[i].depth = Some(e.path);
        }
    } else {
        notes.push("no gt_depth.txt: no true depth".into());
    }
    let count = |f: fn(&Frame) -> bool| frames.iter().filter(|x| f(x)).count();
    let no_pd = count(|f| f.predicted_depth.is_none());
    let no_pp = count(|f| f.predicted_pose.is_none());
    let resets = count(|f| f.reset_before).saturating_sub(1);
    if no_pd > 0 {
        notes.push(format!("{no_pd} of {n} frames have no predicted depth"));
    }
    if no_pp > 0 {
        notes.push(format!("{no_pp} of {n} frames have no predicted pose"));
    }
    if resets > 0 {
        notes.push(format!("{resets} tracking resets after the first frame"));
    }
    Ok(Dataset {
        dir: dir.to_path_buf(),
        layout: Layout::Recording,
        width,
        height,
        intrinsics,
        depth_units_per_mm,
        depth_invalid_raw: None,
        frames,
        notes,
        properties: kv.into_iter().map(|(_, k, v)| (k, v)).collect(),
    })
}
