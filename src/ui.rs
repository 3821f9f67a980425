//! Terminal progress, shared by every long command.

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar, or a hidden one.
pub fn progress_bar(show: bool, len: u64, prefix: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ETA {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_string());
    bar
}

/// A counter with a rate, for work of unknown length (a bag without a summary), or a hidden one.
pub fn spinner(show: bool, prefix: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{prefix} {spinner} {pos} frames ({per_sec}) {msg}")
            .expect("valid template"),
    );
    bar.set_prefix(prefix.to_string());
    bar
}
