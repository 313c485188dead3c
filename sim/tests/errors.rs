//! Bad settings give clear errors and leave nothing behind.

mod common;
use common::scratch;
use dsn_sim::{write_sequence, SimConfig, SimError, Simulator, Size};

fn leftovers(parent: &std::path::Path) -> Vec<String> {
    match std::fs::read_dir(parent) {
        Ok(rd) => rd
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect(),
        Err(_) => Vec::new(),
    }
}

fn assert_invalid(cfg: SimConfig, frames: u64, needle: &str) {
    let dir = scratch("out");
    let parent = dir.parent().unwrap().to_path_buf();
    let err = write_sequence(&cfg, frames, &dir).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, SimError::InvalidConfig(_)), "{msg}");
    assert!(
        msg.contains(needle),
        "message `{msg}` should mention `{needle}`"
    );
    assert!(!dir.exists(), "output folder created despite the error");
    assert!(
        leftovers(&parent).is_empty(),
        "left behind: {:?}",
        leftovers(&parent)
    );
}

#[test]
fn negative_radius_is_rejected() {
    let mut c = SimConfig::new(1, Size::new(64, 64));
    c.tube.mean_radius_mm = -3.0;
    assert_invalid(c, 3, "radius");
    assert!(Simulator::new(c).is_err());
}

#[test]
fn zero_frames_is_rejected() {
    assert_invalid(SimConfig::new(1, Size::new(64, 64)), 0, "frames");
}

#[test]
fn too_small_a_size_is_rejected() {
    let c = SimConfig::new(1, Size::new(16, 256));
    assert_invalid(c, 3, "height");
    assert!(matches!(Simulator::new(c), Err(SimError::InvalidConfig(_))));
    assert!(Size::parse("192by256").is_err());
}

#[test]
fn other_bad_settings_are_rejected() {
    let base = SimConfig::new(1, Size::new(64, 64));
    let mut cases: Vec<(SimConfig, &str)> = Vec::new();
    let mut c = base;
    c.fps = 0.0;
    cases.push((c, "fps"));
    let mut c = base;
    c.noise = f64::NAN;
    cases.push((c, "noise"));
    let mut c = base;
    c.intrinsics.fx = -1.0;
    cases.push((c, "fx"));
    let mut c = base;
    c.motion_blur = 99;
    cases.push((c, "motion blur"));
    let mut c = base;
    c.max_depth_mm = 5000.0;
    cases.push((c, "max depth"));
    for (c, needle) in cases {
        assert_invalid(c, 2, needle);
    }
}

#[test]
fn unwritable_output_folder_is_an_io_error() {
    // The parent of the output is a plain file, so no folder can be made there (even as root).
    let file = scratch("file");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("seq");
    let err = write_sequence(&SimConfig::new(1, Size::new(32, 32)), 2, &out).unwrap_err();
    assert!(matches!(err, SimError::Io { .. }), "{err}");
    assert!(err.to_string().contains("file"), "{err}");
    assert_eq!(leftovers(file.parent().unwrap()), vec!["file".to_string()]);
    // Output path that is an existing file.
    let err = write_sequence(&SimConfig::new(1, Size::new(32, 32)), 2, &file).unwrap_err();
    assert!(matches!(err, SimError::Io { .. }), "{err}");
}

#[test]
fn wrong_buffer_sizes_are_errors() {
    let size = Size::new(32, 32);
    let mut sim = Simulator::new(SimConfig::new(1, size)).unwrap();
    let mut rgb = vec![0u8; 3 * size.pixels() - 1];
    let mut depth = vec![0f32; size.pixels()];
    let err = sim.render_next(&mut rgb, &mut depth).unwrap_err();
    assert!(
        matches!(err, SimError::BufferSize { what: "rgb", .. }),
        "{err}"
    );
    let mut rgb = vec![0u8; 3 * size.pixels()];
    let mut depth = vec![0f32; 7];
    assert!(matches!(
        sim.render_next(&mut rgb, &mut depth),
        Err(SimError::BufferSize {
            what: "depth_mm",
            ..
        })
    ));
    assert_eq!(
        sim.next_index(),
        0,
        "a failed call must not advance the sequence"
    );
}

#[test]
fn reading_a_missing_or_broken_sequence_is_an_error() {
    let dir = scratch("nothing");
    assert!(matches!(
        dsn_sim::read_sequence(&dir),
        Err(SimError::Io { .. })
    ));
    let dir = scratch("broken");
    write_sequence(&SimConfig::new(2, Size::new(32, 32)), 2, &dir).unwrap();
    std::fs::write(dir.join("groundtruth.txt"), "0.000000 1 2 3\n").unwrap();
    let err = dsn_sim::read_sequence(&dir).unwrap_err();
    assert!(matches!(err, SimError::Format { .. }), "{err}");
}

#[test]
fn cli_reports_errors_and_exits_non_zero() {
    let exe = env!("CARGO_BIN_EXE_dsn-sim");
    let out = scratch("cli-bad");
    let r = std::process::Command::new(exe)
        .args([
            "render", "--seed", "1", "--frames", "0", "--size", "64x64", "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("frames"), "{err}");
    assert!(!out.exists());
    let r = std::process::Command::new(exe)
        .args([
            "render", "--seed", "1", "--frames", "2", "--size", "8x8", "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("size"));
    // A good run writes a sequence that reads back.
    let good = scratch("cli-good");
    let r = std::process::Command::new(exe)
        .args([
            "render", "--seed", "5", "--frames", "3", "--size", "48x64", "--preset", "--out",
        ])
        .arg(&good)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let seq = dsn_sim::read_sequence(&good).unwrap();
    assert_eq!(seq.frames.len(), 3);
    assert_eq!(seq.config, SimConfig::preset(5, Size::new(48, 64)));
    // Writing again without --force fails and keeps the first sequence.
    let r = std::process::Command::new(exe)
        .args([
            "render", "--seed", "6", "--frames", "1", "--size", "48x64", "--out",
        ])
        .arg(&good)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("--force"));
    assert_eq!(dsn_sim::read_sequence(&good).unwrap().frames.len(), 3);
}
