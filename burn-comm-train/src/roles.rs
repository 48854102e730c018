//! Roles: which agents share networks, the networks of each role, and what each role's
//! networks read from a batch of observations.
//!
//! Agents with the same role share their networks (matrix: all agents; speaker listener: none;
//! parallel speaker listener: the listeners; simple reference: both), as in the paper. A role is
//! (observation size, message bits, actions, incoming messages); networks shared by several
//! agents may read a one-hot agent index beside the observation (`agent_index`).
//!
//! Rows of a role's tensors are episode-major, then member: row `ep · k + j` is member j of
//! episode ep.

use burn::module::Module;
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::{ANet, ANetConfig, CNet, CNetConfig, ConfigError, Discretizer, DiscretizerConfig};
use burn_comm_envs::EnvSpec;

/// The networks of one role.
#[derive(Module, Debug)]
pub struct RoleNets {
    /// Observation → message logits (senders only).
    pub cnet: Option<CNet>,
    /// Observation + received messages → one output per action (actors only): DIAL's
    /// Q-values, COMA-DIAL's policy logits.
    pub anet: Option<ANet>,
}

/// Every role's networks and the unit.
#[derive(Module, Debug)]
pub struct Agents {
    /// One entry per role, in the order of [`Roles::all`].
    pub roles: Vec<RoleNets>,
    /// The discretization unit.
    pub disc: Discretizer,
}

/// What an acting role's A-Net remembers from one step to the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recurrence {
    /// The MLP A-Net: nothing.
    None,
    /// The recurrent A-Net stepped once from h₀ = 0 at every step (the one-step matrix games).
    OneStep,
    /// The recurrent A-Net whose state runs through the episode, the DIAL paper's agents: it
    /// reads the observation, the message heard and its own last action (one-hot, zeros at the
    /// first step), and the role's C-Net reads its new state (the message is sent after acting,
    /// heard at the next step).
    Carried,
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
    /// Message slots each member reads per step: one per incoming link, or one where the
    /// environment sums them ([`burn_comm_envs::Inbox::Summed`]).
    pub n_in: usize,
}

impl Role {
    /// Whether the role sends messages (has a C-Net).
    pub fn sends(&self) -> bool {
        self.bits > 0
    }

    /// Whether the role acts (has an A-Net).
    pub fn acts(&self) -> bool {
        self.n_actions > 1
    }

    /// Each row's entry of per-agent `[E, N]` values (`n` agents), in the role's row order.
    pub(crate) fn rows_of<T: Copy>(&self, per_agent: &[T], n: usize) -> Vec<T> {
        let e = per_agent.len() / n;
        let mut rows = Vec::with_capacity(e * self.members.len());
        for ep in 0..e {
            rows.extend(self.members.iter().map(|&a| per_agent[ep * n + a]));
        }
        rows
    }

    /// Each row's available actions (its first `n_actions` of `width`) from the `[E, N, width]`
    /// mask of `n` agents, in the role's row order: `[E · k, n_actions]` flat.
    pub(crate) fn rows_of_actions(&self, mask: &[bool], n: usize, width: usize) -> Vec<bool> {
        let e = mask.len() / (n * width).max(1);
        let mut rows = Vec::with_capacity(e * self.members.len() * self.n_actions);
        for ep in 0..e {
            for &a in &self.members {
                let start = (ep * n + a) * width;
                rows.extend_from_slice(&mask[start..start + self.n_actions]);
            }
        }
        rows
    }

    /// The `[E, N]` slot of row `row` (`n` agents).
    pub(crate) fn slot_of_row(&self, row: usize, n: usize) -> usize {
        let k = self.members.len();
        (row / k) * n + self.members[row % k]
    }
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

/// The roles of an environment and how they read its observations.
pub struct Roles {
    /// The roles, in order of their first member.
    pub all: Vec<Role>,
    /// N, the agents of the environment.
    pub n_agents: usize,
    /// Whether observations are one-hot (the matrix games).
    one_hot: bool,
    device: Device,
}

impl Roles {
    /// Groups the agents of `spec` into roles: by `groups` (a group index per agent, numbered
    /// in order of first agent: [`burn_comm_envs::Environment::role_groups`]) where given,
    /// otherwise the agents alike in observation size, bits, actions and incoming links share;
    /// with `agent_index`, networks shared by several agents read a one-hot agent index too;
    /// `one_hot`: the observations are one-hot.
    pub fn new(
        spec: &EnvSpec,
        groups: Option<&[usize]>,
        agent_index: bool,
        one_hot: bool,
        device: &Device,
    ) -> Self {
        let comm = &spec.comm;
        let key = |a: usize| {
            (
                spec.obs_sizes[a],
                comm.bits[a],
                spec.action_counts[a],
                comm.senders_of(a).len(),
            )
        };
        let same = |a: usize, b: usize| match groups {
            Some(g) => g[a] == g[b],
            None => key(a) == key(b),
        };
        let mut all: Vec<Role> = Vec::new();
        for a in 0..spec.n_agents() {
            let (obs_size, bits, n_actions, _) = key(a);
            let n_in = comm.slots_of(a);
            match all.iter_mut().find(|r| same(r.members[0], a)) {
                Some(r) => r.members.push(a),
                None => all.push(Role {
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
            for r in all.iter_mut().filter(|r| r.members.len() > 1) {
                r.index_cols = r.members.len();
            }
        }
        Self {
            all,
            n_agents: spec.n_agents(),
            one_hot,
            device: device.clone(),
        }
    }

    /// The acting roles with their index in [`Roles::all`].
    pub fn acting(&self) -> impl Iterator<Item = (usize, &Role)> {
        self.all.iter().enumerate().filter(|(_, r)| r.acts())
    }

    /// Fresh networks for every role (C-Nets for senders, A-Nets reading `bits`-bit messages
    /// for actors) and the unit, with recurrent A-Nets where `recurrence` says so (see
    /// [`burn_comm::ANet`]); a carried state's A-Net reads the last action too, and its C-Net
    /// the A-Net's last GRU layer; with `rial`, a C-Net gives one Q-value per message (2^bits).
    pub fn init_agents_with(
        &self,
        bits: usize,
        unit: &DiscretizerConfig,
        (cnet_hidden, anet_hidden): (&[usize], &[usize]),
        (recurrence, rial): (Recurrence, bool),
    ) -> Result<Agents, ConfigError> {
        let carried = recurrence == Recurrence::Carried;
        let roles = self
            .all
            .iter()
            .map(|r| {
                let input = r.obs_size + r.index_cols;
                let (cnet_input, last_action) = match (carried, anet_hidden.last()) {
                    (true, Some(&state)) => (state, r.n_actions),
                    _ => (input, 0),
                };
                RoleNets {
                    cnet: r.sends().then(|| {
                        let outputs = if rial { 1 << r.bits } else { r.bits };
                        CNetConfig::new(cnet_input, outputs)
                            .with_hidden(cnet_hidden.to_vec())
                            .init(&self.device)
                    }),
                    anet: r.acts().then(|| {
                        ANetConfig::new(input, r.n_in * bits + last_action, r.n_actions)
                            .with_hidden(anet_hidden.to_vec())
                            .with_recurrent(recurrence != Recurrence::None)
                            .init(&self.device)
                    }),
                }
            })
            .collect();
        Ok(Agents {
            roles,
            disc: unit.try_init()?,
        })
    }

    /// Every role's inputs for one step of `[E, N, W]` observations (`e` episodes, row width
    /// `width`).
    pub(crate) fn observe(&self, obs: &[f32], e: usize, width: usize) -> Vec<Input> {
        self.all
            .iter()
            .map(|r| self.role_input(r, obs, e, width))
            .collect()
    }

    /// The `[E·k, obs + index]` input rows of role `r` from `[E, N, W]` observations.
    fn role_input(&self, r: &Role, obs: &[f32], e: usize, width: usize) -> Input {
        let k = r.members.len();
        let index_col = |j: usize| (0..r.index_cols).map(move |i| if i == j { 1.0 } else { 0.0 });
        if self.one_hot {
            let mut index = Vec::with_capacity(e * k);
            let mut rest = Vec::with_capacity(e * k * r.index_cols);
            for ep in 0..e {
                for (j, &a) in r.members.iter().enumerate() {
                    let start = (ep * self.n_agents + a) * width;
                    let row = &obs[start..start + r.obs_size];
                    index.push(row.iter().position(|&v| v == 1.0).unwrap_or(0) as i64);
                    rest.extend(index_col(j));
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
                rows.extend(index_col(j));
            }
        }
        Input::Dense(Tensor::from_data(
            TensorData::new(rows, [e * k, cols]),
            &self.device,
        ))
    }
}

/// The index of the largest value (the first of ties): the greedy action.
pub(crate) fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}
