//! DIAL — Differentiable Inter-Agent Learning (Foerster et al., 2016) with deep Q-learning.
//!
//! One training iteration plays a batch of E parallel episodes of T steps (T = 1 in the matrix
//! games, 25 in MPE) and takes one optimizer step on their loss:
//!
//! - every sender's C-Net turns its observation into message logits; the discretization unit
//!   (training mode) makes the message; the bit-flip channel corrupts it where the experiment
//!   has one; each receiver's A-Net reads the messages of its senders — in the same round in
//!   the matrix game, at the next step in MPE (zeros at t = 0) — and gives one Q-value per
//!   action; actions are ε-greedy;
//! - the loss is the paper's Eq. dqn_loss, mean over steps, episodes and acting agents of
//!   (y_t − Q(o_t, m_t, u_t; θ))², with y_t = r_t + γ max_u Q(o_{t+1}, m_{t+1}, u; θ⁻) and
//!   y_{T−1} = r_{T−1}; the target network θ⁻ plays along on the same observations with its own
//!   messages and follows θ by the soft update θ⁻ ← τθ + (1 − τ)θ⁻ after every iteration (Eq.
//!   target_network_update). One-step episodes have y = r, so they need no target network;
//! - the loss is back-propagated through the whole episode (no replay, as in the original
//!   DIAL): from every receiver's A-Net through the channel and the unit into the senders'
//!   C-Nets. This is what makes it DIAL.
//!
//! One iteration, top to bottom in [`Dial::train_iteration`]: seeding → `play` → `td_loss` →
//! optimizer step → target update. Roles (who shares which networks) are in [`crate::roles`],
//! the message path in [`crate::comm`], the random streams in [`crate::seeding`]. Evaluation
//! plays fresh episodes greedily with the unit in evaluation mode.

use std::path::Path;
use std::sync::Arc;

use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer, RmsPropConfig};
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::{Mode, Unit};
use burn_comm_envs::EnvRng;

use crate::checkpoint::{load_module, load_optim, save_module, save_optim};
use crate::comm::{
    Comm, adopt_unit, amplitude, amplitude_on_device, no_custom_unit, unit_at, wire_agents,
};
use crate::error::TrainError;
pub use crate::experiment::config::DialConfig;
use crate::experiment::config::{OptimizerKind, RunConfig};
use crate::experiment::env::TrainEnv;
use crate::host::{read_host, read_scalars};
use crate::roles::{Agents, Role, Roles, argmax};
use crate::seeding::{
    EVAL_DEVICE, EVAL_EPISODES, TRAIN_DEVICE, TRAIN_EPISODES, TRAIN_EXPLORE, stream,
};
use crate::stats::{EvalResult, IterationStats, Protocol, team_mean};
use crate::target::soft_update;
use crate::trainer::Trainer;

/// A DIAL run: the networks, their target copy, the optimizer, the environments.
pub struct Dial {
    config: RunConfig,
    hp: DialConfig,
    roles: Roles,
    comm: Comm,
    agents: Agents,
    /// θ⁻ (multi-step episodes only).
    target: Option<Agents>,
    optim: ModuleOptimizer,
    train_env: TrainEnv,
    eval_env: TrainEnv,
    device: Device,
    iteration: usize,
}

impl Dial {
    /// Builds the run on an autodiff `device` (e.g. `default_cpu_device().autodiff()`).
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
        let hp = config.dial().cloned().ok_or_else(|| {
            TrainError::Unsupported("a DIAL run needs a [dial] table".to_string())
        })?;
        // ---- seeding: the device RNG seeded with the run's seed (the networks are drawn
        // lazily, at their first use: see crate::seeding for where that is); everything drawn
        // while training or evaluating comes from streams of (seed, iteration) ----
        device.seed(config.seed);
        let train_env = TrainEnv::new(&config.env, hp.episodes_per_iteration)?;
        let eval_env = TrainEnv::new(&config.env, config.eval_episodes)?;
        let (roles, comm, agents) = wire_agents(
            &config,
            train_env.spec(),
            hp.agent_index,
            &hp.cnet_hidden,
            &hp.anet_hidden,
            device,
        )?;
        // The target network starts as a copy. Not `no_grad()`: on a clone in Burn 0.22.1 that
        // left the online network's loss untracked; the target's outputs are detached instead.
        let target = (train_env.spec().episode_length > 1).then(|| agents.clone());
        let clip = (hp.grad_clip_norm > 0.0)
            .then_some(GradientClippingConfig::Norm(hp.grad_clip_norm as f32));
        let optim = match hp.optimizer {
            OptimizerKind::Adam => AdamConfig::new().with_grad_clipping(clip).init(),
            OptimizerKind::Rmsprop => RmsPropConfig::new().with_grad_clipping(clip).init(),
        };
        Ok(Self {
            config,
            hp,
            roles,
            comm,
            agents,
            target,
            optim,
            train_env,
            eval_env,
            device: device.clone(),
            iteration: 0,
        })
    }

    /// The networks.
    pub fn agents(&self) -> &Agents {
        &self.agents
    }

    /// Puts the user's unit in the networks (and the target's).
    fn set_unit(&mut self, unit: Arc<dyn Unit>) {
        self.agents.disc = self.agents.disc.clone().with_unit(unit.clone());
        if let Some(target) = &mut self.target {
            target.disc = self.agents.disc.clone();
        }
    }

    /// Who shares which networks.
    pub fn roles(&self) -> &[Role] {
        &self.roles.all
    }

    /// Plays one training batch and computes its loss on the networks without autodiff (no
    /// graph, no backward pass, no optimizer step), for the benchmark's breakdown.
    pub fn forward_only(&mut self) -> f32 {
        let (seed, it) = (self.config.seed, self.iteration);
        self.device.seed(stream(seed, TRAIN_DEVICE, it));
        let mut rng = EnvRng::new(stream(seed, TRAIN_EXPLORE, it));
        let (agents, target) = (self.agents.valid(), self.target.as_ref().map(|t| t.valid()));
        let played = play(
            &self.roles,
            &self.comm,
            &agents,
            target.as_ref(),
            &mut self.train_env,
            stream(seed, TRAIN_EPISODES, it),
            Mode::Train,
            Some((self.hp.epsilon, &mut rng)),
        );
        read_host(td_loss(
            played.q_taken,
            &played.target_max,
            &played.rewards,
            self.hp.gamma,
            &self.device,
        ))[0]
    }
}

impl Trainer for Dial {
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

    /// One training iteration: a batch of ε-greedy episodes, the loss, one optimizer step, the
    /// target network's soft update.
    fn train_iteration(&mut self) -> IterationStats {
        // ---- seeding: this iteration's streams ----
        let (seed, it) = (self.config.seed, self.iteration);
        self.device.seed(stream(seed, TRAIN_DEVICE, it));
        let mut rng = EnvRng::new(stream(seed, TRAIN_EXPLORE, it));
        // ---- the unit at this iteration (σ_G, τ from their schedules) ----
        let unit = unit_at(&self.config, &self.agents.disc, it);
        if let Some(target) = &mut self.target {
            target.disc = unit.clone();
        }
        self.agents.disc = unit;
        // ---- play: E ε-greedy episodes; the target only gives constants, so it runs
        // without autodiff (no graph to build) ----
        let target = self.target.as_ref().map(Module::valid);
        let played = play(
            &self.roles,
            &self.comm,
            &self.agents,
            target.as_ref(),
            &mut self.train_env,
            stream(seed, TRAIN_EPISODES, it),
            Mode::Train,
            Some((self.hp.epsilon, &mut rng)),
        );
        // ---- loss: mean (y − Q)² ----
        let loss = td_loss(
            played.q_taken,
            &played.target_max,
            &played.rewards,
            self.hp.gamma,
            &self.device,
        );
        // The statistics for the log: queued now, read together once the update is queued too
        // (on a GPU the read then waits for the whole iteration, once).
        let stats = vec![
            loss.clone().detach(),
            amplitude_on_device(played.logits, &self.device),
        ];
        // ---- step: back-propagated through the episodes, the channel and the units into the
        // senders' C-Nets ----
        let grads = GradientsParams::from_grads(loss.backward(), &self.agents);
        let agents = self.agents.clone();
        self.agents = self.optim.step(self.hp.learning_rate, agents, grads);
        // ---- target update: θ⁻ ← τθ + (1 − τ)θ⁻ ----
        if let Some(target) = self.target.take() {
            self.target = Some(soft_update(target, &self.agents, self.hp.target_update));
        }
        let stats = read_scalars(stats);
        self.iteration += 1;
        IterationStats {
            loss: stats[0],
            team_return: team_mean(&played.returns, self.roles.n_agents),
            comm_amplitude: stats[1],
            critic_loss: None,
            actor_lr: None,
            critic_loss_early: None,
            critic_loss_late: None,
            q_spread: None,
        }
    }

    /// `eval_episodes` fresh greedy episodes, units in evaluation mode (streams of the current
    /// iteration, separate from training's).
    fn evaluate(&mut self) -> EvalResult {
        let (seed, it) = (self.config.seed, self.iteration);
        self.device.seed(stream(seed, EVAL_DEVICE, it));
        let agents = self.agents.valid();
        let played = play(
            &self.roles,
            &self.comm,
            &agents,
            None,
            &mut self.eval_env,
            stream(seed, EVAL_EPISODES, it),
            Mode::Eval,
            None,
        );
        let amplitude = amplitude(played.logits, &self.device);
        EvalResult::from_returns(&played.returns, self.roles.n_agents, amplitude)
    }

    /// The learned protocol of a matrix game: for each input value, `samples` eval-mode
    /// messages and what the receivers get after the channel (the paper's Figure
    /// confusion_matrices), as counts per message code.
    fn protocol(&mut self, samples: usize) -> Option<Protocol> {
        learned_protocol(
            &self.config,
            &self.comm,
            &self.agents,
            samples,
            &self.device,
        )
    }

    /// Writes the networks, the target networks and the optimizer state into `dir`.
    fn save(&self, dir: &Path) -> Result<(), TrainError> {
        save_module(&self.agents, dir, "agents.bpk")?;
        if let Some(t) = &self.target {
            save_module(t, dir, "target.bpk")?;
        }
        save_optim(&self.optim, dir, "optimizer.bpk")
    }

    /// Restores what [`Trainer::save`] wrote, at `iteration`.
    fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError> {
        self.agents = load_module(self.agents.clone(), dir, "agents.bpk")?;
        if let Some(t) = self.target.take() {
            self.target = Some(load_module(t, dir, "target.bpk")?);
        }
        load_optim(&mut self.optim, dir, "optimizer.bpk")?;
        self.iteration = iteration;
        Ok(())
    }
}

/// A matrix game's learned protocol (see [`Trainer::protocol`]) of `agents`: for each input
/// value, `samples` eval-mode messages of the first role's C-Net and what the receivers get
/// after `comm`'s channel, from the device RNG seeded with the run's protocol stream.
pub(crate) fn learned_protocol(
    config: &RunConfig,
    comm: &Comm,
    agents: &Agents,
    samples: usize,
    device: &Device,
) -> Option<Protocol> {
    let m = config.matrix()?.n_values;
    // Message codes are bit patterns; symbol messages (which have no channel) have none.
    if comm.vocab.is_some() {
        return None;
    }
    device.seed(stream(config.seed, EVAL_DEVICE, usize::MAX));
    let agents = agents.valid();
    let cnet = agents.roles[0].cnet.as_ref()?;
    let bits = comm.bits;
    let mut sent = vec![vec![0usize; 1 << bits]; m];
    let mut received = sent.clone();
    for (v, (sent_v, recv_v)) in sent.iter_mut().zip(&mut received).enumerate() {
        let mut x = vec![0f32; samples * m];
        for s in 0..samples {
            x[s * m + v] = 1.0;
        }
        let x = Tensor::<2>::from_data(TensorData::new(x, [samples, m]), device);
        let msg = agents.disc.forward(cnet.forward(x), Mode::Eval);
        let recv = match &comm.channel {
            Some(c) => c.forward(msg.clone()),
            None => msg.clone(),
        };
        for (t, counts) in [(msg, sent_v), (recv, recv_v)] {
            for row in read_host(t).chunks(bits) {
                let code: usize = (0..bits).map(|i| usize::from(row[i] > 0.5) << i).sum();
                counts[code] += 1;
            }
        }
    }
    Some(Protocol {
        bits,
        sent,
        received,
    })
}

/// ε and the iteration's exploration stream, while training (None: greedy).
type Explore<'a> = Option<(f64, &'a mut EnvRng)>;

/// One played batch: per-step tensors kept for the loss.
struct Played {
    /// Per step: Q(o_t, m_t, u_t) of every acting row, `[R, 1]`.
    q_taken: Vec<Tensor<2>>,
    /// Per step: max_u Q⁻ of every acting row, `[R, 1]` (with a target network).
    target_max: Vec<Tensor<2>>,
    /// Per step: the reward of every acting row.
    rewards: Vec<Vec<f32>>,
    /// `[E, N]` returns.
    returns: Vec<f32>,
    /// Per step: the unit inputs of every sending row.
    logits: Vec<Tensor<2>>,
}

/// Plays one batch of `env`'s episodes from `episode_seed`: every step, the message path of
/// [`crate::comm`] then ε-greedy actions. With `target`, the target network plays along on the
/// same observations with its own messages and gives max_u Q⁻.
#[allow(clippy::too_many_arguments)] // the parts of one DIAL batch, named at the call
fn play(
    roles: &Roles,
    comm: &Comm,
    agents: &Agents,
    target: Option<&Agents>,
    env: &mut TrainEnv,
    episode_seed: u64,
    mode: Mode,
    mut explore: Explore<'_>,
) -> Played {
    let (e, n, width) = (env.n_episodes(), roles.n_agents, env.obs_width());
    let mut obs = env.reset(episode_seed).to_vec();
    let (mut in_flight, mut in_flight_target) = (comm.in_flight(e), comm.in_flight(e));
    let mut played = Played {
        q_taken: Vec::new(),
        target_max: Vec::new(),
        rewards: Vec::new(),
        returns: vec![0.0; e * n],
        logits: Vec::new(),
    };
    for _t in 0..env.spec().episode_length {
        let inputs = roles.observe(&obs, e, width);
        let (sent, logits) = comm.send(agents, &inputs, mode);
        played.logits.extend(logits);
        let q = comm.act(agents, &inputs, in_flight.exchange(sent), mode);
        if let Some(target) = target {
            let (sent, _) = comm.send(target, &inputs, mode);
            let q_target = comm.act(target, &inputs, in_flight_target.exchange(sent), mode);
            let maxes: Vec<Tensor<2>> = q_target
                .into_iter()
                .flatten()
                .map(|q| q.max_dim(1))
                .collect();
            if !maxes.is_empty() {
                played.target_max.push(Tensor::cat(maxes, 0).detach());
            }
        }
        let (actions, taken) = epsilon_greedy(roles, &q, e, &mut explore, comm.device());
        let step = env.step(&actions);
        let rewards: Vec<f32> = roles
            .acting()
            .flat_map(|(_, r)| r.rows_of(step.rewards, n))
            .collect();
        for (ret, &rew) in played.returns.iter_mut().zip(step.rewards) {
            *ret += rew;
        }
        obs.copy_from_slice(step.observations);
        if !taken.is_empty() {
            played.q_taken.push(Tensor::cat(taken, 0));
            played.rewards.push(rewards);
        }
    }
    played
}

/// The `[E, N]` joint actions, ε-greedy on every acting role's Q-values `q` (one host read per
/// role: the actions must reach the environment), and Q(o, m, u) of the taken actions per
/// acting role, `[rows, 1]`.
///
/// # Shapes
/// - `q`: per role, `[E·k, actions]` (`None`: a role that does not act)
/// - output: `[E·N]` actions; per acting role, `[E·k, 1]` Q of the taken actions
fn epsilon_greedy(
    roles: &Roles,
    q: &[Option<Tensor<2>>],
    e: usize,
    explore: &mut Explore<'_>,
    device: &Device,
) -> (Vec<usize>, Vec<Tensor<2>>) {
    let n = roles.n_agents;
    let mut actions = vec![0usize; e * n];
    let mut taken = Vec::new();
    for (r, q) in roles.all.iter().zip(q) {
        let Some(q) = q else { continue };
        let values = read_host(q.clone().detach());
        let rows = values.len() / r.n_actions;
        let mut idx = Vec::with_capacity(rows);
        for (row, qa) in values.chunks(r.n_actions).enumerate() {
            let random = match explore.as_mut() {
                Some((eps, rng)) if *eps > 0.0 => {
                    rng.bernoulli(*eps).then(|| rng.below(r.n_actions))
                }
                _ => None,
            };
            let a = random.unwrap_or_else(|| argmax(qa));
            actions[r.slot_of_row(row, n)] = a;
            idx.push(a as i64);
        }
        let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [rows, 1]), device);
        taken.push(q.clone().gather(1, idx));
    }
    (actions, taken)
}

/// The paper's Eq. dqn_loss over a played batch: mean over steps and acting rows of
/// (y_t − Q(o_t, m_t, u_t))², with y_t = r_t + γ max_u Q⁻(o_{t+1}, m_{t+1}, u) before the last
/// step and y_t = r_t at it (and everywhere without a target network: one-step episodes).
///
/// # Shapes
/// - `q_taken`: per step, `[rows, 1]` (the acting roles' rows stacked)
/// - `target_max`: per step, `[rows, 1]` (none: one-step episodes); `rewards`: per step, `rows` values
/// - output: `[1]`
fn td_loss(
    q_taken: Vec<Tensor<2>>,
    target_max: &[Tensor<2>],
    rewards: &[Vec<f32>],
    gamma: f64,
    device: &Device,
) -> Tensor<1> {
    let targets: Vec<Tensor<2>> = rewards
        .iter()
        .enumerate()
        .map(|(t, r)| {
            let r = Tensor::<2>::from_data(TensorData::new(r.clone(), [r.len(), 1]), device);
            match target_max.get(t + 1) {
                Some(next) => r + next.clone() * gamma,
                None => r,
            }
        })
        .collect();
    let q = Tensor::cat(q_taken, 0);
    let y = Tensor::cat(targets, 0);
    (q - y).powi_scalar(2).mean()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::flat_params;

    #[test]
    fn roles_follow_the_topology() {
        let _turn = burn_comm::device::rng_lock();
        let device = burn_comm::device::default_cpu_device().autodiff();
        let matrix = Dial::new(RunConfig::preset("error-correction").unwrap(), &device).unwrap();
        assert_eq!(matrix.roles().len(), 1, "all matrix agents share one role");
        assert_eq!(matrix.roles()[0].members.len(), 10);
        assert_eq!(matrix.roles()[0].n_in, 9);
        let sl = Dial::new(RunConfig::preset("speaker-listener-dial").unwrap(), &device).unwrap();
        let roles = sl.roles();
        assert_eq!(roles.len(), 2, "speaker and listener differ");
        assert!(sl.agents().roles[0].cnet.is_some() && sl.agents().roles[0].anet.is_none());
        assert!(sl.agents().roles[1].cnet.is_none() && sl.agents().roles[1].anet.is_some());
        assert_eq!((roles[1].n_in, roles[1].n_actions), (1, 5));
    }

    #[test]
    fn an_eval_only_channel_leaves_training_messages_intact_and_corrupts_evaluation_ones() {
        let _turn = burn_comm::device::rng_lock();
        let device = burn_comm::device::default_cpu_device().autodiff();
        let text = RunConfig::preset("error-correction").unwrap().to_toml();
        let sets = ["channel.eval_only=true", "channel.error_prob=1.0"].map(String::from);
        let mut eval_only =
            Dial::new(RunConfig::from_toml(&text, &sets, "t").unwrap(), &device).unwrap();
        // The networks are drawn lazily, from the seed each build sets: read before the next.
        let initial = flat_params(&eval_only.agents);
        let mut no_channel = RunConfig::preset("error-correction").unwrap();
        no_channel.channel = None;
        let mut clean = Dial::new(no_channel, &device).unwrap();
        assert_eq!(initial, flat_params(&clean.agents));
        // Q of the taken actions in one batch of 64 episodes from the same streams.
        let q = |dial: &mut Dial, mode: Mode| {
            dial.device.seed(3);
            let agents = dial.agents.valid();
            let played = play(
                &dial.roles,
                &dial.comm,
                &agents,
                None,
                &mut dial.train_env,
                11,
                mode,
                None,
            );
            read_host(Tensor::cat(played.q_taken, 0))
        };
        assert_eq!(q(&mut eval_only, Mode::Train), q(&mut clean, Mode::Train));
        // p = 1: every evaluation message has one bit flipped, so the receivers' Q differ.
        let (corrupted, intact) = (q(&mut eval_only, Mode::Eval), q(&mut clean, Mode::Eval));
        let differing = corrupted
            .iter()
            .zip(&intact)
            .filter(|(a, b)| (*a - *b).abs() > 1e-6)
            .count();
        assert!(
            differing > corrupted.len() / 2,
            "{differing} of {}",
            corrupted.len()
        );
        // And training itself: the same update from the same streams.
        let (a, b) = (eval_only.train_iteration(), clean.train_iteration());
        assert_eq!(a.loss, b.loss);
        assert_eq!(flat_params(&eval_only.agents), flat_params(&clean.agents));
    }

    #[test]
    fn a_recurrent_anet_run_trains_and_differs_from_the_mlp() {
        let _turn = burn_comm::device::rng_lock();
        let device = burn_comm::device::default_cpu_device().autodiff();
        let text = RunConfig::preset("error-correction").unwrap().to_toml();
        let sets = ["dial.recurrent_anet=true".to_string()];
        let mut gru = Dial::new(RunConfig::from_toml(&text, &sets, "t").unwrap(), &device).unwrap();
        assert!(gru.agents.roles[0].anet.as_ref().unwrap().is_recurrent());
        let before = flat_params(&gru.agents);
        let first = gru.train_iteration();
        let stats = (0..20).map(|_| gru.train_iteration()).last().unwrap();
        assert!(first.loss.is_finite() && stats.loss.is_finite());
        assert!(stats.loss < first.loss, "{} → {}", first.loss, stats.loss);
        assert_ne!(before, flat_params(&gru.agents));
        let mut mlp = Dial::new(RunConfig::preset("error-correction").unwrap(), &device).unwrap();
        assert!(!mlp.agents.roles[0].anet.as_ref().unwrap().is_recurrent());
        assert_ne!(mlp.train_iteration().loss, first.loss);
    }

    #[test]
    fn the_soft_update_moves_the_target_by_tau() {
        let _turn = burn_comm::device::rng_lock();
        let device = burn_comm::device::default_cpu_device().autodiff();
        let mut dial =
            Dial::new(RunConfig::preset("speaker-listener-dial").unwrap(), &device).unwrap();
        let before = flat_params(dial.target.as_ref().unwrap());
        assert_eq!(
            before,
            flat_params(&dial.agents),
            "the target starts as a copy"
        );
        dial.train_iteration();
        let online = flat_params(&dial.agents);
        let after = flat_params(dial.target.as_ref().unwrap());
        for ((b, o), a) in before.iter().zip(&online).zip(&after) {
            let expected = 0.99 * b + 0.01 * o;
            assert!((a - expected).abs() <= 1e-6, "{a} vs {expected}");
        }
        assert_ne!(before, after);
    }
}
