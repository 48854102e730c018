//! COMA-DIAL: a centralized counterfactual critic (COMA, Foerster et al., 2018) trains the
//! agents' policies, and the policy loss flows back through the discrete channel into the
//! senders' C-Nets, as in DIAL.
//!
//! One training iteration plays E parallel episodes of T = 25 steps on-policy and takes one
//! optimizer step for the critic and one for the agents:
//!
//! - messages as in DIAL ([`crate::comm`]): C-Net → unit (training mode) → the receivers'
//!   A-Nets at the next step (zeros at t = 0); the A-Net gives action logits, π = softmax;
//! - acting: the behaviour policy π_b = (1 − ε)π + ε/|U| (Eq. behaviour_policy); greedy argmax π
//!   in evaluation;
//! - the reward the critic learns: with `team_reward` (the presets) the team reward, the mean
//!   over agents of their rewards, as COMA assumes one global reward; otherwise each agent's own
//!   (they differ only in simple reference, where an agent's local reward is the other agent's
//!   distance to the landmark it sees, so its own moves would get no credit for it);
//! - the critic Q(s, u) in COMA's form: for acting agent a, input = the global state (the
//!   concatenation of every agent's physical observation: it holds what each agent does not see,
//!   e.g. the speaker's goal colour), a one-hot index among agents that share the critic, and
//!   the other acting agents' current actions (one-hot); output = one Q-value per action of a.
//!   Loss (Eq. action_critic_loss): mean (y_t − Q(s_t, u_t))² with y_t = r_t + γ Q⁻(s_{t+1},
//!   u_{t+1}) — the next joint action actually taken, Q⁻ the target critic — and y_{T−1} =
//!   r_{T−1} (the last step is terminal); with `td_lambda` = λ > 0 the TD(λ) return
//!   G_t = r_t + γ((1 − λ) Q⁻_{t+1} + λ G_{t+1}) instead. The target follows by the soft update
//!   θ⁻ ← τθ + (1 − τ)θ⁻ after every iteration;
//! - the counterfactual advantage (Eqs. action_advantage, action_advantage_v), from the critic
//!   before its update: A^a = Q(s, u) − Σ_{u'} π^a(u' | o^a) Q(s, (u'^a, u^{−a})), divided by
//!   its batch standard deviation when `normalize_advantage` (not in the paper; on by default);
//! - the actor loss (Eq. actor_loss): mean −A · (π/π_b) · ln π(u), the importance ratio π/π_b
//!   a constant weight (off-policy actor-critic), plus `l1_coefficient` · Σ|θ| over the A-Nets'
//!   weights — our reading of the paper's "+|θ|" (default 0: off);
//! - the actor learning-rate scaling (Eq. lr_scaling) on L̄, an exponential moving average of
//!   the critic loss (factor `critic_loss_smoothing`, initialized with the first loss):
//!   α = 0 when L̄ > η_max, α_max(1 − (L̄ − η_min)/(η_max − η_min)) in between, and α_max below
//!   η_min (the paper prints 1 there, a typo for α_max). The C-Nets share the actors' optimizer
//!   and α; with α = 0 the agents' step is skipped.
//!
//! One iteration, top to bottom in [`ComaDial`]'s `train_iteration`: seeding →
//! play → learning pass (`play_to_learn`: the A-Nets' logits of all steps in one graph, as in
//! [`crate::dial`]) → per acting role the critic's TD loss and the actor's loss (`role_losses`)
//! → critic step → actor step at the scaled learning rate → target update.
//!
//! # Members
//!
//! A [`ComaDial`] trains P ≥ 1 runs of one configuration, seeds apart, as one computation
//! (a single run is P = 1; the streams and the message path as in [`crate::dial`]): per
//! acting role, each member's critic inputs, TD targets (from its target critic),
//! counterfactual advantages (normalized over its own rows) and actor loss. Σ_p of the
//! members' critic losses takes one critic step; then each member's actor steps at its own
//! scaled learning rate α_p (from its own smoothed critic loss L̄_p), and a member at α_p = 0
//! does not step at all: its networks, its Adam moments and its step count stay
//! ([`PopulationOptimizer::step_members`]). Member p is, within rounding, the run of its seed
//! alone (tested).
//!
//! Where the networks start: the agents as DIAL's; each member's critic (and the target
//! critic, a copy) is drawn at the first iteration, on the device, after seeding it with the
//! member's `stream(seed, TRAIN_DEVICE, 0)` and drawing as many words as the member's
//! [`MemberRng`] has drawn in that iteration's play ([`MemberRng::drawn`]).

use std::path::Path;
use std::sync::Arc;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Distribution, Int, Tensor, TensorData};
use burn_comm::agents::{Mlp, MlpConfig};
use burn_comm::population::{MemberRng, PopulationMlp};
use burn_comm::{Mode, Unit};
use burn_comm_envs::{Delivery, EnvRng, EnvSpec};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{load_json, load_module, save_json, save_module};
use crate::comm::{
    Comm, LearningPass, MemberInput, Nets, PopulationAgents, Tape, no_custom_unit, with_values_of,
};
use crate::error::TrainError;
pub use crate::experiment::config::ComaDialConfig;
use crate::experiment::config::RunConfig;
use crate::experiment::env::TrainEnv;
use crate::host::{read_host, read_scalars};
use crate::members::{
    Members, amplitude_members, evaluation_streams, iteration_start, member_accessors,
    member_constructors, member_means, member_streams, same_but_seeds, train_streams,
};
use crate::optim::{PopulationAdamConfig, PopulationOptimizer};
use crate::optim::{load_member_optim, save_member_optim, set_population_optim};
use crate::roles::{Agents, Role, Roles, argmax};
use crate::seeding::{TRAIN_DEVICE, TRAIN_EPISODES};
use crate::stats::{EvalResult, IterationStats, team_mean};
use crate::target::soft_update;
use crate::trainer::PopulationTrainer;

/// The critics, one per acting role (shared by its members).
#[derive(Module, Debug)]
pub struct Critics {
    /// Per acting role, in role order: input → one Q-value per action.
    pub nets: Vec<Mlp>,
}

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

/// π_b = (1 − ε)π + ε/|U| of one agent's policy.
pub fn behaviour_policy(pi: &[f32], epsilon: f64) -> Vec<f32> {
    let u = pi.len() as f64;
    pi.iter()
        .map(|&p| ((1.0 - epsilon) * p as f64 + epsilon / u) as f32)
        .collect()
}

/// The counterfactual advantage of every row: Q(s, u)[u^a] − Σ_{u'} π(u') Q(s, ·)[u'].
///
/// # Shapes
/// - `q`, `pi`: `[rows, actions]`; `taken`: `[rows, 1]`; output: `[rows, 1]`
pub fn counterfactual_advantage(q: Tensor<2>, pi: Tensor<2>, taken: Tensor<2, Int>) -> Tensor<2> {
    let baseline = (pi * q.clone()).sum_dim(1);
    q.gather(1, taken) - baseline
}

/// TD targets per step: y_t = r_t + γ((1 − λ) q_{t+1} + λ y_{t+1}), y_{T−1} = r_{T−1}.
/// `rewards` and `target_q` are `[T][rows]`; `target_q[t]` is Q⁻(s_t, u_t) at the taken action.
pub fn td_targets(
    rewards: &[Vec<f32>],
    target_q: &[Vec<f32>],
    gamma: f64,
    lambda: f64,
) -> Vec<Vec<f32>> {
    let t_len = rewards.len();
    let mut y = vec![Vec::new(); t_len];
    for t in (0..t_len).rev() {
        y[t] = if t + 1 == t_len {
            rewards[t].clone()
        } else {
            rewards[t]
                .iter()
                .zip(&target_q[t + 1])
                .zip(&y[t + 1])
                .map(|((&r, &q), &g)| {
                    (r as f64 + gamma * ((1.0 - lambda) * q as f64 + lambda * g as f64)) as f32
                })
                .collect()
        };
    }
    y
}

/// Learned state beyond the modules and optimizers (`coma_state.json` in a checkpoint).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct ComaState {
    pub(crate) smoothed_critic_loss: Option<f64>,
}

/// The critic of acting role `r`: input = the global state (every agent's physical
/// observation), a one-hot index among the role's members (when shared) and the other acting
/// agents' actions (one-hot); output = one Q-value per action of `r`.
pub(crate) fn critic_config(spec: &EnvSpec, r: &Role, hp: &ComaDialConfig) -> MlpConfig {
    let state_size: usize = spec.obs_sizes.iter().sum();
    let others: usize = (0..spec.n_agents())
        .filter(|&b| spec.action_counts[b] > 1 && b != r.members[0])
        .map(|b| spec.action_counts[b])
        .sum();
    let index = if r.members.len() > 1 {
        r.members.len()
    } else {
        0
    };
    let time = usize::from(hp.critic_time_feature);
    MlpConfig::new(
        state_size + index + others + time,
        hp.critic_hidden.clone(),
        r.n_actions,
    )
}

/// What the critic of role `r` learns per step and row: with `team_reward`, its episode's team
/// reward (the mean over agents of the `[E, N]` `rewards`), otherwise each row's own reward
/// (`own`, per step in the role's row order).
pub(crate) fn critic_rewards(
    rewards: &[Vec<f32>],
    own: &[Vec<f32>],
    r: &Role,
    n: usize,
    team_reward: bool,
) -> Vec<Vec<f32>> {
    if !team_reward {
        return own.to_vec();
    }
    let k = r.members.len();
    rewards
        .iter()
        .map(|step| {
            step.chunks(n)
                .map(|ep| ep.iter().sum::<f32>() / n as f32)
                .flat_map(|team| std::iter::repeat_n(team, k))
                .collect()
        })
        .collect()
}

/// The critic inputs of acting role `r` for every step of `e` episodes with observations `obs`
/// (per step `[E, N, W]`) and joint actions `joint` (per step `[E, N]`): `[T·E·k, C]` rows
/// (step-major, then episode, then member; returned flat with C) of the global state, the
/// member index and the other acting agents' actions.
pub(crate) fn critic_rows(
    spec: &EnvSpec,
    r: &Role,
    obs: &[Vec<f32>],
    joint: &[Vec<usize>],
    e: usize,
    width: usize,
    time_feature: bool,
) -> (Vec<f32>, usize) {
    let n = spec.n_agents();
    let horizon = spec.episode_length as f32;
    let k = r.members.len();
    let one_hot = |i: usize, len: usize| (0..len).map(move |j| if i == j { 1.0 } else { 0.0 });
    let mut rows = Vec::new();
    let mut cols = 0;
    for (t, (obs, joint)) in obs.iter().zip(joint).enumerate() {
        for ep in 0..e {
            for (j, &a) in r.members.iter().enumerate() {
                let start = rows.len();
                for b in 0..n {
                    let o = (ep * n + b) * width;
                    rows.extend_from_slice(&obs[o..o + spec.obs_sizes[b]]);
                }
                if k > 1 {
                    rows.extend(one_hot(j, k));
                }
                for b in (0..n).filter(|&b| spec.action_counts[b] > 1 && b != a) {
                    rows.extend(one_hot(joint[ep * n + b], spec.action_counts[b]));
                }
                if time_feature {
                    rows.push((horizon - t as f32) / horizon);
                }
                cols = rows.len() - start;
            }
        }
    }
    (rows, cols.max(1))
}

/// The index of `u` ∈ [0, 1) in the cumulative distribution `p`.
pub(crate) fn sample(p: &[f32], u: f64) -> usize {
    let mut acc = 0.0f64;
    for (i, &pi) in p.iter().enumerate() {
        acc += pi as f64;
        if u < acc {
            return i;
        }
    }
    p.len() - 1
}

/// The critics of every member, one stacked MLP per acting role.
#[derive(Module, Debug)]
pub struct PopulationCritics {
    /// Per acting role, in role order.
    pub nets: Vec<PopulationMlp>,
}

impl PopulationCritics {
    fn from_members(members: &[Critics]) -> Self {
        let nets = (0..members[0].nets.len())
            .map(|r| {
                let m: Vec<Mlp> = members.iter().map(|c| c.nets[r].clone()).collect();
                PopulationMlp::from_members(&m)
            })
            .collect();
        Self { nets }
    }

    fn member(&self, p: usize) -> Critics {
        Critics {
            nets: self.nets.iter().map(|n| n.member(p)).collect(),
        }
    }
}

/// COMA-DIAL for P ≥ 1 runs of one configuration trained as one.
///
/// ```no_run
/// use burn_comm_train::{RunConfig, coma_dial::ComaDial, trainer::PopulationTrainer};
///
/// let device = burn_comm::device::default_cpu_device().autodiff();
/// let mut coma = ComaDial::new(RunConfig::preset("speaker-listener-coma")?, &device)?;
/// let stats = coma.train_iteration();
/// println!("critic loss {:?}", stats[0].critic_loss);
/// # Ok::<(), burn_comm_train::TrainError>(())
/// ```
pub struct ComaDial {
    configs: Vec<RunConfig>,
    hp: ComaDialConfig,
    roles: Roles,
    comm: Comm,
    templates: Vec<Agents>,
    agents: PopulationAgents,
    disc: burn_comm::Discretizer,
    /// The critics and target critics, once drawn (iteration 0) or loaded.
    critics: Option<(PopulationCritics, PopulationCritics)>,
    actor_optim: PopulationOptimizer,
    critic_optim: PopulationOptimizer,
    train_env: TrainEnv,
    eval_env: TrainEnv,
    smoothed_critic_loss: Vec<Option<f64>>,
    device: Device,
    iteration: usize,
    fresh: bool,
    /// A user's unit that draws its own noise (a single run): the device RNG is seeded with
    /// the run's device streams for it.
    own_noise: bool,
}

impl ComaDial {
    /// Whether the CLI can train `config`'s runs (else the reason).
    pub fn check(config: &RunConfig) -> Result<(), TrainError> {
        Self::check_tables(config)?;
        no_custom_unit(config)
    }

    fn check_tables(config: &RunConfig) -> Result<&ComaDialConfig, TrainError> {
        config.coma_dial().ok_or_else(|| {
            TrainError::Unsupported("a COMA-DIAL population needs a [coma_dial] table".into())
        })
    }

    member_constructors!(ComaDial);

    fn build(
        configs: Vec<RunConfig>,
        device: &Device,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        let hp = Self::check_tables(same_but_seeds(&configs)?)?.clone();
        let m = Members::new(configs, unit.as_ref(), (&hp).into(), device)?;
        if m.comm.delivery != Delivery::NextStep {
            return Err(TrainError::Unsupported(
                "COMA-DIAL is for the multi-step MPE experiments (next-step delivery); use DIAL \
                 for the matrix games"
                    .to_string(),
            ));
        }
        Ok(Self {
            disc: m.templates[0].disc.clone(),
            actor_optim: fresh_optim(&hp),
            critic_optim: fresh_optim(&hp),
            smoothed_critic_loss: vec![None; m.configs.len()],
            configs: m.configs,
            hp,
            roles: m.roles,
            comm: m.comm,
            templates: m.templates,
            agents: m.agents,
            critics: None,
            train_env: m.train_env,
            eval_env: m.eval_env,
            device: device.clone(),
            iteration: 0,
            fresh: true,
            own_noise: m.own_noise,
        })
    }

    /// Fresh (lazy) critics of one member.
    fn fresh_critics(&self) -> Critics {
        let spec = self.train_env.spec();
        Critics {
            nets: self
                .roles
                .acting()
                .map(|(_, r)| critic_config(spec, r, &self.hp).init(&self.device))
                .collect(),
        }
    }

    /// Each member's critics drawn at its first iteration: on the device, seeded
    /// with the member's `stream(seed, TRAIN_DEVICE, it)` and advanced past the `rngs[p]`'s
    /// draws of this iteration's play.
    fn draw_critics(&mut self, rngs: &[MemberRng], it: usize) {
        let seeds = member_streams(&self.configs, TRAIN_DEVICE, it);
        let members: Vec<Critics> = seeds
            .iter()
            .zip(rngs)
            .map(|(&seed, rng)| {
                self.device.seed(seed);
                if rng.drawn() > 0 {
                    let past: Tensor<1> =
                        Tensor::random([rng.drawn()], Distribution::Default, &self.device);
                    drop(past);
                }
                let critics = self.fresh_critics();
                let _drawn = critics.valid();
                critics
            })
            .collect();
        let online = PopulationCritics::from_members(&members);
        let target = online.clone();
        self.critics = Some((online, target));
    }

    /// Member `p`'s networks, as one run's networks.
    pub fn member_agents(&self, p: usize) -> Agents {
        self.agents.member(p, &self.templates[p])
    }

    /// Member p's smoothed critic loss and α of Eq. lr_scaling after this iteration's loss.
    fn scaled_lr(&mut self, p: usize, critic_loss: f32) -> f64 {
        let hp = &self.hp;
        let smoothed = match self.smoothed_critic_loss[p] {
            Some(s) => {
                hp.critic_loss_smoothing * s + (1.0 - hp.critic_loss_smoothing) * critic_loss as f64
            }
            None => critic_loss as f64,
        };
        self.smoothed_critic_loss[p] = Some(smoothed);
        scaled_actor_lr(smoothed, hp.actor_lr_max, hp.eta_min, hp.eta_max)
    }

    /// The critic's and the actor's losses of acting role `role` (`slot`-th) for every
    /// member, `[P]` each.
    fn role_losses(
        &self,
        slot: usize,
        role: &Role,
        played: &Played,
        critics: &PopulationCritics,
        target: &PopulationCritics,
    ) -> RoleLosses {
        let trace = &played.roles[slot];
        let batch = self.member_batch(role, played, trace);
        let (q, critic, critic_halves) = self.critic_losses(slot, &batch, critics, target);
        let (n_members, rows) = (self.configs.len(), batch.rows);
        let q = q.detach();
        let spread = (q.clone().max_dim(2) - q.clone().min_dim(2)).reshape([n_members, rows]);
        let q_spread = member_means(spread);
        let actor = self.actor_losses(trace, q, batch);
        RoleLosses {
            critic,
            actor,
            critic_halves,
            q_spread,
        }
    }

    /// Each member's host data for `role`'s critic and actor: critic inputs, rewards, taken
    /// actions and behaviour weights, member-major.
    fn member_batch(&self, role: &Role, played: &Played, trace: &RoleTrace) -> MemberBatch {
        let n_members = self.configs.len();
        let (n, width) = (self.roles.n_agents, self.train_env.obs_width());
        let e = played.returns.len() / n / n_members;
        let k = role.members.len();
        let steps = played.obs.len();
        let rows = steps * e * k;
        let (mut x, mut rewards, mut taken, mut ratio) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut cols = 1;
        let floor = self.hp.behaviour_weight_floor as f32;
        let (obs_span, joint_span, row_span) = (e * n * width, e * n, e * k);
        let part = |v: &[Vec<f32>], p: usize, span: usize| -> Vec<Vec<f32>> {
            v.iter()
                .map(|o| o[p * span..(p + 1) * span].to_vec())
                .collect()
        };
        for p in 0..n_members {
            let joint: Vec<Vec<usize>> = played
                .joint
                .iter()
                .map(|j| j[p * joint_span..(p + 1) * joint_span].to_vec())
                .collect();
            let (rows_p, c) = critic_rows(
                self.train_env.spec(),
                role,
                &part(&played.obs, p, obs_span),
                &joint,
                e,
                width,
                self.hp.critic_time_feature,
            );
            x.extend(rows_p);
            cols = c;
            let team = part(&played.rewards, p, joint_span);
            let own = part(&trace.rewards, p, row_span);
            rewards.push(critic_rewards(&team, &own, role, n, self.hp.team_reward));
            for t in 0..steps {
                let span = p * row_span..(p + 1) * row_span;
                taken.extend(trace.actions[t][span.clone()].iter().map(|&a| a as i64));
                ratio.extend(
                    trace.ratio[t][span]
                        .iter()
                        .map(|&w| if floor > 0.0 { w.max(floor) } else { w }),
                );
            }
        }
        let d = &self.device;
        MemberBatch {
            x: Tensor::<3>::from_data(TensorData::new(x, [n_members, rows, cols]), d),
            taken: Tensor::<3, Int>::from_data(TensorData::new(taken, [n_members, rows, 1]), d),
            rewards,
            ratio,
            rows,
            steps,
        }
    }

    /// Each member's Q(s, ·), its critic's TD loss mean (y − Q(s, u))² with y from its target
    /// critic, and the loss over the first and second half of the steps.
    ///
    /// # Shapes
    /// - Q: `[P, rows, A]`; the losses: `[P]`.
    fn critic_losses(
        &self,
        slot: usize,
        batch: &MemberBatch,
        critics: &PopulationCritics,
        target: &PopulationCritics,
    ) -> (Tensor<3>, Tensor<1>, Option<(Tensor<1>, Tensor<1>)>) {
        let (n_members, rows, steps) = (self.configs.len(), batch.rows, batch.steps);
        let taken = &batch.taken;
        let q = critics.nets[slot].forward(batch.x.clone());
        let q_target = read_host(
            target.nets[slot]
                .forward(batch.x.clone())
                .gather(2, taken.clone()),
        );
        let mut y = Vec::with_capacity(n_members * rows);
        for (p, rewards) in batch.rewards.iter().enumerate() {
            let target_q: Vec<Vec<f32>> = q_target[p * rows..(p + 1) * rows]
                .chunks(rewards[0].len())
                .map(<[f32]>::to_vec)
                .collect();
            let y_p = td_targets(rewards, &target_q, self.hp.gamma, self.hp.td_lambda);
            y.extend(y_p.into_iter().flatten());
        }
        let y = Tensor::<3>::from_data(TensorData::new(y, [n_members, rows, 1]), &self.device);
        let squared = (q.clone().gather(2, taken.clone()) - y)
            .powi_scalar(2)
            .reshape([n_members, rows]);
        let halves = (steps >= 2).then(|| {
            let split = steps / 2 * (rows / steps);
            let d = squared.clone().detach();
            (
                member_means(d.clone().slice([0..n_members, 0..split])),
                member_means(d.slice([0..n_members, split..rows])),
            )
        });
        (q, member_means(squared), halves)
    }

    /// Each member's actor loss mean −A · (π/π_b) · ln π(u), A normalized over its rows, minus
    /// β · H(π) with an entropy bonus.
    ///
    /// # Shapes
    /// - `q`: `[P, rows, A]` (detached); output: `[P]`.
    fn actor_losses(&self, trace: &RoleTrace, q: Tensor<3>, batch: MemberBatch) -> Tensor<1> {
        let (n_members, rows) = (self.configs.len(), batch.rows);
        let logits = trace.logits.clone();
        let pi = softmax(logits.clone().detach(), 2);
        let baseline = (pi * q.clone()).sum_dim(2);
        let mut advantage =
            (q.gather(2, batch.taken.clone()) - baseline).reshape([n_members, rows]);
        if self.hp.normalize_advantage {
            let mean = member_means(advantage.clone()).reshape([n_members, 1]);
            let centered = advantage.clone() - mean;
            let std = member_means(centered.powi_scalar(2))
                .sqrt()
                .add_scalar(1e-8)
                .reshape([n_members, 1]);
            advantage = advantage / std;
        }
        let ratio = Tensor::<2>::from_data(
            TensorData::new(batch.ratio, [n_members, rows]),
            &self.device,
        );
        let log_pi = log_softmax(logits, 2);
        let log_pi_taken = log_pi
            .clone()
            .gather(2, batch.taken)
            .reshape([n_members, rows]);
        let mut actor = member_means(advantage * ratio * log_pi_taken).neg();
        if self.hp.entropy_coefficient > 0.0 {
            let h = (log_pi.clone().exp() * log_pi).sum_dim(2).neg();
            let entropy = h.reshape([n_members, rows]);
            actor = actor - member_means(entropy) * self.hp.entropy_coefficient;
        }
        actor
    }

    /// The critics' and the actors' losses of every member summed over the acting roles (the
    /// actors' with the L1 penalty), `[P]` each, and the statistics to read (`[P]` each): both
    /// losses, the communication amplitude, the Q spread and, for episodes of more than one
    /// step, the critic loss of the first and the second half of the steps.
    fn summed_losses(
        &self,
        played: &Played,
        critics: &PopulationCritics,
        target_valid: &PopulationCritics,
    ) -> (Tensor<1>, Tensor<1>, Vec<Tensor<1>>) {
        let losses: Vec<RoleLosses> = self
            .roles
            .acting()
            .enumerate()
            .map(|(slot, (_, role))| self.role_losses(slot, role, played, critics, target_valid))
            .collect();
        let halves: Option<Vec<(Tensor<1>, Tensor<1>)>> =
            losses.iter().map(|l| l.critic_halves.clone()).collect();
        let n_roles = losses.len();
        let q_spread = sum(losses.iter().map(|l| l.q_spread.clone()).collect()) / n_roles as f32;
        let (critic_losses, actor_losses): (Vec<_>, Vec<_>) =
            losses.into_iter().map(|l| (l.critic, l.actor)).unzip();
        let critic_loss = sum(critic_losses);
        let mut actor_loss = sum(actor_losses);
        if self.hp.l1_coefficient > 0.0 {
            actor_loss = actor_loss + l1_members(&self.agents) * self.hp.l1_coefficient;
        }
        let n = self.configs.len();
        let mut stats = vec![
            critic_loss.clone().detach(),
            actor_loss.clone().detach(),
            amplitude_members(played.logits.clone(), n, &self.device),
            q_spread,
        ];
        if let Some(halves) = halves {
            let (early, late): (Vec<_>, Vec<_>) = halves.into_iter().unzip();
            stats.push(sum(early));
            stats.push(sum(late));
        }
        (critic_loss, actor_loss, stats)
    }
}

/// Each member's statistics of an iteration from the read `[critic loss; actor loss; amplitude;
/// Q spread; (critic loss early; late)]` (P each), the members' α and the `[P · E, N]` returns.
fn member_stats(
    stats: &[f32],
    alphas: &[f64],
    returns: &[f32],
    n_agents: usize,
) -> Vec<IterationStats> {
    let n = alphas.len();
    let per_member = returns.len() / n;
    let field = |i: usize, p: usize| stats.get(i * n + p).copied();
    (0..n)
        .map(|p| IterationStats {
            loss: stats[n + p],
            team_return: team_mean(&returns[p * per_member..(p + 1) * per_member], n_agents),
            comm_amplitude: stats[2 * n + p],
            critic_loss: Some(stats[p]),
            actor_lr: Some(alphas[p] as f32),
            critic_loss_early: field(4, p),
            critic_loss_late: field(5, p),
            q_spread: Some(stats[3 * n + p]),
        })
        .collect()
}

/// A role's host data for every member over a played batch.
struct MemberBatch {
    /// The critic's input rows, `[P, rows, cols]`.
    x: Tensor<3>,
    /// The action each row took, `[P, rows, 1]`.
    taken: Tensor<3, Int>,
    /// Per member, per step, per episode: the reward its critic learns from.
    rewards: Vec<Vec<Vec<f32>>>,
    /// The behaviour weights π/π_b (floored where configured), member-major, `P · rows`.
    ratio: Vec<f32>,
    /// T · E · (the role's agents).
    rows: usize,
    /// T.
    steps: usize,
}

impl PopulationTrainer for ComaDial {
    member_accessors!();

    fn train_iteration(&mut self) -> Vec<IterationStats> {
        // ---- the unit at this iteration, its learning pass; each member's streams ----
        let it = self.iteration;
        let steps = self.train_env.spec().episode_length;
        let own_noise = (self.own_noise, &self.device);
        let nets = (&self.comm, &self.disc, steps);
        let (disc, pass) = iteration_start(&self.configs, own_noise, nets, it);
        (self.disc, self.fresh) = (disc, false);
        let (mut rngs, mut explore) = train_streams(&self.configs, it);
        // ---- play: without a graph where the learning pass replays it ----
        let played = self.play_to_learn(it, pass, &mut rngs, &mut explore);
        if self.critics.is_none() {
            self.draw_critics(&rngs, it);
        }
        let (critics, target) = self.critics.take().expect("drawn above");
        let target_valid = target.valid();
        // ---- losses, each member's summed over the acting roles ----
        let (critic_loss, actor_loss, stats) = self.summed_losses(&played, &critics, &target_valid);
        let n = self.configs.len();
        // ---- critic step ----
        let grads = GradientsParams::from_grads(critic_loss.sum().backward(), &critics);
        let lrs = vec![self.hp.critic_lr; n];
        let critics = self.critic_optim.step(&lrs, critics, grads);
        let stats = read_scalars(stats);
        // ---- actor step: member p at its own α_p, not at all at α_p = 0 ----
        let alphas: Vec<f64> = (0..n).map(|p| self.scaled_lr(p, stats[p])).collect();
        let grads = GradientsParams::from_grads(actor_loss.sum().backward(), &self.agents);
        let lrs: Vec<Option<f64>> = alphas.iter().map(|&a| (a > 0.0).then_some(a)).collect();
        let agents = self.agents.clone();
        self.agents = self.actor_optim.step_members(&lrs, agents, grads);
        // ---- target update ----
        let target = soft_update(target, &critics, self.hp.target_update);
        self.critics = Some((critics, target));
        self.iteration += 1;
        member_stats(&stats, &alphas, &played.returns, self.roles.n_agents)
    }

    fn evaluate(&mut self) -> Vec<EvalResult> {
        let fresh = (self.templates.as_slice(), std::mem::take(&mut self.fresh));
        let noise = (self.own_noise, &self.device);
        let (mut rngs, episode_seeds) =
            evaluation_streams(&self.configs, fresh, noise, self.iteration);
        let agents = self.agents.valid();
        let nets = Nets::of(&self.roles, &self.comm, &agents, &self.disc);
        let played = play(
            &nets,
            (&mut self.eval_env, &episode_seeds),
            (Mode::Eval, None),
            (&mut rngs, false),
        );
        let n = self.configs.len();
        let amplitudes = read_host(amplitude_members(played.logits, n, &self.device));
        let per_member = played.returns.len() / n;
        (0..n)
            .map(|p| {
                let (entropy, rows) = played.roles.iter().fold((0.0, 0), |(h, r), t| {
                    let rows_p = t.actions.iter().map(|a| a.len() / n).sum::<usize>();
                    (h + t.entropy_sum[p], r + rows_p)
                });
                let greedy = played
                    .roles
                    .iter()
                    .zip(self.roles.acting())
                    .map(|(t, (_, r))| {
                        let mut counts = vec![0usize; r.n_actions];
                        for step in &t.actions {
                            let span = step.len() / n;
                            step[p * span..(p + 1) * span]
                                .iter()
                                .for_each(|&a| counts[a] += 1);
                        }
                        let total = counts.iter().sum::<usize>().max(1) as f32;
                        counts.into_iter().map(|c| c as f32 / total).collect()
                    })
                    .collect();
                let returns = &played.returns[p * per_member..(p + 1) * per_member];
                EvalResult::from_returns(returns, self.roles.n_agents, amplitudes[p])
                    .with_policy((entropy / rows.max(1) as f64) as f32, greedy)
            })
            .collect()
    }

    /// Member `member`'s files as one run's (`agents.bpk`, `critic.bpk`,
    /// `target_critic.bpk`, `actor_optimizer.bpk`, `critic_optimizer.bpk`, `coma_state.json`).
    fn save(&self, member: usize, dir: &Path) -> Result<(), TrainError> {
        let agents = self.member_agents(member);
        save_module(&agents, dir, "agents.bpk")?;
        let (online, target) = self.critics.as_ref().ok_or_else(|| {
            TrainError::Unsupported("a checkpoint before the first iteration".into())
        })?;
        let critics = online.member(member);
        save_module(&critics, dir, "critic.bpk")?;
        // The target shares the critic's ids, as a clone does.
        let target = with_values_of(critics.clone(), &target.member(member));
        save_module(&target, dir, "target_critic.bpk")?;
        let (agents_file, critic_file) = (dir.join("agents.bpk"), dir.join("critic.bpk"));
        save_member_optim(
            &self.actor_optim,
            &self.agents,
            &agents,
            member,
            &agents_file,
            dir,
            "actor_optimizer.bpk",
        )?;
        save_member_optim(
            &self.critic_optim,
            online,
            &critics,
            member,
            &critic_file,
            dir,
            "critic_optimizer.bpk",
        )?;
        let state = ComaState {
            smoothed_critic_loss: self.smoothed_critic_loss[member],
        };
        save_json(&state, dir, "coma_state.json")
    }

    fn load(&mut self, dirs: &[&Path], iteration: usize) -> Result<(), TrainError> {
        let (mut agents, mut critics, mut targets) = (Vec::new(), Vec::new(), Vec::new());
        let (mut actor_moments, mut critic_moments) = (Vec::new(), Vec::new());
        for (p, dir) in dirs.iter().enumerate() {
            let a = load_module(self.templates[p].clone(), dir, "agents.bpk")?;
            let c = load_module(self.fresh_critics(), dir, "critic.bpk")?;
            targets.push(load_module(self.fresh_critics(), dir, "target_critic.bpk")?);
            let rule = self.actor_optim.rule();
            actor_moments.push(load_member_optim(&a, rule, dir, "actor_optimizer.bpk")?);
            critic_moments.push(load_member_optim(&c, rule, dir, "critic_optimizer.bpk")?);
            let state: ComaState = load_json(dir, "coma_state.json")?;
            self.smoothed_critic_loss[p] = state.smoothed_critic_loss;
            agents.push(a);
            critics.push(c);
        }
        self.agents = PopulationAgents::from_members(&agents)?;
        let online = PopulationCritics::from_members(&critics);
        let target = with_values_of(online.clone(), &PopulationCritics::from_members(&targets));
        self.actor_optim = fresh_optim(&self.hp);
        self.critic_optim = fresh_optim(&self.hp);
        set_population_optim(&mut self.actor_optim, &self.agents, &actor_moments);
        set_population_optim(&mut self.critic_optim, &online, &critic_moments);
        self.critics = Some((online, target));
        self.iteration = iteration;
        self.fresh = false;
        Ok(())
    }
}

fn fresh_optim(hp: &ComaDialConfig) -> PopulationOptimizer {
    let clip = (hp.grad_clip_norm > 0.0).then_some(hp.grad_clip_norm as f32);
    PopulationAdamConfig::new().with_grad_clip_norm(clip).init()
}

/// One acting role's record of a played batch, every member's rows (member-major, then
/// step-major: `[P, T · E · k]`).
struct RoleTrace {
    /// The A-Nets' action logits of every row, `[P, rows, A]` (in the graph once it is the
    /// learning pass).
    logits: Tensor<3>,
    /// Per step: the logits of that step (while playing).
    step_logits: Vec<Tensor<3>>,
    /// Per step: the taken action of every row.
    actions: Vec<Vec<usize>>,
    /// Per step: π(u)/π_b(u) of every row.
    ratio: Vec<Vec<f32>>,
    /// Per step: every row's reward.
    rewards: Vec<Vec<f32>>,
    /// Per member: Σ of the policy's entropy over its steps and rows (greedy plays only).
    entropy_sum: Vec<f64>,
}

struct RoleLosses {
    critic: Tensor<1>,
    actor: Tensor<1>,
    critic_halves: Option<(Tensor<1>, Tensor<1>)>,
    q_spread: Tensor<1>,
}

struct Played {
    roles: Vec<RoleTrace>,
    /// Per step: the `[P · E, N, W]` observations acted on.
    obs: Vec<Vec<f32>>,
    /// Per step: `[P · E, N]` actions.
    joint: Vec<Vec<usize>>,
    /// Per step: `[P · E, N]` rewards.
    rewards: Vec<Vec<f32>>,
    /// `[P · E, N]` returns.
    returns: Vec<f32>,
    /// Per step and sending role: `[P, E · k, bits]` unit inputs.
    logits: Vec<Tensor<3>>,
    /// Per role: every step's inputs, `[P, T · E · k, ..]`.
    inputs: Vec<MemberInput>,
    /// The draws of every step, where kept for the learning pass.
    tape: Option<Tape>,
}

/// ε and each member's exploration stream (None: greedy).
type Explore<'a> = Option<(f64, &'a mut [EnvRng])>;

impl ComaDial {
    /// Iteration `it`'s training play, its A-Net logits in the graph through `pass`.
    fn play_to_learn(
        &mut self,
        it: usize,
        pass: LearningPass,
        rngs: &mut [MemberRng],
        explore: &mut [EnvRng],
    ) -> Played {
        // The networks without autodiff only where the play runs on them.
        let valid;
        let agents = match pass {
            LearningPass::StepByStep => &self.agents,
            LearningPass::OverSteps => {
                valid = self.agents.valid();
                &valid
            }
        };
        let nets = Nets::of(&self.roles, &self.comm, agents, &self.disc);
        let episode_seeds = member_streams(&self.configs, TRAIN_EPISODES, it);
        let mut played = play(
            &nets,
            (&mut self.train_env, &episode_seeds),
            (Mode::Train, Some((self.hp.epsilon, explore))),
            (rngs, pass == LearningPass::OverSteps),
        );
        if let Some(tape) = played.tape.take() {
            // The learning pass over all steps: the play's draws replayed in one graph.
            let nets = nets.with(&self.agents);
            let steps = played.obs.len();
            let mut draws = tape.over_steps(self.configs.len());
            let inputs = (played.inputs.as_slice(), steps);
            let (outputs, _) = nets.pass(inputs, Mode::Train, &mut draws);
            for (trace, (g, _)) in played.roles.iter_mut().zip(self.roles.acting()) {
                trace.logits = outputs[g].clone().expect("acting roles have an A-Net");
            }
        }
        played
    }
}

/// Plays one batch of every member on-policy with `nets` (member p's draws from `rngs[p]`, onto
/// a tape where `record`, and its exploration stream).
fn play(
    nets: &Nets<'_>,
    (env, episode_seeds): (&mut TrainEnv, &[u64]),
    (mode, mut explore): (Mode, Explore<'_>),
    (rngs, record): (&mut [MemberRng], bool),
) -> Played {
    let roles = nets.roles;
    let (pe, n, width) = (env.n_episodes(), roles.n_agents, env.obs_width());
    let p = episode_seeds.len();
    let mut obs = env.reset_members(episode_seeds).to_vec();
    let mut in_flight = nets.comm.in_flight(pe);
    let mut played = Played::new(roles, p, pe * n, nets.comm.device());
    let mut tape = record.then(Tape::default);
    let mut inputs: Vec<Vec<MemberInput>> = roles.all.iter().map(|_| Vec::new()).collect();
    for _t in 0..env.spec().episode_length {
        let into = (&mut *rngs, tape.as_mut());
        let logits = &mut played.logits;
        let mut step = nets.step((&obs, pe, width), &mut in_flight, mode, into, logits);
        let mut joint = vec![0usize; pe * n];
        for (trace, (g, r)) in played.roles.iter_mut().zip(roles.acting()) {
            let logits = step.outputs[g].take().expect("acting roles have an A-Net");
            sample_actions(r, logits, &mut joint, n, &mut explore, trace);
        }
        let env_step = env.step(&joint);
        for (trace, (_, r)) in played.roles.iter_mut().zip(roles.acting()) {
            trace.rewards.push(r.rows_of(env_step.rewards, n));
        }
        played.rewards.push(env_step.rewards.to_vec());
        for (ret, &rew) in played.returns.iter_mut().zip(env_step.rewards) {
            *ret += rew;
        }
        let next = env_step.observations.to_vec();
        played.obs.push(std::mem::replace(&mut obs, next));
        played.joint.push(joint);
        for (all, x) in inputs.iter_mut().zip(step.inputs) {
            all.push(x);
        }
    }
    // A play kept for the learning pass gets its logits from that pass.
    for trace in played.roles.iter_mut().filter(|_| tape.is_none()) {
        trace.logits = Tensor::cat(std::mem::take(&mut trace.step_logits), 1);
    }
    played.inputs = inputs.into_iter().map(MemberInput::cat_steps).collect();
    played.tape = tape;
    played
}

impl Played {
    /// An empty record of `p` members' play, with `returns` (P · E · N) zeroed returns.
    fn new(roles: &Roles, p: usize, returns: usize, device: &Device) -> Self {
        Played {
            roles: roles
                .acting()
                .map(|_| RoleTrace {
                    logits: Tensor::zeros([p, 0, 1], device),
                    step_logits: Vec::new(),
                    actions: Vec::new(),
                    ratio: Vec::new(),
                    rewards: Vec::new(),
                    entropy_sum: vec![0.0; p],
                })
                .collect(),
            obs: Vec::new(),
            joint: Vec::new(),
            rewards: Vec::new(),
            returns: vec![0.0; returns],
            logits: Vec::new(),
            inputs: Vec::new(),
            tape: None,
        }
    }
}

/// Samples the actions of every member's rows of role `r` from π_b (greedy argmax π in
/// evaluation), recording what the losses need (member p samples from its own stream).
///
/// # Shapes
/// - `logits`: `[P, E·k, actions]`; `joint`: `[P·E·N]`
fn sample_actions(
    r: &Role,
    logits: Tensor<3>,
    joint: &mut [usize],
    n: usize,
    explore: &mut Explore<'_>,
    trace: &mut RoleTrace,
) {
    let [_, rows, n_actions] = logits.dims();
    let pi_host = read_host(softmax(logits.clone().detach(), 2));
    let (mut actions, mut ratio) = (Vec::with_capacity(pi_host.len() / n_actions), Vec::new());
    for (row, probs) in pi_host.chunks(n_actions).enumerate() {
        let member = row / rows;
        if explore.is_none() {
            trace.entropy_sum[member] -= probs
                .iter()
                .filter(|&&q| q > 0.0)
                .map(|&q| q as f64 * (q as f64).ln())
                .sum::<f64>();
        }
        let a = match explore.as_mut() {
            Some((eps, rngs)) => {
                let pb = behaviour_policy(probs, *eps);
                let a = sample(&pb, rngs[member].uniform());
                ratio.push(probs[a] / pb[a]);
                a
            }
            None => argmax(probs),
        };
        joint[r.slot_of_row(row, n)] = a;
        actions.push(a);
    }
    if explore.is_some() {
        trace.ratio.push(ratio);
    }
    trace.step_logits.push(logits);
    trace.actions.push(actions);
}

fn sum(losses: Vec<Tensor<1>>) -> Tensor<1> {
    losses
        .into_iter()
        .reduce(|a, b| a + b)
        .expect("at least one acting role")
}

/// Each member's Σ|θ| over its A-Nets' parameters, `[P]`.
fn l1_members(agents: &PopulationAgents) -> Tensor<1> {
    use burn::module::{ModuleVisitor, Param};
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
    for role in &agents.roles {
        if let Some(anet) = &role.anet {
            anet.visit(&mut abs);
        }
    }
    abs.0.expect("acting roles have parameters")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;

    #[test]
    fn the_actor_learning_rate_follows_the_three_regimes() {
        let lr = |l| scaled_actor_lr(l, 1e-3, 1.0, 10.0);
        assert_eq!(lr(10.5), 0.0, "above η_max: frozen");
        assert_eq!(
            lr(0.5),
            1e-3,
            "below η_min: α_max (the paper's '1' is a typo)"
        );
        assert!((lr(5.5) - 0.5e-3).abs() < 1e-12, "half way: half of α_max");
        assert!(
            (lr(10.0) - 0.0).abs() < 1e-12 && (lr(1.0) - 1e-3).abs() < 1e-12,
            "boundaries"
        );
    }

    #[test]
    fn the_behaviour_policy_sums_to_one_and_mixes_in_epsilon() {
        let pb = behaviour_policy(&[0.7, 0.2, 0.1, 0.0, 0.0], 0.1);
        assert!((pb.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!((pb[0] - (0.9 * 0.7 + 0.02)).abs() < 1e-6);
        assert!((pb[4] - 0.02).abs() < 1e-7, "every action keeps ε/|U|");
        assert_eq!(sample(&pb, 0.0), 0);
        assert_eq!(sample(&pb, 0.999_999), 4);
    }

    #[test]
    fn the_advantage_matches_a_hand_computed_example_and_a_naive_loop() {
        let d = device();
        // Q = [1, 2, 4], π = [0.5, 0.25, 0.25], taken 2: A = 4 − (0.5 + 0.5 + 1) = 2.
        let q = Tensor::<2>::from_floats([[1.0, 2.0, 4.0]], &d);
        let pi = Tensor::<2>::from_floats([[0.5, 0.25, 0.25]], &d);
        let taken = Tensor::<2, Int>::from_data(TensorData::new(vec![2i64], [1, 1]), &d);
        let a = counterfactual_advantage(q, pi, taken).into_scalar::<f32>();
        assert_eq!(a, 2.0);
        let mut rng = EnvRng::new(9);
        let (rows, actions) = (7, 5);
        let qv: Vec<f32> = (0..rows * actions)
            .map(|_| rng.uniform_range(-3.0, 3.0) as f32)
            .collect();
        let mut pv: Vec<f32> = (0..rows * actions).map(|_| rng.uniform() as f32).collect();
        for row in pv.chunks_mut(actions) {
            let s: f32 = row.iter().sum();
            row.iter_mut().for_each(|p| *p /= s);
        }
        let tv: Vec<i64> = (0..rows).map(|_| rng.below(actions) as i64).collect();
        let got = counterfactual_advantage(
            Tensor::from_data(TensorData::new(qv.clone(), [rows, actions]), &d),
            Tensor::from_data(TensorData::new(pv.clone(), [rows, actions]), &d),
            Tensor::from_data(TensorData::new(tv.clone(), [rows, 1]), &d),
        )
        .into_data()
        .try_into_vec_as::<f32>()
        .unwrap();
        for r in 0..rows {
            let mut baseline = 0.0;
            for u in 0..actions {
                baseline += pv[r * actions + u] * qv[r * actions + u];
            }
            let want = qv[r * actions + tv[r] as usize] - baseline;
            assert!(
                (got[r] - want).abs() < 1e-5,
                "row {r}: {} vs {want}",
                got[r]
            );
        }
    }

    #[test]
    fn td_targets_bootstrap_from_the_next_taken_action_and_stop_at_the_end() {
        let rewards = vec![vec![1.0, 0.0], vec![2.0, 1.0], vec![3.0, -1.0]];
        let q = vec![vec![9.0, 9.0], vec![10.0, 20.0], vec![30.0, 40.0]];
        let y = td_targets(&rewards, &q, 0.5, 0.0);
        assert_eq!(y[2], vec![3.0, -1.0], "terminal: the reward alone");
        assert_eq!(y[1], vec![2.0 + 0.5 * 30.0, 1.0 + 0.5 * 40.0]);
        assert_eq!(y[0], vec![1.0 + 0.5 * 10.0, 0.5 * 20.0]);
        // λ = 1: the discounted Monte-Carlo return.
        let mc = td_targets(&rewards, &q, 0.5, 1.0);
        assert_eq!(
            mc[0],
            vec![1.0 + 0.5 * (2.0 + 0.5 * 3.0), 0.5 * (1.0 - 0.5 * 1.0)]
        );
    }

    /// A speaker-listener COMA-DIAL trainer at E = 4 with `edit` applied to its
    /// hyperparameters.
    fn speaker_listener(edit: impl Fn(&mut ComaDialConfig)) -> ComaDial {
        let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
        config.set_episodes_per_iteration(4);
        edit(config.coma_dial_mut().unwrap());
        ComaDial::new(config, &device()).unwrap()
    }

    /// One iteration's statistics of a population of one.
    fn step(coma: &mut ComaDial) -> IterationStats {
        coma.train_iteration()[0]
    }

    #[test]
    fn the_time_feature_widens_the_critic_input_by_one_and_trains() {
        let _turn = burn_comm::device::rng_lock();
        let mut coma = speaker_listener(|hp| hp.critic_time_feature = true);
        let (_, role) = coma.roles.acting().next().unwrap();
        let spec = coma.train_env.spec();
        let mut off = coma.hp.clone();
        off.critic_time_feature = false;
        assert_eq!(
            critic_config(spec, role, &coma.hp).d_input,
            critic_config(spec, role, &off).d_input + 1
        );
        assert!(step(&mut coma).critic_loss.unwrap().is_finite());
    }

    #[test]
    fn the_entropy_bonus_lowers_the_actor_loss_by_beta_times_the_policy_entropy() {
        let _turn = burn_comm::device::rng_lock();
        // The same seed plays the same batch: the losses differ by β · mean H(π) of the one
        // acting role (the listener, 5 actions), so 0 < H ≤ ln 5.
        let beta = 0.1;
        let plain = step(&mut speaker_listener(|_| {})).loss;
        let bonus = step(&mut speaker_listener(|hp| hp.entropy_coefficient = beta)).loss;
        let entropy = (plain - bonus) as f64 / beta;
        assert!(
            entropy > 0.0 && entropy <= 5f64.ln() + 1e-4,
            "H = {entropy}"
        );
    }

    #[test]
    fn a_behaviour_weight_floor_changes_the_actor_loss_and_off_it_does_not() {
        let _turn = burn_comm::device::rng_lock();
        let plain = step(&mut speaker_listener(|_| {})).loss;
        let zero = step(&mut speaker_listener(|hp| hp.behaviour_weight_floor = 0.0)).loss;
        assert_eq!(plain, zero);
        let floored = step(&mut speaker_listener(|hp| hp.behaviour_weight_floor = 1.0)).loss;
        assert!(floored.is_finite() && floored != plain);
    }

    #[test]
    fn the_listeners_actor_loss_reaches_the_speakers_c_net() {
        let _turn = burn_comm::device::rng_lock();
        let d = device();
        let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
        config.set_episodes_per_iteration(4);
        let mut coma = ComaDial::new(config, &d).unwrap();
        let before = coma.member_agents(0).roles[0].cnet.clone().unwrap();
        // α > 0 needs a small critic loss; one step at α_max shows the C-Net moving.
        coma.smoothed_critic_loss = vec![Some(0.0)];
        coma.hp.critic_loss_smoothing = 1.0;
        let s = step(&mut coma);
        assert_eq!(s.actor_lr, Some(1e-3));
        let after = coma.member_agents(0).roles[0].cnet.clone().unwrap();
        assert_ne!(
            flat_params(&before),
            flat_params(&after),
            "the speaker's C-Net learns from the listener's actor loss"
        );
    }

    #[test]
    fn the_actor_unfreezes_within_100_iterations_with_the_defaults() {
        let _turn = burn_comm::device::rng_lock();
        let d = device();
        let mut coma =
            ComaDial::new(RunConfig::preset("speaker-listener-coma").unwrap(), &d).unwrap();
        let alpha = (0..100)
            .map(|_| step(&mut coma).actor_lr.unwrap())
            .fold(0.0f32, f32::max);
        assert!(
            alpha > 0.0,
            "α stayed 0 (critic loss {:?})",
            coma.smoothed_critic_loss[0]
        );
    }

    /// The learning pass over all steps against the step-by-step graph, on each CPU backend:
    /// simple reference (two agents sharing their networks, talking both ways, 25 steps) with
    /// GS's noise, a per-bit channel and the entropy bonus, three members.
    #[test]
    fn the_pass_over_all_steps_gives_the_plays_policies_and_the_step_by_step_gradients() {
        let _turn = burn_comm::device::rng_lock();
        let mut base = RunConfig::preset("simple-reference-coma").unwrap();
        base.set_episodes_per_iteration(4);
        base.coma_dial_mut().unwrap().entropy_coefficient = 0.01;
        let text = base.to_toml();
        let base = RunConfig::from_toml(&text, &["method=\"gs\"".to_string()], "t").unwrap();
        let configs = seeds_with_a_channel(&base, 3);
        for (kind, device) in cpu_devices() {
            let mut coma = ComaDial::population(configs.clone(), &device).unwrap();
            let pass = coma.comm.learning_pass(&coma.disc, 25);
            assert_eq!(pass, LearningPass::OverSteps);
            let mut losses = |pass| {
                let (mut rngs, mut explore) = train_streams(&coma.configs, 0);
                let played = coma.play_to_learn(0, pass, &mut rngs, &mut explore);
                if coma.critics.is_none() {
                    coma.draw_critics(&rngs, 0);
                }
                let (critics, target) = coma.critics.as_ref().unwrap();
                let (critic, actor, _) = coma.summed_losses(&played, critics, &target.valid());
                (critic, actor, played)
            };
            let (critic_a, actor_a, step_by_step) = losses(LearningPass::StepByStep);
            let (critic_b, actor_b, over_steps) = losses(LearningPass::OverSteps);
            for (a, b) in step_by_step.roles.iter().zip(&over_steps.roles) {
                let a = read_host(a.logits.clone().detach());
                let b = read_host(b.logits.clone().detach());
                let worst = largest_difference(&a, &b);
                assert!(worst <= 1e-5, "{kind:?}: logits of play and pass: {worst}");
            }
            let read = |t: &Tensor<1>| read_host(t.clone().detach());
            for (x, y) in read(&critic_b).iter().zip(read(&critic_a)) {
                assert_eq!(*x, y, "{kind:?}: the critic reads no message");
            }
            for (x, y) in read(&actor_b).iter().zip(read(&actor_a)) {
                assert!(
                    (x - y).abs() <= 1e-5 * y.abs().max(1.0),
                    "{kind:?}: {x} vs {y}"
                );
            }
            let (a, b) = (
                gradients_of(actor_b, &coma.agents),
                gradients_of(actor_a, &coma.agents),
            );
            assert!(b.iter().flatten().any(|&g| g != 0.0), "{kind:?}: gradients");
            assert_gradients_close(&a, &b, 1e-5, &format!("{kind:?}"));
        }
    }
}
