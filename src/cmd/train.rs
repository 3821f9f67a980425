//! `depthfuse train`: the flags become a config ([`TrainOverrides`] over the preset and the
//! TOML file) and one [`TrainJob`]; this process trains alone, as a rank, or launches ranks.

use super::DeviceArgs;
use clap::Args;
use depthfuse::model::{Encoder, Preset, Prior, Variant};
use depthfuse::optim::OptimizerKind;
use depthfuse::train::launch::{Role, role};
use depthfuse::train::{StageKind, TrainJob, TrainOverrides, resolve_config};
use depthfuse_core::Size;
use depthfuse_core::data::Sparsifier;
use std::path::PathBuf;

/// Flags of `depthfuse train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Dataset: DIR (format detected), DIR:nyu|kitti|folder, or frames rendered on the fly,
    /// fresh every epoch: synth:indoor|outdoor[,size=HxW,seed=S,frames=N,val=N,randomize=0|1,
    /// jpeg=P,textures=procedural|photo|mixed] (rooms also height=LOW..HIGH,pitch=LOW..HIGH,
    /// lighting=preset|varied,holes=P).
    #[arg(long)]
    data: String,
    /// Network variant [default: the config's, else inductive].
    #[arg(long, value_enum)]
    model: Option<Variant>,
    #[arg(long, default_value = "dataset", help = super::sparsifier_help("Sparse input"))]
    sparsifier: Sparsifier,
    /// Run folder (checkpoints, log, config).
    #[arg(long)]
    out: PathBuf,
    /// TOML training config (see `TrainConfig`); flags below override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Preset: network size and its training recipe (paper: SGD 0.01 x0.1/5 epochs, 30 epochs;
    /// small, tiny: Adam 1e-3 x0.3 halfway, 8 epochs); the config file and flags override it.
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Dense classical prior the network corrects (default: the config's, else none).
    #[arg(long, value_enum)]
    prior: Option<Prior>,
    /// Epochs.
    #[arg(long)]
    epochs: Option<usize>,
    /// Batch size.
    #[arg(long)]
    batch: Option<usize>,
    /// Training crop HxW (default: the dataset's convention).
    #[arg(long)]
    size: Option<Size>,
    #[command(flatten)]
    run: DeviceArgs,
    /// Seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Continue RUN from its last checkpoint.
    #[arg(long)]
    resume: bool,
    /// Staged training as in the paper.
    #[arg(long, value_enum)]
    stage: Option<StageKind>,
    /// Run (or checkpoint) whose context network initialises --stage fusion.
    #[arg(long)]
    init_context: Option<PathBuf>,
    /// Run (or checkpoint) whose depth network initialises --stage fusion.
    #[arg(long)]
    init_depth: Option<PathBuf>,
    /// A trained model (shipped name, run or checkpoint): without --stage, training goes on
    /// from all its weights (its network config; a fresh optimizer); with --stage uncertainty,
    /// its head trains alone.
    #[arg(long)]
    init: Option<PathBuf>,
    /// Let --init-context / --init-depth copy only the tensors that fit this network (names and
    /// shapes); without it any mismatch is an error naming the tensors.
    #[arg(long)]
    allow_partial_init: bool,
    /// The context network's encoder [default: the config's, else resnet].
    #[arg(long, value_enum)]
    encoder: Option<Encoder>,
    /// ImageNet weights (safetensors) for the encoder: a torchvision ResNet's, or
    /// EfficientNet-Lite0's as `make setup` installs them (.venv/pretrained/).
    #[arg(long)]
    pretrained: Option<PathBuf>,
    /// Keep the encoder as it starts (no gradients, BatchNorm statistics fixed).
    #[arg(long)]
    freeze_encoder: bool,
    /// Optimizer.
    #[arg(long, value_enum)]
    optimizer: Option<OptimizerKind>,
    /// Initial learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Threads preparing samples.
    #[arg(long)]
    workers: Option<usize>,
    /// Use at most N training frames.
    #[arg(long)]
    train_limit: Option<usize>,
    /// Validate on at most N frames.
    #[arg(long)]
    val_limit: Option<usize>,
    /// Stop after N steps, leaving a resumable checkpoint (for testing --resume).
    #[arg(long, hide = true)]
    max_steps: Option<usize>,
    /// Data-parallel training in N local processes (Gloo on the CPU; NCCL, one GPU each, with
    /// --device cuda). --batch is per process. Under torchrun or srun (RANK, WORLD_SIZE,
    /// MASTER_ADDR, MASTER_PORT set) leave it out: see docs/distributed.md.
    #[arg(long)]
    nproc: Option<usize>,
    /// Multi-node launches: the address rank 0's rendezvous store listens on (default:
    /// MASTER_ADDR; also DEPTHFUSE_RDZV_BIND). 0.0.0.0 listens on every interface, only if you
    /// ask for it. A --nproc launch listens on loopback.
    #[arg(long, conflicts_with = "nproc")]
    rdzv_bind: Option<String>,
}

impl TrainArgs {
    /// Runs the command.
    pub fn run(&self) -> anyhow::Result<()> {
        let role = role(
            self.nproc,
            self.rdzv_bind.as_deref(),
            self.run.device.device,
        )?;
        let lead = role.lead();
        // A --nproc launcher has waited for its ranks: they did the work.
        let Role::Train { device, group } = role else {
            return Ok(());
        };
        let overrides = TrainOverrides {
            preset: self.preset,
            variant: self.model,
            prior: self.prior,
            epochs: self.epochs,
            batch: self.batch,
            seed: self.seed,
            workers: self.workers,
            optimizer: self.optimizer,
            lr: self.lr,
            train_limit: self.train_limit,
            val_limit: self.val_limit,
            precision: Some(self.run.precision.resolve(device)),
            encoder: self.encoder,
            freeze_encoder: self.freeze_encoder,
        };
        let cfg = resolve_config(self.config.as_deref(), &overrides)?;
        let job = TrainJob {
            data: self.data.clone(),
            sparsifier: self.sparsifier.clone(),
            size: self.size,
            out: self.out.clone(),
            device,
            resume: self.resume,
            stage: self.stage,
            init_context: self.init_context.clone(),
            init_depth: self.init_depth.clone(),
            init: self.init.clone(),
            allow_partial_init: self.allow_partial_init,
            pretrained: self.pretrained.clone(),
            max_steps: self.max_steps,
            progress: lead,
            group,
        };
        let summary = job.run(&cfg)?;
        if lead {
            println!(
                "done: {} steps, best val RMSE {:.4} m (epoch {}), checkpoints in {}",
                summary.steps,
                summary.best_rmse,
                summary.best_epoch + 1,
                self.out.display()
            );
        }
        Ok(())
    }
}
