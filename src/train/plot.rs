//! The training curve of a run, `RUN/loss.png`, from its log.

use super::Loss;
use super::run_dir::RunDir;
use crate::error::Result;

/// The training curve `RUN/loss.png` from the JSONL log.
pub(super) fn plot_losses(run: &RunDir, loss: Loss) -> Result<()> {
    let text = std::fs::read_to_string(run.log()).unwrap_or_default();
    let (mut train, mut val) = (Vec::new(), Vec::new());
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        if v["event"] == "epoch" {
            let e = v["epoch"].as_f64().unwrap_or(0.0) + 1.0;
            if let Some(l) = v["train_loss"].as_f64() {
                train.push((e, l));
            }
            if let Some(r) = v["val"]["mae"].as_f64() {
                val.push((e, r));
            }
        }
    }
    if train.len() < 2 {
        return Ok(());
    }
    let train_name = match loss {
        Loss::L1 => "train L1 (m)",
        Loss::PriorRelative => "train loss (x the prior's L1)",
    };
    let series = vec![
        (train_name.to_string(), train),
        ("val MAE (m)".to_string(), val),
    ];
    depthfuse_core::viz::plot_lines(
        &run.0.join("loss.png"),
        "training",
        "epoch",
        "loss",
        &series,
        false,
    )?;
    Ok(())
}
