//! A network slower than the camera: with automatic decimation the board shows it every N-th
//! camera frame and the recurrent state is kept (the runtime's gap policy counts frames the
//! network missed, not frames skipped on purpose); without it, the frames superseded in the
//! mailbox look like losses and the state is reset again and again.

#[path = "../../runtime/tests/common/mod.rs"]
mod tinynet;

use dsn_board::app::{run, Decimation, RunOptions};
use dsn_board::capture::pattern::PatternSource;
use dsn_board::frame::{FrameRef, PixelFormat, TruthDepth};
use dsn_board::processor::{DepthMap, FrameProcessor, ProcessError, ProcessedView};
use dsn_board::runtime_processor::{load_model_bytes, RuntimeProcessor};
use dsn_board::stats::{Counters, Summary};
use dsn_board::telemetry::Telemetry;
use dsn_runtime::PolicyConfig;
use std::sync::Arc;
use std::time::Duration;

/// The depth network, made slower than the camera.
struct Slow(RuntimeProcessor);

impl FrameProcessor for Slow {
    fn name(&self) -> &'static str {
        "slow"
    }
    fn is_inference(&self) -> bool {
        true
    }
    fn process(&mut self, frame: &FrameRef<'_>, out: &mut ProcessedView) -> Result<(), ProcessError> {
        std::thread::sleep(Duration::from_millis(12));
        self.0.process(frame, out)
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn max_gap(&self) -> u32 {
        self.0.max_gap()
    }
    fn trained_max_stride(&self) -> u32 {
        self.0.trained_max_stride()
    }
    fn resample_truth(&self, truth: &TruthDepth, out: &mut DepthMap) -> bool {
        self.0.resample_truth(truth, out)
    }
}

fn run_with(decimation: Decimation) -> (Summary, Vec<serde_json::Value>) {
    let net = tinynet::TinyNet::new(48, 64, 2);
    let blob = net.blob();
    let model = load_model_bytes(tinynet::blob_bytes(&blob)).unwrap();
    // Scene cuts off: the moving test pattern changes a lot between decimated frames, and this
    // test is about the gap policy.
    let policy = PolicyConfig { scene_cut_threshold: f32::INFINITY, ..PolicyConfig::default() };
    let p = Slow(RuntimeProcessor::new(model, None, policy));
    // A 400 fps camera, 1.5 s; the network takes more than 12 ms a frame.
    let source = PatternSource::new(PixelFormat::Yuyv, 64, 48, Some(600), 400.0);
    let opts = RunOptions { display: (64, 48), decimation, ..RunOptions::default() };
    let path = std::env::temp_dir().join(format!("dsn-board-decimation-{}-{decimation:?}.jsonl", std::process::id()));
    let t = Telemetry::new(Box::new(std::fs::File::create(&path).unwrap()), false);
    let s = run(Box::new(source), Box::new(p), vec![], t, Arc::new(Counters::default()), opts);
    let text = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    (s, text.lines().map(|l| serde_json::from_str(l).unwrap()).collect())
}

#[test]
fn a_slow_network_is_shown_a_steady_stride_and_keeps_its_state() {
    let (auto, events) = run_with(Decimation::Auto);
    assert_eq!(auto.reason, "source_ended");
    assert!(auto.decimation_stride >= 3, "{auto:?}");
    assert!(auto.decimated > 200, "frames skipped on purpose: {}", auto.decimated);
    // The stride is declared, and from then on the state is kept (before it, while the network's
    // speed is measured, its first frames still see the gaps). On a loaded machine the measured
    // speed may move the stride again a few times; the last declaration is the summary's stride.
    let declared: Vec<usize> = events.iter().enumerate().filter(|(_, e)| e["event"] == "decimation").map(|(i, _)| i).collect();
    assert!(!declared.is_empty(), "a decimation event");
    assert!(declared.len() <= 4, "the stride settles: {} declarations", declared.len());
    let d = &events[*declared.last().unwrap()];
    assert_eq!(d["stride"], auto.decimation_stride, "{d}");
    assert!(d["camera_interval_ms"].as_f64().unwrap() > 1.0 && d["process_ms"].as_f64().unwrap() > 10.0, "{d}");
    assert_eq!(d["beyond_training"], true, "the generated test model states no trained stride: {d}");
    // (The frames already captured when the stride changed, at most the two mailbox slots, may
    // still reset; nothing after them.) How many frames reset before the first declaration depends
    // on how long the network's speed takes to settle on this machine, so only the frames after it
    // are counted; the test asserts counts, not times.
    // A network frame slower than the stride allows (the machine busy with other work) is still a
    // gap: at most one in ten processed frames may reset after the first declaration.
    let later: Vec<_> = events[declared[0]..].iter().filter(|e| e["event"] == "state_reset").collect();
    assert!(later.len() <= 2 * declared.len() || later.len() * 10 <= auto.processed as usize, "resets after the stride was set ({} processed): {later:?}", auto.processed);
    // Every frame shown, at the camera's rate: the network falls behind and every frame it
    // takes is a gap past the policy's bound.
    let (every, _) = run_with(Decimation::Fixed(1));
    assert_eq!(every.decimated, 0);
    assert!(every.state_resets > 20, "without decimation: {} resets", every.state_resets);
    assert!(auto.state_resets < every.state_resets, "decimation resets less: {} against {}", auto.state_resets, every.state_resets);
}
