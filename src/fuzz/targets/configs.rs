//! Fuzz targets of configs and checkpoints: training TOML, model config.json, checkpoints.

use super::*;

// ---- configs ----

pub(super) fn toml_seeds() -> Vec<Input> {
    let tiny = TrainConfig::preset(Preset::Tiny, Variant::Inductive, Some(2));
    let text = toml::to_string(&tiny).expect("config serialises");
    vec![
        one("train.toml", text.into_bytes()),
        one(
            "train.toml",
            b"epochs = 3\ncheckpoint_every = 1\n[optimizer]\nlr = 0.002\nkind = \"adam\"\n"
                .to_vec(),
        ),
        one(
            "train.toml",
            b"[model]\nvariant = \"early-ma\"\nprior = \"nearest\"\n".to_vec(),
        ),
    ]
}

pub(super) fn check_train_toml(dir: &Path) -> Check {
    match crate::train::resolve_config(Some(&dir.join("train.toml")), &TrainOverrides::default()) {
        Ok(cfg) => cfg
            .validate()
            .map(|()| Verdict::Accepted)
            .map_err(|e| format!("accepted an invalid config: {e}")),
        Err(e) => rejected(e, dir),
    }
}

pub(super) fn config_seeds() -> Vec<Input> {
    [Variant::Inductive, Variant::EarlyMa, Variant::Late]
        .into_iter()
        .map(|v| {
            let cfg = ModelConfig::preset(Preset::Tiny, v);
            one(
                "config.json",
                serde_json::to_vec_pretty(&cfg).expect("config serialises"),
            )
        })
        .collect()
}

/// Reads `config.json` as a checkpoint's config and builds the network it describes.
pub(super) fn check_model_config(dir: &Path) -> Check {
    match Network::read_config(dir) {
        Ok(cfg) => {
            cfg.validate()
                .map_err(|e| format!("accepted an invalid config: {e}"))?;
            // Building allocates every weight: accepted configs must stay within bounds.
            match Network::new(&cfg, Device::Cpu) {
                Ok(_) => Ok(Verdict::Accepted),
                Err(e) => Err(format!("a validated config does not build: {e}")),
            }
        }
        Err(e) => rejected(e, dir),
    }
}

/// A training checkpoint folder of the tiny network: weights, config, Adam state, state.json.
pub(super) fn checkpoint_seed(dir: &Path) -> Result<Input> {
    tch::manual_seed(0);
    let cfg = ModelConfig::preset(Preset::Tiny, Variant::Inductive);
    let c = Network::new(&cfg, Device::Cpu)?;
    let mut opt = Optimizer::new(&c.vs, adam());
    // Two frames: BatchNorm over the 1x1 deepest features of one frame has no variance.
    let cfg_frames = SynthConfig::new(SceneKind::Indoor, 16, 12, 1);
    let frames: Vec<Sample> = (0..2)
        .map(|i| depthfuse_core::synth::render(&cfg_frames, i))
        .collect();
    let stack = |f: &dyn Fn(&Sample) -> tch::Tensor| {
        tch::Tensor::stack(&frames.iter().map(f).collect::<Vec<_>>(), 0)
    };
    let rgb = stack(&|s| crate::convert::rgb_tensor(&s.rgb));
    let sparse = stack(&|s| crate::convert::depth_tensor(s.sparse.as_ref().expect("lidar")));
    let gt = stack(&|s| crate::convert::depth_tensor(&s.depth));
    let loss = crate::train::masked_l1(&c.forward(&rgb, &sparse, true), &gt);
    opt.backward_step(&loss, 1e-3);
    let state = TrainState {
        step: 1,
        batch_in_epoch: 1,
        ..TrainState::default()
    };
    crate::model::checkpoint::save_training(dir, &c, Some(&opt), &state)?;
    read_tree(dir)
}

pub(super) fn adam() -> OptimizerConfig {
    OptimizerConfig {
        kind: OptimizerKind::Adam,
        ..OptimizerConfig::default()
    }
}

/// Loads the checkpoint as `--resume` does and completes a frame with it.
pub(super) fn check_checkpoint(dir: &Path) -> Check {
    let c = match Network::load(dir, Device::Cpu) {
        Ok(c) => c,
        Err(e) => return rejected(e, dir),
    };
    let mut opt = Optimizer::new(&c.vs, adam());
    if let Err(e) = opt.load(&dir.join(crate::model::checkpoint::OPTIMIZER_FILE)) {
        return rejected(e, dir);
    }
    let state_path = dir.join(crate::model::checkpoint::STATE_FILE);
    let text = std::fs::read(&state_path).unwrap_or_default();
    if let Err(e) = serde_json::from_slice::<TrainState>(&text) {
        return Ok(Verdict::Rejected(format!("{}: {e}", state_path.display())));
    }
    let sample = spec_sample();
    let out = crate::infer::Completer::from_network(c)
        .predict(&sample.rgb, sample.sparse.as_ref().expect("lidar"))
        .map_err(|e| format!("a loaded checkpoint does not complete a frame: {e}"))?
        .depth;
    if (out.width(), out.height()) != (sample.rgb.width(), sample.rgb.height()) {
        return Err(format!("prediction is {}x{}", out.width(), out.height()));
    }
    Ok(Verdict::Accepted)
}
