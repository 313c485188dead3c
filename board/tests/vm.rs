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
                    // `screendump` (the fault phases) or `screendump NAME` (a later phase).
                    let target = match line.rsplit_once("DSN-VM: screendump ") {
                        Some((_, name)) if !name.trim().is_empty() => {
                            out.join(format!("screendump-{}.ppm", name.trim()))
                        }
                        _ => dump.clone(),
                    };
                    let _ = std::fs::remove_file(&target);
                    let mut m = UnixStream::connect(&sock).expect("connect to the QEMU monitor");
                    writeln!(m, "screendump {}", target.display()).unwrap();
                    // Wait until QEMU has written the whole file.
                    let mut last = 0;
                    for _ in 0..100 {
                        std::thread::sleep(Duration::from_millis(100));
                        let len = std::fs::metadata(&target).map(|m| m.len()).unwrap_or(0);
                        if len > 0 && len == last {
                            break;
                        }
                        last = len;
                    }
                    drop(m);
                    dumped |= target == dump;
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

    // 8. Cameras that are merely different (each phase its own telemetry).
    let phase = |name: &str| -> Events {
        let b = lines
            .iter()
            .position(|l| l.ends_with(&format!("DSN-VM: telemetry {name} begin")))
            .unwrap_or_else(|| panic!("no telemetry for phase {name}"));
        let e = lines[b..]
            .iter()
            .position(|l| l.ends_with(&format!("DSN-VM: telemetry {name} end")))
            .unwrap_or_else(|| panic!("phase {name}: telemetry not ended"))
            + b;
        let v: Vec<Value> = lines[b + 1..e]
            .iter()
            .filter_map(|l| l.find('{').map(|i| serde_json::from_str(&l[i..]).unwrap()))
            .collect();
        assert!(
            lines.iter().any(|l| l == &format!("DSN-VM: board exit {name} 0")),
            "phase {name}: dsn-board did not exit 0"
        );
        Events(v)
    };
    let pixel = |name: &str| -> [u8; 3] {
        let l = lines
            .iter()
            .find(|l| l.contains(&format!("DSN-VM: pixel {name} ")))
            .unwrap_or_else(|| panic!("no pixel {name}"));
        let v: Vec<u8> = l
            .rsplit_once(&format!("pixel {name} "))
            .unwrap()
            .1
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        v.try_into().unwrap_or_else(|_| panic!("bad pixel line {l:?}"))
    };
    let near = |got: [u8; 3], want: [u8; 3]| got.iter().zip(want).all(|(&g, w)| g.abs_diff(w) <= 3);
    // The camera panel of a phase's screen dump at camera pixel (x, y) of a w x h frame.
    let screen_at = |name: &str, w: u32, h: u32, x: u32, y: u32| -> [u8; 3] {
        let shot = read_ppm(&out.join(format!("screendump-{name}.ppm")));
        shot.save_png(&out.join(format!("screendump-{name}.png")));
        let d = Display::new(shot.width, shot.height, 5.0, 120.0);
        let cam = d.layout().camera;
        // The board shows the camera image fitted into the panel, centred (display::fit_into),
        // after scaling it to at most 640 x 480 (processor::fit_size).
        let sc = (cam.size.width as f64 / w as f64).min(cam.size.height as f64 / h as f64);
        let (fw, fh) = ((w as f64 * sc) as u32, (h as f64 * sc) as u32);
        let x0 = cam.top_left.x as u32 + (cam.size.width - fw) / 2;
        let y0 = cam.top_left.y as u32 + (cam.size.height - fh) / 2;
        shot.at(x0 + x * fw / w, y0 + y * fh / h)
    };
    let checks = |name: &str, p: &Events| {
        let (_, s) = p.first("stop");
        assert_eq!(s["summary"]["reason"], "signal", "phase {name}: {s}");
    };
    let p709 = phase("rec709");
    let (_, o) = p709.first("camera_opened");
    assert_eq!((o["width"].as_u64(), o["height"].as_u64()), (Some(1280), Some(720)), "{o}");
    assert_eq!(o["colorspace"], "rec709", "{o}");
    assert_eq!(o["ycbcr_encoding"], "bt709", "{o}");
    assert_eq!(o["quantization"], "limited", "{o}");
    checks("rec709", &p709);
    // Detected field of view at 1280 x 720: the bars reach every edge of the network's view, so
    // the whole view is valid (a small ellipse fitted to the caption was the old failure), and
    // the depth is there, the centre included.
    let regions: Vec<&Value> = p709.named("fov").map(|(_, e)| e).collect();
    assert!(!regions.is_empty(), "no fov event");
    assert!(regions.iter().all(|e| e["region"] == "full"), "fov regions at 1280x720: {regions:?}");
    assert!(
        p709.named("stats").any(|(_, e)| e["centre_depth_mm"].as_f64().is_some_and(|d| d > 0.0)),
        "no centre depth in any stats line"
    );
    let bars_709 = [
        ("yellow", [191, 191, 0]),
        ("cyan", [0, 191, 191]),
        ("green", [0, 191, 0]),
        ("magenta", [191, 0, 191]),
        ("blue", [0, 0, 191]),
    ];
    for (bar, want) in bars_709 {
        let got = pixel(&format!("rec709-{bar}"));
        assert!(near(got, want), "Rec. 709 {bar} in the network input: {got:?}, want {want:?}");
    }
    for (bar, want, x) in [("yellow", [191, 191, 0], 240), ("cyan", [0, 191, 191], 400), ("green", [0, 191, 0], 560), ("blue", [0, 0, 191], 1040)] {
        let got = screen_at("rec709", 1280, 720, x, 360);
        assert!(near(got, want), "Rec. 709 {bar} on the screen: {got:?}, want {want:?}");
    }
    let pfull = phase("full");
    let (_, o) = pfull.first("camera_opened");
    assert_eq!(o["quantization"], "full", "{o}");
    assert_eq!(o["color_origin"][1], "driver", "{o}");
    checks("full", &pfull);
    for (bar, want, x) in [("white", [191, 191, 191], 40), ("green", [0, 191, 0], 280), ("blue", [0, 0, 191], 520)] {
        let got = pixel(&format!("full-{bar}"));
        assert!(near(got, want), "full-range {bar} in the network input: {got:?}, want {want:?}");
        let got = screen_at("full", 640, 480, x, 240);
        assert!(near(got, want), "full-range {bar} on the screen: {got:?}, want {want:?}");
    }
    let podd = phase("odd");
    let (io, o) = podd.first("camera_opened");
    let w = o["width"].as_u64().unwrap();
    assert!(
        w % 2 == 0 || o["format"] == "RGB3",
        "an odd width for {}: {o}",
        o["format"]
    );
    // The driver may round the odd request itself; when it gave an odd size, the board said so.
    for (_, r) in podd.named("format_refused") {
        assert!(r["reason"].as_str().unwrap().contains("odd"), "{r}");
    }
    eprintln!("VM odd-size phase: asked 333x251, streamed {} {}x{} after {} refusals", o["format"], w, o["height"], podd.count("format_refused"));
    assert!(podd.named("stats").any(|(i, e)| i > io && e["processed"].as_u64().unwrap() > 0), "nothing processed");
    checks("odd", &podd);
    // The network (tiny int8 under emulation, seconds a frame) against a 1 fps webcam: decimated,
    // and the state kept from the stride's declaration on (the frame then in flight aside).
    let pslow = phase("slow");
    checks("slow", &pslow);
    let (id, d) = pslow.first("decimation");
    assert!(d["stride"].as_u64().unwrap() >= 2, "{d}");
    // The frame in flight when a stride is declared may still reset; under emulation the network's
    // speed (seconds a frame) may move the stride again, each time with its frame in flight.
    let declarations = pslow.count("decimation");
    let later: Vec<_> = pslow.named("state_reset").filter(|(i, _)| *i > id).map(|(_, e)| e).collect();
    assert!(later.len() <= declarations + 1, "state resets after decimation ({declarations} declarations): {later:?}");
    let (_, stop) = pslow.first("stop");
    assert!(stop["summary"]["processed"].as_u64().unwrap() >= 7, "{stop}");
    eprintln!("VM slow phase: {d}; summary {}", stop["summary"]);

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
