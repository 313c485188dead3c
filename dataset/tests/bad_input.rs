//! Bad input: every case is a DatasetError whose Display names the file (and the line).

mod common;

use common::*;
use dsn_dataset::{open, open_many, sequence_dirs, DatasetError, Intrinsics, Options};
use std::fs;
use std::path::Path;

fn k_opts() -> Options {
    Options {
        intrinsics: Some(Intrinsics {
            fx: 3.0,
            fy: 3.0,
            cx: 1.5,
            cy: 1.0,
        }),
        ..Options::default()
    }
}

fn open_err(dir: &Path) -> DatasetError {
    match open(dir, &k_opts()) {
        Ok(_) => panic!("{} should not open", dir.display()),
        Err(e) => e,
    }
}

/// Replaces line `n` (1-based) of a text file.
fn set_line(path: &Path, n: usize, text: &str) {
    let s = fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = s.lines().map(String::from).collect();
    lines[n - 1] = text.to_string();
    fs::write(path, lines.join("\n") + "\n").unwrap();
}

fn line(path: &Path, n: usize) -> String {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .nth(n - 1)
        .unwrap()
        .to_string()
}

// write_small_tum: rgb.txt and depth.txt have 2 comment lines, so frame i is on line 3 + i;
// groundtruth.txt also has 2, so sample k is on line 3 + k.

#[test]
fn list_naming_a_missing_file() {
    let tmp = TempDir::new("bad-missing");
    let dir = tmp.sub("seq");
    write_small_tum(&dir, 3);
    fs::remove_file(dir.join(format!("rgb/{:.6}.png", 100.0 + 1.0 / 30.0))).unwrap();
    let e = open_err(&dir);
    assert_names(&e, "rgb.txt", Some(4));
    assert!(e.to_string().contains("does not exist"), "{e}");
}

#[test]
fn unsorted_and_duplicate_timestamps() {
    let tmp = TempDir::new("bad-order");
    let dir = tmp.sub("seq");
    write_small_tum(&dir, 3);
    let rgb = dir.join("rgb.txt");
    let (l4, l5) = (line(&rgb, 4), line(&rgb, 5));
    set_line(&rgb, 4, &l5);
    set_line(&rgb, 5, &l4);
    let e = open_err(&dir);
    assert_names(&e, "rgb.txt", Some(5));
    let s = e.to_string();
    assert!(
        s.contains("timestamps not increasing (100.033333 after 100.066667)"),
        "{s}"
    );

    write_small_tum(&dir, 3);
    let depth = dir.join("depth.txt");
    let l3 = line(&depth, 3);
    set_line(&depth, 4, &l3);
    let e = open_err(&dir);
    assert_names(&e, "depth.txt", Some(4));
    assert!(e.to_string().contains("duplicate timestamp"), "{e}");

    write_small_tum(&dir, 3);
    let gt = dir.join("groundtruth.txt");
    let l3 = line(&gt, 3);
    set_line(&gt, 6, &l3);
    let e = open_err(&dir);
    assert_names(&e, "groundtruth.txt", Some(6));
}

#[test]
fn non_numeric_fields() {
    let tmp = TempDir::new("bad-num");
    let dir = tmp.sub("seq");
    write_small_tum(&dir, 2);
    set_line(
        &dir.join("groundtruth.txt"),
        5,
        "100.02 0.001 abc 0 0 0 0 1",
    );
    let e = open_err(&dir);
    assert_names(&e, "groundtruth.txt", Some(5));
    assert!(e.to_string().contains("`abc` is not a number"), "{e}");

    write_small_tum(&dir, 2);
    let rgb = dir.join("rgb.txt");
    let l = line(&rgb, 4).replacen("100.", "1O0.", 1);
    set_line(&rgb, 4, &l);
    assert_names(&open_err(&dir), "rgb.txt", Some(4));

    write_small_tum(&dir, 2);
    write(
        &dir.join("intrinsics.txt"),
        "# w h fx fy cx cy\n4 3 three 3 1.5 1\n",
    );
    assert_names(&open_err(&dir), "intrinsics.txt", Some(2));

    write_small_tum(&dir, 2);
    set_line(&dir.join("groundtruth.txt"), 4, "100.00 0 0 0 0 0 1");
    let e = open_err(&dir);
    assert_names(&e, "groundtruth.txt", Some(4));
    assert!(e.to_string().contains("expected 8 fields"), "{e}");
}

#[test]
fn non_finite_and_non_unit_poses() {
    let tmp = TempDir::new("bad-pose");
    let dir = tmp.sub("seq");
    for (bad, what) in [
        ("100.01 NaN 0 0 0 0 0 1", "not a finite number"),
        ("100.01 0 inf 0 0 0 0 1", "not a finite number"),
        ("100.01 0 0 0 0 0 nan 1", "not a finite number"),
        ("100.01 0 0 0 0 0 0.1 1", "not 1"),
        ("100.01 0 0 0 0 0 0 0.998", "not 1"),
    ] {
        write_small_tum(&dir, 2);
        set_line(&dir.join("groundtruth.txt"), 5, bad);
        let e = open_err(&dir);
        assert_names(&e, "groundtruth.txt", Some(5));
        assert!(e.to_string().contains(what), "{e}");
    }
    // Off by less than 1e-3 is accepted (TUM writes 4 decimals).
    write_small_tum(&dir, 2);
    set_line(&dir.join("groundtruth.txt"), 5, "100.01 0 0 0 0 0 0 0.9995");
    open(&dir, &k_opts()).unwrap();
}

/// A small 7-Scenes sequence of 4x3 frames.
fn write_7s(dir: &Path, n: usize) {
    for i in 0..n {
        write(
            &dir.join(format!("frame-{i:06}.pose.txt")),
            "1 0 0 0.5\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        );
        write(
            &dir.join(format!("frame-{i:06}.color.png")),
            rgb_png(4, 3, &pattern(4, 3, i as u32)),
        );
        write(
            &dir.join(format!("frame-{i:06}.depth.png")),
            gray16_png(4, 3, &[1000; 12]),
        );
    }
}

#[test]
fn non_rigid_seven_scenes_poses() {
    let tmp = TempDir::new("bad-7s");
    let dir = tmp.sub("seq-01");
    write_7s(&dir, 3);
    let ds = open(&dir, &k_opts()).unwrap();
    assert_eq!(ds.frames[2].pose.unwrap().t_mm, [500.0, 0.0, 0.0]);
    let f = "frame-000002.pose.txt";
    for (text, line, what) in [
        (
            "1.01 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            1,
            "not orthonormal",
        ),
        (
            "1 0 0 0\n0 1 0.1 0\n0 0 1 0\n0 0 0 1\n",
            1,
            "not orthonormal",
        ),
        ("-1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", 1, "determinant"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0.5 1\n", 4, "not 0 0 0 1"),
        ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 2\n", 4, "not 0 0 0 1"),
        (
            "1 0 0 NaN\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
            1,
            "not a finite number",
        ),
        (
            "1 0 0 0\n0 1 0 0\n0 0 1 inf\n0 0 0 1\n",
            3,
            "not a finite number",
        ),
        (
            "1 0 0 0\n0 1 0 0\n0 0 1\n0 0 0 1\n",
            3,
            "expected 4 numbers",
        ),
    ] {
        write(&dir.join(f), text);
        let e = open_err(&dir);
        assert_names(&e, f, Some(line));
        assert!(e.to_string().contains(what), "{e}");
    }
    write(&dir.join(f), "1 0 0 0\n0 1 0 0\n0 0 1 0\n");
    assert_names(&open_err(&dir), f, None);
}

#[test]
fn seven_scenes_gap_names_the_missing_file() {
    let tmp = TempDir::new("bad-7s-gap");
    let dir = tmp.sub("seq-02");
    write_7s(&dir, 4);
    fs::remove_file(dir.join("frame-000001.color.png")).unwrap();
    let e = open_err(&dir);
    assert_names(&e, "frame-000001.color.png", None);
    write_7s(&dir, 4);
    fs::remove_file(dir.join("frame-000002.pose.txt")).unwrap();
    assert_names(&open_err(&dir), "frame-000002.pose.txt", None);
    write_7s(&dir, 4);
    fs::remove_file(dir.join("frame-000003.depth.png")).unwrap();
    assert_names(&open_err(&dir), "frame-000003.depth.png", None);
}

#[test]
fn depth_of_the_wrong_bit_depth_or_size() {
    let tmp = TempDir::new("bad-depth");
    let dir = tmp.sub("seq");
    write_small_tum(&dir, 3);
    let ds = open(&dir, &k_opts()).unwrap();
    assert_eq!(ds.load_depth_mm(0).unwrap().unwrap(), vec![1000.0; 12]);
    let d0 = ds.frames[0].depth.clone().unwrap();
    let name = d0.file_name().unwrap().to_string_lossy().into_owned();
    // 8-bit grey.
    write(
        &d0,
        png_bytes(
            4,
            3,
            png::ColorType::Grayscale,
            png::BitDepth::Eight,
            &[9; 12],
        ),
    );
    let e = ds.load_depth_mm(0).unwrap_err();
    assert_names(&e, &name, None);
    assert!(
        e.to_string().contains("8-bit grey") && e.to_string().contains("16-bit"),
        "{e}"
    );
    // 16-bit RGB.
    write(
        &d0,
        png_bytes(4, 3, png::ColorType::Rgb, png::BitDepth::Sixteen, &[1; 72]),
    );
    assert_names(&ds.load_depth_mm(0).unwrap_err(), &name, None);
    // Wrong size.
    write(&d0, gray16_png(5, 3, &[1; 15]));
    let e = ds.load_depth_mm(0).unwrap_err();
    assert_names(&e, &name, None);
    assert!(e.to_string().contains("5x3"), "{e}");
    // A JPEG as depth.
    write(&d0, jpeg_rgb(4, 3, &pattern(4, 3, 0), 90));
    assert_names(&ds.load_depth_mm(0).unwrap_err(), &name, None);
    // An rgb frame of the wrong size.
    let r1 = ds.frames[1].rgb.clone();
    write(&r1, rgb_png(4, 4, &pattern(4, 4, 0)));
    let e = ds.load_rgb(1).unwrap_err();
    assert_names(&e, &r1.file_name().unwrap().to_string_lossy(), None);
    assert!(e.to_string().contains("4x4"), "{e}");
}

#[test]
fn truncated_jpeg_and_png() {
    let tmp = TempDir::new("bad-trunc");
    let dir = tmp.sub("seq");
    write_small_tum(&dir, 3);
    let ds = open(&dir, &k_opts()).unwrap();
    // A JPEG under a .png name is read by its magic bytes.
    let r1 = ds.frames[1].rgb.clone();
    let jpeg = jpeg_rgb(4, 3, &pattern(4, 3, 1), 90);
    write(&r1, &jpeg);
    assert_eq!(ds.load_rgb(1).unwrap().width, 4);
    let name1 = r1.file_name().unwrap().to_string_lossy().into_owned();
    for cut in [2, 10, jpeg.len() / 2, jpeg.len() - 2, jpeg.len() - 1] {
        write(&r1, &jpeg[..cut]);
        let e = ds.load_rgb(1).unwrap_err();
        assert_names(&e, &name1, None);
    }
    write(&r1, &jpeg[..jpeg.len() - 2]);
    assert!(ds
        .load_rgb(1)
        .unwrap_err()
        .to_string()
        .contains("truncated"));

    let r2 = ds.frames[2].rgb.clone();
    let png = fs::read(&r2).unwrap();
    let name2 = r2.file_name().unwrap().to_string_lossy().into_owned();
    for cut in [0, 4, 8, 20, png.len() / 2, png.len() - 12, png.len() - 1] {
        write(&r2, &png[..cut]);
        let e = ds.load_rgb(2).unwrap_err();
        assert_names(&e, &name2, None);
    }
    let d2 = ds.frames[2].depth.clone().unwrap();
    let dpng = fs::read(&d2).unwrap();
    write(&d2, &dpng[..dpng.len() / 2]);
    assert_names(
        &ds.load_depth_mm(2).unwrap_err(),
        &d2.file_name().unwrap().to_string_lossy(),
        None,
    );
}

#[test]
fn tum_without_any_association() {
    let tmp = TempDir::new("bad-assoc");
    let dir = tmp.sub("seq");
    write_small_tum(&dir, 3);
    // Move every depth timestamp 1 s later.
    let depth = dir.join("depth.txt");
    let s: String = fs::read_to_string(&depth)
        .unwrap()
        .lines()
        .map(|l| match l.split_once(' ') {
            Some((t, f)) if !l.starts_with('#') => {
                format!("{:.6} {f}\n", t.parse::<f64>().unwrap() + 1.0)
            }
            _ => format!("{l}\n"),
        })
        .collect();
    fs::write(&depth, s).unwrap();
    let e = open_err(&dir);
    assert_names(&e, "rgb.txt", None);
    assert_names(&e, "depth.txt", None);
    assert!(
        e.to_string().contains("no rgb frame has a depth map"),
        "{e}"
    );
}

#[test]
fn empty_rgb_list() {
    let tmp = TempDir::new("bad-empty");
    let dir = tmp.sub("seq");
    write_small_tum(&dir, 2);
    write(
        &dir.join("rgb.txt"),
        "# color images\n\n# timestamp filename\n",
    );
    let e = open_err(&dir);
    assert_names(&e, "rgb.txt", None);
    assert!(e.to_string().contains("lists no frames"), "{e}");
    // A list line with a missing field.
    write(&dir.join("rgb.txt"), "# color images\n100.000000\n");
    assert_names(&open_err(&dir), "rgb.txt", Some(2));
}

#[test]
fn dsn_sim_lists_that_disagree() {
    let tmp = TempDir::new("bad-sim");
    let dir = tmp.path().join("seq");
    let cfg = dsn_sim::SimConfig::new(3, dsn_sim::Size::new(32, 32));
    dsn_sim::write_sequence(&cfg, 3, &dir).unwrap();
    open(&dir, &Options::default()).unwrap();
    let keep = |f: &str| fs::read_to_string(dir.join(f)).unwrap();
    let (depth, gt, jumps, settings) = (
        keep("depth.txt"),
        keep("groundtruth.txt"),
        keep("jumps.txt"),
        keep("settings.txt"),
    );
    // dsn-sim lists have 3 comment lines: frame i is on line 4 + i.
    let depth_path = dir.join("depth.txt");
    let short: Vec<&str> = depth.lines().take(5).collect();
    fs::write(&depth_path, short.join("\n") + "\n").unwrap();
    let e = open(&dir, &Options::default()).unwrap_err();
    assert_names(&e, "rgb.txt", Some(6));
    assert!(e.to_string().contains("no entry in depth.txt"), "{e}");
    fs::write(&depth_path, &depth).unwrap();

    let gt_path = dir.join("groundtruth.txt");
    let l = line(&gt_path, 5);
    let (t, rest) = l.split_once(' ').unwrap();
    let t2: f64 = t.parse::<f64>().unwrap() + 0.001;
    set_line(&gt_path, 5, &format!("{t2:.6} {rest}"));
    let e = open(&dir, &Options::default()).unwrap_err();
    assert_names(&e, "groundtruth.txt", Some(5));
    assert!(e.to_string().contains("rgb.txt:5"), "{e}");
    fs::write(&gt_path, &gt).unwrap();

    fs::write(dir.join("jumps.txt"), format!("{jumps}7\n")).unwrap();
    let e = open(&dir, &Options::default()).unwrap_err();
    assert_names(&e, "jumps.txt", Some(jumps.lines().count() + 1));
    fs::write(dir.join("jumps.txt"), &jumps).unwrap();

    fs::write(
        dir.join("settings.txt"),
        settings.replace("frames = 3", "frames = 4"),
    )
    .unwrap();
    let e = open(&dir, &Options::default()).unwrap_err();
    let n = settings.lines().position(|l| l == "frames = 3").unwrap() + 1;
    assert_names(&e, "settings.txt", Some(n));
    fs::write(dir.join("settings.txt"), &settings).unwrap();

    fs::write(dir.join("depth_scale.txt"), "# scale\n-100\n").unwrap();
    assert_names(
        &open(&dir, &Options::default()).unwrap_err(),
        "depth_scale.txt",
        Some(2),
    );
}

#[test]
fn recording_entry_for_an_unknown_frame() {
    let tmp = TempDir::new("bad-rec");
    let dir = tmp.sub("rec");
    write_small_tum(&dir, 2);
    write(&dir.join("depth_scale.txt"), "5\n");
    write(&dir.join("recording.txt"), "model = m\n");
    fs::remove_file(dir.join("groundtruth.txt")).unwrap();
    // Predicted depth list: the rgb timestamps, then one that rgb.txt lacks.
    let rgb = fs::read_to_string(dir.join("rgb.txt")).unwrap();
    let first = rgb
        .lines()
        .nth(2)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .to_string();
    let depth_name = fs::read_to_string(dir.join("depth.txt"))
        .unwrap()
        .lines()
        .nth(2)
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .to_string();
    write(
        &dir.join("depth.txt"),
        format!("{first} {depth_name}\n{first}1 {depth_name}\n"),
    );
    write(
        &dir.join("trajectory.txt"),
        format!("# reset\n{first} 0 0 0 0 0 0 1\n"),
    );
    let e = open_err(&dir);
    assert_names(&e, "depth.txt", Some(2));
    assert!(e.to_string().contains("is not in rgb.txt"), "{e}");
    write(&dir.join("depth.txt"), format!("{first} {depth_name}\n"));
    let ds = open(&dir, &k_opts()).unwrap();
    assert!(ds.frames[0].predicted_pose.is_some() && ds.frames[1].predicted_pose.is_none());
    write(
        &dir.join("trajectory.txt"),
        format!("# reset\n{first} 0 0 0 0 0 0 1\n{first}5 0 0 0 0.5 0 0 1\n"),
    );
    let e = open_err(&dir);
    assert_names(&e, "trajectory.txt", Some(3));
}

#[test]
fn unknown_layouts_and_non_utf8() {
    let tmp = TempDir::new("bad-layout");
    let dir = tmp.sub("nothing");
    let e = open(&dir, &Options::default()).unwrap_err();
    assert!(matches!(e, DatasetError::UnknownLayout { .. }));
    assert_names(&e, "nothing", None);
    let e = open(&tmp.path().join("absent"), &Options::default()).unwrap_err();
    assert_names(&e, "absent", None);
    let e = sequence_dirs(&dir).unwrap_err();
    assert_names(&e, "nothing", None);

    let seq = tmp.sub("seq");
    write_small_tum(&seq, 2);
    let mut bytes = fs::read(seq.join("rgb.txt")).unwrap();
    bytes.extend_from_slice(b"\xff\xfe bad\n");
    fs::write(seq.join("rgb.txt"), bytes).unwrap();
    assert_names(&open_err(&seq), "rgb.txt", Some(5));

    let e = open(
        &seq,
        &Options {
            max_difference_s: -1.0,
            ..Options::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("max_difference_s"), "{e}");
}

#[test]
fn open_many_reports_the_bad_one_and_reads_the_rest() {
    let tmp = TempDir::new("many");
    write_small_tum(&tmp.sub("a_good"), 2);
    let bad = tmp.sub("b_bad");
    write_small_tum(&bad, 3);
    let rgb = bad.join("rgb.txt");
    let (l3, l4) = (line(&rgb, 3), line(&rgb, 4));
    set_line(&rgb, 3, &l4);
    set_line(&rgb, 4, &l3);
    write_7s(&tmp.sub("c_good"), 2);
    tmp.sub("d_not_a_sequence");
    write(&tmp.path().join("e_file.txt"), "not a folder");

    let dirs = sequence_dirs(tmp.path()).unwrap();
    assert_eq!(dirs.len(), 3);
    let (good, errs) = open_many(tmp.path(), &k_opts());
    assert_eq!(good.len(), 2);
    assert_eq!(good[0].dir, tmp.path().join("a_good"));
    assert_eq!(good[1].dir, tmp.path().join("c_good"));
    assert_eq!(errs.len(), 1);
    assert_eq!(errs[0].0, bad);
    assert_names(&errs[0].1, "rgb.txt", Some(4));
    // A sequence folder itself is its own single sequence.
    assert_eq!(sequence_dirs(&bad).unwrap(), vec![bad.clone()]);
}
