//! COMA-DIAL's actors: the behaviour policy they explore with, the counterfactual advantage,
//! their loss (Eq. actor_loss) and the learning rate the critic's loss scales (Eq.
//! lr_scaling), every member's at once.

use burn::module::{ModuleVisitor, Param};
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

use super::ComaDialConfig;
use super::critic::MemberBatch;
use crate::members::masked_member_means;
use crate::networks::AgentNets;
use crate::play::mask_logits;

/// α of Eq. lr_scaling for a (smoothed) critic loss `loss`.
pub fn scaled_actor_lr(loss: f64, lr_max: f64, eta_min: f64, eta_max: f64) -> f64 {
    if loss > eta_max {
        0.0
    } else if loss < eta_min {
        lr_max
    } else {
        lr_max * (1.0 - (loss - eta_min) / (eta_max - eta_min))
    }
}

/// The counterfactual advantage of every row (Eqs. action_advantage, action_advantage_v):
/// A = Q(s, u)[u^a] − Σ_{u'} π(u') Q(s, ·)[u'].
///
/// # Shapes
/// - `q`, `pi`: `[P, rows, actions]`; `taken`: `[P, rows, 1]`; output: `[P, rows, 1]`
pub fn counterfactual_advantage(q: Tensor<3>, pi: Tensor<3>, taken: Tensor<3, Int>) -> Tensor<3> {
    let baseline = (pi * q.clone()).sum_dim(2);
    q.gather(2, taken) - baseline
}

/// Each member's actor loss mean −A · (π/π_b) · ln π(u) over the rows of running episodes,
/// A the counterfactual advantage of the critic's `q` normalized over the member's rows, minus
/// β · H(π) with an entropy bonus; `logits` the A-Nets' outputs, `unavailable` the actions a
/// row may not take.
///
/// # Shapes
/// - `logits`, `q` (detached): `[P, rows, A]`; output: `[P]`.
pub(crate) fn actor_losses(
    (logits, unavailable): (Tensor<3>, Option<Tensor<3, Bool>>),
    q: Tensor<3>,
    batch: MemberBatch,
    hp: &ComaDialConfig,
    device: &Device,
) -> Tensor<1> {
    let (n_members, rows) = (batch.rewards.len(), batch.rows);
    let logits = match &unavailable {
        Some(u) => mask_logits(logits, u.clone()),
        None => logits,
    };
    let alive = batch.alive;
    let pi = softmax(logits.clone().detach(), 2);
    let mut advantage =
        counterfactual_advantage(q, pi, batch.taken.clone()).reshape([n_members, rows]);
    if hp.normalize_advantage {
        let mean = masked_member_means(advantage.clone(), alive.as_ref()).reshape([n_members, 1]);
        let centered = advantage.clone() - mean;
        let std = masked_member_means(centered.powi_scalar(2), alive.as_ref())
            .sqrt()
            .add_scalar(1e-8)
            .reshape([n_members, 1]);
        advantage = advantage / std;
    }
    let ratio = Tensor::<2>::from_data(TensorData::new(batch.ratio, [n_members, rows]), device);
    let log_pi = log_softmax(logits, 2);
    let log_pi_taken = log_pi
        .clone()
        .gather(2, batch.taken)
        .reshape([n_members, rows]);
    let mut actor = masked_member_means(advantage * ratio * log_pi_taken, alive.as_ref()).neg();
    if hp.entropy_coefficient > 0.0 {
        let terms = log_pi.clone().exp() * log_pi;
        // An unavailable action's term is 0 · ln 0: none.
        let terms = match unavailable {
            Some(u) => terms.mask_fill(u, 0.0),
            None => terms,
        };
        let entropy = terms.sum_dim(2).neg().reshape([n_members, rows]);
        actor = actor - masked_member_means(entropy, alive.as_ref()) * hp.entropy_coefficient;
    }
    actor
}

/// Each member's Σ|θ| over its A-Nets' parameters, `[P]`.
pub(crate) fn l1_members<N: AgentNets>(agents: &N::Population) -> Tensor<1> {
    struct Abs(Option<Tensor<1>>);
    impl ModuleVisitor for Abs {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let v = param.val();
            let p = v.dims()[0];
            let n = v.shape().num_elements() / p;
            let flat: Tensor<2> = v.abs().reshape([p, n]);
            let s = (0..p)
                .map(|m| flat.clone().slice(m..m + 1).reshape([n]).sum())
                .collect();
            let s = Tensor::cat(s, 0);
            self.0 = Some(match self.0.take() {
                Some(acc) => acc + s,
                None => s,
            });
        }
    }
    let mut abs = Abs(None);
    N::visit_anets(agents, &mut abs);
    abs.0.expect("acting roles have parameters")
}
