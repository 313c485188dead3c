//! Microsoft 7-Scenes: numbered frames, 65535 as invalid depth, a JPEG colour frame, metres to mm.

// Index loops read best for 3x3 matrices.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use dsn_dataset::{detect, open, Intrinsics, Layout, Options, Pose};
use std::path::Path;

const W: u32 = 640;
const H: u32 = 480;

fn rotation(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let h = 0.5 * angle;
    Pose::from_quaternion(
        [
            axis[0] / n * h.sin(),
            axis[1] / n * h.sin(),
            axis[2] / n * h.sin(),
            h.cos(),
        ],
        [0.0; 3],
    )
    .r
}

/// A pose file as 7-Scenes writes it: 4 rows, tab-separated, a trailing tab, exponent notation.
fn pose_text(r: &[[f64; 3]; 3], t_m: [f64; 3]) -> String {
    let mut s = String::new();
    for i in 0..3 {
        s.push_str(&format!(
            "{:e}\t{:e}\t{:e}\t{:e}\t\n",
            r[i][0], r[i][1], r[i][2], t_m[i]
        ));
    }
    s.push_str("0.0000000e+000\t0.0000000e+000\t0.0000000e+000\t1.0000000e+000\t\n");
    s
}

/// A smooth colour image (JPEG-friendly).
fn smooth(seed: u32) -> Vec<u8> {
    let mut v = Vec::with_capacity((3 * W * H) as usize);
    for y in 0..H {
        for x in 0..W {
            v.push((40 + x * 150 / W + seed) as u8);
            v.push((60 + y * 120 / H) as u8);
            v.push((200 - (x + y) * 100 / (W + H)) as u8);
        }
    }
    v
}

fn depth_raw(i: usize) -> Vec<u16> {
    let mut v: Vec<u16> = (0..(W * H) as usize)
        .map(|k| (500 + i * 10 + k % 1000) as u16)
        .collect();
    v[0] = 65535;
    v[1] = 0;
    v
}

fn write_fixture(
    dir: &Path,
    n: usize,
    jpeg_frame: Option<usize>,
) -> Vec<([[f64; 3]; 3], [f64; 3])> {
    let mut poses = Vec::new();
    for i in 0..n {
        let r = rotation([0.3, -1.0, 0.2], 0.1 + 0.05 * i as f64);
        let t = [0.25 + 0.01 * i as f64, -0.125, 1.5 - 0.002 * i as f64];
        write(
            &dir.join(format!("frame-{i:06}.pose.txt")),
            pose_text(&r, t),
        );
        if jpeg_frame == Some(i) {
            write(
                &dir.join(format!("frame-{i:06}.color.jpg")),
                jpeg_rgb(W as u16, H as u16, &smooth(i as u32), 95),
            );
        } else {
            write(
                &dir.join(format!("frame-{i:06}.color.png")),
                rgb_png(W, H, &smooth(i as u32)),
            );
        }
        write(
            &dir.join(format!("frame-{i:06}.depth.png")),
            gray16_png(W, H, &depth_raw(i)),
        );
        poses.push((r, t));
    }
    poses
}

#[test]
fn frames_depth_poses_and_a_jpeg() {
    let tmp = TempDir::new("7s");
    let dir = tmp.sub("seq-01");
    let poses = write_fixture(&dir, 3, Some(1));
    assert_eq!(detect(&dir).unwrap(), Layout::SevenScenes);
    let ds = open(&dir, &Options::default()).unwrap();
    assert_eq!(ds.layout, Layout::SevenScenes);
    assert_eq!((ds.width, ds.height), (W, H));
    assert_eq!(
        ds.intrinsics,
        Intrinsics {
            fx: 585.0,
            fy: 585.0,
            cx: 320.0,
            cy: 240.0
        }
    );
    assert_eq!(ds.depth_units_per_mm, 1.0);
    assert_eq!(ds.frames.len(), 3);
    for (i, f) in ds.frames.iter().enumerate() {
        assert_eq!(f.timestamp_s, i as f64 / 30.0);
        assert_eq!(f.reset_before, i == 0);
        let p = f.pose.unwrap();
        let (r, t) = poses[i];
        for k in 0..3 {
            assert!((p.t_mm[k] - t[k] * 1000.0).abs() < 1e-9);
            for c in 0..3 {
                assert!((p.r[k][c] - r[k][c]).abs() < 1e-12);
            }
        }
        let d = ds.load_depth_mm(i).unwrap().unwrap();
        let raw = depth_raw(i);
        assert_eq!(d[0], 0.0, "65535 is invalid");
        assert_eq!(d[1], 0.0);
        for k in 2..d.len() {
            assert_eq!(d[k], raw[k] as f32);
        }
        let img = ds.load_rgb(i).unwrap();
        let want = smooth(i as u32);
        if i == 1 {
            assert!(f.rgb.to_string_lossy().ends_with(".color.jpg"));
            let worst = img
                .rgb
                .iter()
                .zip(&want)
                .map(|(a, b)| (*a as i32 - *b as i32).abs())
                .max()
                .unwrap();
            assert!(worst <= 6, "JPEG decoded {worst} levels off");
        } else {
            assert_eq!(img.rgb, want);
        }
    }
    let notes = ds.notes.join("\n");
    assert!(notes.contains("not calibrated"), "{notes}");
    assert!(notes.contains("1 of 3 colour frames are JPEG"), "{notes}");

    // Options' intrinsics replace the published ones.
    let k = Intrinsics {
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
    };
    let ds = open(
        &dir,
        &Options {
            intrinsics: Some(k),
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(ds.intrinsics, k);
}
