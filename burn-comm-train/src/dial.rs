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
//! Roles (who shares which networks), message routing and the run's random streams are in
//! [`crate::wiring`]. Evaluation plays fresh episodes greedily with the unit in evaluation mode.

use std::path::Path;

use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer, RmsPropConfig};
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::Mode;
use burn_comm_envs::{Delivery, EnvRng};

pub use crate::config::DialConfig;
use crate::config::{OptimizerKind, RunConfig};
use crate::env::TrainEnv;
use crate::error::TrainError;
use crate::trainer::{load_module, load_optim, save_module, save_optim};
pub use crate::wiring::{Agents, EvalResult, IterationStats, Protocol, Role, RoleNets};
use crate::wiring::{
    EVAL_DEVICE, EVAL_EPISODES, TRAIN_DEVICE, TRAIN_EPISODES, TRAIN_EXPLORE, Wiring, amplitude,
    amplitude_on_device, argmax, eval_result, read_host, read_scalars, soft_update, stream,
    team_mean,
};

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

impl Wiring {
    /// Plays one batch. With `target`, also evaluates the target network's max Q along.
    fn play(
        &self,
        nets: &Agents,
        target: Option<&Agents>,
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
            let inputs = self.inputs(&obs, e, width);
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
                let values = read_host(q.clone().detach());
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
}

/// A DIAL run: the networks, their target copy, the optimizer, the environments.
pub struct Dial {
    config: RunConfig,
    hp: DialConfig,
    wiring: Wiring,
    agents: Agents,
    target: Option<Agents>,
    optim: ModuleOptimizer,
    train_env: TrainEnv,
    eval_env: TrainEnv,
    iteration: usize,
}

impl Dial {
    /// Builds the run on an autodiff `device` (e.g. `default_cpu_device().autodiff()`).
    pub fn new(config: RunConfig, device: &Device) -> Result<Self, TrainError> {
        config.validate()?;
        let hp = config.dial.clone().ok_or_else(|| {
            TrainError::Unsupported("a DIAL run needs a [dial] table".to_string())
        })?;
        let d = &hp;
        // ---- seeding: the device RNG seeded with the run's seed; everything drawn while
        // training or evaluating from streams of (seed, iteration), see `stream`. Burn draws
        // parameters lazily, at their first use, from the device RNG as it is then (the first
        // iteration's or evaluation's stream): deterministic for a seed and a backend, but a
        // GPU's RNG is not the CPU's, so a wgpu run starts from other networks than a flex run ----
        device.seed(config.seed);
        let train_env = TrainEnv::new(&config.env, d.episodes_per_iteration)?;
        let eval_env = TrainEnv::new(&config.env, config.eval_episodes)?;
        let wiring = Wiring::new(&config, &train_env, device, d.agent_index)?;
        let agents = wiring.init_agents(&config, &d.cnet_hidden, &d.anet_hidden)?;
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
            hp,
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
    pub fn agents(&self) -> &Agents {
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
        self.hp.episodes_per_iteration * self.wiring.episode_length
    }

    /// One training iteration: a batch of ε-greedy episodes, the loss, one optimizer step, the
    /// target network's soft update.
    pub fn train_iteration(&mut self) -> IterationStats {
        let (seed, it) = (self.config.seed, self.iteration);
        let device = self.wiring.device.clone();
        device.seed(stream(seed, TRAIN_DEVICE, it));
        let mut rng = EnvRng::new(stream(seed, TRAIN_EXPLORE, it));
        // The target only gives constants: run it without autodiff (no graph to build).
        let target = self.target.as_ref().map(Module::valid);
        let played = self.wiring.play(
            &self.agents,
            target.as_ref(),
            &mut self.train_env,
            stream(seed, TRAIN_EPISODES, it),
            Mode::Train,
            Some((self.hp.epsilon, &mut rng)),
        );
        let (loss, returns, logits) = self.loss(played);
        // The statistics for the log: queued now, read together once the update is queued too
        // (on a GPU the read then waits for the whole iteration, once).
        let stats = vec![loss.clone().detach(), amplitude_on_device(logits, &device)];
        let grads = GradientsParams::from_grads(loss.backward(), &self.agents);
        let agents = self.agents.clone();
        self.agents = self.optim.step(self.hp.learning_rate, agents, grads);
        if let Some(target) = self.target.take() {
            self.target = Some(soft_update(target, &self.agents, self.hp.target_update));
        }
        let stats = read_scalars(stats);
        self.iteration += 1;
        IterationStats {
            loss: stats[0],
            team_return: team_mean(&returns, self.wiring.n_agents),
            comm_amplitude: stats[1],
            critic_loss: None,
            actor_lr: None,
        }
    }

    /// The paper's Eq. dqn_loss over a played batch: mean (y_t − Q(o_t, m_t, u_t))², with
    /// y_t = r_t + γ max_u Q⁻(o_{t+1}, m_{t+1}, u) before the last step and r_t at it.
    fn loss(&self, played: Played) -> (Tensor<1>, Vec<f32>, Vec<Tensor<2>>) {
        let device = &self.wiring.device;
        let steps = played.q_taken.len();
        let gamma = self.hp.gamma;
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
            Some((self.hp.epsilon, &mut rng)),
        );
        read_host(self.loss(played).0)[0]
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
            amplitude(played.logits, &self.wiring.device),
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
                let bitsv = read_host(t);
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
        save_module(&self.agents, dir, "agents.bpk")?;
        if let Some(t) = &self.target {
            save_module(t, dir, "target.bpk")?;
        }
        save_optim(&self.optim, dir, "optimizer.bpk")
    }

    /// Restores what [`Dial::save`] wrote, at `iteration`.
    pub fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError> {
        self.agents = load_module(self.agents.clone(), dir, "agents.bpk")?;
        if let Some(t) = self.target.take() {
            self.target = Some(load_module(t, dir, "target.bpk")?);
        }
        load_optim(&mut self.optim, dir, "optimizer.bpk")?;
        self.iteration = iteration;
        Ok(())
    }
}

impl crate::trainer::Trainer for Dial {
    fn config(&self) -> &RunConfig {
        Dial::config(self)
    }
    fn iteration(&self) -> usize {
        Dial::iteration(self)
    }
    fn n_agents(&self) -> usize {
        Dial::n_agents(self)
    }
    fn env_steps_per_iteration(&self) -> usize {
        Dial::env_steps_per_iteration(self)
    }
    fn train_iteration(&mut self) -> IterationStats {
        Dial::train_iteration(self)
    }
    fn evaluate(&mut self) -> EvalResult {
        Dial::evaluate(self)
    }
    fn protocol(&mut self, samples: usize) -> Option<Protocol> {
        Dial::protocol(self, samples)
    }
    fn save(&self, dir: &Path) -> Result<(), TrainError> {
        Dial::save(self, dir)
    }
    fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError> {
        Dial::load(self, dir, iteration)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        use burn::module::{ModuleVisitor, Param};
        struct All(Vec<f32>);
        impl ModuleVisitor for All {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let v = param.val().into_data().try_into_vec_as::<f32>().unwrap();
                self.0.extend(v);
            }
        }
        let weights = |a: &Agents| {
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
