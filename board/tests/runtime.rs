//! The depth network through the board: dsn-sim frames -> RuntimeProcessor (dsn_runtime's
//! Pipeline on dsn-core) -> display, with accuracy against the simulator's truth. The model is
//! the runtime's generated test network (a real blob with random weights), so the figures check
//! the plumbing, not the network's quality.

#[path = "../../runtime/tests/common/mod.rs"]
mod tinynet;

use dsn_board::app::{run, RunOptions};
use dsn_board::capture::pattern::PatternSource;
use dsn_board::capture::sim::SimSource;
use dsn_board::frame::PixelFormat;
use dsn_board::processor::{FrameProcessor, ProcessedView};
use dsn_board::runtime_processor::{load_model_bytes, Calibration, RuntimeProcessor};
use dsn_board::stats::Counters;
use dsn_board::telemetry::Telemetry;
use dsn_runtime::PolicyConfig;
use std::io::Write;
use std::sync::{Arc, Mutex};

#[derive(Clone, Default)]
struct Lines(Arc<Mutex<Vec<u8>>>);
impl Write for Lines {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn model() -> dsn_core::Model<'static> {
    let net = tinynet::TinyNet::new(192, 256, 2);
    let blob = net.blob();
    load_model_bytes(tinynet::blob_bytes(&blob)).expect("generated blob loads")
}

#[test]
fn sim_frames_through_the_network_give_depth_trajectory_and_accuracy() {
    let src = SimSource::new(7, 320, 240, dsn_sim::DEFAULT_HFOV_DEG, 0.0, Some(40)).unwrap();
    let cal = Calibration {
        intrinsics: src.intrinsics(),
        size: (320, 240),
    };
    let p = RuntimeProcessor::new(model(), Some(cal), PolicyConfig::default());
    assert_eq!(p.input_size(), (256, 192));
    let lines = Lines::default();
    let telemetry = Telemetry::new(Box::new(lines.clone()), false);
    let opts = RunOptions {
        mode: "sim",
        display: (640, 360),
        lockstep: true,
        ..RunOptions::default()
    };
    let s = run(
        Box::new(src),
        Box::new(p),
        vec![],
        telemetry,
        Arc::new(Counters::default()),
        opts,
    );
    assert_eq!(s.reason, "source_ended");
    assert_eq!(s.captured, 40);
    // Lockstep: every frame is processed, none superseded, each compared with its truth.
    assert_eq!(
        (s.processed, s.superseded, s.process_errors),
        (40, 0, 0),
        "{s:?}"
    );
    assert_eq!(s.depth_frames_compared, 40, "{s:?}");
    assert!(s.depth_sc_inv.unwrap().is_finite());
    // The trajectory is compared with the simulator's poses over the last segment.
    assert!(s.ate_frames >= 3, "{s:?}");
    assert!(s.ate_rigid_mm.unwrap().is_finite() && s.ate_sim3_mm.unwrap().is_finite());
    let a = s.depth_abs_rel.unwrap();
    assert!(a.is_finite() && a > 0.0, "abs-rel {a}");
    assert!(s.depth_rmse_mm.unwrap().is_finite());
    let text = String::from_utf8(lines.0.lock().unwrap().clone()).unwrap();
    let start: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(start["inference"], true);
    assert_eq!(start["processor"], "dsn");
    assert_eq!(start["threads"], 1);
    assert_eq!(start["tier"], dsn_core::Tier::best().name());
}

/// The committed tiny int8 model: its layers are split into parts on the worker threads.
fn int8_model() -> dsn_core::Model<'static> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/tiny-int8.dsn");
    dsn_board::runtime_processor::load_model(std::path::Path::new(path)).unwrap()
}

#[test]
fn worker_threads_give_the_same_depth_and_poses_as_one_thread() {
    use dsn_board::capture::FrameSource;
    let mut procs: Vec<RuntimeProcessor> = [1, 2, 3]
        .into_iter()
        .map(|n| {
            RuntimeProcessor::new(int8_model(), None, PolicyConfig::default())
                .with_threads(n)
                .unwrap()
        })
        .collect();
    let threads: Vec<usize> = procs.iter().map(|p| p.threads()).collect();
    assert_eq!(threads, [1, 2, 3]);
    let mut src = PatternSource::new(PixelFormat::Yuyv, 320, 240, None, 0.0);
    let mut buf = dsn_board::frame::FrameBuf::with_capacity(0);
    let mut views: Vec<ProcessedView> =
        procs.iter().map(|_| ProcessedView::new(buf.meta)).collect();
    for i in 0..5 {
        src.next_frame(&mut buf).unwrap();
        let frame = buf.as_frame().unwrap();
        for (p, v) in procs.iter_mut().zip(views.iter_mut()) {
            p.process(&frame, v).unwrap();
        }
        let bits = |v: &ProcessedView| -> Vec<u32> {
            let mut b: Vec<u32> = v.depth.values().iter().map(|d| d.to_bits()).collect();
            let w = v.world.unwrap();
            b.extend(w.r.iter().flatten().chain(w.t.iter()).map(|x| x.to_bits()));
            b
        };
        let want = bits(&views[0]);
        assert!(views[0].depth.values().iter().any(|&d| d > 0.0), "frame {i}: no depth");
        assert_eq!(bits(&views[1]), want, "2 threads, frame {i}");
        assert_eq!(bits(&views[2]), want, "3 threads, frame {i}");
    }
    // The tier in force once the pipeline exists.
    assert_eq!(procs[2].tier(), Some(dsn_core::Tier::best().name()));
}

#[test]
fn processor_writes_valid_depth_and_resets_on_request() {
    let mut p = RuntimeProcessor::new(model(), None, PolicyConfig::default());
    let mut src = PatternSource::new(PixelFormat::Yuyv, 320, 180, Some(3), 0.0);
    let mut buf = dsn_board::frame::FrameBuf::with_capacity(0);
    let mut view = ProcessedView::new(buf.meta);
    use dsn_board::capture::FrameSource;
    for i in 0..3 {
        src.next_frame(&mut buf).unwrap();
        if i == 2 {
            p.reset();
        }
        p.process(&buf.as_frame().unwrap(), &mut view).unwrap();
        assert!(view.has_depth);
        assert_eq!((view.depth.width, view.depth.height), (256, 192));
        assert!(
            view.depth.values().iter().any(|&d| d > 0.0),
            "no valid depth"
        );
        assert!(view
            .depth
            .values()
            .iter()
            .all(|d| d.is_finite() && *d >= 0.0));
        assert!(view.position_mm.unwrap().iter().all(|v| v.is_finite()));
        // Resets the board asked for are not reported again as the runtime's own.
        assert_eq!(view.reset, None);
    }
    // A frame whose sequence number jumps: the runtime's policy resets and says why.
    src = PatternSource::new(PixelFormat::Yuyv, 320, 180, Some(1), 0.0);
    src.next_frame(&mut buf).unwrap();
    buf.meta.sequence = 1000;
    p.process(&buf.as_frame().unwrap(), &mut view).unwrap();
    assert_eq!(view.reset, Some("gap"));
    // And one that goes backwards (a restarted stream).
    src = PatternSource::new(PixelFormat::Yuyv, 320, 180, Some(1), 0.0);
    src.next_frame(&mut buf).unwrap();
    p.process(&buf.as_frame().unwrap(), &mut view).unwrap();
    assert_eq!(view.reset, Some("sequence_restart"));
}
