//! `--record DIR`, `score DIR` and `replay DIR` through the binary: a recorded simulated run holds
//! every frame in the TUM layout, reads back through `dsn_dataset` with the figures the run
//! printed, replays as a camera, and bad requests are setup errors that touch nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_dsn-board");

fn model() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/tiny-int8.dsn")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dsn-board-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(args: &[&str]) -> Output {
    // Shared by the tests that run at once, so never removed here.
    let out = std::env::temp_dir().join(format!("dsn-board-record-{}-out", std::process::id()));
    let mut c = Command::new(BIN);
    c.arg("--model").arg(model()).args(["--sink", "none", "--threads", "1", "--png-dir"]).arg(&out).args(args);
    c.env_remove("DSN_THREADS").env_remove("DSN_TIER");
    c.output().expect("dsn-board runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn stop_summary(telemetry: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(telemetry).unwrap();
    let line = t.lines().find(|l| l.contains("\"event\":\"stop\"")).expect("a stop event");
    serde_json::from_str::<serde_json::Value>(line).unwrap()["summary"].clone()
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs().max(1e-9)
}

#[test]
fn a_recorded_run_reads_back_scores_the_same_and_replays() {
    let base = tmp("roundtrip");
    std::fs::create_dir_all(&base).unwrap();
    let rec = base.join("rec");
    let tel = base.join("t.jsonl");
    let o = run(&[
        "--record",
        rec.to_str().unwrap(),
        "--telemetry",
        tel.to_str().unwrap(),
        "sim",
        "--seed",
        "2",
        "--length",
        "12",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let s = stop_summary(&tel);
    assert_eq!(s["recorded"], 12, "{s}");
    assert_eq!(s["record_dropped"], 0, "{s}");
    assert_eq!(s["record_write_errors"], 0, "{s}");

    // The files, as any TUM reader sees them.
    let ds = dsn_dataset::open(&rec, &dsn_dataset::Options::default()).unwrap();
    assert_eq!(ds.layout, dsn_dataset::Layout::Recording);
    assert_eq!((ds.width, ds.height), (256, 192));
    assert_eq!(ds.frames.len(), 12);
    assert!(ds.frames[0].reset_before);
    for (i, f) in ds.frames.iter().enumerate() {
        assert!(f.predicted_pose.is_some() && f.pose.is_some(), "frame {i}");
        assert!(f.depth.is_some() && f.predicted_depth.is_some(), "frame {i}");
        let img = ds.load_rgb(i).unwrap();
        assert!(img.rgb.iter().any(|&v| v > 0), "frame {i}: a network view, not black");
        let d = ds.load_predicted_depth_mm(i).unwrap().unwrap();
        assert!(d.iter().any(|&v| v > 0.0), "frame {i}: predicted depth");
    }
    let p0 = ds.frames[0].predicted_pose.unwrap();
    assert!(p0.t_mm.iter().all(|v| v.abs() < 1e-9), "a segment starts at its own camera");

    // dsn-board score: the figures the run printed (depth quantised to 0.01 mm, poses to 1e-6).
    let o = Command::new(BIN).args(["score", rec.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let sc: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(sc["frames"], 12);
    let (a, b) = (sc["depth_abs_rel"].as_f64().unwrap(), s["depth_abs_rel"].as_f64().unwrap());
    assert!(close(a, b, 1e-3), "abs-rel from the files {a} against the run's {b}");
    let (a, b) = (sc["ate_rigid_mm"].as_f64().unwrap(), s["ate_rigid_mm"].as_f64().unwrap());
    assert!(close(a, b, 1e-3), "ATE from the files {a} against the run's {b}");

    // The recording replays as a camera: every frame processed, with its truth.
    let tel2 = base.join("t2.jsonl");
    let o = run(&["--telemetry", tel2.to_str().unwrap(), "replay", rec.to_str().unwrap(), "--fps", "0"]);
    assert!(o.status.success(), "{}", text(&o));
    let s2 = stop_summary(&tel2);
    assert_eq!(s2["processed"], 12, "{s2}");
    assert_eq!(s2["depth_frames_compared"], 12, "{s2}");

    // A recording never overwrites a folder with something in it.
    let o = run(&["--record", rec.to_str().unwrap(), "sim", "--length", "2"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("not empty"), "{}", text(&o));
    assert_eq!(dsn_dataset::open(&rec, &Default::default()).unwrap().frames.len(), 12);
    // Nothing to record without the network.
    let o = run(&["--processor", "passthrough", "--record", base.join("p").to_str().unwrap(), "sim"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!base.join("p").exists());
    // score refuses what is not a recording, naming it.
    let o = Command::new(BIN).args(["score", "../dsn-data-does-not-exist"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn a_bad_sequence_folder_is_a_setup_error_naming_the_file() {
    let base = tmp("bad");
    std::fs::create_dir_all(&base).unwrap();
    // A TUM-looking folder whose rgb list names a file that is not there.
    std::fs::write(base.join("rgb.txt"), "# rgb\n1.0 rgb/1.0.png\n").unwrap();
    std::fs::write(base.join("depth.txt"), "# depth\n1.0 depth/1.0.png\n").unwrap();
    let o = run(&["replay", base.to_str().unwrap(), "--intrinsics", "100,100,63.5,47.5"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("1.0.png"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&base);
}
