//! Progress reporting for long work: a bar on a terminal, nothing when piped or quiet.

//!
//! A [`Progress`] also carries an optional cancellation flag: front ends that cannot stop
//! the process (the Python module) set it, and long loops return [`Error::Interrupted`] at
//! their next [`Progress::check`].

use crate::error::{Error, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A progress sink. [`Progress::hidden`] for libraries and tests; [`Progress::terminal`]
/// draws on stderr when it is a terminal.
#[derive(Clone)]
pub struct Progress {
    bar: ProgressBar,
    cancel: Option<Arc<AtomicBool>>,
}

impl Progress {
    /// Reports nothing.
    pub fn hidden() -> Self {
        Progress {
            bar: ProgressBar::hidden(),
            cancel: None,
        }
    }

    /// The same sink, stopping with [`Error::Interrupted`] once `flag` is set.
    pub fn with_cancel(mut self, flag: Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// A sink that draws nothing but shares this one's cancellation flag (for work running
    /// beside the stage this one shows).
    pub fn silent(&self) -> Self {
        Progress {
            bar: ProgressBar::hidden(),
            cancel: self.cancel.clone(),
        }
    }

    /// `Err(Error::Interrupted)` once cancellation was asked for; long loops call this
    /// between steps (an atomic load: cheap enough for every block).
    pub fn check(&self) -> Result<()> {
        match &self.cancel {
            Some(flag) if flag.load(Ordering::Relaxed) => Err(Error::Interrupted),
            _ => Ok(()),
        }
    }

    /// A bar on stderr when stderr is a terminal and `quiet` is false; otherwise hidden.
    pub fn terminal(quiet: bool) -> Self {
        if quiet || !std::io::stderr().is_terminal() {
            return Self::hidden();
        }
        let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} {prefix:>12} [{elapsed_precise}] {wide_bar} {pos}/{len} {msg}",
            )
            .unwrap(),
        );
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        Progress { bar, cancel: None }
    }

    /// Starts a stage with `total` steps.
    pub fn stage(&self, name: &str, total: u64) {
        self.bar.set_prefix(name.to_string());
        self.bar.set_length(total);
        self.bar.set_position(0);
        self.bar.set_message("");
    }

    /// Sets the position within the current stage, with a short message.
    pub fn set(&self, position: u64, message: impl Into<String>) {
        self.bar.set_position(position);
        self.bar.set_message(message.into());
    }

    /// Clears the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
