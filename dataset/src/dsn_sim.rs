//! The dsn-sim layout: what `dsn_sim::write_sequence` writes.
//!
//! ```text
//! rgb/<t>.png        8-bit RGB frames
//! depth/<t>.png      16-bit grey TRUE depth, value = depth_mm * depth_scale, 0 = no depth
//! rgb.txt            `timestamp filename`
//! depth.txt          `timestamp filename`, the same timestamps line for line
//! groundtruth.txt    `timestamp tx ty tz qx qy qz qw`, camera-to-world, millimetres, the same
//!                    timestamps line for line
//! intrinsics.txt     `width height fx fy cx cy`, pixels (pixel centres at integer coordinates)
//! depth_scale.txt    depth PNG units per millimetre (dsn-sim writes 100)
//! settings.txt       `key = value` lines (read into Dataset::properties; `frames` is checked)
//! jumps.txt          optional: frame indices (from 0) before which the camera jumped
//! ```
//!
//! Units and conventions: timestamps in seconds; translations in mm; camera axes OpenCV (x right,
//! y down, z forward); depth is z in the camera frame. Frames are matched by index: the three
//! lists must have the same length and the same timestamps, line for line. A frame in `jumps.txt`
//! (and the first frame) has `reset_before`.

use crate::error::{file_err, line_err, DatasetError};
use crate::geometry::Pose;
use crate::text::{
    data_lines, read_depth_scale, read_intrinsics, read_key_values, read_list, read_poses,
    read_text, read_text_opt,
};
use crate::{Dataset, Frame, Layout, Options};
use std::path::Path;

/// Checks that list `b` has the same timestamps as list `a`, entry for entry. Entries are
/// `(line, t)`.
pub(crate) fn check_same_times(
    a_path: &Path,
    a: &[(usize, f64)],
    b_path: &Path,
    b: &[(usize, f64)],
) -> Result<(), DatasetError> {
    let a_name = file_name(a_path);
    let b_name = file_name(b_path);
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        if x.1 != y.1 {
            return Err(line_err(
                b_path,
                y.0,
                format!(
                    "frame {k} has timestamp {:.6}, but {a_name}:{} has {:.6}; the lists of a dsn-sim \
                     sequence must list the same frames line for line",
                    y.1, x.0, x.1
                ),
            ));
        }
    }
    if a.len() > b.len() {
        let (line, t) = a[b.len()];
        return Err(line_err(
            a_path,
            line,
            format!(
                "frame {} (t = {t:.6}) has no entry in {b_name}, which lists {} frames; the lists of \
                 a dsn-sim sequence must list the same frames",
                b.len(),
                b.len()
            ),
        ));
    }
    if b.len() > a.len() {
        let (line, t) = b[a.len()];
        return Err(line_err(
            b_path,
            line,
            format!(
                "entry {} (t = {t:.6}) is beyond the {} frames of {a_name}; the lists of a dsn-sim \
                 sequence must list the same frames",
                a.len(),
                a.len()
            ),
        ));
    }
    Ok(())
}

pub(crate) fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

/// Reads `jumps.txt` (optional): per frame, whether the camera jumped just before it.
fn read_jumps(dir: &Path, frames: usize) -> Result<Vec<bool>, DatasetError> {
    let path = dir.join("jumps.txt");
    let mut jumped = vec![false; frames];
    let Some(text) = read_text_opt(&path)? else {
        return Ok(jumped);
    };
    for (n, l) in data_lines(&text) {
        let i = l.parse::<usize>().map_err(|_| {
            line_err(
                &path,
                n,
                format!("`{l}` is not a frame index; write one index (from 0) a line"),
            )
        })?;
        let slot = jumped.get_mut(i).ok_or_else(|| {
            line_err(
                &path,
                n,
                format!("frame {i} is beyond the sequence's {frames} frames (numbered from 0)"),
            )
        })?;
        *slot = true;
    }
    Ok(jumped)
}

/// Reads a dsn-sim sequence folder (see the module docs).
pub(crate) fn open(dir: &Path, opts: &Options) -> Result<Dataset, DatasetError> {
    let mut notes = Vec::new();
    let settings_path = dir.join("settings.txt");
    let settings = read_text(&settings_path)?;
    let (kv, other) = read_key_values(&settings);
    if let Some((n, l)) = other.first() {
        return Err(line_err(
            &settings_path,
            *n,
            format!("`{l}` is not a `key = value` line"),
        ));
    }
    let mut declared = None;
    for (n, k, v) in &kv {
        if k == "frames" {
            let c = v.parse::<usize>().map_err(|_| {
                line_err(
                    &settings_path,
                    *n,
                    format!("frames = `{v}` is not a number of frames"),
                )
            })?;
            declared = Some((*n, c));
        }
    }
    let (width, height, intrinsics, _) = read_intrinsics(&dir.join("intrinsics.txt"))?;
    if opts.intrinsics.is_some() {
        notes.push("the intrinsics given in the options are not used: intrinsics.txt gives the sequence's own".into());
    }
    let depth_units_per_mm = read_depth_scale(&dir.join("depth_scale.txt"))?;
    let (rgb_path, rgb) = read_list(dir, "rgb.txt")?;
    if rgb.is_empty() {
        return Err(file_err(
            &rgb_path,
            "lists no frames; a sequence needs at least one `timestamp filename` line",
        ));
    }
    let (depth_path, depth) = read_list(dir, "depth.txt")?;
    let gt_path = dir.join("groundtruth.txt");
    let gt = read_poses(&gt_path, 1.0)?;
    let rgb_t: Vec<(usize, f64)> = rgb.iter().map(|e| (e.line, e.t)).collect();
    let depth_t: Vec<(usize, f64)> = depth.iter().map(|e| (e.line, e.t)).collect();
    let gt_t: Vec<(usize, f64)> = gt.iter().map(|e| (e.line, e.t)).collect();
    check_same_times(&rgb_path, &rgb_t, &depth_path, &depth_t)?;
    check_same_times(&rgb_path, &rgb_t, &gt_path, &gt_t)?;
    if let Some((n, c)) = declared {
        if c != rgb.len() {
            return Err(line_err(
                &settings_path,
                n,
                format!(
                    "says frames = {c}, but rgb.txt lists {}; the sequence is incomplete or its \
                     lists were edited",
                    rgb.len()
                ),
            ));
        }
    }
    let jumped = read_jumps(dir, rgb.len())?;
    let frames = rgb
        .into_iter()
        .zip(depth)
        .zip(gt)
        .zip(jumped)
        .enumerate()
        .map(|(i, (((r, d), g), j))| Frame {
            timestamp_s: r.t,
            rgb: r.path,
            depth: Some(d.path),
            pose: Some(Pose::from_quaternion(g.q, g.t_mm)),
            reset_before: i == 0 || j,
            predicted_depth: None,
            predicted_pose: None,
        })
        .collect();
    Ok(Dataset {
        dir: dir.to_path_buf(),
        layout: Layout::DsnSim,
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
