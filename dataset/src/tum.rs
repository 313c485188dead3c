//! TUM RGB-D, as published (<https://cvg.cit.tum.de/data/datasets/rgbd-dataset>).
//!
//! ```text
//! rgb/<t>.png + rgb.txt       8-bit colour frames, `timestamp filename`
//! depth/<t>.png + depth.txt   16-bit grey depth, 5000 units per metre (5 per mm), 0 = no depth;
//!                             registered to the colour camera; timestamps independent of rgb.txt
//! groundtruth.txt             optional: `timestamp tx ty tz qx qy qz qw`, metres, camera-to-world
//!                             pose of the colour camera's optical centre (optical axes: x right,
//!                             y down, z forward), motion capture at about 100 Hz
//! intrinsics.txt              optional (not in the published sequences): `width height fx fy cx cy`
//! ```
//!
//! `#` comments and blank lines are skipped. Units here: translations are converted to mm, depth
//! to mm; timestamps stay in seconds.
//!
//! **Association** as TUM's `associate.py`: every (rgb, depth) pair with
//! `|t_rgb - t_depth| < max_difference` (default 0.02 s) is a candidate; candidates are taken
//! greedily by increasing difference (ties by rgb then depth time), each rgb and each depth at most
//! once. An rgb frame left without a partner is kept with `depth = None`; the counts of unpaired
//! rgb and depth entries are in `notes`. No pair at all is an error.
//!
//! **Ground truth** is interpolated to each rgb time between the two bracketing samples: linear in
//! translation, slerp in rotation (shorter arc). A frame gets no pose when its time is outside the
//! ground truth's span or its bracketing samples are more than 0.1 s apart (counted in `notes`).
//!
//! **Intrinsics**: `intrinsics.txt` if present, else [`crate::Options::intrinsics`], else the
//! published values for a folder whose name contains `freiburg1` (517.3 516.5 318.6 255.3),
//! `freiburg2` (520.9 521.0 325.1 249.7) or `freiburg3` (535.4 539.2 320.1 247.6), for 640x480
//! images; fr1 and fr2 images are distorted (the published distortion is not applied here; a
//! note says so), fr3 images are not. Else an error asking for intrinsics. The image size comes
//! from the first rgb image.

use crate::error::{file_err, line_err, DatasetError};
use crate::geometry::{slerp, Intrinsics, Pose};
use crate::image::image_size;
use crate::text::{read_intrinsics, read_list, read_poses, PoseEntry};
use crate::{Dataset, Frame, Layout, Options};
use std::path::Path;

/// TUM depth PNG units per millimetre (5000 per metre).
pub const DEPTH_UNITS_PER_MM: f64 = 5.0;
/// Largest gap between the two ground-truth samples a pose is interpolated between, seconds.
pub const MAX_GT_GAP_S: f64 = 0.1;
/// Image size the published intrinsics are for (width, height).
pub const PUBLISHED_SIZE: (u32, u32) = (640, 480);

/// The published intrinsics of the TUM RGB-D colour cameras, by folder-name fragment.
pub const PUBLISHED: [(&str, Intrinsics); 3] = [
    (
        "freiburg1",
        Intrinsics {
            fx: 517.3,
            fy: 516.5,
            cx: 318.6,
            cy: 255.3,
        },
    ),
    (
        "freiburg2",
        Intrinsics {
            fx: 520.9,
            fy: 521.0,
            cx: 325.1,
            cy: 249.7,
        },
    ),
    (
        "freiburg3",
        Intrinsics {
            fx: 535.4,
            fy: 539.2,
            cx: 320.1,
            cy: 247.6,
        },
    ),
];

/// TUM's `associate.py` on sorted timestamp lists: for each entry of `a`, the index of its partner
/// in `b`, if any (see the module docs). Both lists must be sorted increasing.
pub fn associate(a: &[f64], b: &[f64], max_difference_s: f64) -> Vec<Option<usize>> {
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    let mut lo = 0;
    for (i, &ta) in a.iter().enumerate() {
        while lo < b.len() && b[lo] <= ta - max_difference_s {
            lo += 1;
        }
        let mut j = lo;
        while j < b.len() && b[j] < ta + max_difference_s {
            let d = (ta - b[j]).abs();
            if d < max_difference_s {
                cand.push((d, i, j));
            }
            j += 1;
        }
    }
    cand.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let mut out = vec![None; a.len()];
    let mut used = vec![false; b.len()];
    for (_, i, j) in cand {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}

/// The pose at time `t` interpolated in `gt` (sorted, translations in mm), or `None` outside the
/// span or across a gap of more than [`MAX_GT_GAP_S`].
fn interpolate(gt: &[PoseEntry], t: f64) -> Option<Pose> {
    let k = gt.partition_point(|e| e.t <= t);
    if k == 0 {
        return None;
    }
    let a = &gt[k - 1];
    if a.t == t {
        return Some(Pose::from_quaternion(a.q, a.t_mm));
    }
    let b = gt.get(k)?;
    if b.t - a.t > MAX_GT_GAP_S {
        return None;
    }
    let f = (t - a.t) / (b.t - a.t);
    let tr = [
        a.t_mm[0] + f * (b.t_mm[0] - a.t_mm[0]),
        a.t_mm[1] + f * (b.t_mm[1] - a.t_mm[1]),
        a.t_mm[2] + f * (b.t_mm[2] - a.t_mm[2]),
    ];
    Some(Pose::from_quaternion(slerp(a.q, b.q, f), tr))
}

fn folder_name(dir: &Path) -> String {
    let canon = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    canon
        .file_name()
        .or_else(|| dir.file_name())
        .map(|n| n.to_string_lossy().to_lowercase())
        .unwrap_or_default()
}

/// Reads a TUM RGB-D sequence folder (see the module docs).
pub(crate) fn open(dir: &Path, opts: &Options) -> Result<Dataset, DatasetError> {
    let mut notes = Vec::new();
    let (rgb_path, rgb) = read_list(dir, "rgb.txt")?;
    if rgb.is_empty() {
        return Err(file_err(
            &rgb_path,
            "lists no frames; a sequence needs at least one `timestamp filename` line",
        ));
    }
    let (depth_path, depth) = read_list(dir, "depth.txt")?;
    let rgb_t: Vec<f64> = rgb.iter().map(|e| e.t).collect();
    let depth_t: Vec<f64> = depth.iter().map(|e| e.t).collect();
    let pairs = associate(&rgb_t, &depth_t, opts.max_difference_s);
    let paired = pairs.iter().filter(|p| p.is_some()).count();
    if paired == 0 {
        return Err(file_err(
            &rgb_path,
            format!(
                "no rgb frame has a depth map in {} within {} s ({} rgb, {} depth entries); check \
                 that the two lists are of the same recording, or raise max_difference_s",
                depth_path.display(),
                opts.max_difference_s,
                rgb.len(),
                depth.len()
            ),
        ));
    }
    if paired < rgb.len() {
        notes.push(format!(
            "{} of {} rgb frames have no depth map within {} s (depth None)",
            rgb.len() - paired,
            rgb.len(),
            opts.max_difference_s
        ));
    }
    if paired < depth.len() {
        notes.push(format!(
            "{} of {} depth maps have no rgb frame within {} s (unused)",
            depth.len() - paired,
            depth.len(),
            opts.max_difference_s
        ));
    }

    // Image size from the first rgb image's header.
    let first = &rgb[0].path;
    let bytes = crate::read_image_file(first)?;
    let (width, height) = image_size(first, &bytes)?;

    let kpath = dir.join("intrinsics.txt");
    let intrinsics = if kpath.is_file() {
        let (w, h, k, line) = read_intrinsics(&kpath)?;
        if (w, h) != (width, height) {
            return Err(line_err(
                &kpath,
                line,
                format!(
                    "says the images are {w}x{h}, but {} is {width}x{height}; give the intrinsics \
                     at the images' size",
                    first.display()
                ),
            ));
        }
        if opts.intrinsics.is_some() {
            notes.push("the intrinsics given in the options are not used: intrinsics.txt gives the sequence's own".into());
        }
        k
    } else if let Some(k) = opts.intrinsics {
        k
    } else {
        let name = folder_name(dir);
        let Some((which, k)) = PUBLISHED.iter().find(|(n, _)| name.contains(n)) else {
            return Err(DatasetError::NeedIntrinsics {
                dir: dir.to_path_buf(),
            });
        };
        if (width, height) != PUBLISHED_SIZE {
            return Err(file_err(
                first,
                format!(
                    "is {width}x{height}, but the published {which} intrinsics are for 640x480; \
                     pass intrinsics for this size in the options or add an intrinsics.txt"
                ),
            ));
        }
        notes.push(format!(
            "intrinsics: the published {which} colour camera values (fx {} fy {} cx {} cy {})",
            k.fx, k.fy, k.cx, k.cy
        ));
        if *which != "freiburg3" {
            notes.push(format!(
                "{which} images are not undistorted (TUM publishes their distortion; it is not \
                 applied here)"
            ));
        }
        *k
    };

    let gt_path = dir.join("groundtruth.txt");
    let gt = if gt_path.is_file() {
        Some(read_poses(&gt_path, 1000.0)?)
    } else {
        notes.push("no groundtruth.txt: no poses".into());
        None
    };
    let mut frames = Vec::with_capacity(rgb.len());
    let mut no_pose = 0;
    for (i, (e, p)) in rgb.into_iter().zip(pairs).enumerate() {
        let pose = gt.as_deref().and_then(|g| interpolate(g, e.t));
        if gt.is_some() && pose.is_none() {
            no_pose += 1;
        }
        frames.push(Frame {
            timestamp_s: e.t,
            rgb: e.path,
            depth: p.and_then(|j| depth.get(j)).map(|d| d.path.clone()),
            pose,
            reset_before: i == 0,
            predicted_depth: None,
            predicted_pose: None,
        });
    }
    if no_pose > 0 {
        notes.push(format!(
            "{no_pose} of {} rgb frames have no ground-truth pose (outside the ground truth's time \
             span, or between samples more than {MAX_GT_GAP_S} s apart)",
            frames.len()
        ));
    }
    Ok(Dataset {
        dir: dir.to_path_buf(),
        layout: Layout::Tum,
        width,
        height,
        intrinsics,
        depth_units_per_mm: DEPTH_UNITS_PER_MM,
        depth_invalid_raw: None,
        frames,
        notes,
        properties: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn associate_like_associate_py() {
        // rgb 1.000 pairs with depth 1.005 (0.005) rather than 0.990 (0.010); rgb 1.012 would like
        // 1.005 too (0.007) but it is taken, so it gets 1.030 (0.018); 2.0 has none.
        let a = [1.000, 1.012, 2.0];
        let b = [0.990, 1.005, 1.030, 3.0];
        assert_eq!(associate(&a, &b, 0.02), vec![Some(1), Some(2), None]);
        assert_eq!(associate(&a, &b, 0.001), vec![None, None, None]);
        assert_eq!(associate(&[], &b, 0.02), Vec::<Option<usize>>::new());
        assert_eq!(associate(&a, &[], 0.02), vec![None, None, None]);
    }
}
