//! A Recording written with the crate's own writing helpers, read back exactly.

// Index loops read best for 3x3 matrices.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use dsn_dataset::{
    detect, encode_depth_png, encode_rgb_png, open, tum_list_line, tum_pose_line, Layout, Options,
    Pose, RESET_MARK,
};
use std::path::Path;

const W: u32 = 16;
const H: u32 = 12;
const UPM: f64 = 100.0;
const N: usize = 6;
/// The recorder dropped frame 2's prediction; tracking reset before frame 4.
const DROPPED: usize = 2;
const RESET: usize = 4;

fn t(i: usize) -> f64 {
    format!("{:.6}", 12.5 + i as f64 / 30.0).parse().unwrap()
}

fn pose(i: usize, predicted: bool) -> Pose {
    let a = 0.05 * i as f64 + if predicted { 0.01 } else { 0.0 };
    Pose::from_quaternion(
        [0.2 * a.sin(), 0.1, -0.3 * a.cos(), 1.0],
        [1.5 * i as f64, -0.25 * i as f64, 40.0 + 0.125 * i as f64],
    )
}

/// Depth in mm, exact in 1/100 mm: pixel 0 invalid, pixel 1 beyond 655.35 mm (saturates).
fn depth(i: usize, predicted: bool) -> Vec<f32> {
    let mut d: Vec<f32> = (0..(W * H) as usize)
        .map(|k| 10.0 + 0.25 * k as f32 + i as f32 + if predicted { 0.5 } else { 0.0 })
        .collect();
    d[0] = 0.0;
    d[1] = 1000.0;
    d
}

fn quantised(d: &[f32]) -> Vec<f32> {
    d.iter()
        .map(|&x| ((x as f64 * UPM).round().min(65535.0) / UPM) as f32)
        .collect()
}

fn write_recording(dir: &Path) {
    let mut rgb_txt = String::from("# network-view frames\n# timestamp filename\n");
    let mut depth_txt = String::from("# predicted depth\n# timestamp filename\n");
    let mut gtd_txt = String::from("# true depth\n# timestamp filename\n");
    let mut traj = String::from("# predicted trajectory, camera-to-world, mm\n");
    let mut gt = String::from("# true trajectory, camera-to-world, mm\n");
    for i in 0..N {
        let name = format!("rgb/{:.6}.png", t(i));
        write(
            &dir.join(&name),
            encode_rgb_png(W, H, &pattern(W, H, i as u32)).unwrap(),
        );
        rgb_txt.push_str(&(tum_list_line(t(i), &name) + "\n"));
        let gname = format!("gt_depth/{:.6}.png", t(i));
        write(
            &dir.join(&gname),
            encode_depth_png(W, H, &depth(i, false), UPM).unwrap(),
        );
        gtd_txt.push_str(&(tum_list_line(t(i), &gname) + "\n"));
        gt.push_str(&(tum_pose_line(t(i), &pose(i, false)) + "\n"));
        if i == DROPPED {
            continue;
        }
        let dname = format!("depth/{:.6}.png", t(i));
        write(
            &dir.join(&dname),
            encode_depth_png(W, H, &depth(i, true), UPM).unwrap(),
        );
        depth_txt.push_str(&(tum_list_line(t(i), &dname) + "\n"));
        if i == 0 || i == RESET {
            traj.push_str(RESET_MARK);
            traj.push('\n');
        }
        traj.push_str(&(tum_pose_line(t(i), &pose(i, true)) + "\n"));
    }
    write(&dir.join("rgb.txt"), rgb_txt);
    write(&dir.join("depth.txt"), depth_txt);
    write(&dir.join("gt_depth.txt"), gtd_txt);
    write(&dir.join("trajectory.txt"), traj);
    write(&dir.join("groundtruth.txt"), gt);
    write(
        &dir.join("intrinsics.txt"),
        format!("# width height fx fy cx cy\n{W} {H} 14.5 14.5 7.5 5.5\n"),
    );
    write(&dir.join("depth_scale.txt"), format!("{UPM}\n"));
    write(
        &dir.join("recording.txt"),
        "# recorded on a board\nmodel = dsn-small.dsn\ncamera = /dev/video0\n",
    );
}

fn assert_pose_eq(a: &Pose, b: &Pose) {
    for r in 0..3 {
        assert!((a.t_mm[r] - b.t_mm[r]).abs() < 1e-12, "{a:?} vs {b:?}");
        for c in 0..3 {
            assert!((a.r[r][c] - b.r[r][c]).abs() < 1e-12, "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn recording_reads_back_exactly() {
    let tmp = TempDir::new("rec");
    let dir = tmp.sub("rec-0001");
    write_recording(&dir);
    assert_eq!(detect(&dir).unwrap(), Layout::Recording);
    let ds = open(&dir, &Options::default()).unwrap();
    assert_eq!(ds.layout, Layout::Recording);
    assert_eq!((ds.width, ds.height), (W, H));
    assert_eq!(ds.intrinsics.fx, 14.5);
    assert_eq!(ds.depth_units_per_mm, UPM);
    assert_eq!(
        ds.properties,
        vec![
            ("model".to_string(), "dsn-small.dsn".to_string()),
            ("camera".to_string(), "/dev/video0".to_string())
        ]
    );
    assert_eq!(ds.frames.len(), N);
    for (i, f) in ds.frames.iter().enumerate() {
        assert_eq!(f.timestamp_s, t(i));
        assert_eq!(f.reset_before, i == 0 || i == RESET, "frame {i}");
        assert_eq!(ds.load_rgb(i).unwrap().rgb, pattern(W, H, i as u32));
        let gd = ds.load_depth_mm(i).unwrap().unwrap();
        assert_eq!(gd, quantised(&depth(i, false)));
        assert_eq!(gd[0], 0.0);
        assert_eq!(gd[1], 655.35);
        assert_pose_eq(&f.pose.unwrap(), &pose(i, false));
        if i == DROPPED {
            assert!(f.predicted_depth.is_none() && f.predicted_pose.is_none());
            assert!(ds.load_predicted_depth_mm(i).unwrap().is_none());
        } else {
            let pd = ds.load_predicted_depth_mm(i).unwrap().unwrap();
            assert_eq!(pd, quantised(&depth(i, true)));
            assert_pose_eq(&f.predicted_pose.unwrap(), &pose(i, true));
        }
    }
    let notes = ds.notes.join("\n");
    assert!(
        notes.contains("1 of 6 frames have no predicted depth"),
        "{notes}"
    );
    assert!(notes.contains("1 tracking resets"), "{notes}");
}

#[test]
fn recording_without_ground_truth() {
    let tmp = TempDir::new("rec-nogt");
    let dir = tmp.sub("rec");
    write_recording(&dir);
    std::fs::remove_file(dir.join("groundtruth.txt")).unwrap();
    std::fs::remove_file(dir.join("gt_depth.txt")).unwrap();
    let ds = open(&dir, &Options::default()).unwrap();
    assert!(ds
        .frames
        .iter()
        .all(|f| f.pose.is_none() && f.depth.is_none()));
    assert!(ds.load_depth_mm(0).unwrap().is_none());
    let notes = ds.notes.join("\n");
    assert!(notes.contains("no groundtruth.txt") && notes.contains("no gt_depth.txt"));
}

#[test]
fn encoders_refuse_bad_buffers() {
    let e = encode_rgb_png(4, 3, &[0; 35]).unwrap_err();
    assert!(e.to_string().contains("36"), "{e}");
    let e = encode_depth_png(4, 3, &[0.0; 11], 100.0).unwrap_err();
    assert!(e.to_string().contains("12"), "{e}");
    assert!(encode_depth_png(4, 3, &[0.0; 12], 0.0).is_err());
    assert!(encode_depth_png(4, 3, &[0.0; 12], f64::NAN).is_err());
    assert!(encode_rgb_png(0, 3, &[]).is_err());
    // Invalid depth is 0; tiny positive depth stays valid (1 unit).
    let d = [f32::NAN, f32::INFINITY, -1.0, 0.0, 0.001, 1e9];
    let png = encode_depth_png(6, 1, &d, 100.0).unwrap();
    let mut dec = png::Decoder::new(&png[..]);
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    r.next_frame(&mut buf).unwrap();
    let v: Vec<u16> = buf
        .chunks_exact(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect();
    assert_eq!(v, vec![0, 0, 0, 0, 1, 65535]);
}
