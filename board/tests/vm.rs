//! dsn-board against a real V4L2 driver: Debian's kernel in qemu (TCG) with vivid, the kernel's
//! virtual video driver, and bochs DRM for /dev/fb0.
//!
//! The guest's init (tests/vm/init.sh) starts the board before the camera exists, loads vivid,
//! then drives vivid's error-injection controls: "Inject V4L2_BUF_FLAG_ERROR", "Percentage of
//! Dropped Buffers", "Inject Fatal Streaming Error" with "Wrap Sequence Number", and
//! "Disconnect" (vivid then fails every call with ENODEV, opening included, until its last
//! file handle closes; the guest holds one for 3 s, so the camera is away that long). This
//! test boots the VM, takes a QEMU screen dump when the guest asks for it, and checks the
//! board's telemetry: each fault was seen, handled, and frames kept coming after it; and the
//! screen shows the HUD.
//!
//! It needs qemu-system-x86, a Debian kernel (linux-image-amd64), busybox-static, cpio, kmod,
//! musl-tools and the rustup target x86_64-unknown-linux-musl; it fails (it never
//! skips) when any is missing. It is `#[ignore]`d so that a plain `cargo test` stays fast;
//! run it with `cargo test -p dsn-board --test vm -- --ignored --nocapture`.

use dsn_board::display::{Display, HudInfo};
use dsn_board::frame::{FrameMeta, PixelFormat};
use dsn_board::processor::ProcessedView;
use dsn_board::stats::SourceState;
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn require(tool: &str, package: &str) {
    let found = std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).any(|d| d.join(tool).is_file()))
        .unwrap_or(false);
    assert!(
        found,
        "{tool} not found: install the Debian package {package} (see .ci/run)"
    );
}

/// A PPM (P6) image.
struct Ppm {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

fn read_ppm(path: &Path) -> Ppm {
    let bytes = std::fs::read(path).expect("screen dump");
    let mut fields = Vec::new();
    let mut i = 0;
    while fields.len() < 4 {
        while bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if bytes[i] == b'#' {
            while bytes[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        let start = i;
        while !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        fields.push(String::from_utf8_lossy(&bytes[start..i]).into_owned());
    }
    assert_eq!(fields[0], "P6", "screen dump is not a binary PPM");
    assert_eq!(fields[3], "255");
    let (width, height): (u32, u32) = (fields[1].parse().unwrap(), fields[2].parse().unwrap());
    let rgb = bytes[i + 1..].to_vec();
    assert_eq!(rgb.len(), (width * height * 3) as usize, "PPM data size");
    Ppm { width, height, rgb }
}

impl Ppm {
    fn at(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    fn save_png(&self, path: &Path) {
        let f = std::fs::File::create(path).unwrap();
        let mut e = png::Encoder::new(std::io::BufWriter::new(f), self.width, self.height);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        e.write_header()
            .unwrap()
            .write_image_data(&self.rgb)
            .unwrap();
    }
}

struct Events(Vec<Value>);

impl Events {
    fn named(&self, name: &str) -> std::vec::IntoIter<(usize, &Value)> {
        let v: Vec<(usize, &Value)> = self
            .0
            .iter()
            .enumerate()
            .filter(|(_, e)| e["event"] == name)
            .collect();
        v.into_iter()
    }
    fn first(&self, name: &str) -> (usize, &Value) {
        self.named(name)
            .next()
            .unwrap_or_else(|| panic!("no {name} event in the telemetry"))
    }
    fn count(&self, name: &str) -> usize {
        self.named(name).count()
    }
    /// Frames drawn according to the last `stats` line before `index`.
    fn displayed_before(&self, index: usize) -> u64 {
        self.0[..index]
            .iter()
            .rev()
            .find(|e| e["event"] == "stats")
            .map(|e| e["displayed"].as_u64().unwrap())
            .unwrap_or(0)
    }
    /// The board kept going after event `index`: a later `stats` line shows more frames drawn
    /// while streaming.
    fn kept_going_after(&self, index: usize, what: &str) -> u64 {
        let before = self.displayed_before(index);
        let after = self.0[index..]
            .iter()
            .filter(|e| e["event"] == "stats" && e["state"] == "streaming")
            .map(|e| e["displayed"].as_u64().unwrap())
            .max()
            .unwrap_or(0);
        assert!(
            after > before + 5,
            "after {what}: frames drawn went from {before} only to {after}"
        );
        after - before
    }
}

#[test]
#[ignore = "boots a VM for a few minutes; run with --ignored (CI does)"]
fn board_survives_vivid_faults_in_a_vm() {
    for (tool, pkg) in [
        ("qemu-system-x86_64", "qemu-system-x86"),
        ("busybox", "busybox-static"),
        ("cpio", "cpio"),
        ("modprobe", "kmod"),
        ("musl-gcc", "musl-tools"),
    ] {
        require(tool, pkg);
    }
    let t0 = Instant::now();
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("vm");
    std::fs::create_dir_all(&out).unwrap();
    let status = Command::new("sh")
        .arg(repo_root().join("tests/vm/build.sh"))
        .arg(&out)
        .status()
        .expect("run tests/vm/build.sh");
    assert!(status.success(), "tests/vm/build.sh failed");
    let built = t0.elapsed();

    let sock = out.join("monitor.sock");
    let dump = out.join("screendump.ppm");
    let _ = std::fs::remove_file(&sock);
    let _ = std::fs::remove_file(&dump);
    let boot = Instant::now();
    let mut qemu = Command::new("qemu-system-x86_64")
        .args([
            "-accel",
            "tcg",
            "-m",
            "512",
            "-smp",
            "2",
            "-nodefaults",
            "-no-reboot",
        ])
        .args([
            "-vga", "std", "-display", "none", "-serial", "stdio", "-net", "none",
        ])
        .arg("-monitor")
        .arg(format!("unix:{},server,nowait", sock.display()))
        .arg("-kernel")
        .arg(out.join("vmlinuz"))
        .arg("-initrd")
        .arg(out.join("initramfs.cpio.gz"))
        .args([
            "-append",
            "console=ttyS0 loglevel=3 vt.global_cursor_default=0 panic=-1",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start qemu-system-x86_64");
    let mut stdin = qemu.stdin.take().unwrap();
    let stdout = qemu.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        let mut r = BufReader::new(stdout);
        let mut buf = Vec::new();
        while r
            .read_until(b'\n', &mut buf)
            .map(|n| n > 0)
            .unwrap_or(false)
        {
            let line = String::from_utf8_lossy(&buf)
                .trim_end_matches(['\r', '\n'])
                .to_string();
            eprintln!("vm| {line}");
            if tx.send(line).is_err() {
                break;
            }
            buf.clear();
        }
    });

    // Guard against a hung guest; not a timing assertion.
    let deadline = Instant::now() + Duration::from_secs(600);
    let mut lines: Vec<String> = Vec::new();
    let mut dumped = false;
    let mut done = false;
    while !done {
        let now = Instant::now();
        if now > deadline {
            let _ = qemu.kill();
            panic!("the VM did not finish in 10 minutes");
        }
        match rx.recv_timeout(Duration::from_secs(1)) {
            Ok(line) => {
                if line.contains("DSN-VM: screendump") && !line.contains("acknowledged") {
                    let mut m = UnixStream::connect(&sock).expect("connect to the QEMU monitor");
                    writeln!(m, "screendump {}", dump.display()).unwrap();
                    // Wait until QEMU has written the whole file.
                    let mut last = 0;
                    for _ in 0..100 {
                        std::thread::sleep(Duration::from_millis(100));
                        let len = std::fs::metadata(&dump).map(|m| m.len()).unwrap_or(0);
                        if len > 0 && len == last {
                            break;
                        }
                        last = len;
                    }
                    drop(m);
                    dumped = true;
                    stdin.write_all(b"ok\n").unwrap();
                    stdin.flush().unwrap();
                }
                done = line.contains("DSN-VM: done");
                lines.push(line);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    let exit_deadline = Instant::now() + Duration::from_secs(60);
    while qemu.try_wait().unwrap().is_none() && Instant::now() < exit_deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = qemu.kill();
    let _ = qemu.wait();
    let ran = boot.elapsed();

    let log = lines.join("\n");
    if let Some(f) = lines.iter().find(|l| l.contains("DSN-VM: FAIL")) {
        panic!("guest reported a failure: {f}");
    }
    assert!(done, "the guest did not finish its schedule");
    assert!(
        lines.iter().any(|l| l == "DSN-VM: board exit 0"),
        "dsn-board did not exit 0 after SIGTERM"
    );

    // Telemetry.
    let begin = lines
        .iter()
        .position(|l| l.ends_with("DSN-VM: telemetry begin"))
        .expect("telemetry begin");
    let end = lines
        .iter()
        .position(|l| l.ends_with("DSN-VM: telemetry end"))
        .expect("telemetry end");
    let mut events = Vec::new();
    for l in &lines[begin + 1..end] {
        match l.find('{') {
            Some(i) => events.push(
                serde_json::from_str::<Value>(&l[i..])
                    .unwrap_or_else(|e| panic!("bad line {l:?}: {e}")),
            ),
            None => continue,
        }
    }
    let ev = Events(events);
    std::fs::write(
        out.join("telemetry.jsonl"),
        ev.0.iter()
            .map(|e| e.to_string() + "\n")
            .collect::<String>(),
    )
    .unwrap();
    std::fs::write(out.join("serial.log"), &log).unwrap();

    // 1. Missing at start: waited, retried, then opened.
    let (iu, u) = ev.first("camera_unavailable");
    assert_eq!(u["errno"], "ENOENT", "{u}");
    let (io, opened) = ev.first("camera_opened");
    assert!(iu < io);
    assert_eq!(opened["driver"], "vivid");
    assert_eq!(opened["reconnect"], false);
    let fmt = opened["format"].as_str().unwrap().to_string();
    let size = (
        opened["width"].as_u64().unwrap(),
        opened["height"].as_u64().unwrap(),
    );
    assert!(["YUYV", "UYVY", "NV12", "RGB3", "BGR3", "GREY"].contains(&fmt.as_str()));
    let fps_first = ev.kept_going_after(io, "opening the camera");

    // 2. V4L2_BUF_FLAG_ERROR: skipped and counted.
    let (ib, b) = ev.first("buffer_error");
    assert_eq!(b["total"], 1);
    ev.kept_going_after(ib, "an error buffer");

    // 3. Dropped buffers: counted from sequence gaps.
    let drops: Vec<&Value> = ev.named("frames_dropped").map(|(_, e)| e).collect();
    assert!(
        drops.len() >= 5,
        "only {} frames_dropped events",
        drops.len()
    );
    assert!(
        drops
            .iter()
            .all(|e| (1..1000).contains(&e["dropped"].as_u64().unwrap())),
        "implausible gap"
    );
    let (id, _) = ev
        .named("frames_dropped")
        .find(|(i, _)| *i > ib)
        .expect("no drops after the error buffer");
    ev.kept_going_after(id, "dropped buffers");

    // 4. EIO: streaming restarted, state reset, frames again; then the wrap is not a loss.
    let (ie, se) = ev.first("stream_error");
    assert_eq!(se["errno"], "EIO", "{se}");
    let (ir, _) = ev.first("stream_restarted");
    assert!(ie < ir);
    assert!(
        ev.named("state_reset")
            .any(|(i, e)| i > ir && e["reason"] == "epoch"),
        "no state reset after the restart"
    );
    ev.kept_going_after(ir, "the stream restart");
    let (iw, w) = ev.first("sequence_wrap");
    assert!(iw > ir);
    assert!(w["from"].as_u64().unwrap() >= 0xFFFF_FF00, "{w}");
    assert!(w["to"].as_u64().unwrap() < 0x100, "{w}");
    assert!(
        !ev.named("frames_dropped")
            .any(|(i, e)| i > iw && i < iw + 3 && e["dropped"].as_u64().unwrap() > 1000),
        "the wrap was counted as a loss"
    );
    ev.kept_going_after(iw, "the sequence wrap");

    // 5. Disconnect: lost (ENODEV), closed, reopened when it returned, state reset.
    let (il, l) = ev.first("camera_lost");
    assert_eq!(l["errno"], "ENODEV", "{l}");
    let (ro, _) = ev
        .named("camera_opened")
        .find(|(i, e)| *i > il && e["reconnect"] == true)
        .expect("the camera was not reopened");
    assert!(
        ev.named("camera_unavailable")
            .any(|(i, e)| i > il && i < ro && e["errno"] == "ENODEV"),
        "no failed reopen (ENODEV) while the camera was away"
    );
    assert!(
        ev.named("state_reset")
            .any(|(i, e)| i > ro && e["reason"] == "epoch"),
        "no state reset after reopening"
    );
    ev.kept_going_after(ro, "reconnecting");

    // 6. SIGTERM: clean stop with a summary.
    let (_, stop) = ev.first("stop");
    let s = &stop["summary"];
    assert_eq!(s["reason"], "signal");
    assert!(s["error_buffers"].as_u64().unwrap() >= 1);
    assert!(s["dropped"].as_u64().unwrap() >= 5);
    assert!(s["stream_restarts"].as_u64().unwrap() >= 1);
    assert!(s["seq_wraps"].as_u64().unwrap() >= 1);
    assert!(s["disconnects"].as_u64().unwrap() >= 1);
    assert!(s["reconnects"].as_u64().unwrap() >= 1);

    // 7. The screen: the HUD's fixed labels exactly where the board draws them, and a live
    //    camera picture (vivid's colour bars) in the camera panel.
    assert!(dumped, "the guest never asked for a screen dump");
    let shot = read_ppm(&dump);
    shot.save_png(&out.join("screendump.png"));
    let (_, start) = ev.first("start");
    let disp = (
        start["display"][0].as_u64().unwrap() as u32,
        start["display"][1].as_u64().unwrap() as u32,
    );
    assert_eq!(
        (shot.width, shot.height),
        disp,
        "screen size differs from the board's display"
    );
    let mut reference = Display::new(shot.width, shot.height, 5.0, 120.0);
    let mut v = ProcessedView::new(FrameMeta::new(PixelFormat::Rgb24, 2, 2));
    v.image.set_size(2, 2);
    let hud = HudInfo {
        fps: 0.0,
        latency_ms: 0.0,
        dropped: 0,
        errors: 0,
        state: SourceState::Streaming,
        processor: "passthrough",
        inference: false,
        recoveries: 0,
    };
    reference.render(Some(&v), &hud);
    for label in reference.static_labels() {
        let sz = reference.label_size(&label);
        let (mut same, mut lit) = (0u32, 0u32);
        for y in 0..sz.height {
            for x in 0..sz.width {
                let (px, py) = (label.at.x as u32 + x, label.at.y as u32 + y);
                let want = reference.canvas().rgb(px, py);
                same += (shot.at(px, py) == want) as u32;
                lit += (want != [0x22, 0x2a, 0x33]) as u32;
            }
        }
        assert!(lit > 10, "label {} draws nothing", label.text);
        assert_eq!(
            same,
            sz.width * sz.height,
            "HUD label {:?} is not on the screen",
            label.text
        );
    }
    let cam = reference.layout().camera;
    let mut colours = std::collections::HashSet::new();
    for y in (cam.top_left.y as u32..cam.top_left.y as u32 + cam.size.height).step_by(4) {
        for x in (cam.top_left.x as u32..cam.top_left.x as u32 + cam.size.width).step_by(4) {
            colours.insert(shot.at(x, y));
        }
    }
    assert!(
        colours.len() >= 8,
        "camera panel shows {} colours: no camera picture",
        colours.len()
    );

    let stats: Vec<&Value> = ev.named("stats").map(|(_, e)| e).collect();
    let fps: Vec<f64> = stats
        .iter()
        .filter(|e| e["state"] == "streaming" && e["fps"].as_f64().unwrap() > 0.0)
        .map(|e| e["fps"].as_f64().unwrap())
        .collect();
    let lat: Vec<f64> = stats
        .iter()
        .filter(|e| e["state"] == "streaming" && e["fps"].as_f64().unwrap() > 0.0)
        .map(|e| e["latency_ms"].as_f64().unwrap())
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    eprintln!(
        "VM test: build {:.0} s, VM {:.0} s; camera {fmt} {}x{}; {} events ({} frames_dropped, {} buffer_error, {} stream_restarted, {} sequence_wrap, {} camera_lost, {} camera_opened); drawn first {} frames after open; display {:.1} fps, latency {:.1} ms mean over streaming periods; summary {}",
        built.as_secs_f64(),
        ran.as_secs_f64(),
        size.0,
        size.1,
        ev.0.len(),
        ev.count("frames_dropped"),
        ev.count("buffer_error"),
        ev.count("stream_restarted"),
        ev.count("sequence_wrap"),
        ev.count("camera_lost"),
        ev.count("camera_opened"),
        fps_first,
        mean(&fps),
        mean(&lat),
        s
    );
}
