//! What a training step minimises: the masked L1 (the paper's), the prior-relative L1, and the
//! uncertainty head's Laplace NLL, each normalised over every rank of a data-parallel group so
//! that one process and N ranks compute the same gradient.

use super::Loss;
use super::distributed::ProcessGroup;
use crate::error::Result;
use tch::{Kind, Tensor};

/// Masked L1: mean |pred - gt| over pixels with gt > 0 (one process's [`step_loss`] with
/// [`Loss::L1`]).
pub fn masked_l1(pred: &Tensor, gt: &Tensor) -> Tensor {
    let (sum, count) = masked_abs(pred, gt).l1_parts();
    sum / count.clamp_min(1.0)
}

/// |pred - gt| where the ground truth is valid (> 0), and that mask.
struct MaskedAbs {
    abs: Tensor,
    valid: Tensor,
}

fn masked_abs(pred: &Tensor, gt: &Tensor) -> MaskedAbs {
    let valid = gt.gt(0.0).to_kind(Kind::Float);
    MaskedAbs {
        abs: (pred - gt).abs() * &valid,
        valid,
    }
}

impl MaskedAbs {
    /// The L1's numerator and its count of valid pixels.
    fn l1_parts(&self) -> (Tensor, Tensor) {
        (
            self.abs.sum(Kind::Float),
            self.valid.sum(Kind::Float).detach(),
        )
    }
}

/// A frame's prior error below this (metres) counts as this much in [`Loss::PriorRelative`]: a
/// frame the prior already gets right to a centimetre is not worth an unbounded weight.
const PRIOR_ERROR_FLOOR: f64 = 0.01;

/// The loss of one step and its value for the log: `kind` on this process's frames, normalised
/// over the frames (or valid pixels) of every rank of `group`, so that the summed gradients of
/// the ranks are exactly those of one process on all their frames.
///
/// # Errors
/// A failed all-reduce.
pub fn step_loss(
    kind: Loss,
    pred: &Tensor,
    gt: &Tensor,
    sparse: &Tensor,
    group: Option<&ProcessGroup>,
) -> Result<(Tensor, f64)> {
    let m = masked_abs(pred, gt);
    let (abs, valid) = (&m.abs, &m.valid);
    let (numerator, count) = match kind {
        Loss::L1 => m.l1_parts(),
        Loss::PriorRelative => {
            let dims: &[i64] = &[1, 2, 3];
            let pixels = valid.sum_dim_intlist(dims, false, Kind::Float);
            let prior = crate::model::prior::nearest_fill(sparse);
            let prior_err = ((&prior - gt).abs() * valid).sum_dim_intlist(dims, false, Kind::Float)
                / pixels.clamp_min(1.0);
            let err = abs.sum_dim_intlist(dims, false, Kind::Float) / pixels.clamp_min(1.0);
            let ratio = err / prior_err.clamp_min(PRIOR_ERROR_FLOOR).detach();
            // Frames without valid ground truth count for nothing.
            (
                ratio.sum(Kind::Float),
                pixels.gt(0.0).to_kind(Kind::Float).sum(Kind::Float),
            )
        }
    };
    normalise_over_group(numerator, count, group)
}

/// `numerator / count` with `count` summed over every rank of `group`, so that the summed
/// gradients of the ranks are those of one process on all their frames; with the value summed
/// over the ranks for the log.
fn normalise_over_group(
    numerator: Tensor,
    count: Tensor,
    group: Option<&ProcessGroup>,
) -> Result<(Tensor, f64)> {
    if let Some(g) = group {
        g.all_reduce_sum(std::slice::from_ref(&count))?;
    }
    let loss = numerator / count.clamp_min(1.0);
    let total = loss.detach().copy();
    if let Some(g) = group {
        g.all_reduce_sum(std::slice::from_ref(&total))?;
    }
    Ok((loss, total.double_value(&[])))
}

/// The uncertainty head's Laplace NLL for one step ([`crate::model::uncertainty::laplace_nll`]),
/// normalised over the valid pixels of every rank of `group` as [`step_loss`]; its value for
/// the log.
///
/// # Errors
/// A failed all-reduce.
pub fn step_nll(
    pred: &Tensor,
    scale: &Tensor,
    gt: &Tensor,
    group: Option<&ProcessGroup>,
) -> Result<(Tensor, f64)> {
    let (sum, count) = crate::model::uncertainty::laplace_nll(pred, scale, gt);
    normalise_over_group(sum, count, group)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_prior_relative_loss_weighs_frames_by_the_prior_error_on_them() {
        let t = |v: &[f32]| Tensor::from_slice(v).view([2, 1, 1, 2]);
        // Frame A: the prior (nearest fill of [2, -]) is exact, so its error counts against the
        // 1 cm floor. Frame B: the prior fills 3 m where the truth is 4 m (its second pixel has
        // no ground truth).
        let gt = t(&[2.0, 2.0, 4.0, 0.0]);
        let sparse = t(&[2.0, 0.0, 0.0, 3.0]);
        let pred = t(&[2.0, 2.1, 4.5, 9.0]).set_requires_grad(true);
        let (loss, value) = step_loss(Loss::PriorRelative, &pred, &gt, &sparse, None).unwrap();
        // A: mean error 0.05 / 0.01 = 5; B: 0.5 / 1.0 = 0.5; mean over frames 2.75.
        assert!((value - 2.75).abs() < 1e-5, "{value}");
        loss.backward();
        let g = Vec::<f32>::try_from(pred.grad().view([-1])).unwrap();
        // d/dpred: A's pixels 1/(2 * 0.01 * 2 frames) each (sign of the error, 0 where exact);
        // B's valid pixel 1/(1 * 1.0 * 2); its invalid one 0.
        let want = [0.0, 25.0, 0.5, 0.0];
        for (a, b) in g.iter().zip(want) {
            assert!((a - b).abs() < 1e-4, "{g:?}");
        }
        // Plain L1: 0.6 m over 3 valid pixels.
        let (_, l1) = step_loss(Loss::L1, &pred, &gt, &sparse, None).unwrap();
        assert!((l1 - 0.2).abs() < 1e-6, "{l1}");
    }
}
