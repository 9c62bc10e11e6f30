//! Progress bars on stderr (hidden when stderr is not a terminal).

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar for `total` steps labelled `what`.
pub fn bar(total: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    let style = ProgressStyle::with_template(
        "{msg:>10} [{bar:40}] {pos}/{len} ({percent}%, {elapsed}, eta {eta})",
    )
    .map(|s| s.progress_chars("=> "))
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_message(what.to_string());
    bar
}

/// A progress bar fed by a library's [`skillfield_launch::Progress`] reports: it shows the
/// stage it is told (babbling, training) and clears itself when a stage is done.
pub struct Bar(ProgressBar);

impl Bar {
    /// A hidden bar until the first report.
    pub fn new() -> Self {
        Bar(bar(0, ""))
    }

    /// Takes one report.
    pub fn report(&self, what: &str, done: u64, total: u64) {
        if self.0.message() != what {
            self.0.reset();
            self.0.set_message(what.to_string());
        }
        self.0.set_length(total);
        self.0.set_position(done);
        if total > 0 && done >= total {
            self.0.finish_and_clear();
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
