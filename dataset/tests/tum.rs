//! TUM RGB-D: association as associate.py, depth in mm, interpolated ground truth, intrinsics.

// Index loops read best for 3x3 matrices.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use dsn_dataset::{detect, open, Intrinsics, Layout, Options, Pose};
use std::path::Path;

const T0: f64 = 1305031102.0;
const W: u32 = 8;
const H: u32 = 6;

/// Analytic ground truth: translation in metres linear in time, rotation at a constant rate about a
/// fixed axis; `s` is seconds since T0.
fn truth(s: f64) -> ([f64; 3], [f64; 4]) {
    let t = [0.1 + 0.5 * s, -0.2 + 0.25 * s, 1.0 - 0.3 * s];
    let n = (1.0f64 + 4.0 + 9.0).sqrt();
    let axis = [1.0 / n, 2.0 / n, 3.0 / n];
    let half = 0.5 * (0.3 + 2.0 * s);
    let q = [
        axis[0] * half.sin(),
        axis[1] * half.sin(),
        axis[2] * half.sin(),
        half.cos(),
    ];
    (t, q)
}

fn ts(s: f64) -> String {
    format!("{:.6}", T0 + s)
}

fn parsed(s: f64) -> f64 {
    ts(s).parse().unwrap()
}

/// rgb frames (seconds after T0) and their intended depth partners.
const RGB: [f64; 6] = [0.175304, 0.211284, 0.243271, 0.275300, 0.400000, 0.700000];
const DEPTH: [f64; 6] = [0.180304, 0.223284, 0.235271, 0.290300, 0.550000, 0.690000];
/// Depth entry paired with each rgb frame.
const EXPECT: [Option<usize>; 6] = [Some(0), Some(1), Some(2), Some(3), None, Some(5)];

fn depth_raw(j: usize) -> Vec<u16> {
    // Pixel 0: 1.234 m at 5000 per metre; pixel 1 invalid; the rest tell the maps apart.
    let mut v = vec![0u16; (W * H) as usize];
    v[0] = 6170;
    v[1] = 0;
    for (k, x) in v.iter_mut().enumerate().skip(2) {
        *x = (5 * (1000 + 100 * j + k)) as u16;
    }
    v
}

fn write_fixture(dir: &Path) {
    let mut rgb_txt = String::from("# color images\n# file: 'fixture'\n# timestamp filename\n");
    for (i, &s) in RGB.iter().enumerate() {
        let name = format!("rgb/{}.png", ts(s));
        write(&dir.join(&name), rgb_png(W, H, &pattern(W, H, i as u32)));
        rgb_txt.push_str(&format!("{} {name}\n", ts(s)));
    }
    let mut depth_txt = String::from("# depth maps\n# file: 'fixture'\n# timestamp filename\n");
    for (j, &s) in DEPTH.iter().enumerate() {
        let name = format!("depth/{}.png", ts(s));
        write(&dir.join(&name), gray16_png(W, H, &depth_raw(j)));
        depth_txt.push_str(&format!("{} {name}\n", ts(s)));
    }
    write(&dir.join("rgb.txt"), rgb_txt);
    write(&dir.join("depth.txt"), depth_txt);
    // 100 Hz from 0.1537 to 0.2937, then a 0.16 s gap to 0.4537 .. 0.5037 (rgb 0.4 falls in the
    // gap; rgb 0.7 is after the end).
    let mut gt = String::from("# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n");
    let mut times: Vec<f64> = (0..15).map(|k| 0.1537 + k as f64 * 0.01).collect();
    times.extend((0..6).map(|k| 0.4537 + k as f64 * 0.01));
    for s in times {
        let sp = parsed(s) - T0;
        let (t, q) = truth(sp);
        gt.push_str(&format!(
            "{} {} {} {} {} {} {} {}\n",
            ts(s),
            t[0],
            t[1],
            t[2],
            q[0],
            q[1],
            q[2],
            q[3]
        ));
    }
    write(&dir.join("groundtruth.txt"), gt);
}

fn opts_k() -> Options {
    Options {
        intrinsics: Some(Intrinsics {
            fx: 6.0,
            fy: 6.5,
            cx: 3.5,
            cy: 2.5,
        }),
        ..Options::default()
    }
}

#[test]
fn association_depth_and_interpolated_poses() {
    let tmp = TempDir::new("tum");
    let dir = tmp.sub("seq");
    write_fixture(&dir);
    assert_eq!(detect(&dir).unwrap(), Layout::Tum);
    let ds = open(&dir, &opts_k()).unwrap();
    assert_eq!(ds.layout, Layout::Tum);
    assert_eq!((ds.width, ds.height), (W, H));
    assert_eq!(ds.intrinsics, opts_k().intrinsics.unwrap());
    assert_eq!(ds.depth_units_per_mm, 5.0);
    assert_eq!(ds.frames.len(), RGB.len());
    for (i, f) in ds.frames.iter().enumerate() {
        assert_eq!(f.timestamp_s, parsed(RGB[i]));
        assert_eq!(f.rgb, dir.join(format!("rgb/{}.png", ts(RGB[i]))));
        let want = EXPECT[i].map(|j| dir.join(format!("depth/{}.png", ts(DEPTH[j]))));
        assert_eq!(f.depth, want, "frame {i}");
        assert_eq!(f.reset_before, i == 0);
        assert!(f.predicted_depth.is_none() && f.predicted_pose.is_none());
        // Pixels read back exactly.
        assert_eq!(ds.load_rgb(i).unwrap().rgb, pattern(W, H, i as u32));
        match EXPECT[i] {
            Some(j) => {
                let d = ds.load_depth_mm(i).unwrap().unwrap();
                assert_eq!(d[0], 1234.0);
                assert_eq!(d[1], 0.0);
                for (k, &v) in d.iter().enumerate().skip(2) {
                    assert_eq!(v, (1000 + 100 * j + k) as f32);
                }
            }
            None => assert!(ds.load_depth_mm(i).unwrap().is_none()),
        }
    }
    // Poses: frames 0..4 inside the dense part of the ground truth; 4 in the gap; 5 after the end.
    for (i, f) in ds.frames.iter().enumerate() {
        if i >= 4 {
            assert!(f.pose.is_none(), "frame {i} should have no pose");
            continue;
        }
        let p = f.pose.expect("pose");
        let (t, q) = truth(f.timestamp_s - T0);
        let want = Pose::from_quaternion(q, [t[0] * 1000.0, t[1] * 1000.0, t[2] * 1000.0]);
        for k in 0..3 {
            assert!(
                (p.t_mm[k] - want.t_mm[k]).abs() < 1e-6,
                "frame {i}: {:?} vs {:?}",
                p.t_mm,
                want.t_mm
            );
            for c in 0..3 {
                assert!((p.r[k][c] - want.r[k][c]).abs() < 1e-6);
            }
        }
    }
    let notes = ds.notes.join("\n");
    assert!(
        notes.contains("1 of 6 rgb frames have no depth map"),
        "{notes}"
    );
    assert!(
        notes.contains("1 of 6 depth maps have no rgb frame"),
        "{notes}"
    );
    assert!(
        notes.contains("2 of 6 rgb frames have no ground-truth pose"),
        "{notes}"
    );
}

#[test]
fn greedy_association_gives_a_taken_depth_to_nobody_else() {
    // rgb 0.000 and 0.010 both nearest to depth 0.006; 0.010 wins (0.004 < 0.006), 0.000 takes
    // depth -0.012 (0.012), as associate.py does.
    let tmp = TempDir::new("tum-greedy");
    let dir = tmp.sub("seq");
    let mut rgb_txt = String::new();
    let mut depth_txt = String::new();
    for (i, s) in [0.0, 0.010].iter().enumerate() {
        let n = format!("rgb/{i}.png");
        write(&dir.join(&n), rgb_png(W, H, &pattern(W, H, 0)));
        rgb_txt.push_str(&format!("{} {n}\n", ts(*s)));
    }
    for (j, s) in [-0.012, 0.006].iter().enumerate() {
        let n = format!("depth/{j}.png");
        write(&dir.join(&n), gray16_png(W, H, &depth_raw(j)));
        depth_txt.push_str(&format!("{} {n}\n", ts(*s)));
    }
    write(&dir.join("rgb.txt"), rgb_txt);
    write(&dir.join("depth.txt"), depth_txt);
    let ds = open(&dir, &opts_k()).unwrap();
    assert_eq!(ds.frames[0].depth, Some(dir.join("depth/0.png")));
    assert_eq!(ds.frames[1].depth, Some(dir.join("depth/1.png")));
    assert!(ds.frames.iter().all(|f| f.pose.is_none()));
    assert!(ds.notes.join("\n").contains("no groundtruth.txt"));
    // A tighter threshold leaves frame 0 without depth.
    let tight = Options {
        max_difference_s: 0.01,
        ..opts_k()
    };
    let ds = open(&dir, &tight).unwrap();
    assert_eq!(ds.frames[0].depth, None);
    assert_eq!(ds.frames[1].depth, Some(dir.join("depth/1.png")));
}

#[test]
fn intrinsics_file_published_values_or_an_error() {
    let tmp = TempDir::new("tum-k");
    // intrinsics.txt wins over the options.
    let dir = tmp.sub("plain");
    write_small_tum(&dir, 2);
    let ds = open(&dir, &opts_k()).unwrap();
    assert_eq!(
        ds.intrinsics,
        Intrinsics {
            fx: 3.0,
            fy: 3.0,
            cx: 1.5,
            cy: 1.0
        }
    );
    assert!(ds.notes.join("\n").contains("not used"));
    // Without intrinsics.txt, options, or a freiburg name: an error asking for intrinsics.
    std::fs::remove_file(dir.join("intrinsics.txt")).unwrap();
    let e = open(&dir, &Options::default()).unwrap_err();
    assert_names(&e, "plain", None);
    assert!(e.to_string().contains("intrinsics.txt"), "{e}");
    // Published values by folder name, for 640x480 images.
    for (name, fx, distorted) in [
        ("rgbd_dataset_freiburg1_xyz", 517.3, true),
        ("rgbd_dataset_freiburg2_desk", 520.9, true),
        ("rgbd_dataset_freiburg3_long_office_household", 535.4, false),
    ] {
        let dir = tmp.sub(name);
        let rgb = vec![90u8; 640 * 480 * 3];
        write(&dir.join("rgb/1.png"), rgb_png(640, 480, &rgb));
        write(
            &dir.join("depth/1.png"),
            gray16_png(640, 480, &vec![5000; 640 * 480]),
        );
        write(&dir.join("rgb.txt"), "1.000000 rgb/1.png\n");
        write(&dir.join("depth.txt"), "1.010000 depth/1.png\n");
        let ds = open(&dir, &Options::default()).unwrap();
        assert_eq!(ds.intrinsics.fx, fx);
        assert_eq!((ds.width, ds.height), (640, 480));
        let notes = ds.notes.join("\n");
        assert_eq!(notes.contains("not undistorted"), distorted, "{notes}");
        assert_eq!(ds.load_depth_mm(0).unwrap().unwrap()[0], 1000.0);
    }
    // A published value for another image size is refused, naming the image.
    let dir = tmp.sub("rgbd_dataset_freiburg1_small");
    write_small_tum(&dir, 1);
    std::fs::remove_file(dir.join("intrinsics.txt")).unwrap();
    let e = open(&dir, &Options::default()).unwrap_err();
    assert!(e.to_string().contains("640x480"), "{e}");
    assert!(e.to_string().contains(".png"), "{e}");
}
