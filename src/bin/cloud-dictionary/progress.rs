//! Progress bars on standard error, one line per stage (hidden with `--quiet` or when
//! standard error is not a terminal).

use cloud_dictionary::Progress;
use indicatif::{ProgressBar, ProgressStyle};
use std::ops::ControlFlow;
use std::time::Duration;

/// The stages of a run as they are reported: each gets its own line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Learning,
    Pass(usize),
    Tiles(usize),
    /// A step without progress of its own.
    Step,
}

/// One bar per stage, the current one drawn and the finished ones left above it.
pub struct Bars {
    quiet: bool,
    current: Option<(Stage, ProgressBar)>,
}

impl Bars {
    pub fn new(quiet: bool) -> Self {
        Self { quiet, current: None }
    }

    /// A line for a step that reports no progress of its own (reading, estimating,
    /// writing): a spinner until the next step starts.
    pub fn step(&mut self, message: &str) {
        self.finish();
        if !self.quiet {
            let bar =
                ProgressBar::new_spinner().with_style(spinner_style()).with_message(message.to_string());
            bar.enable_steady_tick(Duration::from_millis(120));
            self.current = Some((Stage::Step, bar));
        }
    }

    /// Leaves the current line as it is, finished.
    pub fn finish(&mut self) {
        if let Some((_, bar)) = self.current.take() {
            bar.finish();
        }
    }

    /// The library's progress callback.
    pub fn report(&mut self, progress: Progress) -> ControlFlow<()> {
        if self.quiet {
            return ControlFlow::Continue(());
        }
        let (stage, done, total, label) = match progress {
            Progress::Learning { iteration, total, rms_error } => {
                (Stage::Learning, iteration, total, format!("learning (rms {rms_error:.4})"))
            }
            Progress::Coding { pass, done, total } => {
                (Stage::Pass(pass), done, total, format!("pass {pass}"))
            }
            Progress::Relaxing => {
                self.step("relaxing tangentially");
                return ControlFlow::Continue(());
            }
            Progress::Tile { stage, stages, done, total } => {
                (Stage::Tiles(stage), done, total, format!("tiles, stage {stage}/{stages}"))
            }
            _ => return ControlFlow::Continue(()),
        };
        if self.current.as_ref().is_none_or(|(s, _)| *s != stage) {
            self.finish();
            let bar = ProgressBar::new(total as u64).with_style(bar_style()).with_message(label.clone());
            self.current = Some((stage, bar));
        }
        if let Some((_, bar)) = &self.current {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(label);
        }
        ControlFlow::Continue(())
    }
}

impl Drop for Bars {
    fn drop(&mut self) {
        self.finish();
    }
}

fn bar_style() -> ProgressStyle {
    ProgressStyle::with_template("{msg:>28} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

fn spinner_style() -> ProgressStyle {
    ProgressStyle::with_template("{msg:>28} {spinner} {elapsed_precise}")
        .unwrap_or_else(|_| ProgressStyle::default_spinner())
}
