//! SIGTERM stops a running board cleanly with a summary (in its own test process, since the
//! stop flag is process-wide).

#![deny(unsafe_code)]

use dsn_board::app::{run, RunOptions};
use dsn_board::capture::pattern::PatternSource;
use dsn_board::frame::PixelFormat;
use dsn_board::processor::Passthrough;
use dsn_board::signals;
use dsn_board::stats::Counters;
use dsn_board::telemetry::Telemetry;
use std::sync::atomic::{AtomicBool, Ordering::SeqCst};
use std::sync::Arc;

#[test]
fn sigterm_stops_the_board_with_a_summary() {
    signals::install().unwrap();
    assert!(!signals::stop_requested());
    // An endless source: only the signal can end this run.
    let source = PatternSource::new(PixelFormat::Yuyv, 64, 48, None, 0.0);
    let raised = Arc::new(AtomicBool::new(false));
    let flag = raised.clone();
    let probe = Box::new(move |shown: u64| {
        if shown == 20 && !flag.swap(true, SeqCst) {
            dsn_board::sys::raise(libc::SIGTERM).expect("raise");
        }
    });
    let opts = RunOptions {
        display: (160, 120),
        probe: Some(probe),
        ..RunOptions::default()
    };
    let s = run(
        Box::new(source),
        Box::new(Passthrough::default()),
        vec![],
        Telemetry::discard(),
        Arc::new(Counters::default()),
        opts,
    );
    assert!(raised.load(SeqCst));
    assert_eq!(signals::received(), Some(libc::SIGTERM));
    assert_eq!(s.reason, "signal");
    assert!(s.displayed >= 20);
}
