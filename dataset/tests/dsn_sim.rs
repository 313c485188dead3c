//! A real dsn-sim sequence, written by `dsn_sim::write_sequence`, read back.

// Index loops read best for 3x3 matrices.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use dsn_dataset::{detect, open, Layout, Options, Pose};
use dsn_sim::{Motion, SimConfig, Simulator, Size};

#[test]
fn sim_sequence_reads_back_exactly() {
    let tmp = TempDir::new("sim");
    let dir = tmp.path().join("seq");
    let size = Size::new(48, 64);
    let mut cfg = SimConfig::new(7, size);
    // Jump motion: at least one jump in the first 10 frames.
    cfg.motion = Motion::Jumps;
    let n = 10;
    let infos = dsn_sim::write_sequence(&cfg, n, &dir).unwrap();
    assert!(infos.iter().any(|f| f.jumped), "the fixture needs a jump");

    assert_eq!(detect(&dir).unwrap(), Layout::DsnSim);
    let ds = open(&dir, &Options::default()).unwrap();
    assert_eq!(ds.layout, Layout::DsnSim);
    assert_eq!((ds.width, ds.height), (64, 48));
    let k = cfg.intrinsics;
    assert_eq!(
        (
            ds.intrinsics.fx,
            ds.intrinsics.fy,
            ds.intrinsics.cx,
            ds.intrinsics.cy
        ),
        (k.fx, k.fy, k.cx, k.cy)
    );
    assert_eq!(ds.depth_units_per_mm, dsn_sim::DEPTH_UNITS_PER_MM);
    assert!(ds.properties.iter().any(|(k, v)| k == "seed" && v == "7"));
    assert_eq!(ds.frames.len(), n as usize);

    // Render the same frames again (same seed and settings give the same bytes).
    let mut sim = Simulator::new(cfg).unwrap();
    let mut rgb = vec![0u8; 3 * size.pixels()];
    let mut depth = vec![0f32; size.pixels()];
    for (i, (f, info)) in ds.frames.iter().zip(&infos).enumerate() {
        let again = sim.render_next(&mut rgb, &mut depth).unwrap();
        assert_eq!(again, *info);
        assert_eq!(
            f.timestamp_s,
            format!("{:.6}", info.timestamp_s).parse::<f64>().unwrap()
        );
        assert_eq!(f.reset_before, i == 0 || info.jumped, "frame {i}");
        let img = ds.load_rgb(i).unwrap();
        assert_eq!((img.width, img.height), (64, 48));
        assert_eq!(img.rgb, rgb, "frame {i} rgb");
        let d = ds.load_depth_mm(i).unwrap().unwrap();
        assert_eq!(d, dsn_sim::quantised_depth_mm(&depth), "frame {i} depth");
        assert!(ds.load_predicted_depth_mm(i).unwrap().is_none());
        let p = f.pose.unwrap();
        let want = Pose::from_quaternion(info.pose.q, info.pose.t);
        let m = info.pose.matrix();
        for r in 0..3 {
            assert!((p.t_mm[r] - info.pose.t[r]).abs() < 1e-9);
            for c in 0..3 {
                assert!((p.r[r][c] - m[r][c]).abs() < 1e-9);
                assert!((p.r[r][c] - want.r[r][c]).abs() < 1e-15);
            }
        }
        // The sequence on disk and the live simulator give the pipeline the same bits: the file
        // holds the exact quaternion and both take one conversion route.
        assert_eq!(dsn_runtime::Pose::from_f64(p.r, p.t_mm), info.pose.to_runtime(), "frame {i} pose");
        let q = p.to_quaternion();
        let dot: f64 = (0..4).map(|k| q[k] * info.pose.q[k]).sum();
        assert!((dot.abs() - 1.0).abs() < 1e-9);
    }
    assert!(ds.load_rgb(n as usize).is_err());
}
