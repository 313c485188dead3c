//! The committed V4L2 bindings against the kernel headers of the machine: compiles
//! `board/v4l2-sys/abi_probe.c` with the C compiler (`$DSN_ABI_CC`, else `cc`), runs it (through
//! `$DSN_ABI_RUNNER` if set, e.g. `qemu-aarch64 -L /usr/aarch64-linux-gnu`), and requires every
//! size, alignment, field offset, constant and ioctl number it prints to equal the value the
//! board computes from its bindings (`dsn_board::v4l2_abi::facts`).
//!
//! A C compiler and `linux/videodev2.h` (Debian's linux-libc-dev, which gcc's libc6-dev pulls in)
//! are required: without them the test fails and says so.

use std::path::PathBuf;
use std::process::Command;

fn probe_source() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("v4l2-sys/abi_probe.c")
}

/// Compiles and runs the probe; returns its stdout.
fn run_probe() -> String {
    let cc = std::env::var("DSN_ABI_CC").unwrap_or_else(|_| "cc".into());
    let dir = std::env::temp_dir().join(format!("dsn-v4l2-abi-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let exe = dir.join("abi_probe");
    let out = Command::new(&cc)
        .arg(probe_source())
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler `{cc}` ({e}); set DSN_ABI_CC"));
    assert!(
        out.status.success(),
        "`{cc}` could not compile the ABI probe (are the kernel headers, linux-libc-dev, installed?):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut cmd = match std::env::var("DSN_ABI_RUNNER") {
        Ok(r) if !r.trim().is_empty() => {
            let mut words = r.split_whitespace();
            let mut c = Command::new(words.next().unwrap());
            c.args(words);
            c.arg(&exe);
            c
        }
        _ => Command::new(&exe),
    };
    let out = cmd.output().expect("run the ABI probe");
    assert!(out.status.success(), "the ABI probe failed: {}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(&dir);
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn bindings_match_the_kernel_headers() {
    let probe = run_probe();
    let ours = dsn_board::v4l2_abi::render();
    let theirs: Vec<&str> = probe.lines().collect();
    let mine: Vec<&str> = ours.lines().collect();
    assert_eq!(theirs.len(), mine.len(), "the probe printed {} facts, the bindings {}", theirs.len(), mine.len());
    let wrong: Vec<String> = theirs
        .iter()
        .zip(&mine)
        .filter(|(a, b)| a != b)
        .map(|(a, b)| format!("  headers: {a:<50} bindings: {b}"))
        .collect();
    assert!(wrong.is_empty(), "{} of {} V4L2 ABI facts differ (run board/v4l2-sys/regenerate.sh):\n{}", wrong.len(), mine.len(), wrong.join("\n"));
    // The facts are real: a size of zero or a missing ioctl would mean the probe printed nothing useful.
    assert!(mine.iter().any(|l| l.starts_with("size v4l2_buffer ") && !l.ends_with(" 0")));
    assert_eq!(mine.iter().filter(|l| l.starts_with("ioctl ")).count(), 13);
}
