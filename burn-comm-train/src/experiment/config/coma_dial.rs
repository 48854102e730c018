//! The COMA-DIAL table (`[coma_dial]`): the actor-critic's hyperparameters, the same for every
//! method.

use serde::{Deserialize, Serialize};

use super::{bad, check_hidden, is_false, is_zero_f64};
use crate::error::TrainError;

/// COMA-DIAL's hyperparameters, the same for every discretization method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComaDialConfig {
    /// E, parallel episodes per training iteration (on-policy).
    pub episodes_per_iteration: usize,
    /// α_max, the actor's (and the C-Nets') Adam learning rate before scaling.
    pub actor_lr_max: f64,
    /// The critic's Adam learning rate.
    pub critic_lr: f64,
    /// γ, the discount.
    pub gamma: f64,
    /// λ of the critic's TD(λ) target (0: the paper's one-step target).
    pub td_lambda: f64,
    /// ε of the behaviour policy π_b = (1 − ε)π + ε/|U|.
    pub epsilon: f64,
    /// η_min of the actor learning-rate scaling (Eq. lr_scaling).
    pub eta_min: f64,
    /// η_max of the actor learning-rate scaling.
    pub eta_max: f64,
    /// Factor of the exponential moving average of the critic loss that the scaling reads.
    pub critic_loss_smoothing: f64,
    /// τ of the target critic's soft update, once per iteration.
    pub target_update: f64,
    /// Train the critic on the team reward (the mean over agents of their rewards), as COMA
    /// assumes, instead of each agent's own; they differ only in simple reference. Absent in
    /// files written before it existed, which trained on each agent's own reward.
    #[serde(default)]
    pub team_reward: bool,
    /// Divide the advantages by their batch standard deviation (not in the paper).
    pub normalize_advantage: bool,
    /// Coefficient of the L1 penalty on the actor weights (the paper's "+|θ|"; 0: off).
    pub l1_coefficient: f64,
    /// Gradient-norm clipping of both optimizers (0: off).
    pub grad_clip_norm: f64,
    /// Hidden layers of the C-Net.
    pub cnet_hidden: Vec<usize>,
    /// Hidden layers of the A-Net (the actor).
    pub anet_hidden: Vec<usize>,
    /// Hidden layers of the critic.
    pub critic_hidden: Vec<usize>,
    /// Append a one-hot agent index to the inputs of networks shared by several agents.
    pub agent_index: bool,
    /// Append the time left (T − t)/T to the critic's input (not in the paper; off: absent from
    /// the file). The episodes end after T steps, so Q of the same state depends on t.
    #[serde(default, skip_serializing_if = "is_false")]
    pub critic_time_feature: bool,
    /// Coefficient β of an entropy bonus: the actor minimizes its loss − β · mean H(π) (not in
    /// the paper; 0: off, absent from the file).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub entropy_coefficient: f64,
    /// Floor of the behaviour weight π(u)/π_b(u) in the actor loss, so that an explored action
    /// the policy has all but ruled out still carries its advantage (not in the paper; 0: off,
    /// absent from the file).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub behaviour_weight_floor: f64,
}

impl Default for ComaDialConfig {
    /// The speaker-listener-coma preset's table: E = 32, α_max = 1e-3, a critic at 3e-3,
    /// γ = 0.9, ε = 0.1, η in [1, 10], the team reward, normalized advantages, the critic's
    /// time feature, C-Net `[64]`, A-Net and critic `[128, 128]`.
    fn default() -> Self {
        Self {
            episodes_per_iteration: 32,
            actor_lr_max: 0.001,
            critic_lr: 0.003,
            gamma: 0.9,
            td_lambda: 0.0,
            epsilon: 0.1,
            eta_min: 1.0,
            eta_max: 10.0,
            critic_loss_smoothing: 0.9,
            target_update: 0.01,
            team_reward: true,
            normalize_advantage: true,
            l1_coefficient: 0.0,
            grad_clip_norm: 0.0,
            cnet_hidden: vec![64],
            anet_hidden: vec![128, 128],
            critic_hidden: vec![128, 128],
            agent_index: false,
            critic_time_feature: true,
            entropy_coefficient: 0.0,
            behaviour_weight_floor: 0.0,
        }
    }
}

impl ComaDialConfig {
    /// Checks every value; the error names the first bad one.
    pub fn validate(&self) -> Result<(), TrainError> {
        let c = self;
        if c.episodes_per_iteration == 0 {
            return Err(bad("coma_dial.episodes_per_iteration", "at least 1", 0));
        }
        for (field, v) in [
            ("coma_dial.actor_lr_max", c.actor_lr_max),
            ("coma_dial.critic_lr", c.critic_lr),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, "a finite number > 0", v));
            }
        }
        for (field, v) in [
            ("coma_dial.gamma", c.gamma),
            ("coma_dial.td_lambda", c.td_lambda),
            ("coma_dial.epsilon", c.epsilon),
            ("coma_dial.critic_loss_smoothing", c.critic_loss_smoothing),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(field, "in [0, 1]", v));
            }
        }
        if !(c.eta_min.is_finite() && c.eta_min >= 0.0) {
            return Err(bad("coma_dial.eta_min", "a finite number ≥ 0", c.eta_min));
        }
        if !(c.entropy_coefficient.is_finite() && c.entropy_coefficient >= 0.0) {
            return Err(bad(
                "coma_dial.entropy_coefficient",
                "a finite number ≥ 0",
                c.entropy_coefficient,
            ));
        }
        if !(0.0..=1.0).contains(&c.behaviour_weight_floor) {
            return Err(bad(
                "coma_dial.behaviour_weight_floor",
                "in [0, 1]",
                c.behaviour_weight_floor,
            ));
        }
        if !(c.eta_max.is_finite() && c.eta_max > c.eta_min) {
            return Err(bad(
                "coma_dial.eta_max",
                "a finite number > coma_dial.eta_min",
                c.eta_max,
            ));
        }
        if !(c.target_update > 0.0 && c.target_update <= 1.0) {
            return Err(bad("coma_dial.target_update", "in (0, 1]", c.target_update));
        }
        for (field, v) in [
            ("coma_dial.l1_coefficient", c.l1_coefficient),
            ("coma_dial.grad_clip_norm", c.grad_clip_norm),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, "a finite number ≥ 0", v));
            }
        }
        check_hidden("coma_dial.cnet_hidden", &c.cnet_hidden)?;
        check_hidden("coma_dial.anet_hidden", &c.anet_hidden)?;
        check_hidden("coma_dial.critic_hidden", &c.critic_hidden)
    }
}
