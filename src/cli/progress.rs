//! The progress bar of `maces run`: an observer of the run's events.

use indicatif::{ProgressBar, ProgressStyle};
use maces::experiment::{Event, Observer, ObserverError};

/// Shows trials done, elapsed time, ETA and the last trial's ETCs on stderr, and prints
/// the lines of earlier runs that were skipped.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar on stderr, or a hidden one with `show = false`.
    pub fn new(show: bool) -> Self {
        let bar = if show {
            let b = ProgressBar::new(0);
            let style = ProgressStyle::with_template(
                "{bar:40} {pos}/{len} trials  {elapsed} (ETA {eta})  {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            b.set_style(style);
            b
        } else {
            ProgressBar::hidden()
        };
        Progress { bar }
    }
}

impl Observer for Progress {
    fn on_event(&self, event: &Event<'_>) -> Result<(), ObserverError> {
        match event {
            Event::Started { total, done } => {
                self.bar.set_length(*total as u64);
                self.bar.set_position(*done as u64);
            }
            Event::Skipped(s) => self.bar.suspend(|| eprintln!("warning: skipped {s}")),
            Event::TrialDone {
                variant,
                trial,
                results,
            } => {
                self.bar.inc(1);
                let etcs: Vec<String> = results.iter().map(|x| x.etc.to_string()).collect();
                self.bar
                    .set_message(format!("{} #{trial}: ETC {}", variant.name, etcs.join("/")));
            }
            Event::Resumed {
                variant,
                trial,
                round,
            } => self.bar.suspend(|| {
                eprintln!(
                    "maces: {} trial {trial} continues from its checkpoint after {round} episodes",
                    variant.name
                )
            }),
            Event::Finished => self.bar.finish_and_clear(),
            _ => {}
        }
        Ok(())
    }
}
