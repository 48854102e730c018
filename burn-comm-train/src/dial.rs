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
//! Agents with the same role share their networks (matrix: all agents; speaker listener: none),
//! as in the paper; a role is (observation size, message bits, actions, incoming messages).
//! Evaluation plays fresh episodes greedily with the unit in evaluation mode.
//!
//! Seeding: every random draw of iteration i (unit noise and channel flips from the device RNG,
//! episodes, exploration) comes from streams derived from (seed, i), and every evaluation's
//! from (seed, i) on other streams. A run is therefore fixed by its seed, and a checkpoint needs
//! no RNG state beyond the iteration count: resuming replays exactly what an uninterrupted run
//! does.

use std::collections::HashMap;
use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer, RmsPropConfig};
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::{
    ANet, ANetConfig, BitFlipChannel, CNet, CNetConfig, Discretizer, Mode, comm_amplitude,
};
use burn_comm_envs::{Delivery, EnvRng, splitmix64};

pub use crate::config::DialConfig;
use crate::config::{OptimizerKind, RunConfig};
use crate::env::TrainEnv;
use crate::error::{TrainError, io_err};

/// The networks of one role.
#[derive(Module, Debug)]
pub struct RoleNets {
    /// Observation → message logits (senders only).
    pub cnet: Option<CNet>,
    /// Observation + received messages → one Q-value per action (actors only).
    pub anet: Option<ANet>,
}

/// Every role's networks and the unit.
#[derive(Module, Debug)]
pub struct DialAgents {
    /// One entry per role, in the order of [`Dial::roles`].
    pub roles: Vec<RoleNets>,
    /// The discretization unit.
    pub disc: Discretizer,
}

/// Agents that share networks.
#[derive(Clone, Debug)]
pub struct Role {
    /// The agents, in order.
    pub members: Vec<usize>,
    /// Physical observation size.
    pub obs_size: usize,
    /// One-hot agent-index columns appended to the observation (0 or `members.len()`).
    pub index_cols: usize,
    /// Message bits sent per step (0: not a sender).
    pub bits: usize,
    /// Actions (1: does not act).
    pub n_actions: usize,
    /// Messages each member reads per step.
    pub n_in: usize,
}

impl Role {
    fn sends(&self) -> bool {
        self.bits > 0
    }

    fn acts(&self) -> bool {
        self.n_actions > 1
    }
}

/// What one training iteration did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationStats {
    /// The TD loss.
    pub loss: f32,
    /// Mean team return of the batch (ε-greedy, training-mode unit).
    pub team_return: f32,
    /// Mean |x| of the units' inputs, the paper's communication amplitude.
    pub comm_amplitude: f32,
}

/// What an evaluation measured (greedy, units in evaluation mode).
#[derive(Clone, Debug, PartialEq)]
pub struct EvalResult {
    /// Mean over episodes of the team return: the mean over agents of their returns (with a
    /// shared reward, as in all DIAL experiments, the team reward counted once).
    pub team_mean: f32,
    /// Standard deviation over episodes of the team return.
    pub team_std: f32,
    /// Mean over episodes of the sum over agents of their returns.
    pub sum_mean: f32,
    /// Each agent's mean return.
    pub per_agent: Vec<f32>,
    /// Communication amplitude of the units' inputs.
    pub comm_amplitude: f32,
}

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

/// Stream purposes (mixed into the per-iteration seeds).
const TRAIN_DEVICE: u64 = 1;
const TRAIN_EPISODES: u64 = 2;
const TRAIN_EXPLORE: u64 = 3;
const EVAL_DEVICE: u64 = 4;
const EVAL_EPISODES: u64 = 5;

/// The seed of stream `purpose` at `iteration` of a run seeded with `seed`.
fn stream(seed: u64, purpose: u64, iteration: usize) -> u64 {
    let mut s = seed
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(purpose.wrapping_mul(0xd1b5_4a32_d192_ed03))
        ^ (iteration as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    splitmix64(&mut s)
}

/// A role's observations for one step: dense rows, or (one-hot observations: the matrix
/// game) the index of each row's 1 plus any columns after the one-hot block, which lets the
/// first layers look up weight rows instead of multiplying by the one-hot matrix.
enum Input {
    Dense(Tensor<2>),
    OneHot {
        index: Tensor<1, Int>,
        width: usize,
        rest: Option<Tensor<2>>,
        rows: usize,
    },
}

impl Input {
    fn rows(&self) -> usize {
        match self {
            Input::Dense(x) => x.dims()[0],
            Input::OneHot { rows, .. } => *rows,
        }
    }

    fn cnet(&self, cnet: &CNet) -> Tensor<2> {
        match self {
            Input::Dense(x) => cnet.forward(x.clone()),
            Input::OneHot {
                index, width, rest, ..
            } => cnet.forward_one_hot(index.clone(), *width, rest.clone()),
        }
    }

    fn anet(&self, anet: &ANet, received: Tensor<2>) -> Tensor<2> {
        match self {
            Input::Dense(x) => anet.forward(x.clone(), received),
            Input::OneHot {
                index, width, rest, ..
            } => anet.forward_one_hot(index.clone(), *width, rest.clone(), received),
        }
    }
}

/// The fixed wiring: roles, who hears whom, the channel, the device.
struct Wiring {
    roles: Vec<Role>,
    /// Per role: for each member, the sender slots it reads (member-major), as an index tensor.
    inbox: Vec<Option<Tensor<1, Int>>>,
    n_slots: usize,
    bits: usize,
    delivery: Delivery,
    channel: Option<BitFlipChannel>,
    n_agents: usize,
    episode_length: usize,
    /// Whether observations are one-hot (the matrix games).
    one_hot: bool,
    device: Device,
}

impl Wiring {
    fn new(config: &RunConfig, env: &TrainEnv, device: &Device) -> Result<Self, TrainError> {
        let spec = env.spec();
        let n = spec.n_agents();
        let comm = &spec.comm;
        let key = |a: usize| {
            (
                spec.obs_sizes[a],
                comm.bits[a],
                spec.action_counts[a],
                comm.senders_of(a).len(),
            )
        };
        let mut roles: Vec<Role> = Vec::new();
        for a in 0..n {
            let (obs_size, bits, n_actions, n_in) = key(a);
            match roles.iter_mut().find(|r| key(r.members[0]) == key(a)) {
                Some(r) => r.members.push(a),
                None => roles.push(Role {
                    members: vec![a],
                    obs_size,
                    index_cols: 0,
                    bits,
                    n_actions,
                    n_in,
                }),
            }
        }
        if config.dial.agent_index {
            for r in roles.iter_mut().filter(|r| r.members.len() > 1) {
                r.index_cols = r.members.len();
            }
        }
        let bits = config.bits();
        if comm.bits.iter().any(|&b| b != 0 && b != bits) {
            return Err(TrainError::Unsupported(format!(
                "DIAL here needs equal message sizes for all senders, got {:?}",
                comm.bits
            )));
        }
        // Sender slots: senders in role order, members in order.
        let mut slot_of = vec![usize::MAX; n];
        let mut n_slots = 0;
        for r in roles.iter().filter(|r| r.sends()) {
            for &a in &r.members {
                slot_of[a] = n_slots;
                n_slots += 1;
            }
        }
        let inbox = roles
            .iter()
            .map(|r| {
                (r.acts() && r.n_in > 0).then(|| {
                    let idx: Vec<i64> = r
                        .members
                        .iter()
                        .flat_map(|&a| comm.senders_of(a))
                        .map(|s| slot_of[s] as i64)
                        .collect();
                    let len = idx.len();
                    Tensor::from_data(TensorData::new(idx, [len]), device)
                })
            })
            .collect();
        Ok(Self {
            roles,
            inbox,
            n_slots,
            bits,
            delivery: comm.delivery,
            channel: config.channel_config().map(|c| c.try_init()).transpose()?,
            n_agents: n,
            episode_length: spec.episode_length,
            one_hot: config.matrix().is_some(),
            device: device.clone(),
        })
    }

    fn init_agents(&self, config: &RunConfig) -> Result<DialAgents, TrainError> {
        let d = &config.dial;
        let roles = self
            .roles
            .iter()
            .map(|r| {
                let input = r.obs_size + r.index_cols;
                RoleNets {
                    cnet: r.sends().then(|| {
                        CNetConfig::new(input, r.bits)
                            .with_hidden(d.cnet_hidden.clone())
                            .init(&self.device)
                    }),
                    anet: r.acts().then(|| {
                        ANetConfig::new(input, r.n_in * self.bits, r.n_actions)
                            .with_hidden(d.anet_hidden.clone())
                            .init(&self.device)
                    }),
                }
            })
            .collect();
        Ok(DialAgents {
            roles,
            disc: config.discretizer().try_init()?,
        })
    }

    /// The `[E·k, obs + index]` input rows of role `r` (episode-major) from `[E, N, W]`.
    fn role_obs(&self, r: &Role, obs: &[f32], e: usize, width: usize) -> Input {
        let k = r.members.len();
        if self.one_hot {
            let mut index = Vec::with_capacity(e * k);
            let mut rest = Vec::with_capacity(e * k * r.index_cols);
            for ep in 0..e {
                for (j, &a) in r.members.iter().enumerate() {
                    let start = (ep * self.n_agents + a) * width;
                    let row = &obs[start..start + r.obs_size];
                    index.push(row.iter().position(|&v| v == 1.0).unwrap_or(0) as i64);
                    rest.extend((0..r.index_cols).map(|i| if i == j { 1.0 } else { 0.0 }));
                }
            }
            let rest = (r.index_cols > 0).then(|| {
                Tensor::from_data(TensorData::new(rest, [e * k, r.index_cols]), &self.device)
            });
            return Input::OneHot {
                index: Tensor::from_data(TensorData::new(index, [e * k]), &self.device),
                width: r.obs_size,
                rest,
                rows: e * k,
            };
        }
        let cols = r.obs_size + r.index_cols;
        let mut rows = Vec::with_capacity(e * k * cols);
        for ep in 0..e {
            for (j, &a) in r.members.iter().enumerate() {
                let start = (ep * self.n_agents + a) * width;
                rows.extend_from_slice(&obs[start..start + r.obs_size]);
                rows.extend((0..r.index_cols).map(|i| if i == j { 1.0 } else { 0.0 }));
            }
        }
        Input::Dense(Tensor::from_data(
            TensorData::new(rows, [e * k, cols]),
            &self.device,
        ))
    }

    /// Plays one batch. With `target`, also evaluates the target network's max Q along.
    fn play(
        &self,
        nets: &DialAgents,
        target: Option<&DialAgents>,
        env: &mut TrainEnv,
        env_seed: u64,
        mode: Mode,
        mut explore: Option<(f64, &mut EnvRng)>,
    ) -> Played {
        let (e, n, width) = (env.n_episodes(), self.n_agents, env.obs_width());
        let mut obs = env.reset(env_seed).to_vec();
        let zeros = || Tensor::<3>::zeros([e, self.n_slots.max(1), self.bits], &self.device);
        // Messages in flight (sent at t − 1), for next-step delivery.
        let (mut inflight, mut inflight_target) = (zeros(), zeros());
        let mut played = Played {
            q_taken: Vec::new(),
            target_max: Vec::new(),
            rewards: Vec::new(),
            returns: vec![0.0; e * n],
            logits: Vec::new(),
        };
        for _t in 0..self.episode_length {
            let inputs: Vec<Input> = self
                .roles
                .iter()
                .map(|r| self.role_obs(r, &obs, e, width))
                .collect();
            let (sent, logits) = self.send(nets, &inputs, mode);
            played.logits.extend(logits);
            let heard = match self.delivery {
                Delivery::SameRound => sent.clone(),
                Delivery::NextStep => std::mem::replace(&mut inflight, sent),
            };
            let q = self.act(nets, &inputs, &heard);
            if let Some(tn) = target {
                let (sent_t, _) = self.send(tn, &inputs, mode);
                let heard_t = match self.delivery {
                    Delivery::SameRound => sent_t,
                    Delivery::NextStep => std::mem::replace(&mut inflight_target, sent_t),
                };
                let q_t = self.act(tn, &inputs, &heard_t);
                let maxes: Vec<Tensor<2>> =
                    q_t.into_iter().flatten().map(|q| q.max_dim(1)).collect();
                if !maxes.is_empty() {
                    played.target_max.push(Tensor::cat(maxes, 0).detach());
                }
            }
            // ε-greedy actions: the one host read per step.
            let mut actions = vec![0usize; e * n];
            let mut taken = Vec::new();
            for (r, q) in self.roles.iter().zip(&q) {
                let Some(q) = q else { continue };
                let values = q
                    .clone()
                    .detach()
                    .into_data()
                    .try_into_vec_as::<f32>()
                    .expect("f32 Q-values");
                let k = r.members.len();
                let mut idx = Vec::with_capacity(e * k);
                for (row, qa) in values.chunks(r.n_actions).enumerate() {
                    let random = match explore.as_mut() {
                        Some((eps, rng)) if *eps > 0.0 => {
                            rng.bernoulli(*eps).then(|| rng.below(r.n_actions))
                        }
                        _ => None,
                    };
                    let a = random.unwrap_or_else(|| argmax(qa));
                    actions[(row / k) * n + r.members[row % k]] = a;
                    idx.push(a as i64);
                }
                let idx =
                    Tensor::<2, Int>::from_data(TensorData::new(idx, [e * k, 1]), &self.device);
                taken.push(q.clone().gather(1, idx));
            }
            let step = env.step(&actions);
            let mut rewards = Vec::new();
            for r in self.roles.iter().filter(|r| r.acts()) {
                for ep in 0..e {
                    rewards.extend(r.members.iter().map(|&a| step.rewards[ep * n + a]));
                }
            }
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

    /// Every sender's message this step, `[E, slots, bits]`, and the units' inputs.
    fn send(&self, nets: &DialAgents, inputs: &[Input], mode: Mode) -> (Tensor<3>, Vec<Tensor<2>>) {
        let e = inputs[0].rows() / self.roles[0].members.len();
        let mut messages = Vec::new();
        let mut logits = Vec::new();
        for ((r, net), x) in self.roles.iter().zip(&nets.roles).zip(inputs) {
            if let Some(cnet) = &net.cnet {
                let l = x.cnet(cnet);
                let m = nets.disc.forward(l.clone(), mode);
                messages.push(m.reshape([e, r.members.len(), self.bits]));
                logits.push(l);
            }
        }
        let mut sent = if messages.is_empty() {
            Tensor::zeros([e, 1, self.bits], &self.device)
        } else {
            Tensor::cat(messages, 1)
        };
        if let Some(c) = self.channel.as_ref().filter(|c| !c.per_receiver()) {
            sent = c.forward(sent);
        }
        (sent, logits)
    }

    /// Every acting role's Q-values, `[E·k, actions]`, from what it heard.
    fn act(
        &self,
        nets: &DialAgents,
        inputs: &[Input],
        heard: &Tensor<3>,
    ) -> Vec<Option<Tensor<2>>> {
        self.roles
            .iter()
            .zip(&nets.roles)
            .zip(inputs)
            .zip(&self.inbox)
            .map(|(((r, net), x), inbox)| {
                let anet = net.anet.as_ref()?;
                let rows = x.rows();
                let received = match inbox {
                    Some(idx) => {
                        let mut m = heard.clone().select(1, idx.clone());
                        if let Some(c) = self.channel.as_ref().filter(|c| c.per_receiver()) {
                            m = c.forward(m);
                        }
                        m.reshape([rows, r.n_in * self.bits])
                    }
                    None => Tensor::zeros([rows, 0], &self.device),
                };
                Some(x.anet(anet, received))
            })
            .collect()
    }
}

fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

/// A DIAL run: the networks, their target copy, the optimizer, the environments.
pub struct Dial {
    config: RunConfig,
    wiring: Wiring,
    agents: DialAgents,
    target: Option<DialAgents>,
    optim: ModuleOptimizer,
    train_env: TrainEnv,
    eval_env: TrainEnv,
    iteration: usize,
}

impl Dial {
    /// Builds the run on an autodiff `device` (e.g. `default_cpu_device().autodiff()`).
    pub fn new(config: RunConfig, device: &Device) -> Result<Self, TrainError> {
        config.validate()?;
        let d = &config.dial;
        // ---- seeding: parameters from the device RNG seeded with the run's seed; everything
        // drawn while training or evaluating from streams of (seed, iteration), see `stream` ----
        device.seed(config.seed);
        let train_env = TrainEnv::new(&config.env, d.episodes_per_iteration)?;
        let eval_env = TrainEnv::new(&config.env, config.eval_episodes)?;
        let wiring = Wiring::new(&config, &train_env, device)?;
        let agents = wiring.init_agents(&config)?;
        // The target network starts as a copy. Not `no_grad()`: on a clone in Burn 0.22.1 that
        // left the online network's loss untracked; the target's outputs are detached instead.
        let target = (wiring.episode_length > 1).then(|| agents.clone());
        let clip = (d.grad_clip_norm > 0.0)
            .then_some(GradientClippingConfig::Norm(d.grad_clip_norm as f32));
        let optim = match d.optimizer {
            OptimizerKind::Adam => AdamConfig::new().with_grad_clipping(clip).init(),
            OptimizerKind::Rmsprop => RmsPropConfig::new().with_grad_clipping(clip).init(),
        };
        Ok(Self {
            config,
            wiring,
            agents,
            target,
            optim,
            train_env,
            eval_env,
            iteration: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// The networks.
    pub fn agents(&self) -> &DialAgents {
        &self.agents
    }

    /// Who shares which networks.
    pub fn roles(&self) -> &[Role] {
        &self.wiring.roles
    }

    /// N, the agents of the environment.
    pub fn n_agents(&self) -> usize {
        self.wiring.n_agents
    }

    /// Training iterations done.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// Environment steps per training iteration (E · T).
    pub fn env_steps_per_iteration(&self) -> usize {
        self.config.dial.episodes_per_iteration * self.wiring.episode_length
    }

    /// One training iteration: a batch of ε-greedy episodes, the loss, one optimizer step, the
    /// target network's soft update.
    pub fn train_iteration(&mut self) -> IterationStats {
        let (seed, it) = (self.config.seed, self.iteration);
        let device = self.wiring.device.clone();
        device.seed(stream(seed, TRAIN_DEVICE, it));
        let mut rng = EnvRng::new(stream(seed, TRAIN_EXPLORE, it));
        let played = self.wiring.play(
            &self.agents,
            self.target.as_ref(),
            &mut self.train_env,
            stream(seed, TRAIN_EPISODES, it),
            Mode::Train,
            Some((self.config.dial.epsilon, &mut rng)),
        );
        let (loss, returns, logits) = self.loss(played);
        let loss_value = loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &self.agents);
        let agents = self.agents.clone();
        self.agents = self
            .optim
            .step(self.config.dial.learning_rate, agents, grads);
        if let Some(target) = self.target.take() {
            self.target = Some(soft_update(
                target,
                &self.agents,
                self.config.dial.target_update,
            ));
        }
        self.iteration += 1;
        IterationStats {
            loss: loss_value,
            team_return: team_mean(&returns, self.wiring.n_agents),
            comm_amplitude: amplitude(logits),
        }
    }

    /// The paper's Eq. dqn_loss over a played batch: mean (y_t − Q(o_t, m_t, u_t))², with
    /// y_t = r_t + γ max_u Q⁻(o_{t+1}, m_{t+1}, u) before the last step and r_t at it.
    fn loss(&self, played: Played) -> (Tensor<1>, Vec<f32>, Vec<Tensor<2>>) {
        let device = &self.wiring.device;
        let steps = played.q_taken.len();
        let gamma = self.config.dial.gamma;
        let targets: Vec<Tensor<2>> = (0..steps)
            .map(|t| {
                let r = &played.rewards[t];
                let r = Tensor::<2>::from_data(TensorData::new(r.clone(), [r.len(), 1]), device);
                match played.target_max.get(t + 1) {
                    Some(next) => r + next.clone() * gamma,
                    None => r,
                }
            })
            .collect();
        let q = Tensor::cat(played.q_taken, 0);
        let y = Tensor::cat(targets, 0);
        let loss = (q - y).powi_scalar(2).mean();
        (loss, played.returns, played.logits)
    }

    /// Plays one training batch and computes its loss on the networks without autodiff (no
    /// graph, no backward pass, no optimizer step), for the benchmark's breakdown.
    pub fn forward_only(&mut self) -> f32 {
        let (seed, it) = (self.config.seed, self.iteration);
        let device = self.wiring.device.clone();
        device.seed(stream(seed, TRAIN_DEVICE, it));
        let mut rng = EnvRng::new(stream(seed, TRAIN_EXPLORE, it));
        let (agents, target) = (self.agents.valid(), self.target.as_ref().map(|t| t.valid()));
        let played = self.wiring.play(
            &agents,
            target.as_ref(),
            &mut self.train_env,
            stream(seed, TRAIN_EPISODES, it),
            Mode::Train,
            Some((self.config.dial.epsilon, &mut rng)),
        );
        self.loss(played).0.into_scalar::<f32>()
    }

    /// `eval_episodes` fresh greedy episodes, units in evaluation mode (streams of the current
    /// iteration, separate from training's).
    pub fn evaluate(&mut self) -> EvalResult {
        let (seed, it) = (self.config.seed, self.iteration);
        self.wiring.device.seed(stream(seed, EVAL_DEVICE, it));
        let agents = self.agents.valid();
        let played = self.wiring.play(
            &agents,
            None,
            &mut self.eval_env,
            stream(seed, EVAL_EPISODES, it),
            Mode::Eval,
            None,
        );
        eval_result(
            &played.returns,
            self.wiring.n_agents,
            amplitude(played.logits),
        )
    }

    /// The learned protocol of a matrix game: for each input value, `samples` eval-mode
    /// messages and what the receivers get after the channel (the paper's Figure
    /// confusion_matrices), as counts per message code (bit i of the code = bit i of the
    /// message).
    pub fn protocol(&mut self, samples: usize) -> Option<Protocol> {
        let m = self.config.matrix()?.n_values;
        let device = self.wiring.device.clone();
        device.seed(stream(self.config.seed, EVAL_DEVICE, usize::MAX));
        let agents = self.agents.valid();
        let cnet = agents.roles[0].cnet.as_ref()?;
        let bits = self.wiring.bits;
        let codes = 1usize << bits;
        let mut sent = vec![vec![0usize; codes]; m];
        let mut received = vec![vec![0usize; codes]; m];
        for (v, (sent_v, recv_v)) in sent.iter_mut().zip(&mut received).enumerate() {
            let mut x = vec![0f32; samples * m];
            for s in 0..samples {
                x[s * m + v] = 1.0;
            }
            let x = Tensor::<2>::from_data(TensorData::new(x, [samples, m]), &device);
            let msg = agents.disc.forward(cnet.forward(x), Mode::Eval);
            let recv = match &self.wiring.channel {
                Some(c) => c.forward(msg.clone()),
                None => msg.clone(),
            };
            for (t, counts) in [(msg, sent_v), (recv, recv_v)] {
                let bitsv = t
                    .into_data()
                    .try_into_vec_as::<f32>()
                    .expect("f32 messages");
                for row in bitsv.chunks(bits) {
                    let code = row
                        .iter()
                        .enumerate()
                        .map(|(i, &b)| usize::from(b > 0.5) << i)
                        .sum::<usize>();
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

    /// Writes the networks, the target networks and the optimizer state into `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), TrainError> {
        self.agents
            .clone()
            .save_file(dir.join("agents.bpk"))
            .map_err(|e| io_err(&dir.join("agents.bpk"), e))?;
        if let Some(t) = &self.target {
            t.clone()
                .save_file(dir.join("target.bpk"))
                .map_err(|e| io_err(&dir.join("target.bpk"), e))?;
        }
        self.optim
            .save(dir.join("optimizer.bpk"))
            .map_err(|e| io_err(&dir.join("optimizer.bpk"), e))
    }

    /// Restores what [`Dial::save`] wrote, at `iteration`.
    pub fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError> {
        let corrupt = |p: &Path, e: &dyn std::fmt::Display| {
            TrainError::Checkpoint(p.display().to_string(), format!("cannot load: {e}"))
        };
        let path = dir.join("agents.bpk");
        self.agents = self
            .agents
            .clone()
            .try_load_file(&path)
            .map_err(|e| corrupt(&path, &e))?;
        if let Some(t) = self.target.take() {
            let path = dir.join("target.bpk");
            self.target = Some(t.try_load_file(&path).map_err(|e| corrupt(&path, &e))?);
        }
        let path = dir.join("optimizer.bpk");
        let optim = std::mem::replace(&mut self.optim, AdamConfig::new().init());
        self.optim = optim.load(&path).map_err(|e| corrupt(&path, &e))?;
        self.iteration = iteration;
        Ok(())
    }
}

/// A learned matrix-game protocol: `sent[v][code]`, `received[v][code]` counts.
#[derive(Clone, Debug, PartialEq)]
pub struct Protocol {
    /// Message bits.
    pub bits: usize,
    /// Per input value, how often each message code was sent.
    pub sent: Vec<Vec<usize>>,
    /// Per input value, how often each code arrived after the channel.
    pub received: Vec<Vec<usize>>,
}

/// θ⁻ ← τθ + (1 − τ)θ⁻, parameter by parameter (matched by id: the target is a clone).
fn soft_update(target: DialAgents, online: &DialAgents, tau: f64) -> DialAgents {
    struct Collect(HashMap<ParamId, Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val().detach();
            let len = t.shape().num_elements();
            self.0.insert(param.id, t.reshape([len]));
        }
    }
    struct Blend(HashMap<ParamId, Tensor<1>>, f64);
    impl ModuleMapper for Blend {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let online = self
                .0
                .remove(&param.id)
                .expect("target and online share ids");
            let tau = self.1;
            param.map(|t| {
                let dims = t.dims();
                (t * (1.0 - tau) + online.reshape(dims) * tau).detach()
            })
        }
    }
    let mut collect = Collect(HashMap::new());
    online.visit(&mut collect);
    target.map(&mut Blend(collect.0, tau))
}

/// Mean |x| over every unit input of the batch.
fn amplitude(logits: Vec<Tensor<2>>) -> f32 {
    if logits.is_empty() {
        return 0.0;
    }
    let flat: Vec<Tensor<1>> = logits
        .into_iter()
        .map(|l| {
            let len = l.shape().num_elements();
            l.detach().reshape([len])
        })
        .collect();
    let all = Tensor::cat(flat, 0);
    let len = all.shape().num_elements();
    comm_amplitude(all.reshape([1, len])).into_scalar::<f32>()
}

/// Mean over episodes of the mean over agents of the `[E, N]` returns.
fn team_mean(returns: &[f32], n: usize) -> f32 {
    let e = returns.len() / n;
    returns.iter().sum::<f32>() / (e * n) as f32
}

fn eval_result(returns: &[f32], n: usize, comm_amplitude: f32) -> EvalResult {
    let e = returns.len() / n;
    let team: Vec<f64> = returns
        .chunks(n)
        .map(|ep| ep.iter().map(|&r| r as f64).sum::<f64>() / n as f64)
        .collect();
    let mean = team.iter().sum::<f64>() / e as f64;
    let var = team.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / e as f64;
    let per_agent: Vec<f32> = (0..n)
        .map(|a| {
            (returns
                .iter()
                .skip(a)
                .step_by(n)
                .map(|&r| r as f64)
                .sum::<f64>()
                / e as f64) as f32
        })
        .collect();
    EvalResult {
        team_mean: mean as f32,
        team_std: var.sqrt() as f32,
        sum_mean: per_agent.iter().sum(),
        per_agent,
        comm_amplitude,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_team_return_is_the_mean_over_agents_and_episodes() {
        // Two episodes, three agents with a shared reward: the team reward counted once.
        let r = eval_result(&[3.0, 3.0, 3.0, 1.0, 1.0, 1.0], 3, 0.5);
        assert_eq!(r.team_mean, 2.0);
        assert_eq!(r.team_std, 1.0);
        assert_eq!(r.per_agent, vec![2.0, 2.0, 2.0]);
        assert_eq!(r.sum_mean, 6.0);
        assert_eq!(team_mean(&[3.0, 3.0, 1.0, 1.0], 2), 2.0);
    }

    #[test]
    fn streams_differ_by_seed_purpose_and_iteration() {
        let s = stream(0, TRAIN_DEVICE, 0);
        assert_ne!(s, stream(1, TRAIN_DEVICE, 0));
        assert_ne!(s, stream(0, TRAIN_EPISODES, 0));
        assert_ne!(s, stream(0, TRAIN_DEVICE, 1));
        assert_eq!(s, stream(0, TRAIN_DEVICE, 0));
    }

    #[test]
    fn roles_follow_the_topology() {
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
    fn the_soft_update_moves_the_target_by_tau() {
        let device = burn_comm::device::default_cpu_device().autodiff();
        let mut dial =
            Dial::new(RunConfig::preset("speaker-listener-dial").unwrap(), &device).unwrap();
        struct All(Vec<f32>);
        impl ModuleVisitor for All {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let v = param.val().into_data().try_into_vec_as::<f32>().unwrap();
                self.0.extend(v);
            }
        }
        let weights = |a: &DialAgents| {
            let mut all = All(Vec::new());
            a.visit(&mut all);
            all.0
        };
        let before = weights(dial.target.as_ref().unwrap());
        assert_eq!(before, weights(&dial.agents), "the target starts as a copy");
        dial.train_iteration();
        let online = weights(&dial.agents);
        let after = weights(dial.target.as_ref().unwrap());
        for ((b, o), a) in before.iter().zip(&online).zip(&after) {
            let expected = 0.99 * b + 0.01 * o;
            assert!((a - expected).abs() <= 1e-6, "{a} vs {expected}");
        }
        assert_ne!(before, after);
    }
}
