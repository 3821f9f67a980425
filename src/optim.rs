//! SGD with momentum and Adam written out over the VarStore's tensors, so that their state
//! (momentum buffers, moments, step) is saved with a checkpoint and a killed training resumes
//! exactly where it stopped. tch's built-in optimizers keep that state out of reach.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use tch::{Tensor, nn};

/// Which update rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerKind {
    /// SGD with momentum (the paper, Ma et al.).
    Sgd,
    /// Adam (Kingma and Ba).
    Adam,
}

/// Optimizer hyper-parameters (the learning rate comes per step from the schedule).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizerConfig {
    /// Update rule.
    pub kind: OptimizerKind,
    /// Initial learning rate.
    pub lr: f64,
    /// SGD momentum.
    pub momentum: f64,
    /// L2 weight decay (added to the gradient, as torch.optim does).
    pub weight_decay: f64,
    /// Multiply the learning rate by `lr_gamma` every `lr_step_epochs` epochs.
    pub lr_step_epochs: usize,
    /// Decay factor.
    pub lr_gamma: f64,
    /// Adam's beta1, beta2.
    pub betas: (f64, f64),
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        OptimizerConfig {
            kind: OptimizerKind::Sgd,
            lr: 0.01,
            momentum: 0.9,
            weight_decay: 1e-4,
            lr_step_epochs: 5,
            lr_gamma: 0.1,
            betas: (0.9, 0.999),
        }
    }
}

impl OptimizerConfig {
    /// The step schedule: lr x gamma^(epoch / step), epochs counted from 0.
    pub fn learning_rate(&self, epoch: usize) -> f64 {
        // lr_step_epochs = 0: no decay.
        let decays = epoch.checked_div(self.lr_step_epochs).unwrap_or(0);
        self.lr * self.lr_gamma.powi(decays as i32)
    }
}

/// The optimizer over the trainable variables of a VarStore, with its state by variable name.
pub struct Optimizer {
    cfg: OptimizerConfig,
    params: Vec<(String, Tensor)>,
    state: BTreeMap<String, Tensor>,
    steps: i64,
}

impl Optimizer {
    /// An optimizer over every trainable variable of `vs`.
    pub fn new(vs: &nn::VarStore, cfg: OptimizerConfig) -> Self {
        let mut params: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        Optimizer {
            cfg,
            params,
            state: BTreeMap::new(),
            steps: 0,
        }
    }

    /// Zeroes the gradients, back-propagates `loss` and applies one update at learning rate `lr`.
    pub fn backward_step(&mut self, loss: &Tensor, lr: f64) {
        self.backward(loss);
        self.step(lr);
    }

    /// Zeroes the gradients and back-propagates `loss` (the first half of
    /// [`Optimizer::backward_step`]).
    pub fn backward(&mut self, loss: &Tensor) {
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
        loss.backward();
    }

    /// The gradients of the trainable variables that have one, in name order (what a
    /// data-parallel step all-reduces).
    pub fn gradients(&self) -> Vec<Tensor> {
        self.params
            .iter()
            .map(|(_, p)| p.grad())
            .filter(|g| g.defined())
            .collect()
    }

    /// Whether every gradient is finite (no NaN or Inf). A full pass over the gradients (about
    /// 13% of a `small` training step here), so training checks it only before a step whose
    /// weights are saved next.
    pub fn gradients_finite(&self) -> bool {
        tch::no_grad(|| {
            // One flag per gradient, then one read: a single synchronisation per step.
            let flags: Vec<Tensor> = self
                .params
                .iter()
                .map(|(_, p)| p.grad())
                .filter(|g| g.defined())
                .map(|g| g.isfinite().all())
                .collect();
            flags.is_empty() || Tensor::stack(&flags, 0).all().int64_value(&[]) == 1
        })
    }

    /// Applies one update at learning rate `lr` from the gradients in place (the second half of
    /// [`Optimizer::backward_step`]).
    pub fn step(&mut self, lr: f64) {
        self.steps += 1;
        let c = self.cfg.clone();
        tch::no_grad(|| {
            for (name, p) in &mut self.params {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let g = if c.weight_decay != 0.0 {
                    g + &*p * c.weight_decay
                } else {
                    g.shallow_clone()
                };
                match c.kind {
                    OptimizerKind::Sgd => {
                        let buf = self
                            .state
                            .entry(format!("{name}.momentum"))
                            .or_insert_with(|| g.zeros_like());
                        let _ = buf.g_mul_scalar_(c.momentum).g_add_(&g);
                        let _ = p.g_sub_(&(&*buf * lr));
                    }
                    OptimizerKind::Adam => {
                        let (b1, b2) = c.betas;
                        let m = self
                            .state
                            .entry(format!("{name}.m"))
                            .or_insert_with(|| g.zeros_like());
                        let _ = m.g_mul_scalar_(b1).g_add_(&(&g * (1.0 - b1)));
                        let m_hat = &*m / (1.0 - b1.powi(self.steps as i32));
                        let v = self
                            .state
                            .entry(format!("{name}.v"))
                            .or_insert_with(|| g.zeros_like());
                        let _ = v.g_mul_scalar_(b2).g_add_(&(&g * &g * (1.0 - b2)));
                        let v_hat = &*v / (1.0 - b2.powi(self.steps as i32));
                        let _ = p.g_sub_(&(m_hat / (v_hat.sqrt() + 1e-8) * lr));
                    }
                }
            }
        });
    }

    /// Writes the state (buffers and step count) as safetensors at `path` (a `.safetensors` name).
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut named: Vec<(String, Tensor)> = self
            .state
            .iter()
            .map(|(k, v)| (k.clone(), v.shallow_clone()))
            .collect();
        named.push(("__steps".into(), Tensor::from(self.steps)));
        Tensor::write_safetensors(&named, path)
            .map_err(|e| Error::Model(format!("{}: {e}", path.display())))
    }

    /// Restores the state written by [`Optimizer::save`]. Every buffer must belong to a trainable
    /// variable (`NAME.momentum` for SGD, `NAME.m` / `NAME.v` for Adam), have its shape and hold
    /// finite floats, and the step count must be a non-negative scalar; otherwise nothing changes.
    ///
    /// # Errors
    /// An unreadable file or a state that does not fit this optimizer, naming the file.
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let bad = |why: String| Error::Model(format!("{}: {why}", path.display()));
        let named = Tensor::read_safetensors(path).map_err(|e| bad(e.to_string()))?;
        let device = self
            .params
            .first()
            .map(|(_, p)| p.device())
            .unwrap_or(tch::Device::Cpu);
        let suffixes: &[&str] = match self.cfg.kind {
            OptimizerKind::Sgd => &["momentum"],
            OptimizerKind::Adam => &["m", "v"],
        };
        let mut steps = None;
        let mut state = BTreeMap::new();
        for (k, v) in named {
            if k == "__steps" {
                let n = (v.numel() == 1 && !v.is_floating_point())
                    .then(|| v.reshape([1]).int64_value(&[0]))
                    .filter(|&n| n >= 0)
                    .ok_or_else(|| {
                        bad(format!(
                            "`__steps` must be one non-negative integer, found {:?} {:?}",
                            v.kind(),
                            v.size()
                        ))
                    })?;
                steps = Some(n);
                continue;
            }
            let param = k.rsplit_once('.').and_then(|(name, suffix)| {
                suffixes
                    .contains(&suffix)
                    .then(|| self.params.iter().find(|(n, _)| n == name))
                    .flatten()
            });
            let Some((_, p)) = param else {
                return Err(bad(format!(
                    "`{k}` is not a {:?} buffer of this network's variables",
                    self.cfg.kind
                )));
            };
            if v.size() != p.size() || v.kind() != p.kind() {
                return Err(bad(format!(
                    "`{k}` is {:?} {:?}, its variable {:?} {:?}",
                    v.kind(),
                    v.size(),
                    p.kind(),
                    p.size()
                )));
            }
            if !bool::try_from(v.isfinite().all()).unwrap_or(false) {
                return Err(bad(format!("`{k}` holds NaN or infinite values")));
            }
            state.insert(k, v.to_device(device));
        }
        self.steps = steps.ok_or_else(|| bad("no `__steps` entry".into()))?;
        self.state = state;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    /// One parameter, loss = sum(w * x): the gradient is x, so updates are hand-computable.
    fn setup(kind: OptimizerKind) -> (nn::VarStore, Tensor, Optimizer) {
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().var("w", &[2], nn::Init::Const(1.0));
        let cfg = OptimizerConfig {
            kind,
            weight_decay: 0.0,
            ..Default::default()
        };
        let opt = Optimizer::new(&vs, cfg);
        (vs, w, opt)
    }

    #[test]
    fn sgd_momentum_matches_hand_computation() {
        let (_vs, w, mut opt) = setup(OptimizerKind::Sgd);
        let x = Tensor::from_slice(&[1.0f32, 2.0]);
        opt.backward_step(&(&w * &x).sum(Kind::Float), 0.1);
        // buf = g = x; w = 1 - 0.1 x
        assert_eq!(Vec::<f32>::try_from(&w).unwrap(), vec![0.9, 0.8]);
        opt.backward_step(&(&w * &x).sum(Kind::Float), 0.1);
        // buf = 0.9 x + x = 1.9 x; w = 1 - 0.1 x - 0.19 x = 1 - 0.29 x
        let got = Vec::<f32>::try_from(&w).unwrap();
        assert!(
            (got[0] - 0.71).abs() < 1e-6 && (got[1] - 0.42).abs() < 1e-6,
            "{got:?}"
        );
    }

    #[test]
    fn adam_first_step_moves_by_lr_and_state_round_trips() {
        let (_vs, w, mut opt) = setup(OptimizerKind::Adam);
        let x = Tensor::from_slice(&[1.0f32, -3.0]);
        opt.backward_step(&(&w * &x).sum(Kind::Float), 0.01);
        // Bias-corrected first step is lr * sign(g).
        let got = Vec::<f32>::try_from(&w).unwrap();
        assert!(
            (got[0] - 0.99).abs() < 1e-5 && (got[1] - 1.01).abs() < 1e-5,
            "{got:?}"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("opt.safetensors");
        opt.save(&path).unwrap();
        let (_vs2, w2, mut opt2) = setup(OptimizerKind::Adam);
        tch::no_grad(|| w2.shallow_clone().copy_(&w));
        opt2.load(&path).unwrap();
        opt.backward_step(&(&w * &x).sum(Kind::Float), 0.01);
        opt2.backward_step(&(&w2 * &x).sum(Kind::Float), 0.01);
        assert!(w.equal(&w2), "a restored optimizer continues identically");
    }

    #[test]
    fn step_schedule() {
        let c = OptimizerConfig::default();
        assert_eq!(c.learning_rate(0), 0.01);
        assert!((c.learning_rate(5) - 0.001).abs() < 1e-12);
        assert!((c.learning_rate(14) - 0.0001).abs() < 1e-12);
    }
}
