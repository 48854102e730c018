//! The differentiable channel shared by the trainers: which agents share networks (roles), who
//! hears whom and when, the message path C-Net → unit → bit-flip channel → A-Net, the run's
//! random streams, and the evaluation statistics.
//!
//! Agents with the same role share their networks (matrix: all agents; speaker listener: none;
//! parallel speaker listener: the listeners; simple reference: both), as in the paper; a role is
//! (observation size, message bits, actions, incoming messages).
//!
//! Seeding: every random draw of iteration i (unit noise and channel flips from the device RNG,
//! episodes, exploration) comes from streams derived from (seed, i), and every evaluation's
//! from (seed, i) on other streams. A run is therefore fixed by its seed, and a checkpoint needs
//! no RNG state beyond the iteration count: resuming replays exactly what an uninterrupted run
//! does.

use std::collections::HashMap;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::{
    ANet, ANetConfig, BitFlipChannel, CNet, CNetConfig, Discretizer, Mode, comm_amplitude,
};
use burn_comm_envs::{Delivery, splitmix64};

use crate::config::RunConfig;
use crate::env::TrainEnv;
use crate::error::TrainError;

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
pub struct Agents {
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
    pub(crate) fn sends(&self) -> bool {
        self.bits > 0
    }

    pub(crate) fn acts(&self) -> bool {
        self.n_actions > 1
    }
}

/// What one training iteration did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationStats {
    /// The loss that trains the agents: DIAL's TD loss, COMA-DIAL's actor loss.
    pub loss: f32,
    /// Mean team return of the batch (exploring, training-mode unit).
    pub team_return: f32,
    /// Mean |x| of the units' inputs, the paper's communication amplitude.
    pub comm_amplitude: f32,
    /// COMA-DIAL: the critic's TD loss.
    pub critic_loss: Option<f32>,
    /// COMA-DIAL: the scaled actor learning rate α used this iteration.
    pub actor_lr: Option<f32>,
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

/// Stream purposes (mixed into the per-iteration seeds).
pub(crate) const TRAIN_DEVICE: u64 = 1;
pub(crate) const TRAIN_EPISODES: u64 = 2;
pub(crate) const TRAIN_EXPLORE: u64 = 3;
pub(crate) const EVAL_DEVICE: u64 = 4;
pub(crate) const EVAL_EPISODES: u64 = 5;

/// The seed of stream `purpose` at `iteration` of a run seeded with `seed`.
pub(crate) fn stream(seed: u64, purpose: u64, iteration: usize) -> u64 {
    let mut s = seed
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(purpose.wrapping_mul(0xd1b5_4a32_d192_ed03))
        ^ (iteration as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    splitmix64(&mut s)
}

/// A role's observations for one step: dense rows, or (one-hot observations: the matrix
/// game) the index of each row's 1 plus any columns after the one-hot block, which lets the
/// first layers look up weight rows instead of multiplying by the one-hot matrix.
#[allow(clippy::large_enum_variant)] // a handful per step: boxing would buy nothing
pub(crate) enum Input {
    Dense(Tensor<2>),
    OneHot {
        index: Tensor<1, Int>,
        width: usize,
        rest: Option<Tensor<2>>,
        rows: usize,
    },
}

impl Input {
    pub(crate) fn rows(&self) -> usize {
        match self {
            Input::Dense(x) => x.dims()[0],
            Input::OneHot { rows, .. } => *rows,
        }
    }

    pub(crate) fn cnet(&self, cnet: &CNet) -> Tensor<2> {
        match self {
            Input::Dense(x) => cnet.forward(x.clone()),
            Input::OneHot {
                index, width, rest, ..
            } => cnet.forward_one_hot(index.clone(), *width, rest.clone()),
        }
    }

    pub(crate) fn anet(&self, anet: &ANet, received: Tensor<2>) -> Tensor<2> {
        match self {
            Input::Dense(x) => anet.forward(x.clone(), received),
            Input::OneHot {
                index, width, rest, ..
            } => anet.forward_one_hot(index.clone(), *width, rest.clone(), received),
        }
    }
}

/// The fixed wiring: roles, who hears whom, the channel, the device.
pub(crate) struct Wiring {
    pub(crate) roles: Vec<Role>,
    /// Per role: for each member, the sender slots it reads (member-major), as an index tensor.
    pub(crate) inbox: Vec<Option<Tensor<1, Int>>>,
    pub(crate) n_slots: usize,
    pub(crate) bits: usize,
    pub(crate) delivery: Delivery,
    pub(crate) channel: Option<BitFlipChannel>,
    pub(crate) n_agents: usize,
    pub(crate) episode_length: usize,
    /// Whether observations are one-hot (the matrix games).
    pub(crate) one_hot: bool,
    pub(crate) device: Device,
}

impl Wiring {
    pub(crate) fn new(
        config: &RunConfig,
        env: &TrainEnv,
        device: &Device,
        agent_index: bool,
    ) -> Result<Self, TrainError> {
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
        if agent_index {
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

    pub(crate) fn init_agents(
        &self,
        config: &RunConfig,
        cnet_hidden: &[usize],
        anet_hidden: &[usize],
    ) -> Result<Agents, TrainError> {
        let roles = self
            .roles
            .iter()
            .map(|r| {
                let input = r.obs_size + r.index_cols;
                RoleNets {
                    cnet: r.sends().then(|| {
                        CNetConfig::new(input, r.bits)
                            .with_hidden(cnet_hidden.to_vec())
                            .init(&self.device)
                    }),
                    anet: r.acts().then(|| {
                        ANetConfig::new(input, r.n_in * self.bits, r.n_actions)
                            .with_hidden(anet_hidden.to_vec())
                            .init(&self.device)
                    }),
                }
            })
            .collect();
        Ok(Agents {
            roles,
            disc: config.discretizer().try_init()?,
        })
    }

    /// Every role's inputs for one step of `[E, N, W]` observations.
    pub(crate) fn inputs(&self, obs: &[f32], e: usize, width: usize) -> Vec<Input> {
        self.roles
            .iter()
            .map(|r| self.role_obs(r, obs, e, width))
            .collect()
    }

    /// The `[E·k, obs + index]` input rows of role `r` (episode-major) from `[E, N, W]`.
    pub(crate) fn role_obs(&self, r: &Role, obs: &[f32], e: usize, width: usize) -> Input {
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

    /// Every sender's message this step, `[E, slots, bits]`, and the units' inputs.
    pub(crate) fn send(
        &self,
        nets: &Agents,
        inputs: &[Input],
        mode: Mode,
    ) -> (Tensor<3>, Vec<Tensor<2>>) {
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
    pub(crate) fn act(
        &self,
        nets: &Agents,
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

pub(crate) fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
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
pub(crate) fn soft_update<M: Module>(target: M, online: &M, tau: f64) -> M {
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

/// Mean |x| over every unit input of the batch, on the device, `[1]` (zero without messages).
pub(crate) fn amplitude_on_device(logits: Vec<Tensor<2>>, device: &Device) -> Tensor<1> {
    if logits.is_empty() {
        return Tensor::zeros([1], device);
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
    comm_amplitude(all.reshape([1, len])).reshape([1])
}

/// Mean |x| over every unit input of the batch (one host read).
pub(crate) fn amplitude(logits: Vec<Tensor<2>>, device: &Device) -> f32 {
    read_host(amplitude_on_device(logits, device))[0]
}

thread_local! {
    static HOST_READS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// Device → host reads the trainers have made on this thread so far.
///
/// Every read of tensor data in DIAL and COMA-DIAL goes through one function that counts it, so
/// the difference over an iteration is the number of times that iteration waited for the
/// device. On a GPU each read is a synchronization point; uploads (observations, rewards,
/// actions) are not counted, they do not wait.
pub fn host_reads() -> u64 {
    HOST_READS.with(|c| c.get())
}

/// The elements of `t` as f32 on the host: one counted read (see [`host_reads`]).
pub(crate) fn read_host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    HOST_READS.with(|c| c.set(c.get() + 1));
    t.into_data()
        .try_into_vec_as::<f32>()
        .expect("the trainers' tensors are float")
}

/// Several `[1]` statistics read back in one counted read.
pub(crate) fn read_scalars(scalars: Vec<Tensor<1>>) -> Vec<f32> {
    read_host(Tensor::cat(scalars, 0))
}

/// Mean over episodes of the mean over agents of the `[E, N]` returns.
pub(crate) fn team_mean(returns: &[f32], n: usize) -> f32 {
    let e = returns.len() / n;
    returns.iter().sum::<f32>() / (e * n) as f32
}

pub(crate) fn eval_result(returns: &[f32], n: usize, comm_amplitude: f32) -> EvalResult {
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
}
