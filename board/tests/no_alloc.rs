//! The board's steady state allocates nothing: a counting global allocator watches every
//! thread (capture, inference, display and sinks, telemetry) over 1000 drawn frames, with the
//! passthrough processor and with the depth network (the runtime's generated test model, and the
//! committed int8 model on 2 threads).
//!
//! Run without libtest (`harness = false` in Cargo.toml): the harness's own messages allocate.

#[path = "../../runtime/tests/common/mod.rs"]
mod tinynet;

#[path = "../../runtime/tests/common/counting_alloc.rs"]
mod counting_alloc;

use dsn_board::app::{run, RunOptions};
use dsn_board::capture::pattern::PatternSource;
use dsn_board::capture::FrameSource;
use dsn_board::display::Canvas;
use dsn_board::frame::PixelFormat;
use dsn_board::processor::{FrameProcessor, Passthrough};
use dsn_board::record::{RecordConfig, Recorder};
use dsn_board::runtime_processor::{load_model, load_model_bytes, RuntimeProcessor};
use dsn_board::sinks::fbdev::{blit, FbLayout};
use dsn_board::sinks::y4m::Y4mSink;
use dsn_board::sinks::{Sink, SinkError};
use dsn_board::stats::Counters;
use dsn_board::telemetry::Telemetry;
use dsn_runtime::PolicyConfig;
use std::sync::atomic::{AtomicU64, Ordering::SeqCst};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A framebuffer in memory, written the way the fbdev sink writes the real one.
struct MemoryFb {
    layout: FbLayout,
    mem: Vec<u8>,
    writes: Arc<AtomicU64>,
}

impl Sink for MemoryFb {
    fn name(&self) -> &'static str {
        "memory-fb"
    }
    fn write(&mut self, canvas: &Canvas, _index: u64) -> Result<(), SinkError> {
        blit(canvas, &self.layout, &mut self.mem);
        self.writes.fetch_add(1, SeqCst);
        Ok(())
    }
}

/// Runs the board over `WARMUP + measured` drawn frames and returns the allocations counted
/// between the two marks.
fn allocations_in_steady_state(
    processor: Box<dyn FrameProcessor>,
    source: Box<dyn FrameSource>,
    measured: u64,
) -> u64 {
    allocations_with(processor, source, measured, None)
}

fn allocations_with(
    processor: Box<dyn FrameProcessor>,
    source: Box<dyn FrameSource>,
    measured: u64,
    recorder: Option<Recorder>,
) -> u64 {
    const WARMUP: u64 = 100;
    let marks = Arc::new(Mutex::new((0u64, 0u64)));
    let probe_marks = marks.clone();
    let probe = Box::new(move |shown: u64| {
        if shown == WARMUP || shown == WARMUP + measured {
            let now = counting_alloc::allocations();
            // Locking a std Mutex does not allocate.
            let mut m = probe_marks.lock().unwrap();
            if shown == WARMUP {
                m.0 = now;
            } else {
                m.1 = now;
            }
        }
    });
    let (w, h) = (320, 240);
    let layout = FbLayout::xrgb8888(w, h);
    let writes = Arc::new(AtomicU64::new(0));
    let fb = MemoryFb {
        layout,
        mem: vec![0; layout.span()],
        writes: writes.clone(),
    };
    let y4m = Y4mSink::create(std::path::Path::new("/dev/null"), w, h, 30).unwrap();
    let sinks: Vec<Box<dyn Sink>> = vec![Box::new(fb), Box::new(y4m)];
    // Stats every frame exercise the telemetry serializer.
    let telemetry = Telemetry::new(Box::new(std::io::sink()), false);
    let counters = Arc::new(Counters::default());
    let opts = RunOptions {
        mode: "pattern",
        max_frames: Some(WARMUP + measured),
        stats_every: Duration::from_millis(1),
        display: (w, h),
        probe: Some(probe),
        recorder,
        ..RunOptions::default()
    };
    let summary = run(source, processor, sinks, telemetry, counters, opts);
    assert_eq!(summary.reason, "frame_limit");
    assert_eq!(summary.displayed, WARMUP + measured);
    assert!(summary.captured >= WARMUP + measured);
    assert_eq!(summary.process_errors, 0);
    assert_eq!(writes.load(SeqCst), WARMUP + measured);
    let (a, b) = *marks.lock().unwrap();
    assert!(a > 0, "the warm-up mark was taken");
    b - a
}

fn main() {
    steady_state_allocates_nothing_over_1000_frames();
    println!("no_alloc: steady_state_allocates_nothing_over_1000_frames ... ok");
}

fn steady_state_allocates_nothing_over_1000_frames() {
    // The counter sees allocations at all.
    let before = counting_alloc::allocations();
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(counting_alloc::allocations() > before);
    drop(v);

    // Passthrough; skipped sequence numbers exercise the drop accounting.
    let source = PatternSource::new(PixelFormat::Yuyv, 160, 120, None, 0.0).with_drops(7);
    let n =
        allocations_in_steady_state(Box::new(Passthrough::new(160, 120)), Box::new(source), 1000);
    assert_eq!(
        n, 0,
        "allocations in 1000 steady-state frames with the passthrough"
    );

    // The depth network (a small generated model at the reference input size, 256x192).
    let net = tinynet::TinyNet::new(192, 256, 2);
    let blob = net.blob();
    let model = load_model_bytes(tinynet::blob_bytes(&blob)).unwrap();
    let source = PatternSource::new(PixelFormat::Yuyv, 320, 240, None, 0.0).with_drops(50);
    let p = RuntimeProcessor::new(model, None, PolicyConfig::default());
    let n = allocations_in_steady_state(Box::new(p), Box::new(source), 1000);
    assert_eq!(
        n, 0,
        "allocations in 1000 steady-state frames with the depth network"
    );

    // The committed int8 model on 2 threads: its layers are split into parts that run on a
    // worker thread as well (fewer frames: each takes milliseconds).
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/tiny-int8.dsn");
    let model = load_model(std::path::Path::new(path)).unwrap();
    let source = PatternSource::new(PixelFormat::Yuyv, 320, 240, None, 0.0).with_drops(50);
    let p = RuntimeProcessor::new(model, None, PolicyConfig::default())
        .with_threads(2)
        .unwrap();
    let n = allocations_in_steady_state(Box::new(p), Box::new(source), 200);
    assert_eq!(
        n, 0,
        "allocations in 200 steady-state frames with the int8 network on 2 threads"
    );

    // Recording (`--record`): the inference thread fills preallocated frames and the recording
    // thread writes them (uncompressed PNGs, reused buffers) without allocating either.
    let dir = std::env::temp_dir().join(format!("dsn-no-alloc-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let net = tinynet::TinyNet::new(192, 256, 2);
    let blob = net.blob();
    let model = load_model_bytes(tinynet::blob_bytes(&blob)).unwrap();
    let k = dsn_runtime::model_intrinsics(model.meta());
    let cfg = RecordConfig {
        dir: dir.clone(),
        // Enough room that this run records every frame on a normal disk.
        queue: 64,
        width: 256,
        height: 192,
        intrinsics: [k.fx, k.fy, k.cx, k.cy],
        notes: vec![],
    };
    let rec = Recorder::start(cfg, Telemetry::new(Box::new(std::io::sink()), false)).unwrap();
    let source = PatternSource::new(PixelFormat::Yuyv, 320, 240, None, 0.0);
    let p = RuntimeProcessor::new(model, None, PolicyConfig::default());
    let n = allocations_with(Box::new(p), Box::new(source), 200, Some(rec));
    let listed = std::fs::read_to_string(dir.join("rgb.txt")).unwrap();
    let frames = listed.lines().filter(|l| !l.starts_with('#')).count();
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        n, 0,
        "allocations in 200 steady-state frames with the network and the recorder"
    );
    assert!(frames > 0, "the recording holds frames");
}
