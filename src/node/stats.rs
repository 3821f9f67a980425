//! What the node counts: messages in, frames completed and dropped, skips by reason, and the
//! latency from an image's arrival to the publication of its depth.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The p-th percentile (0-100) of `values`, by the nearest rank; None when empty.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    Some(v[rank.clamp(1, v.len()) - 1])
}

/// Latency percentiles, milliseconds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    /// Median.
    pub p50_ms: Option<f64>,
    /// 95th percentile.
    pub p95_ms: Option<f64>,
    /// Largest.
    pub max_ms: Option<f64>,
}

impl Latency {
    /// The percentiles of `ms`.
    pub fn of(ms: &[f64]) -> Latency {
        Latency {
            p50_ms: percentile(ms, 50.0),
            p95_ms: percentile(ms, 95.0),
            max_ms: percentile(ms, 100.0),
        }
    }
}

/// Counts since the node started (or since the last log line, for [`Counts::since`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    /// Image messages received.
    pub images: u64,
    /// Scans received.
    pub scans: u64,
    /// CameraInfo messages received.
    pub camera_infos: u64,
    /// Frames completed and published.
    pub completed: u64,
    /// Paired frames replaced by a newer one before the network was free.
    pub dropped: u64,
    /// Images or messages skipped, by reason: `image`, `no_scan`, `camera_info`, `transform`,
    /// `scan`, `time_jump` (the pairing's), `dds` (a read failed), `network`, `publish`.
    pub skipped: BTreeMap<String, u64>,
}

impl Counts {
    /// Counts one skip of `kind`.
    pub fn skip(&mut self, kind: &str) {
        *self.skipped.entry(kind.to_string()).or_default() += 1;
    }

    /// All skips.
    pub fn skipped_total(&self) -> u64 {
        self.skipped.values().sum()
    }

    /// What changed since `before`.
    pub fn since(&self, before: &Counts) -> Counts {
        Counts {
            images: self.images - before.images,
            scans: self.scans - before.scans,
            camera_infos: self.camera_infos - before.camera_infos,
            completed: self.completed - before.completed,
            dropped: self.dropped - before.dropped,
            skipped: self
                .skipped
                .iter()
                .map(|(k, v)| (k.clone(), v - before.skipped.get(k).copied().unwrap_or(0)))
                .filter(|(_, v)| *v > 0)
                .collect(),
        }
    }
}

/// One log line: what happened in the last `seconds`.
pub fn log_line(delta: &Counts, seconds: f64, latency_ms: &[f64]) -> String {
    let rate = |n: u64| n as f64 / seconds.max(1e-9);
    let lat = Latency::of(latency_ms);
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
    let skipped = if delta.skipped.is_empty() {
        "0".to_string()
    } else {
        delta
            .skipped
            .iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "ros: in {:.1} img/s {:.1} scan/s | completed {:.1}/s, dropped {}, skipped {} | latency p50 {} ms p95 {} ms",
        rate(delta.images),
        rate(delta.scans),
        rate(delta.completed),
        delta.dropped,
        skipped,
        ms(lat.p50_ms),
        ms(lat.p95_ms),
    )
}

/// What a run of the node did; printed at the end and written as `--summary FILE`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeSummary {
    /// The DDS domain.
    pub domain: u16,
    /// The model that completed the frames (none before the first frame).
    pub model: Option<String>,
    /// Seconds the node ran.
    pub seconds: f64,
    /// Everything counted.
    pub counts: Counts,
    /// Completed frames per second over the run.
    pub completed_per_s: f64,
    /// Arrival of the image to the publication of its depth, over the last 10,000 frames.
    pub latency: Latency,
    /// The network's own time per frame (completion only), the last 10,000 frames.
    pub compute: Latency,
    /// The first reason seen of each kind of skip, in full.
    pub first_skip: BTreeMap<String, String>,
}

impl NodeSummary {
    /// The last line the node prints.
    pub fn line(&self) -> String {
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
        format!(
            "ros: stopped after {:.1} s: {} images, {} scans in; {} completed ({:.1}/s), {} dropped, {} skipped; latency p50 {} ms p95 {} ms",
            self.seconds,
            self.counts.images,
            self.counts.scans,
            self.counts.completed,
            self.completed_per_s,
            self.counts.dropped,
            self.counts.skipped_total(),
            ms(self.latency.p50_ms),
            ms(self.latency.p95_ms),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=20).map(f64::from).rev().collect();
        assert_eq!(percentile(&v, 50.0), Some(10.0));
        assert_eq!(percentile(&v, 95.0), Some(19.0));
        assert_eq!(percentile(&v, 100.0), Some(20.0));
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&[], 50.0), None);
    }

    #[test]
    fn counts_since_give_the_changes_only() {
        let mut before = Counts {
            images: 3,
            ..Default::default()
        };
        before.skip("scan");
        let mut now = before.clone();
        now.images = 10;
        now.skip("scan");
        now.skip("image");
        let d = now.since(&before);
        assert_eq!(d.images, 7);
        assert_eq!(d.skipped.get("scan"), Some(&1));
        assert_eq!(d.skipped.get("image"), Some(&1));
        assert_eq!(now.skipped_total(), 3);
        let line = log_line(&d, 2.0, &[10.0, 30.0]);
        assert!(
            line.contains("in 3.5 img/s") && line.contains("1 image, 1 scan"),
            "{line}"
        );
    }
}
