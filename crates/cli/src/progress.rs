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

/// A progress bar fed by a library's [`skillfield_launch::Progress`] reports: nothing is
/// drawn until the first report; each stage (a new name, or a count that starts over) gets a
/// bar of its own, cleared when the stage is done.
pub struct Bar(std::sync::Mutex<Option<ProgressBar>>);

impl Bar {
    /// No bar until the first report.
    pub fn new() -> Self {
        Bar(std::sync::Mutex::new(None))
    }

    /// Takes one report (from any thread).
    pub fn report(&self, what: &str, done: u64, total: u64) {
        let Ok(mut cur) = self.0.lock() else {
            return;
        };
        let fresh = cur
            .as_ref()
            .is_none_or(|b| b.is_finished() || b.message() != what || done < b.position());
        if fresh {
            if let Some(old) = cur.take() {
                old.finish_and_clear();
            }
            *cur = Some(bar(total, what));
        }
        if let Some(b) = cur.as_ref() {
            b.set_length(total);
            b.set_position(done);
            if total > 0 && done >= total {
                b.finish_and_clear();
            }
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        if let Ok(mut cur) = self.0.lock()
            && let Some(b) = cur.take()
        {
            b.finish_and_clear();
        }
    }
}
