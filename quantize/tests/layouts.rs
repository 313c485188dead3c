//! Sequences of other cameras reach calibration and verify on the model's view: a TUM RGB-D folder
//! (depth at 5000 units per metre, unsynchronised depth timestamps) from a wider camera is mapped
//! by the runtime's crop and resize (RGB bilinear, depth nearest), and one from a narrower camera
//! is refused with both fields of view named.

use dsn_quantize::calib::InputSpec;
use std::path::{Path, PathBuf};

/// The model: 16 x 12 at a 90-degree horizontal view.
const SPEC: InputSpec = InputSpec { height: 12, width: 16, intrinsics: Some([8.0, 8.0, 7.5, 5.5]) };

fn tum_fixture(name: &str, k: [f64; 4]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsn-quantize-layouts-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("rgb")).unwrap();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    let (w, h) = (32u32, 24u32);
    let (mut rgb_list, mut depth_list, mut gt) = (String::new(), String::new(), String::from("# t tx ty tz qx qy qz qw\n"));
    for i in 0..3u32 {
        let t = 1.0 + f64::from(i) / 30.0;
        let rgb: Vec<u8> = (0..w * h).flat_map(|p| [((p % w) * 7 + i) as u8, ((p / w) * 9) as u8, 100]).collect();
        let depth: Vec<f32> = (0..w * h).map(|p| 20.0 + (p % w) as f32 + 0.2 * (p / w) as f32).collect();
        std::fs::write(dir.join(format!("rgb/{t:.6}.png")), dsn_dataset::encode_rgb_png(w, h, &rgb).unwrap()).unwrap();
        let td = t + 0.007;
        std::fs::write(dir.join(format!("depth/{td:.6}.png")), dsn_dataset::encode_depth_png(w, h, &depth, 5.0).unwrap()).unwrap();
        rgb_list += &format!("{t:.6} rgb/{t:.6}.png\n");
        depth_list += &format!("{td:.6} depth/{td:.6}.png\n");
    }
    for j in 0..20 {
        let t = 0.95 + f64::from(j) * 0.01;
        gt += &format!("{t:.4} {} 0 0 0 0 0 1\n", 0.001 * f64::from(j));
    }
    std::fs::write(dir.join("rgb.txt"), rgb_list).unwrap();
    std::fs::write(dir.join("depth.txt"), depth_list).unwrap();
    std::fs::write(dir.join("groundtruth.txt"), gt).unwrap();
    std::fs::write(dir.join("intrinsics.txt"), format!("{w} {h} {} {} {} {}\n", k[0], k[1], k[2], k[3])).unwrap();
    dir
}

fn open(dir: &Path) -> dsn_dataset::Dataset {
    dsn_dataset::open(dir, &Default::default()).unwrap()
}

#[test]
fn a_wider_camera_is_mapped_onto_the_model_view() {
    // Exactly twice the model's intrinsics at twice its size: model pixel u samples camera pixel
    // 2u + 0.5, the mean of 2u and 2u + 1 (and likewise in v).
    let dir = tum_fixture("wide", [16.0, 16.0, 15.5, 11.5]);
    let ds = open(&dir);
    assert_eq!(ds.layout, dsn_dataset::Layout::Tum);
    let frames = dsn_quantize::data::view_frames(&ds, SPEC, true).unwrap();
    assert_eq!(frames.len(), 3);
    assert!(frames[0].cut && !frames[1].cut);
    let src = ds.load_rgb(1).unwrap();
    let src_d = ds.load_depth_mm(1).unwrap().unwrap();
    let f = &frames[1];
    for v in 0..12usize {
        for u in 0..16usize {
            for c in 0..3 {
                let at = |y: usize, x: usize| u32::from(src.rgb[3 * (y * 32 + x) + c]);
                let mean = (at(2 * v, 2 * u) + at(2 * v, 2 * u + 1) + at(2 * v + 1, 2 * u) + at(2 * v + 1, 2 * u + 1) + 2) / 4;
                let got = u32::from(f.rgb[3 * (v * 16 + u) + c]);
                assert!(got.abs_diff(mean) <= 1, "pixel ({u}, {v}) channel {c}: {got} against {mean}");
            }
            // Depth: the nearest source pixel, 2u + 0.5 rounded away from zero, in mm from 5000/m.
            let d = f.depth_mm.as_ref().unwrap()[v * 16 + u];
            assert_eq!(d, src_d[(2 * v + 1) * 32 + 2 * u + 1], "depth ({u}, {v})");
        }
    }
    assert!((src_d[0] - 20.0).abs() < 0.2 + 1e-3, "5000 units per metre read as mm: {}", src_d[0]);
    // Poses interpolated from metres to mm at the frame times.
    let p = f.pose.unwrap();
    assert!((p.t[0] - (1.0 + 1.0 / 30.0 - 0.95) / 0.01).abs() < 1e-3, "{:?}", p.t);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_narrower_camera_is_refused_naming_both_views() {
    let dir = tum_fixture("narrow", [40.0, 40.0, 15.5, 11.5]);
    let e = dsn_quantize::data::view_frames(&open(&dir), SPEC, true).unwrap_err().to_string();
    assert!(e.contains("43.6 x 33.4 degrees") && e.contains("90.0 x 73.7") && e.contains("refused"), "{e}");
    // Calibration says the same.
    let e = dsn_quantize::calib::read_calibration_dir(&dir, SPEC).unwrap_err().to_string();
    assert!(e.contains("refused"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
