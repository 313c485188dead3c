//! Writing, reading back, determinism and the golden hash.

mod common;
use common::scratch;
use dsn_sim::{
    fnv1a64_continue, quantised_depth_mm, read_sequence, write_sequence, write_sequence_with,
    FrameInfo, Motion, SimConfig, Simulator, Size, WriteOptions,
};
use std::collections::BTreeMap;
use std::path::Path;

fn render(cfg: SimConfig, frames: usize) -> Vec<(FrameInfo, Vec<u8>, Vec<f32>)> {
    let mut sim = Simulator::new(cfg).unwrap();
    (0..frames)
        .map(|_| {
            let mut rgb = vec![0u8; 3 * cfg.size.pixels()];
            let mut depth = vec![0f32; cfg.size.pixels()];
            let info = sim.render_next(&mut rgb, &mut depth).unwrap();
            (info, rgb, depth)
        })
        .collect()
}

fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn golden_config() -> SimConfig {
    let mut c = SimConfig::preset(11, Size::new(48, 64));
    c.deforming = true;
    c.motion = Motion::Jumps;
    c.motion_blur = 2;
    c.noise = 3.0;
    c
}

/// Hash of the rendered bytes (RGB, depth quantised as stored, pose text) of the golden sequence.
fn golden_hash() -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (info, rgb, depth) in render(golden_config(), 12) {
        h = fnv1a64_continue(h, &rgb);
        for d in quantised_depth_mm(&depth) {
            h = fnv1a64_continue(h, &d.to_le_bytes());
        }
        let p = info.pose;
        let line = format!("{} {:?} {:?}\n", info.index, p.t, p.q);
        h = fnv1a64_continue(h, line.as_bytes());
    }
    h
}

/// Changes whenever the rendered output changes: update it only on purpose, with a note of why.
const GOLDEN: u64 = 0x4c91_d4a0_109a_c02d;

#[test]
fn output_matches_the_golden_hash() {
    let h = golden_hash();
    assert_eq!(h, golden_hash(), "two runs differ");
    assert_eq!(h, GOLDEN, "rendered output changed: hash {h:#018x}");
}

#[test]
fn written_sequence_reads_back_identically() {
    let mut cfg = SimConfig::preset(7, Size::new(40, 56));
    cfg.deforming = true;
    let frames = 9;
    let dir = scratch("seq");
    let infos = write_sequence(&cfg, frames, &dir).unwrap();
    assert_eq!(infos.len(), frames as usize);
    let seq = read_sequence(&dir).unwrap();
    assert_eq!(seq.config, cfg);
    assert_eq!(seq.size, cfg.size);
    assert_eq!(seq.intrinsics, cfg.intrinsics);
    assert_eq!(seq.depth_units_per_mm, 100.0);
    let expect = render(cfg, frames as usize);
    assert_eq!(seq.frames.len(), expect.len());
    for (got, (info, rgb, depth)) in seq.frames.iter().zip(&expect) {
        assert_eq!(&got.rgb, rgb);
        assert_eq!(got.depth_mm, quantised_depth_mm(depth));
        assert_eq!(got.pose, info.pose, "poses must round-trip exactly");
        assert_eq!(got.jumped, info.jumped);
        assert!((got.timestamp_s - info.timestamp_s).abs() < 1e-6);
        // Quantisation is finer than 0.01 mm.
        for (a, b) in got.depth_mm.iter().zip(depth) {
            assert!((a - b).abs() <= 0.005 + 1e-4, "{a} vs {b}");
        }
    }
    // The TUM files are there with their headers.
    for f in [
        "rgb.txt",
        "depth.txt",
        "groundtruth.txt",
        "intrinsics.txt",
        "depth_scale.txt",
        "settings.txt",
        "jumps.txt",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    let gt = std::fs::read_to_string(dir.join("groundtruth.txt")).unwrap();
    assert!(gt.contains("# timestamp tx ty tz qx qy qz qw"));
}

#[test]
fn two_writes_give_identical_bytes() {
    let cfg = SimConfig::preset(3, Size::new(36, 48));
    let a = scratch("a");
    let b = scratch("b");
    write_sequence(&cfg, 5, &a).unwrap();
    write_sequence(&cfg, 5, &b).unwrap();
    let fa = files(&a);
    let fb = files(&b);
    assert_eq!(fa.len(), 5 * 2 + 7);
    assert_eq!(fa, fb);
}

#[test]
fn different_seeds_give_different_frames() {
    let a = render(SimConfig::new(1, Size::new(32, 32)), 1);
    let b = render(SimConfig::new(2, Size::new(32, 32)), 1);
    assert_ne!(a[0].1, b[0].1);
}

#[test]
fn existing_output_needs_force() {
    let cfg = SimConfig::new(4, Size::new(32, 40));
    let dir = scratch("exists");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("keep.txt"), b"mine").unwrap();
    let err = write_sequence(&cfg, 2, &dir).unwrap_err();
    assert!(matches!(err, dsn_sim::SimError::OutputExists(_)), "{err}");
    assert_eq!(std::fs::read(dir.join("keep.txt")).unwrap(), b"mine");
    write_sequence_with(&cfg, 2, &dir, &WriteOptions { force: true }).unwrap();
    assert!(!dir.join("keep.txt").exists());
    assert_eq!(read_sequence(&dir).unwrap().frames.len(), 2);
    // An existing empty folder is fine without force.
    let empty = scratch("empty");
    std::fs::create_dir_all(&empty).unwrap();
    write_sequence(&cfg, 1, &empty).unwrap();
}

#[test]
fn jumps_and_smooth_paths_move_as_described() {
    let size = Size::new(32, 40);
    let mut smooth = SimConfig::new(8, size);
    smooth.motion = Motion::Smooth;
    let s = render(smooth, 60);
    for w in s.windows(2) {
        let rel = w[0].0.pose.relative_to(&w[1].0.pose);
        assert!(!w[1].0.jumped);
        assert!(
            rel.translation_norm() < 5.0,
            "smooth step {} mm",
            rel.translation_norm()
        );
        assert!(
            rel.angle() < 5f64.to_radians(),
            "smooth turn {} rad",
            rel.angle()
        );
    }
    let mut jumps = smooth;
    jumps.motion = Motion::Jumps;
    let j = render(jumps, 60);
    let jumped: Vec<_> = j.iter().filter(|f| f.0.jumped).map(|f| f.0.index).collect();
    assert!(!jumped.is_empty());
    let big = j
        .windows(2)
        .filter(|w| {
            let rel = w[0].0.pose.relative_to(&w[1].0.pose);
            rel.translation_norm() > 4.0 || rel.angle() > 0.1
        })
        .count();
    assert!(
        big >= 1,
        "no jump is visible in the poses (jump frames {jumped:?})"
    );
}

#[test]
fn deforming_lumen_changes_depth_at_a_fixed_pose() {
    let size = Size::new(32, 40);
    let p = dsn_sim::Pose::new([0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 50.0]);
    let depth_at = |cfg: SimConfig, t: f64| {
        let mut sim = Simulator::new(cfg).unwrap();
        let mut rgb = vec![0u8; 3 * size.pixels()];
        let mut depth = vec![0f32; size.pixels()];
        sim.render_view(&p, t, 0, &mut rgb, &mut depth).unwrap();
        depth
    };
    let mut rigid = common::straight_tube(15.0, size);
    rigid.tube.fold_depth = 0.2;
    assert_eq!(depth_at(rigid, 0.0), depth_at(rigid, 1.7));
    let mut soft = rigid;
    soft.deforming = true;
    soft.deform_amplitude = 0.15;
    let (a, b) = (depth_at(soft, 0.0), depth_at(soft, 1.7));
    let changed = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| (*x - *y).abs() > 0.05)
        .count();
    assert!(changed > a.len() / 4, "only {changed} pixels moved");
}

#[test]
fn jumps_are_written_to_jumps_txt_and_read_back() {
    let mut cfg = SimConfig::new(8, Size::new(32, 40));
    cfg.motion = Motion::Jumps;
    let dir = scratch("jumps");
    let infos = write_sequence(&cfg, 30, &dir).unwrap();
    let expect: Vec<u64> = infos.iter().filter(|i| i.jumped).map(|i| i.index).collect();
    assert!(!expect.is_empty());
    let text = std::fs::read_to_string(dir.join("jumps.txt")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("# frames before which the camera jumped (state reset, no pose loss across)")
    );
    let listed: Vec<u64> = lines.map(|l| l.parse().unwrap()).collect();
    assert_eq!(listed, expect);
    let seq = read_sequence(&dir).unwrap();
    let read: Vec<u64> = (0..seq.frames.len() as u64)
        .filter(|&i| seq.frames[i as usize].jumped)
        .collect();
    assert_eq!(read, expect);

    // Without jumps the file holds only its header.
    let mut smooth = cfg;
    smooth.motion = Motion::Scope;
    let calm = scratch("calm");
    write_sequence(&smooth, 3, &calm).unwrap();
    let text = std::fs::read_to_string(calm.join("jumps.txt")).unwrap();
    assert_eq!(text.lines().count(), 1);
    assert!(text.starts_with("# frames before which"));

    // Sequences written before jumps.txt existed read as having no jumps.
    std::fs::remove_file(dir.join("jumps.txt")).unwrap();
    let old = read_sequence(&dir).unwrap();
    assert!(old.frames.iter().all(|f| !f.jumped));
    assert_eq!(old.frames.len(), 30);

    // A frame index that is not one is a format error.
    for bad in ["x\n", "30\n", "-1\n"] {
        std::fs::write(dir.join("jumps.txt"), format!("# header\n{bad}")).unwrap();
        let err = read_sequence(&dir).unwrap_err();
        assert!(
            matches!(err, dsn_sim::SimError::Format { .. }),
            "{bad}: {err}"
        );
        assert!(err.to_string().contains("jumps.txt"), "{err}");
    }
}

#[test]
fn scope_sequences_render_backwards_and_forwards_without_jumps() {
    let mut cfg = SimConfig::new(4, Size::new(32, 40));
    cfg.motion = Motion::Scope;
    cfg.noise = 0.0;
    let frames = render(cfg, 150);
    let (mut back, mut fwd) = (0, 0);
    for w in frames.windows(2) {
        assert!(!w[1].0.jumped);
        let rel = w[0].0.pose.relative_to(&w[1].0.pose);
        assert!(rel.translation_norm() < 2.0 && rel.angle() < 3f64.to_radians());
        back += (rel.t[2] < -0.05) as usize;
        fwd += (rel.t[2] > 0.05) as usize;
    }
    assert!(back > 10 && fwd > 10, "{back} frames back, {fwd} forward");
    for (info, _, depth) in &frames {
        let valid = depth.iter().filter(|&&d| d > 0.0).count();
        assert!(
            valid > depth.len() / 3,
            "frame {}: {valid} valid pixels",
            info.index
        );
        assert!(depth
            .iter()
            .all(|&d| d == 0.0 || (0.5..=150.0).contains(&d)));
    }
    // Behind the start (negative s) the periodic lumen renders as one period further on.
    let mut sim = Simulator::new(cfg).unwrap();
    let (mut rgb, mut a) = (
        vec![0u8; 3 * cfg.size.pixels()],
        vec![0f32; cfg.size.pixels()],
    );
    let mut b = a.clone();
    let p = frames
        .iter()
        .map(|f| f.0.pose)
        .min_by(|x, y| x.t[2].total_cmp(&y.t[2]))
        .unwrap();
    assert!(
        p.t[2] < -1.0,
        "the path never went behind its start ({} mm)",
        p.t[2]
    );
    let mut q = p;
    q.t[2] += dsn_sim::PERIOD_MM;
    sim.render_view(&p, 0.0, 0, &mut rgb, &mut a).unwrap();
    sim.render_view(&q, 0.0, 0, &mut rgb, &mut b).unwrap();
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(worst < 1e-3, "depth differs by {worst} mm one period apart");
    assert!(a.iter().filter(|&&d| d > 0.0).count() > a.len() / 3);
}
