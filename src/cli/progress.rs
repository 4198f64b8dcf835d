//! A progress bar on standard error for runs longer than about a second,
//! drawn only when standard error is a terminal.

use crate::clock::Stopwatch;
use std::io::Write;

/// Draws `[#####.....] 42% label` at most ten times a second.
#[derive(Debug)]
pub struct Progress {
    start: Stopwatch,
    last_ns: Option<u64>,
    tty: bool,
    label: String,
    drawn: bool,
}

impl Progress {
    /// A bar for `label`.
    #[must_use]
    pub fn new(label: impl Into<String>) -> Self {
        // SAFETY: isatty only inspects the descriptor.
        let tty = unsafe { libc::isatty(2) } == 1;
        Self { start: Stopwatch::start(), last_ns: None, tty, label: label.into(), drawn: false }
    }

    /// Report `done` of `total`, with an extra live figure.
    pub fn update(&mut self, done: u64, total: u64, extra: &str) {
        if !self.tty {
            return;
        }
        let now = self.start.elapsed_ns();
        if now < 1_000_000_000 || self.last_ns.is_some_and(|l| now - l < 100_000_000) {
            return;
        }
        self.last_ns = Some(now);
        let frac = if total == 0 { 1.0 } else { done as f64 / total as f64 };
        let width = 30;
        let filled = (frac * width as f64).round() as usize;
        let bar: String = (0..width).map(|k| if k < filled { '#' } else { '.' }).collect();
        let elapsed = now as f64 / 1e9;
        let eta = if frac > 0.0 { elapsed * (1.0 - frac) / frac } else { 0.0 };
        let mut e = std::io::stderr().lock();
        let _ = write!(e, "\r[{bar}] {:>3.0}% {} {extra} (eta {eta:.0} s)   ", 100.0 * frac, self.label);
        let _ = e.flush();
        self.drawn = true;
    }

    /// Clear the line.
    pub fn finish(&mut self) {
        if self.drawn {
            let mut e = std::io::stderr().lock();
            let _ = write!(e, "\r{:100}\r", "");
            let _ = e.flush();
        }
    }

    /// Seconds since the bar was made.
    #[must_use]
    pub fn elapsed_s(&self) -> f64 {
        self.start.elapsed_s()
    }
}
