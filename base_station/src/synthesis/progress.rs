//! Progress of long searches on standard error: a spinner with the states
//! built, their rate and the time elapsed, shown only on a terminal and only
//! once a search has run for a second (short ones stay silent).

use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How long a search runs before it shows progress.
const QUIET_FOR: Duration = Duration::from_secs(1);

/// The progress of one search.
#[derive(Debug)]
pub struct Progress {
    what: &'static str,
    enabled: bool,
    started: Instant,
    bar: Option<ProgressBar>,
}

impl Progress {
    /// Progress of the search `what`, drawn when `enabled` and standard
    /// error is a terminal.
    pub fn new(what: &'static str, enabled: bool) -> Self {
        Progress { what, enabled, started: Instant::now(), bar: None }
    }

    /// `states` built so far; cheap enough to call every few thousand.
    pub fn tick(&mut self, states: usize) {
        if !self.enabled {
            return;
        }
        if self.bar.is_none() && self.started.elapsed() >= QUIET_FOR {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
            let style = ProgressStyle::with_template("{spinner} {msg}, {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner());
            bar.set_style(style);
            self.bar = Some(bar);
        }
        if let Some(bar) = &self.bar {
            let rate = states as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            bar.set_message(format!("{}: {states} states, {rate:.0} states/s", self.what));
            bar.tick();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}
