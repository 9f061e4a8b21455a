//! Progress of long searches on standard error: a spinner with the states
//! built, their rate and the time elapsed, shown only on a terminal and only
//! once a search has run for a second (short ones stay silent).

use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How long a search runs before it shows progress.
const QUIET_FOR: Duration = Duration::from_secs(1);

/// A spinner on standard error (drawn only when it is a terminal) with a
/// message and the time elapsed.
fn spinner() -> ProgressBar {
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    let style = ProgressStyle::with_template("{spinner} {msg}, {elapsed}")
        .unwrap_or_else(|_| ProgressStyle::default_spinner());
    bar.set_style(style);
    bar
}

/// The progress of one search.
#[derive(Debug)]
pub struct Spinner {
    what: &'static str,
    enabled: bool,
    started: Instant,
    bar: Option<ProgressBar>,
}

impl Spinner {
    /// Progress of the search `what`, drawn when `enabled` and standard
    /// error is a terminal.
    pub fn new(what: &'static str, enabled: bool) -> Self {
        Spinner { what, enabled, started: Instant::now(), bar: None }
    }

    /// `states` built so far; cheap enough to call every few thousand.
    pub fn tick(&mut self, states: usize) {
        if !self.enabled {
            return;
        }
        if self.bar.is_none() && self.started.elapsed() >= QUIET_FOR {
            self.bar = Some(spinner());
        }
        if let Some(bar) = &self.bar {
            let rate = states as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            bar.set_message(format!("{}: {states} states, {rate:.0} states/s", self.what));
            bar.tick();
        }
    }
}

impl Drop for Spinner {
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

/// A spinner for work that cannot count its steps (the explicit
/// construction): shown on a terminal once the work has run for a second,
/// with the time elapsed, until dropped.
#[derive(Debug)]
pub struct Busy {
    done: Option<std::sync::mpsc::Sender<()>>,
    watcher: Option<std::thread::JoinHandle<()>>,
}

impl Busy {
    /// Starts watching the work `what` (nothing is drawn unless `enabled`).
    pub fn new(what: &'static str, enabled: bool) -> Self {
        if !enabled {
            return Busy { done: None, watcher: None };
        }
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let watcher = std::thread::spawn(move || {
            if rx.recv_timeout(QUIET_FOR).is_ok() {
                return;
            }
            let bar = spinner();
            bar.set_message(what);
            bar.enable_steady_tick(Duration::from_millis(200));
            // Until the work is done (or its owner gone).
            let _ = rx.recv();
            bar.finish_and_clear();
        });
        Busy { done: Some(tx), watcher: Some(watcher) }
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        if let Some(tx) = self.done.take() {
            let _ = tx.send(());
        }
        if let Some(w) = self.watcher.take() {
            let _ = w.join();
        }
    }
}
