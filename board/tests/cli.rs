//! The binary's `--threads` flag and `DSN_THREADS`: unusable values stop the board before it
//! opens anything, with a message and exit status 2; the flag wins over the variable; the thread
//! count and the kernel tier are in the `start` telemetry event and the summary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_dsn-board");

fn model() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/tiny-int8.dsn")
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dsn-board-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs the board on 3 simulated frames with the tiny int8 model, no sinks, telemetry under `dir`.
fn board(dir: &Path, args: &[&str], env: Option<&str>) -> Output {
    let mut c = Command::new(BIN);
    c.args(["--model"])
        .arg(model())
        .args(["--sink", "none", "--png-dir"])
        .arg(dir)
        .args(args)
        .args(["sim", "--length", "3", "--size", "160x120"]);
    c.env_remove("DSN_THREADS").env_remove("DSN_TIER");
    if let Some(v) = env {
        c.env("DSN_THREADS", v);
    }
    c.output().expect("dsn-board runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn start_event(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("telemetry.jsonl")).unwrap();
    let line = text.lines().find(|l| l.contains("\"event\":\"start\"")).unwrap();
    serde_json::from_str(line).unwrap()
}

#[test]
fn unusable_thread_counts_are_setup_errors() {
    let dir = out_dir("bad");
    for (args, env, origin) in [
        (&["--threads", "0"][..], None, "--threads \"0\""),
        (&["--threads", "17"][..], None, "--threads \"17\""),
        (&["--threads", "many"][..], Some("2"), "--threads \"many\""),
        (&[][..], Some("0"), "DSN_THREADS \"0\""),
        (&[][..], Some("fast"), "DSN_THREADS \"fast\""),
    ] {
        let o = board(&dir, args, env);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?} {env:?}: {e}");
        assert!(e.contains(origin) && e.contains("from 1 to 16"), "{args:?} {env:?}: {e}");
        // Nothing was opened: no telemetry file.
        assert!(!dir.join("telemetry.jsonl").exists(), "{args:?} {env:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_flag_wins_and_the_count_and_tier_are_reported() {
    let dir = out_dir("flag");
    let o = board(&dir, &["--threads", "3"], Some("junk"));
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    let start = start_event(&dir);
    assert_eq!(start["threads"], 3, "{start}");
    let tier = start["tier"].as_str().unwrap().to_owned();
    assert!(dsn_core::Tier::from_name(&tier).is_some(), "{tier}");
    // The summary states them too.
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains(&format!("(3 threads, tier {tier})")), "{out}");
    let _ = std::fs::remove_dir_all(&dir);

    let dir = out_dir("env");
    let o = board(&dir, &[], Some("1"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(start_event(&dir)["threads"], 1);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("(1 thread, tier "), "{out}");
    let _ = std::fs::remove_dir_all(&dir);

    let dir = out_dir("default");
    let o = board(&dir, &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert_eq!(start_event(&dir)["threads"], cpus.min(2) as u64);
    let _ = std::fs::remove_dir_all(&dir);
}
