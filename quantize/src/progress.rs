//! A progress bar for long work, drawn on stderr only when stderr is a terminal (logs and CI stay
//! clean).

use std::io::{IsTerminal, Write};
use std::time::Instant;

/// Counts steps of a job of known length and redraws one stderr line at most ten times a second.
pub struct Progress {
    label: &'static str,
    total: usize,
    done: usize,
    start: Instant,
    last_draw: Option<Instant>,
    draw: bool,
}

impl Progress {
    /// A bar for `total` steps; it draws only when `enabled` and stderr is a terminal.
    pub fn new(label: &'static str, total: usize, enabled: bool) -> Progress {
        Progress { label, total, done: 0, start: Instant::now(), last_draw: None, draw: enabled && std::io::stderr().is_terminal() }
    }

    /// One step done.
    pub fn inc(&mut self) {
        self.done += 1;
        if self.draw && self.last_draw.is_none_or(|t| t.elapsed().as_millis() >= 100 || self.done == self.total) {
            self.last_draw = Some(Instant::now());
            self.render();
        }
    }

    fn render(&self) {
        const WIDTH: usize = 30;
        let frac = if self.total == 0 { 1.0 } else { self.done as f64 / self.total as f64 };
        let filled = ((frac * WIDTH as f64) as usize).min(WIDTH);
        let secs = self.start.elapsed().as_secs_f64();
        let eta = if self.done > 0 { secs / self.done as f64 * (self.total.saturating_sub(self.done)) as f64 } else { 0.0 };
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r{:<15} [{}{}] {}/{} frames, {:.0} s, {:.0} s left ",
            self.label,
            "#".repeat(filled),
            " ".repeat(WIDTH - filled),
            self.done,
            self.total,
            secs,
            eta
        );
        let _ = err.flush();
    }

    /// Ends the bar's line.
    pub fn finish(&mut self) {
        if self.draw && self.done > 0 {
            self.render();
            let _ = writeln!(std::io::stderr());
        }
    }
}
