//! DIAL — Differentiable Inter-Agent Learning (Foerster et al., 2016) with deep Q-learning, on
//! the matrix communication games of the paper (simple, complex, error correction).
//!
//! One iteration plays a batch of E one-step episodes: every agent's C-Net turns its one-hot
//! number into message logits; the discretization unit (training mode) makes the message; the
//! message of every other agent (through the bit-flip channel where there is one) reaches each
//! agent's A-Net in the same round; the A-Net gives Q(Same), Q(Different); actions are ε-greedy.
//! Episodes have one step, so the Q target is the team reward r (the paper's Eq. dqn_loss with
//! no bootstrap term, hence no target network), and the loss is mean (Q(o, m, a) − r)² over
//! episodes and agents. Its gradient flows from every receiver's A-Net back through the channel
//! and the unit into the senders' C-Net — this is DIAL. All agents share one C-Net and one
//! A-Net, as in the paper (and the PyTorch reference in `shared/bench`). Evaluation plays
//! fresh episodes from a separate RNG stream, greedily, with the unit in evaluation mode.

use burn::config::Config;
use burn::module::Module;
use burn::optim::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::{
    ANet, ANetConfig, BitFlipChannel, BitFlipChannelConfig, CNet, CNetConfig, ConfigError,
    Discretizer, DiscretizerConfig, Mode, comm_amplitude,
};
use burn_comm_envs::matrix::{MatrixConfig, MatrixGame};
use burn_comm_envs::{EnvError, EnvRng, VecEnv};
use thiserror::Error;

/// A configuration value out of range; the message names it.
#[derive(Debug, Error)]
pub enum DialError {
    /// The environment's configuration.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The unit's or the channel's configuration.
    #[error(transparent)]
    Comm(#[from] ConfigError),
    /// A trainer value.
    #[error("{field} must be {expected}, got {value}")]
    Value {
        /// The field.
        field: &'static str,
        /// What was expected.
        expected: &'static str,
        /// What came in.
        value: String,
    },
}

/// Every hyperparameter of a DIAL run on a matrix game; the defaults are the issue's, the same
/// for every discretization method.
#[derive(Config, Debug)]
pub struct DialConfig {
    /// The matrix game (N, M, message bits).
    pub env: MatrixConfig,
    /// The discretization unit (method, σ_G, τ).
    pub discretizer: DiscretizerConfig,
    /// The bit-flip channel between senders and receivers (error correction), if any.
    #[config(default = "None")]
    pub channel: Option<BitFlipChannelConfig>,
    /// E, episodes per training iteration.
    #[config(default = 64)]
    pub episodes_per_iteration: usize,
    /// Adam's learning rate.
    #[config(default = 1e-3)]
    pub learning_rate: f64,
    /// ε of the ε-greedy exploration.
    #[config(default = 0.05)]
    pub epsilon: f64,
    /// Hidden layers of the C-Net.
    #[config(default = "vec![64]")]
    pub cnet_hidden: Vec<usize>,
    /// Hidden layers of the A-Net.
    #[config(default = "vec![128, 128]")]
    pub anet_hidden: Vec<usize>,
    /// Gradient-norm clipping (0: off).
    #[config(default = 0.0)]
    pub grad_clip_norm: f64,
    /// Episodes per evaluation.
    #[config(default = 100)]
    pub eval_episodes: usize,
    /// The run's seed (parameters, noise, episodes, exploration).
    #[config(default = 0)]
    pub seed: u64,
}

impl DialConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), DialError> {
        self.env.validate()?;
        self.discretizer.validate()?;
        if let Some(c) = &self.channel {
            c.validate_for_bits(self.env.bits)?;
        }
        let bad = |field, expected, value: String| {
            Err(DialError::Value {
                field,
                expected,
                value,
            })
        };
        if self.episodes_per_iteration == 0 {
            return bad("episodes_per_iteration", "at least 1", "0".into());
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "at least 1", "0".into());
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                "learning_rate",
                "a finite number > 0",
                self.learning_rate.to_string(),
            );
        }
        if !(0.0..=1.0).contains(&self.epsilon) {
            return bad("epsilon", "in [0, 1]", self.epsilon.to_string());
        }
        if !(self.grad_clip_norm.is_finite() && self.grad_clip_norm >= 0.0) {
            return bad(
                "grad_clip_norm",
                "a finite number ≥ 0",
                self.grad_clip_norm.to_string(),
            );
        }
        Ok(())
    }
}

/// The shared networks of all agents.
#[derive(Module, Debug)]
pub struct DialAgents {
    /// Observation → message logits.
    pub cnet: CNet,
    /// Observation + received messages → Q(Same), Q(Different).
    pub anet: ANet,
    /// The discretization unit.
    pub disc: Discretizer,
}

/// What one training iteration did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationStats {
    /// The TD (here: regression-to-reward) loss.
    pub loss: f32,
    /// Mean team reward of the batch (ε-greedy, training-mode units).
    pub team_reward: f32,
    /// Mean |x| of the units' inputs, the paper's communication amplitude.
    pub comm_amplitude: f32,
}

/// One batch of played episodes.
struct Played {
    q: Tensor<2>,
    logits: Tensor<2>,
    actions: Vec<usize>,
    rewards: Vec<f32>,
}

/// The agents' networks with what connects them: the channel and who hears whom.
struct Team {
    agents: DialAgents,
    channel: Option<BitFlipChannel>,
    /// For each receiver in order, the other agents (receiver-major, ascending).
    senders: Tensor<1, Int>,
    device: Device,
}

impl Team {
    /// Plays one batch of episodes from `env` with the unit in `mode` and ε-greedy actions.
    fn play(
        &self,
        env: &mut VecEnv<MatrixGame>,
        mode: Mode,
        epsilon: f64,
        rng: &mut EnvRng,
    ) -> Played {
        let (agents, channel, device) = (&self.agents, self.channel.as_ref(), &self.device);
        let spec = env.spec();
        let (e, n, m, bits) = (
            env.n_episodes(),
            spec.n_agents(),
            spec.obs_sizes[0],
            spec.comm.bits[0],
        );
        let obs = env.reset(None);
        let obs = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [e * n, m]), device);
        let logits = agents.cnet.forward(obs.clone());
        let mut messages = agents
            .disc
            .forward(logits.clone(), mode)
            .reshape([e, n, bits]);
        let shared_channel = channel.filter(|c| !c.per_receiver());
        if let Some(c) = shared_channel {
            messages = c.forward(messages);
        }
        // Receiver r reads the messages of every other agent, in ascending order.
        let mut received = messages.select(1, self.senders.clone());
        if let Some(c) = channel.filter(|c| c.per_receiver()) {
            received = c.forward(received);
        }
        let received = received.reshape([e * n, (n - 1) * bits]);
        let q = agents.anet.forward(obs, received);
        let q_host = q
            .clone()
            .detach()
            .into_data()
            .try_into_vec_as::<f32>()
            .expect("f32 Q-values");
        let actions: Vec<usize> = q_host
            .chunks(2)
            .map(|qa| {
                if epsilon > 0.0 && rng.bernoulli(epsilon) {
                    rng.below(2)
                } else {
                    usize::from(qa[1] > qa[0])
                }
            })
            .collect();
        let rewards = env.step(&actions).rewards.to_vec();
        Played {
            q,
            logits,
            actions,
            rewards,
        }
    }
}

/// A DIAL run on a matrix game.
pub struct Dial {
    config: DialConfig,
    team: Team,
    optim: ModuleOptimizer,
    train_env: VecEnv<MatrixGame>,
    eval_env: VecEnv<MatrixGame>,
    explore_rng: EnvRng,
    iteration: usize,
}

impl Dial {
    /// Builds the run on an autodiff `device` (e.g. `default_cpu_device().autodiff()`).
    pub fn new(config: DialConfig, device: &Device) -> Result<Self, DialError> {
        config.validate()?;
        // ---- seeding: parameters and unit noise from the device RNG; episodes and exploration
        // from the environments' own RNGs, each stream derived from the run's seed ----
        device.seed(config.seed);
        let train_seed = config.seed.wrapping_mul(2).wrapping_add(1);
        let eval_seed = config.seed.wrapping_mul(2).wrapping_add(2);
        let explore_rng = EnvRng::new(config.seed ^ 0x0e7a_1b5e_ed00_0000);

        let env = &config.env;
        let (n, m, bits) = (env.n_agents, env.n_values, env.bits);
        let agents = DialAgents {
            cnet: CNetConfig::new(m, bits)
                .with_hidden(config.cnet_hidden.clone())
                .init(device),
            anet: ANetConfig::new(m, (n - 1) * bits, 2)
                .with_hidden(config.anet_hidden.clone())
                .init(device),
            disc: config.discretizer.try_init()?,
        };
        let mut adam = AdamConfig::new();
        if config.grad_clip_norm > 0.0 {
            adam = adam.with_grad_clipping(Some(GradientClippingConfig::Norm(
                config.grad_clip_norm as f32,
            )));
        }
        let channel = config.channel.as_ref().map(|c| c.try_init()).transpose()?;
        let mut train_env = VecEnv::new(env.build()?, config.episodes_per_iteration)?;
        train_env.seed(train_seed);
        let mut eval_env = VecEnv::new(env.build()?, config.eval_episodes)?;
        eval_env.seed(eval_seed);
        let senders: Vec<i64> = (0..n)
            .flat_map(|r| (0..n).filter(move |&s| s != r).map(|s| s as i64))
            .collect();
        let senders = Tensor::from_data(TensorData::new(senders, [n * (n - 1)]), device);
        Ok(Self {
            optim: adam.init(),
            config,
            team: Team {
                agents,
                channel,
                senders,
                device: device.clone(),
            },
            train_env,
            eval_env,
            explore_rng,
            iteration: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DialConfig {
        &self.config
    }

    /// The networks.
    pub fn agents(&self) -> &DialAgents {
        &self.team.agents
    }

    /// Training iterations done.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// One training iteration: a batch of ε-greedy episodes, the loss, one Adam step.
    pub fn train_iteration(&mut self) -> IterationStats {
        let played = self.team.play(
            &mut self.train_env,
            Mode::Train,
            self.config.epsilon,
            &mut self.explore_rng,
        );
        let device = &self.team.device;
        let rows = played.actions.len();
        let actions: Vec<i64> = played.actions.iter().map(|&a| a as i64).collect();
        let actions = Tensor::<2, Int>::from_data(TensorData::new(actions, [rows, 1]), device);
        let target =
            Tensor::<2>::from_data(TensorData::new(played.rewards.clone(), [rows, 1]), device);
        let q_taken = played.q.gather(1, actions);
        let loss = (q_taken - target).powi_scalar(2).mean();
        let loss_value = loss.clone().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &self.team.agents);
        let agents = self.team.agents.clone();
        self.team.agents = self.optim.step(self.config.learning_rate, agents, grads);
        self.iteration += 1;
        let n = self.train_env.spec().n_agents();
        IterationStats {
            loss: loss_value,
            team_reward: team_reward(&played.rewards, n),
            comm_amplitude: comm_amplitude(played.logits.detach()).into_scalar::<f32>(),
        }
    }

    /// Mean team reward (the shared reward, counted once) over `eval_episodes` fresh episodes,
    /// greedy, units in evaluation mode.
    pub fn evaluate(&mut self) -> f32 {
        let mut no_rng = EnvRng::new(0); // ε = 0 never draws
        let played = self
            .team
            .play(&mut self.eval_env, Mode::Eval, 0.0, &mut no_rng);
        team_reward(&played.rewards, self.eval_env.spec().n_agents())
    }
}

/// Mean over episodes of the team reward (every agent gets it; counted once).
fn team_reward(rewards: &[f32], n_agents: usize) -> f32 {
    let episodes = rewards.len() / n_agents;
    rewards.iter().step_by(n_agents).sum::<f32>() / episodes as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn_comm::Method;

    #[test]
    fn invalid_values_are_refused_with_their_name() {
        let cfg = DialConfig::new(
            MatrixConfig::simple(),
            DiscretizerConfig::new(Method::StDru),
        );
        let msg = |c: DialConfig| c.validate().unwrap_err().to_string();
        assert_eq!(
            msg(cfg.clone().with_epsilon(1.5)),
            "epsilon must be in [0, 1], got 1.5"
        );
        assert_eq!(
            msg(cfg.clone().with_learning_rate(0.0)),
            "learning_rate must be a finite number > 0, got 0"
        );
        assert_eq!(
            msg(cfg
                .clone()
                .with_channel(Some(BitFlipChannelConfig::new().with_flips(3)))),
            "flips (k) = 3 exceeds the message size of 2 bits"
        );
        assert_eq!(
            msg(DialConfig::new(MatrixConfig::new(1, 4), cfg.discretizer)),
            "n_agents (N) must be at least 2, got 1"
        );
    }

    #[test]
    fn team_reward_counts_the_shared_reward_once() {
        assert_eq!(team_reward(&[3.0, 3.0, 3.0, 1.0, 1.0, 1.0], 3), 2.0);
    }
}
