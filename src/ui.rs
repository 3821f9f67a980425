//! Terminal progress, shared by every long command, and the synthetic datasets written under it.

use crate::error::{Error, Result};
use depthfuse_core::data::folder::Manifest;
use depthfuse_core::synth::SynthConfig;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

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

/// Writes `count` synthetic frames to `out` with a progress bar (`synth`, and the data of the
/// demo, the reproduction and the benchmarks).
///
/// # Errors
/// A zero count, and the writer's errors.
pub fn synthesise(cfg: &SynthConfig, count: usize, out: &Path, progress: bool) -> Result<Manifest> {
    if count == 0 {
        return Err(Error::Invalid("--count must be at least 1".into()));
    }
    let bar = progress_bar(progress, count as u64, "synth");
    let manifest = depthfuse_core::synth::write_dataset(cfg, count, out, &|n| bar.inc(n as u64))?;
    bar.finish_and_clear();
    Ok(manifest)
}
