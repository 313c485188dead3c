//! Microsoft 7-Scenes (<https://www.microsoft.com/en-us/research/project/rgb-d-dataset-7-scenes/>),
//! one `seq-NN` folder.
//!
//! ```text
//! frame-NNNNNN.color.png   8-bit colour (or frame-NNNNNN.color.jpg), 640x480
//! frame-NNNNNN.depth.png   16-bit grey depth in millimetres; 0 and 65535 = no depth
//! frame-NNNNNN.pose.txt    4x4 camera-to-world matrix, metres, whitespace-separated, 4 lines
//! ```
//!
//! Frames are numbered contiguously from 000000 (6 digits); a missing file below the highest pose
//! number is an error naming it. Timestamps are `index / 30` s (the Kinect's rate; the dataset
//! has no timestamps). Units here: translations are converted to mm, depth read as mm.
//!
//! A pose must be rigid: finite, `R^T R` within 1e-3 of the identity, `det R > 0`, last row
//! `0 0 0 1`; it is then snapped to the nearest rotation through its quaternion.
//!
//! **Intrinsics**: [`crate::Options::intrinsics`], else the published 585, 585, 320, 240 for
//! 640x480. The dataset says its colour and depth cameras are not calibrated: the published values
//! are the KinectFusion defaults of the depth camera, the depth maps are not registered to the
//! colour images, and the poses are those of the depth camera (a note says so).

use crate::error::{file_err, io_err, line_err, DatasetError};
use crate::geometry::{rigidity, Intrinsics, Pose};
use crate::image::image_size;
use crate::text::{data_lines, parse_f64, read_text};
use crate::{Dataset, Frame, Layout, Options};
use std::collections::HashSet;
use std::fs;
use std::path::Path;

/// Frame rate used for timestamps, frames per second.
pub const FPS: f64 = 30.0;
/// The published intrinsics (pixels, for 640x480).
pub const PUBLISHED: Intrinsics = Intrinsics {
    fx: 585.0,
    fy: 585.0,
    cx: 320.0,
    cy: 240.0,
};
/// Raw depth value, besides 0, that means no depth.
pub const DEPTH_INVALID: u16 = 65535;
/// Tolerance of the rigidity checks on a pose matrix.
pub const RIGID_TOL: f64 = 1e-3;

/// Reads a `frame-NNNNNN.pose.txt`: a rigid 4x4 camera-to-world matrix in metres, returned with
/// its translation in mm.
pub(crate) fn read_pose_matrix(path: &Path) -> Result<Pose, DatasetError> {
    let text = read_text(path)?;
    let mut m = [[0f64; 4]; 4];
    let mut lines = [0usize; 4];
    let mut rows = 0;
    for (n, l) in data_lines(&text) {
        if rows == 4 {
            return Err(line_err(
                path,
                n,
                "a fifth row; a pose file holds 4 rows of 4 numbers",
            ));
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() != 4 {
            return Err(line_err(
                path,
                n,
                format!(
                    "expected 4 numbers (a row of the 4x4 camera-to-world matrix), found {}",
                    f.len()
                ),
            ));
        }
        for (c, s) in f.iter().enumerate() {
            m[rows][c] = parse_f64(path, n, &format!("element ({}, {})", rows + 1, c + 1), s)?;
        }
        lines[rows] = n;
        rows += 1;
    }
    if rows < 4 {
        return Err(file_err(
            path,
            format!("has {rows} rows; a pose file holds 4 rows of 4 numbers (the 4x4 camera-to-world matrix, metres)"),
        ));
    }
    let last = m[3];
    let want = [0.0, 0.0, 0.0, 1.0];
    if (0..4).any(|c| (last[c] - want[c]).abs() > 1e-6) {
        return Err(line_err(
            path,
            lines[3],
            format!(
                "the last row is {} {} {} {}, not 0 0 0 1; the matrix is not a rigid transform",
                last[0], last[1], last[2], last[3]
            ),
        ));
    }
    let r = [
        [m[0][0], m[0][1], m[0][2]],
        [m[1][0], m[1][1], m[1][2]],
        [m[2][0], m[2][1], m[2][2]],
    ];
    let (off, det) = rigidity(&r);
    if off > RIGID_TOL {
        return Err(line_err(
            path,
            lines[0],
            format!(
                "the rotation (rows 1 to 3, columns 1 to 3) is not orthonormal: R^T R is {off:.2e} off \
                 the identity (at most {RIGID_TOL}); the matrix is not a rigid transform"
            ),
        ));
    }
    if det < 0.0 {
        return Err(line_err(
            path,
            lines[0],
            format!(
                "the rotation (rows 1 to 3) has determinant {det:.4}, a reflection, not a rotation; \
                 the matrix is not a rigid transform"
            ),
        ));
    }
    let t_mm = [m[0][3] * 1000.0, m[1][3] * 1000.0, m[2][3] * 1000.0];
    let q = Pose { r, t_mm }.to_quaternion();
    Ok(Pose::from_quaternion(q, t_mm))
}

fn frame_index(name: &str) -> Option<usize> {
    let digits = name.strip_prefix("frame-")?.strip_suffix(".pose.txt")?;
    (digits.len() == 6 && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}

/// Reads a 7-Scenes sequence folder (see the module docs).
pub(crate) fn open(dir: &Path, opts: &Options) -> Result<Dataset, DatasetError> {
    let mut notes = Vec::new();
    let mut names = HashSet::new();
    for entry in fs::read_dir(dir).map_err(|e| io_err("list", dir, e))? {
        let entry = entry.map_err(|e| io_err("list", dir, e))?;
        names.insert(entry.file_name().to_string_lossy().into_owned());
    }
    let Some(last) = names.iter().filter_map(|n| frame_index(n)).max() else {
        return Err(file_err(
            &dir.join("frame-000000.pose.txt"),
            "does not exist; a 7-Scenes sequence has frame-NNNNNN.pose.txt, .color.png and \
             .depth.png files numbered from 000000",
        ));
    };
    let missing = |name: &str| {
        file_err(
            &dir.join(name),
            format!(
                "is missing; 7-Scenes frames must be numbered contiguously from frame-000000 (the \
                 highest pose file is frame-{last:06}.pose.txt)"
            ),
        )
    };
    let mut frames = Vec::with_capacity(last + 1);
    let mut jpg = 0;
    for i in 0..=last {
        let pose_name = format!("frame-{i:06}.pose.txt");
        let png_name = format!("frame-{i:06}.color.png");
        let jpg_name = format!("frame-{i:06}.color.jpg");
        let depth_name = format!("frame-{i:06}.depth.png");
        if !names.contains(&pose_name) {
            return Err(missing(&pose_name));
        }
        let color = if names.contains(&png_name) {
            png_name
        } else if names.contains(&jpg_name) {
            jpg += 1;
            jpg_name
        } else {
            return Err(missing(&png_name));
        };
        if !names.contains(&depth_name) {
            return Err(missing(&depth_name));
        }
        let pose = read_pose_matrix(&dir.join(&pose_name))?;
        frames.push(Frame {
            timestamp_s: i as f64 / FPS,
            rgb: dir.join(color),
            depth: Some(dir.join(depth_name)),
            pose: Some(pose),
            reset_before: i == 0,
            predicted_depth: None,
            predicted_pose: None,
        });
    }
    notes.push(
        "7-Scenes' colour and depth cameras are not calibrated: depth is not registered to colour \
         and the poses are the depth camera's"
            .into(),
    );
    if jpg > 0 {
        notes.push(format!("{jpg} of {} colour frames are JPEG", frames.len()));
    }
    let first = &frames[0].rgb;
    let bytes = crate::read_image_file(first)?;
    let (width, height) = image_size(first, &bytes)?;
    let intrinsics = match opts.intrinsics {
        Some(k) => k,
        None => {
            if (width, height) != (640, 480) {
                return Err(file_err(
                    first,
                    format!(
                        "is {width}x{height}, but the published 7-Scenes intrinsics are for \
                         640x480; pass intrinsics for this size in the options"
                    ),
                ));
            }
            notes.push(
                "intrinsics: the published 7-Scenes values (fx 585 fy 585 cx 320 cy 240), the \
                 KinectFusion defaults of the depth camera"
                    .into(),
            );
            PUBLISHED
        }
    };
    Ok(Dataset {
        dir: dir.to_path_buf(),
        layout: Layout::SevenScenes,
        width,
        height,
        intrinsics,
        depth_units_per_mm: 1.0,
        depth_invalid_raw: Some(DEPTH_INVALID),
        frames,
        notes,
        properties: Vec::new(),
    })
}
