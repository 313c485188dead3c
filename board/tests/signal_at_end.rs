//! A signal that stops the capture thread while the display waits on the mailbox is still
//! reported as the stop's reason (`signal`), not as the source ending (in its own test process,
//! since the stop flag is process-wide).

#![deny(unsafe_code)]

use dsn_board::app::{run, RunOptions};
use dsn_board::capture::{FrameSource, Next, SourceError};
use dsn_board::frame::{FrameBuf, FrameMeta, PixelFormat};
use dsn_board::processor::Passthrough;
use dsn_board::signals;
use dsn_board::stats::Counters;
use dsn_board::telemetry::Telemetry;
use std::sync::Arc;

/// Ten frames, then SIGTERM, then the end: the mailbox closes right after the signal.
struct SignalThenEnd(u32);

impl FrameSource for SignalThenEnd {
    fn name(&self) -> &'static str {
        "signal-then-end"
    }
    fn next_frame(&mut self, dst: &mut FrameBuf) -> Result<Next, SourceError> {
        if self.0 == 10 {
            // Let the display show the last frame and wait on the mailbox, then signal and end
            // at once: the display wakes to a closed mailbox with the signal already set.
            std::thread::sleep(std::time::Duration::from_millis(50));
            dsn_board::sys::raise(libc::SIGTERM).expect("raise");
            self.0 += 1;
            return Ok(Next::Ended);
        }
        let mut meta = FrameMeta::new(PixelFormat::Grey, 8, 8);
        meta.sequence = self.0;
        dst.fill(meta, &[128; 64]);
        self.0 += 1;
        Ok(Next::Frame)
    }
}

#[test]
fn a_signal_during_the_close_is_the_reason() {
    signals::install().unwrap();
    let opts = RunOptions { display: (64, 48), lockstep: true, ..RunOptions::default() };
    let s = run(
        Box::new(SignalThenEnd(0)),
        Box::new(Passthrough::default()),
        vec![],
        Telemetry::discard(),
        Arc::new(Counters::default()),
        opts,
    );
    assert_eq!(signals::received(), Some(libc::SIGTERM));
    assert_eq!(s.reason, "signal");
}
