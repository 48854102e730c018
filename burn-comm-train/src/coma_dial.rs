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
//! One iteration, top to bottom in [`ComaDial`]'s `train_iteration`: seeding → `play` →
//! per acting role the critic's TD loss and the actor's loss (`role_losses`) →
//! critic step → actor step at the scaled learning rate → target update.

use std::path::Path;
use std::sync::Arc;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::agents::{Mlp, MlpConfig};
use burn_comm::{Mode, Unit};
use burn_comm_envs::{Delivery, EnvRng, EnvSpec};
use serde::{Deserialize, Serialize};

use crate::checkpoint::{load_json, load_module, load_optim, save_json, save_module, save_optim};
use crate::comm::{
    Comm, adopt_unit, amplitude, amplitude_on_device, no_custom_unit, unit_at, wire_agents,
};
use crate::error::TrainError;
pub use crate::experiment::config::ComaDialConfig;
use crate::experiment::config::RunConfig;
use crate::experiment::env::TrainEnv;
use crate::host::{read_host, read_scalars};
use crate::roles::{Agents, Role, Roles, argmax};
use crate::seeding::{
    EVAL_DEVICE, EVAL_EPISODES, TRAIN_DEVICE, TRAIN_EPISODES, TRAIN_EXPLORE, stream,
};
use crate::stats::{EvalResult, IterationStats, team_mean};
use crate::target::soft_update;
use crate::trainer::Trainer;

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

/// A COMA-DIAL run.
pub struct ComaDial {
    config: RunConfig,
    hp: ComaDialConfig,
    roles: Roles,
    comm: Comm,
    agents: Agents,
    critics: Critics,
    target_critics: Critics,
    actor_optim: ModuleOptimizer,
    critic_optim: ModuleOptimizer,
    train_env: TrainEnv,
    eval_env: TrainEnv,
    smoothed_critic_loss: Option<f64>,
    device: Device,
    iteration: usize,
}

impl ComaDial {
    /// Builds the run on an autodiff `device`.
    pub fn new(config: RunConfig, device: &Device) -> Result<Self, TrainError> {
        no_custom_unit(&config)?;
        Self::build(config, device)
    }

    /// Builds the run with a user's own [`Unit`] in place of `config.method` (recorded as
    /// `unit.custom`); σ_G and τ (and their schedules) reach it as [`burn_comm::UnitParams`].
    pub fn with_unit(
        mut config: RunConfig,
        unit: Arc<dyn Unit>,
        device: &Device,
    ) -> Result<Self, TrainError> {
        adopt_unit(&mut config, unit.as_ref())?;
        let mut run = Self::build(config, device)?;
        run.set_unit(unit);
        Ok(run)
    }

    fn build(config: RunConfig, device: &Device) -> Result<Self, TrainError> {
        config.validate()?;
        let hp = config.coma_dial().cloned().ok_or_else(|| {
            TrainError::Unsupported("a COMA-DIAL run needs a [coma_dial] table".to_string())
        })?;
        // ---- seeding: as in `Dial::new` (the device RNG seeded with the run's seed, parameters
        // drawn lazily at their first use, see crate::seeding; everything else from streams of
        // (seed, iteration)) ----
        device.seed(config.seed);
        let train_env = TrainEnv::new(&config.env, hp.episodes_per_iteration)?;
        let eval_env = TrainEnv::new(&config.env, config.eval_episodes)?;
        let spec = train_env.spec();
        let (roles, comm, agents) = wire_agents(
            &config,
            spec,
            hp.agent_index,
            &hp.cnet_hidden,
            &hp.anet_hidden,
            device,
        )?;
        if comm.delivery != Delivery::NextStep {
            return Err(TrainError::Unsupported(
                "COMA-DIAL is for the multi-step MPE experiments (next-step delivery); use DIAL \
                 for the matrix games"
                    .to_string(),
            ));
        }
        let nets = roles
            .acting()
            .map(|(_, r)| critic_config(spec, r, &hp).init(device))
            .collect();
        let critics = Critics { nets };
        let target_critics = critics.clone();
        let clip = (hp.grad_clip_norm > 0.0)
            .then_some(GradientClippingConfig::Norm(hp.grad_clip_norm as f32));
        Ok(Self {
            actor_optim: AdamConfig::new().with_grad_clipping(clip.clone()).init(),
            critic_optim: AdamConfig::new().with_grad_clipping(clip).init(),
            config,
            hp,
            roles,
            comm,
            agents,
            critics,
            target_critics,
            train_env,
            eval_env,
            smoothed_critic_loss: None,
            device: device.clone(),
            iteration: 0,
        })
    }

    /// The networks.
    pub fn agents(&self) -> &Agents {
        &self.agents
    }

    /// Puts the user's unit in the networks.
    fn set_unit(&mut self, unit: Arc<dyn Unit>) {
        self.agents.disc = self.agents.disc.clone().with_unit(unit);
    }

    /// The smoothed critic loss L̄ the learning-rate scaling reads (None before training).
    pub fn smoothed_critic_loss(&self) -> Option<f64> {
        self.smoothed_critic_loss
    }

    /// The critic's and the actor's losses summed over the acting roles (the actor's with the
    /// L1 penalty), and the statistics to read: both losses, the communication amplitude, the
    /// critic's Q spread and, for episodes of more than one step, the critic loss of the first
    /// and the second half of the steps.
    fn summed_losses(&self, played: &Played) -> (Tensor<1>, Tensor<1>, Vec<Tensor<1>>) {
        // The target critic only gives constants, so it runs without autodiff.
        let target_critics = self.target_critics.valid();
        let losses: Vec<RoleLosses> = self
            .roles
            .acting()
            .enumerate()
            .map(|(slot, (_, role))| self.role_losses(slot, role, played, &target_critics))
            .collect();
        // Summed over the roles like the critic loss; absent for episodes of one step.
        let halves: Option<Vec<(Tensor<1>, Tensor<1>)>> =
            losses.iter().map(|l| l.critic_halves.clone()).collect();
        let n_roles = losses.len();
        let q_spread = sum(losses.iter().map(|l| l.q_spread.clone()).collect()) / n_roles as f32;
        let (critic_losses, actor_losses): (Vec<_>, Vec<_>) =
            losses.into_iter().map(|l| (l.critic, l.actor)).unzip();
        let critic_loss = sum(critic_losses);
        let mut actor_loss = sum(actor_losses);
        if self.hp.l1_coefficient > 0.0 {
            actor_loss = actor_loss + l1(&self.agents) * self.hp.l1_coefficient;
        }
        let mut stats = vec![
            critic_loss.clone().detach(),
            actor_loss.clone().detach(),
            amplitude_on_device(played.logits.clone(), &self.device),
            q_spread,
        ];
        if let Some(halves) = halves {
            let (early, late): (Vec<_>, Vec<_>) = halves.into_iter().unzip();
            stats.push(sum(early));
            stats.push(sum(late));
        }
        (critic_loss, actor_loss, stats)
    }

    /// The critic's TD loss and the actor's loss of the acting role `role` (`slot`-th acting
    /// role) over a played batch, from the critic before its update.
    fn role_losses(
        &self,
        slot: usize,
        role: &Role,
        played: &Played,
        target_critics: &Critics,
    ) -> RoleLosses {
        let trace = &played.roles[slot];
        let batch = self.critic_batch(role, played, trace);
        let (q, critic, critic_halves) = self.critic_loss(slot, &batch, target_critics);
        let q = q.detach();
        let q_spread = (q.clone().max_dim(1) - q.clone().min_dim(1)).mean();
        let actor = self.actor_loss(trace, q, batch.taken, batch.rows);
        RoleLosses {
            critic,
            actor,
            critic_halves,
            q_spread,
        }
    }

    /// The critic's inputs for `role` (global state, agent index, the other agents' actions),
    /// the actions taken and the rewards it learns from.
    fn critic_batch(&self, role: &Role, played: &Played, trace: &RoleTrace) -> CriticBatch {
        let rewards = critic_rewards(
            &played.rewards,
            &trace.rewards,
            role,
            self.roles.n_agents,
            self.hp.team_reward,
        );
        let e = played.returns.len() / self.roles.n_agents;
        let (x, cols) = critic_rows(
            self.train_env.spec(),
            role,
            &played.obs,
            &played.joint,
            e,
            self.train_env.obs_width(),
            self.hp.critic_time_feature,
        );
        let n_rows = x.len() / cols;
        let x = Tensor::<2>::from_data(TensorData::new(x, [n_rows, cols]), &self.device);
        let rows = x.dims()[0];
        let taken: Vec<i64> = trace.actions.iter().flatten().map(|&a| a as i64).collect();
        let taken = Tensor::<2, Int>::from_data(TensorData::new(taken, [rows, 1]), &self.device);
        CriticBatch {
            x,
            taken,
            rewards,
            rows,
        }
    }

    /// Q(s, ·) of the online critic, its TD loss mean (y − Q(s, u))² with y from the target
    /// critic (a host read), and the loss over the first and second half of the steps.
    ///
    /// # Shapes
    /// - Q: `[rows, A]`, rows step-major (E per step).
    fn critic_loss(
        &self,
        slot: usize,
        batch: &CriticBatch,
        target_critics: &Critics,
    ) -> (Tensor<2>, Tensor<1>, Option<(Tensor<1>, Tensor<1>)>) {
        let (rows, rewards, taken) = (batch.rows, &batch.rewards, &batch.taken);
        let q = self.critics.nets[slot].forward(batch.x.clone());
        let q_target = read_host(
            target_critics.nets[slot]
                .forward(batch.x.clone())
                .gather(1, taken.clone()),
        );
        let target_q: Vec<Vec<f32>> = q_target
            .chunks(rewards[0].len())
            .map(<[f32]>::to_vec)
            .collect();
        let y = td_targets(rewards, &target_q, self.hp.gamma, self.hp.td_lambda);
        let y: Vec<f32> = y.into_iter().flatten().collect();
        let y = Tensor::<2>::from_data(TensorData::new(y, [rows, 1]), &self.device);
        let squared = (q.clone().gather(1, taken.clone()) - y).powi_scalar(2);
        // The diagnostics: the same loss over the first and the second half of the steps
        // (rows are step-major, E per step), detached.
        let steps = rewards.len();
        let halves = if steps >= 2 {
            let split = steps / 2 * (rows / steps);
            let d = squared.clone().detach();
            Some((
                d.clone().slice(0..split).mean(),
                d.slice(split..rows).mean(),
            ))
        } else {
            None
        };
        (q, squared.mean(), halves)
    }

    /// The actor's loss mean −A · (π/π_b) · ln π(u), the counterfactual advantage A from the
    /// detached Q a constant (normalized where configured), minus β · H(π) with an entropy
    /// bonus.
    ///
    /// # Shapes
    /// - `q`: `[rows, A]`; `taken`: `[rows, 1]`.
    fn actor_loss(
        &self,
        trace: &RoleTrace,
        q: Tensor<2>,
        taken: Tensor<2, Int>,
        rows: usize,
    ) -> Tensor<1> {
        let pi = Tensor::cat(trace.pi.clone(), 0);
        let mut advantage = counterfactual_advantage(q, pi, taken);
        if self.hp.normalize_advantage {
            let centered = advantage.clone() - advantage.clone().mean().unsqueeze_dim(0);
            let std = centered.powi_scalar(2).mean().sqrt().add_scalar(1e-8);
            advantage = advantage / std.unsqueeze_dim(0);
        }
        let floor = self.hp.behaviour_weight_floor as f32;
        let ratio: Vec<f32> = trace
            .ratio
            .iter()
            .flatten()
            .map(|&w| if floor > 0.0 { w.max(floor) } else { w })
            .collect();
        let ratio = Tensor::<2>::from_data(TensorData::new(ratio, [rows, 1]), &self.device);
        let log_pi = Tensor::cat(trace.log_pi_taken.clone(), 0);
        let mut actor_loss = (advantage * ratio * log_pi).mean().neg();
        if self.hp.entropy_coefficient > 0.0 {
            let entropy = Tensor::cat(trace.entropy.clone(), 0).mean();
            actor_loss = actor_loss - entropy * self.hp.entropy_coefficient;
        }
        actor_loss
    }

    /// α of Eq. lr_scaling after folding this iteration's critic loss into L̄.
    fn scaled_lr(&mut self, critic_loss: f32) -> f64 {
        let hp = &self.hp;
        let smoothed = match self.smoothed_critic_loss {
            Some(s) => {
                hp.critic_loss_smoothing * s + (1.0 - hp.critic_loss_smoothing) * critic_loss as f64
            }
            None => critic_loss as f64,
        };
        self.smoothed_critic_loss = Some(smoothed);
        scaled_actor_lr(smoothed, hp.actor_lr_max, hp.eta_min, hp.eta_max)
    }
}

impl Trainer for ComaDial {
    fn config(&self) -> &RunConfig {
        &self.config
    }

    fn iteration(&self) -> usize {
        self.iteration
    }

    fn n_agents(&self) -> usize {
        self.roles.n_agents
    }

    fn env_steps_per_iteration(&self) -> usize {
        self.hp.episodes_per_iteration * self.train_env.spec().episode_length
    }

    /// One training iteration: a batch of π_b episodes, the critic's TD step, the actors' (and
    /// C-Nets') step at the scaled learning rate, the target critic's soft update.
    fn train_iteration(&mut self) -> IterationStats {
        // ---- seeding: this iteration's streams ----
        let (seed, it) = (self.config.seed, self.iteration);
        self.device.seed(stream(seed, TRAIN_DEVICE, it));
        let mut rng = EnvRng::new(stream(seed, TRAIN_EXPLORE, it));
        // ---- the unit at this iteration (σ_G, τ from their schedules) ----
        let unit = unit_at(&self.config, &self.agents.disc, it);
        self.agents.disc = unit;
        // ---- play: E episodes sampled from π_b ----
        let played = play(
            &self.roles,
            &self.comm,
            &self.agents,
            &mut self.train_env,
            stream(seed, TRAIN_EPISODES, it),
            Mode::Train,
            Some((self.hp.epsilon, &mut rng, self.hp.entropy_coefficient > 0.0)),
        );
        // ---- losses, summed over the acting roles ----
        let (critic_loss, actor_loss, stats) = self.summed_losses(&played);
        // ---- critic step ----
        let grads = GradientsParams::from_grads(critic_loss.backward(), &self.critics);
        let critics = self.critics.clone();
        self.critics = self.critic_optim.step(self.hp.critic_lr, critics, grads);
        // Read together, after the critic step is queued: the critic loss sets the actor's
        // learning rate; the rest is logged.
        let stats = read_scalars(stats);
        // ---- actor step (A-Nets and C-Nets) at the scaled learning rate ----
        let alpha = self.scaled_lr(stats[0]);
        let grads = GradientsParams::from_grads(actor_loss.backward(), &self.agents);
        if alpha > 0.0 {
            let agents = self.agents.clone();
            self.agents = self.actor_optim.step(alpha, agents, grads);
        }
        // ---- target update: θ⁻ ← τθ + (1 − τ)θ⁻ ----
        let target = std::mem::replace(&mut self.target_critics, Critics { nets: Vec::new() });
        self.target_critics = soft_update(target, &self.critics, self.hp.target_update);
        self.iteration += 1;
        IterationStats {
            loss: stats[1],
            team_return: team_mean(&played.returns, self.roles.n_agents),
            comm_amplitude: stats[2],
            critic_loss: Some(stats[0]),
            actor_lr: Some(alpha as f32),
            critic_loss_early: stats.get(4).copied(),
            critic_loss_late: stats.get(5).copied(),
            q_spread: Some(stats[3]),
        }
    }

    /// `eval_episodes` fresh greedy episodes (argmax π), units in evaluation mode.
    fn evaluate(&mut self) -> EvalResult {
        let (seed, it) = (self.config.seed, self.iteration);
        self.device.seed(stream(seed, EVAL_DEVICE, it));
        let agents = self.agents.valid();
        let played = play(
            &self.roles,
            &self.comm,
            &agents,
            &mut self.eval_env,
            stream(seed, EVAL_EPISODES, it),
            Mode::Eval,
            None,
        );
        let amplitude = amplitude(played.logits, &self.device);
        let (entropy, rows) = played.roles.iter().fold((0.0, 0), |(h, n), t| {
            (
                h + t.entropy_sum,
                n + t.actions.iter().map(Vec::len).sum::<usize>(),
            )
        });
        let greedy = played
            .roles
            .iter()
            .zip(self.roles.acting())
            .map(|(t, (_, r))| {
                let mut counts = vec![0usize; r.n_actions];
                t.actions.iter().flatten().for_each(|&a| counts[a] += 1);
                let total = counts.iter().sum::<usize>().max(1) as f32;
                counts.into_iter().map(|c| c as f32 / total).collect()
            })
            .collect();
        EvalResult::from_returns(&played.returns, self.roles.n_agents, amplitude)
            .with_policy((entropy / rows.max(1) as f64) as f32, greedy)
    }

    /// Writes the networks, the critics, the target critics, both optimizers and L̄.
    fn save(&self, dir: &Path) -> Result<(), TrainError> {
        save_module(&self.agents, dir, "agents.bpk")?;
        save_module(&self.critics, dir, "critic.bpk")?;
        save_module(&self.target_critics, dir, "target_critic.bpk")?;
        save_optim(&self.actor_optim, dir, "actor_optimizer.bpk")?;
        save_optim(&self.critic_optim, dir, "critic_optimizer.bpk")?;
        let state = ComaState {
            smoothed_critic_loss: self.smoothed_critic_loss,
        };
        save_json(&state, dir, "coma_state.json")
    }

    /// Restores what [`Trainer::save`] wrote, at `iteration`.
    fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError> {
        self.agents = load_module(self.agents.clone(), dir, "agents.bpk")?;
        self.critics = load_module(self.critics.clone(), dir, "critic.bpk")?;
        self.target_critics = load_module(self.target_critics.clone(), dir, "target_critic.bpk")?;
        load_optim(&mut self.actor_optim, dir, "actor_optimizer.bpk")?;
        load_optim(&mut self.critic_optim, dir, "critic_optimizer.bpk")?;
        let state: ComaState = load_json(dir, "coma_state.json")?;
        self.smoothed_critic_loss = state.smoothed_critic_loss;
        self.iteration = iteration;
        Ok(())
    }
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

/// One acting role's record of a played batch.
#[derive(Default)]
struct RoleTrace {
    /// Per step: ln π(u) of every row, `[rows, 1]` (in the graph).
    log_pi_taken: Vec<Tensor<2>>,
    /// Per step: π of every row, `[rows, A]` (detached).
    pi: Vec<Tensor<2>>,
    /// Per step, per row: the taken action.
    actions: Vec<Vec<usize>>,
    /// Per step, per row: π(u)/π_b(u).
    ratio: Vec<Vec<f32>>,
    /// Per step, per row: the reward.
    rewards: Vec<Vec<f32>>,
    /// Σ over steps and rows of the policy's entropy −Σ π ln π (nats; greedy plays only).
    entropy_sum: f64,
    /// Per step: H(π) of every row, `[rows, 1]` (in the graph; only with an entropy bonus).
    entropy: Vec<Tensor<2>>,
}

/// One acting role's losses over a played batch.
struct RoleLosses {
    /// The critic's TD loss (in the graph).
    critic: Tensor<1>,
    /// The actor's loss (in the graph).
    actor: Tensor<1>,
    /// The critic's TD loss over the first and the second half of the steps (detached; none
    /// for one-step episodes).
    critic_halves: Option<(Tensor<1>, Tensor<1>)>,
    /// Mean over rows of max_u − min_u of the critic's Q(s, (u, u⁻ᵃ)) (detached).
    q_spread: Tensor<1>,
}

/// What a role's critic reads and learns from over a played batch.
struct CriticBatch {
    /// The critic's input rows, `[rows, cols]`, step-major.
    x: Tensor<2>,
    /// The action each row took, `[rows, 1]`.
    taken: Tensor<2, Int>,
    /// Per step, per episode: the reward the critic learns from.
    rewards: Vec<Vec<f32>>,
    /// T · E.
    rows: usize,
}

/// One played batch.
struct Played {
    /// Per acting role, in order.
    roles: Vec<RoleTrace>,
    /// Per step: `[E, N, W]` observations the agents acted on.
    obs: Vec<Vec<f32>>,
    /// Per step: `[E, N]` actions.
    joint: Vec<Vec<usize>>,
    /// Per step: `[E, N]` rewards.
    rewards: Vec<Vec<f32>>,
    /// `[E, N]` returns.
    returns: Vec<f32>,
    /// Per step: the unit inputs of every sending row.
    logits: Vec<Tensor<2>>,
}

/// ε, the iteration's exploration stream and whether to keep H(π) in the graph (for an
/// entropy bonus), while training (None: greedy).
type Explore<'a> = Option<(f64, &'a mut EnvRng, bool)>;

/// Plays one batch of `env`'s episodes from `episode_seed`: every step, the message path of
/// [`crate::comm`] then actions sampled from π_b with `explore`, greedy (argmax π) without.
fn play(
    roles: &Roles,
    comm: &Comm,
    agents: &Agents,
    env: &mut TrainEnv,
    episode_seed: u64,
    mode: Mode,
    mut explore: Explore<'_>,
) -> Played {
    let (e, n, width) = (env.n_episodes(), roles.n_agents, env.obs_width());
    let mut obs = env.reset(episode_seed).to_vec();
    let mut in_flight = comm.in_flight(e);
    let mut played = Played {
        roles: roles.acting().map(|_| RoleTrace::default()).collect(),
        obs: Vec::new(),
        joint: Vec::new(),
        rewards: Vec::new(),
        returns: vec![0.0; e * n],
        logits: Vec::new(),
    };
    for _t in 0..env.spec().episode_length {
        let inputs = roles.observe(&obs, e, width);
        let (sent, logits) = comm.send(agents, &inputs, mode);
        played.logits.extend(logits);
        let mut outputs = comm.act(agents, &inputs, in_flight.exchange(sent), mode);
        let mut joint = vec![0usize; e * n];
        for (trace, (g, r)) in played.roles.iter_mut().zip(roles.acting()) {
            let logits = outputs[g].take().expect("acting roles have an A-Net");
            sample_actions(r, logits, &mut joint, n, &mut explore, trace);
        }
        let step = env.step(&joint);
        for (trace, (_, r)) in played.roles.iter_mut().zip(roles.acting()) {
            trace.rewards.push(r.rows_of(step.rewards, n));
        }
        played.rewards.push(step.rewards.to_vec());
        for (ret, &rew) in played.returns.iter_mut().zip(step.rewards) {
            *ret += rew;
        }
        played
            .obs
            .push(std::mem::replace(&mut obs, step.observations.to_vec()));
        played.joint.push(joint);
    }
    played
}

/// Role `r`'s actions for one step from its A-Net `logits` (π = softmax, one host read):
/// sampled from π_b while exploring, recording ln π(u), π and π(u)/π_b(u) in `trace`; argmax
/// π otherwise. Written into the `[E, N]` joint action (`n` agents).
///
/// # Shapes
/// - `logits`: `[E·k, actions]`; `joint`: `[E·N]`
fn sample_actions(
    r: &Role,
    logits: Tensor<2>,
    joint: &mut [usize],
    n: usize,
    explore: &mut Explore<'_>,
    trace: &mut RoleTrace,
) {
    let device = &logits.device();
    let entropy_in_graph = matches!(explore, Some((_, _, true)));
    let pi = softmax(logits.clone(), 1);
    let pi_host = read_host(pi.clone());
    let (mut actions, mut ratio) = (Vec::with_capacity(pi_host.len() / r.n_actions), Vec::new());
    for (row, p) in pi_host.chunks(r.n_actions).enumerate() {
        if explore.is_none() {
            // Reported for evaluations only: no work on the training path.
            trace.entropy_sum -= p
                .iter()
                .filter(|&&q| q > 0.0)
                .map(|&q| q as f64 * (q as f64).ln())
                .sum::<f64>();
        }
        let a = match explore.as_mut() {
            Some((eps, rng, _)) => {
                let pb = behaviour_policy(p, *eps);
                let a = sample(&pb, rng.uniform());
                ratio.push(p[a] / pb[a]);
                a
            }
            None => argmax(p),
        };
        joint[r.slot_of_row(row, n)] = a;
        actions.push(a);
    }
    if explore.is_some() {
        let rows = actions.len();
        let idx: Vec<i64> = actions.iter().map(|&a| a as i64).collect();
        let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [rows, 1]), device);
        let log_pi = log_softmax(logits, 1);
        if entropy_in_graph {
            let h = (log_pi.clone().exp() * log_pi.clone()).sum_dim(1).neg();
            trace.entropy.push(h);
        }
        trace.log_pi_taken.push(log_pi.gather(1, idx));
        trace.pi.push(pi.detach());
        trace.ratio.push(ratio);
    }
    trace.actions.push(actions);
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

fn sum(losses: Vec<Tensor<1>>) -> Tensor<1> {
    losses
        .into_iter()
        .reduce(|a, b| a + b)
        .expect("at least one acting role")
}

/// Σ|θ| over the A-Nets' parameters.
fn l1(agents: &Agents) -> Tensor<1> {
    struct Abs(Option<Tensor<1>>);
    impl ModuleVisitor for Abs {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let s = param.val().abs().sum();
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
    use crate::test_support::flat_params;

    fn device() -> Device {
        burn_comm::device::default_cpu_device().autodiff()
    }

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
        assert!(coma.train_iteration().critic_loss.unwrap().is_finite());
    }

    #[test]
    fn the_entropy_bonus_lowers_the_actor_loss_by_beta_times_the_policy_entropy() {
        let _turn = burn_comm::device::rng_lock();
        // The same seed plays the same batch: the losses differ by β · mean H(π) of the one
        // acting role (the listener, 5 actions), so 0 < H ≤ ln 5.
        let beta = 0.1;
        let plain = speaker_listener(|_| {}).train_iteration().loss;
        let bonus = speaker_listener(|hp| hp.entropy_coefficient = beta)
            .train_iteration()
            .loss;
        let entropy = (plain - bonus) as f64 / beta;
        assert!(
            entropy > 0.0 && entropy <= 5f64.ln() + 1e-4,
            "H = {entropy}"
        );
    }

    #[test]
    fn a_behaviour_weight_floor_changes_the_actor_loss_and_off_it_does_not() {
        let _turn = burn_comm::device::rng_lock();
        let plain = speaker_listener(|_| {}).train_iteration().loss;
        let zero = speaker_listener(|hp| hp.behaviour_weight_floor = 0.0)
            .train_iteration()
            .loss;
        assert_eq!(plain, zero);
        let floored = speaker_listener(|hp| hp.behaviour_weight_floor = 1.0)
            .train_iteration()
            .loss;
        assert!(floored.is_finite() && floored != plain);
    }

    #[test]
    fn the_listeners_actor_loss_reaches_the_speakers_c_net() {
        let _turn = burn_comm::device::rng_lock();
        let d = device();
        let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
        config.set_episodes_per_iteration(4);
        let mut coma = ComaDial::new(config, &d).unwrap();
        let before = coma.agents().roles[0].cnet.clone().unwrap();
        // α > 0 needs a small critic loss; one step at α_max shows the C-Net moving.
        coma.smoothed_critic_loss = Some(0.0);
        coma.hp.critic_loss_smoothing = 1.0;
        let s = coma.train_iteration();
        assert_eq!(s.actor_lr, Some(1e-3));
        let after = coma.agents().roles[0].cnet.as_ref().unwrap();
        assert_ne!(
            flat_params(&before),
            flat_params(after),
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
            .map(|_| coma.train_iteration().actor_lr.unwrap())
            .fold(0.0f32, f32::max);
        assert!(
            alpha > 0.0,
            "α stayed 0 (critic loss {:?})",
            coma.smoothed_critic_loss()
        );
    }
}
