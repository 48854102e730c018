//! A population's networks and its message path: [`crate::comm`] for P members at once.
//!
//! The rows of a population's batch are member-major: P blocks of E episodes, member p's
//! episodes `p · E .. (p + 1) · E`, each block laid out as a single run's (episode-major, then
//! the role's agents; [`crate::roles`]). A role's rows are therefore `[P · E · k, ..]` in the
//! single-run code and `[P, E · k, ..]` here, the same memory: a reshape, never a copy. Member
//! p's networks read member p's rows only; its unit noise and channel flips come from its own
//! stream ([`MemberRng`]), drawn in its single run's order.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::nn::gru::Gru;
use burn::tensor::{Int, Tensor};
use burn_comm::population::{
    MemberRng, PopulationGru, PopulationMlp, member_categorical_noise, member_noise,
};
use burn_comm::{Discretizer, Mode};

use crate::comm::Comm;
use crate::error::TrainError;
use crate::roles::{Agents, Input, RoleNets};

/// The networks of one role, every member's stacked.
#[derive(Module, Debug)]
pub struct PopulationRoleNets {
    /// The C-Nets' MLPs (senders only).
    pub cnet: Option<PopulationMlp>,
    /// The A-Nets' MLPs (actors only; a recurrent A-Net's embedding and output layers).
    pub anet: Option<PopulationMlp>,
    /// A recurrent A-Net's GRU layers (after `anet`: the order a member's parameters are
    /// visited in, which its optimizer file follows).
    pub anet_gru: Option<Vec<PopulationGru>>,
}

/// Every role's networks, for P members: [`Agents`] with a population dimension.
#[derive(Module, Debug)]
pub struct PopulationAgents {
    /// One entry per role, in the order of [`crate::roles::Roles::all`].
    pub roles: Vec<PopulationRoleNets>,
}

impl PopulationAgents {
    /// Stacks the members' networks (copies).
    pub fn from_members(members: &[Agents]) -> Result<Self, TrainError> {
        let recurrent = |m: &Agents| -> Vec<bool> {
            let anets = m.roles.iter().map(|r| r.anet.as_ref());
            anets.map(|a| a.is_some_and(|a| a.is_recurrent())).collect()
        };
        if members
            .iter()
            .any(|m| recurrent(m) != recurrent(&members[0]))
        {
            return Err(TrainError::Unsupported(
                "a population's members need the same A-Nets (all recurrent or none)".into(),
            ));
        }
        let n_roles = members[0].roles.len();
        let roles = (0..n_roles)
            .map(|r| {
                let cnets: Option<Vec<_>> = members
                    .iter()
                    .map(|m| m.roles[r].cnet.as_ref().map(|c| c.mlp().clone()))
                    .collect();
                let anets: Option<Vec<_>> = members
                    .iter()
                    .map(|m| m.roles[r].anet.as_ref().map(|a| a.mlp().clone()))
                    .collect();
                // Layer by layer: each GRU layer of every member's recurrent A-Net.
                let grus: Option<Vec<&[Gru]>> = members
                    .iter()
                    .map(|m| m.roles[r].anet.as_ref()?.gru())
                    .collect();
                let anet_gru = grus.map(|grus| {
                    (0..grus[0].len())
                        .map(|l| {
                            let layer: Vec<Gru> = grus.iter().map(|g| g[l].clone()).collect();
                            PopulationGru::from_members(&layer)
                        })
                        .collect()
                });
                PopulationRoleNets {
                    cnet: cnets.map(|m| PopulationMlp::from_members(&m)),
                    anet: anets.map(|m| PopulationMlp::from_members(&m)),
                    anet_gru,
                }
            })
            .collect();
        Ok(Self { roles })
    }

    /// P, the number of members.
    pub fn n_members(&self) -> usize {
        let nets = self.roles.iter().flat_map(|r| [&r.cnet, &r.anet]);
        nets.flatten().map(|m| m.n_members()).next().unwrap_or(0)
    }

    /// Member `p`'s networks as a single run's [`Agents`]: `template` (a single run's
    /// networks of the same configuration, e.g. the member's own at the start) with member
    /// p's parameters in place (copies).
    pub fn member(&self, p: usize, template: &Agents) -> Agents {
        let roles = self
            .roles
            .iter()
            .zip(&template.roles)
            .map(|(pop, single)| RoleNets {
                cnet: single
                    .cnet
                    .clone()
                    .zip(pop.cnet.as_ref())
                    .map(|(c, m)| c.with_mlp(m.member(p))),
                anet: single.anet.clone().zip(pop.anet.as_ref()).map(|(a, m)| {
                    let a = a.with_mlp(m.member(p));
                    match &pop.anet_gru {
                        Some(layers) => a.with_gru(layers.iter().map(|g| g.member(p)).collect()),
                        None => a,
                    }
                }),
            })
            .collect();
        Agents {
            roles,
            disc: template.disc.clone(),
        }
    }
}

/// A role's observations for one step, per member: [`Input`] with the rows split `[P, E · k]`.
#[allow(clippy::large_enum_variant)] // a handful per step, as `Input`
pub(crate) enum MemberInput {
    Dense(Tensor<3>),
    OneHot {
        index: Tensor<2, Int>,
        width: usize,
        rest: Option<Tensor<3>>,
    },
}

impl MemberInput {
    /// `input`'s `P · R` rows as P members' R rows each.
    pub(crate) fn split(input: Input, n_members: usize) -> Self {
        match input {
            Input::Dense(x) => {
                let [rows, cols] = x.dims();
                MemberInput::Dense(x.reshape([n_members, rows / n_members, cols]))
            }
            Input::OneHot {
                index,
                width,
                rest,
                rows,
            } => MemberInput::OneHot {
                index: index.reshape([n_members, rows / n_members]),
                width,
                rest: rest.map(|r| {
                    let cols = r.dims()[1];
                    r.reshape([n_members, rows / n_members, cols])
                }),
            },
        }
    }

    /// Rows per member.
    fn rows(&self) -> usize {
        match self {
            MemberInput::Dense(x) => x.dims()[1],
            MemberInput::OneHot { index, .. } => index.dims()[1],
        }
    }

    /// The C-Nets' message logits, `[P, rows, bits]`.
    ///
    /// # Shapes
    /// - output: `[P, rows, bits]`
    fn cnet(&self, mlp: &PopulationMlp) -> Tensor<3> {
        match self {
            MemberInput::Dense(x) => mlp.forward(x.clone()),
            MemberInput::OneHot { index, width, rest } => {
                mlp.forward_one_hot(index.clone(), *width, rest.clone())
            }
        }
    }

    /// The A-Nets' outputs given what each row `received`, `[P, rows, n_in · bits]`, as
    /// [`burn_comm::ANet`]: the messages read after the observation's columns; a recurrent
    /// A-Net's embedding through its GRU layers (one step from h₀ = 0) before the output layer.
    ///
    /// # Shapes
    /// - `received`: `[P, rows, n_in · bits]`; output: `[P, rows, actions]` (`None` for a role without A-Net)
    fn anet(&self, nets: &PopulationRoleNets, received: Tensor<3>) -> Option<Tensor<3>> {
        let mlp = nets.anet.as_ref()?;
        let h = self.anet_first(mlp, received);
        Some(match &nets.anet_gru {
            None => mlp.forward_after_first(h),
            Some(layers) => {
                let h = layers.iter().fold(h, |h, layer| layer.step(h, None));
                mlp.layers[1].forward(h)
            }
        })
    }

    /// The A-Nets' first-layer pre-activation outputs (see [`MemberInput::anet`]).
    ///
    /// # Shapes
    /// - `received`: `[P, rows, n_in · bits]`; output: `[P, rows, hidden]`
    fn anet_first(&self, mlp: &PopulationMlp, received: Tensor<3>) -> Tensor<3> {
        let after = |x: Tensor<3>| {
            if received.dims()[2] == 0 {
                x
            } else {
                Tensor::cat(vec![x, received.clone()], 2)
            }
        };
        match self {
            MemberInput::Dense(x) => mlp.first(after(x.clone())),
            MemberInput::OneHot { index, width, rest } => {
                let rest = match rest {
                    Some(r) => after(r.clone()),
                    None => received.clone(),
                };
                mlp.first_one_hot(index.clone(), *width, Some(rest))
            }
        }
    }
}

/// The unit on every member's logits `[P, rows, width]`, member p's noise from `rngs[p]`:
/// elementwise for bits, over each symbol's K logits for symbols (as [`Comm::discretize`]).
///
/// # Shapes
/// - `logits`: `[P, rows, width]`; output: the same shape
fn discretize_members(
    comm: &Comm,
    disc: &Discretizer,
    logits: Tensor<3>,
    mode: Mode,
    rngs: &mut [MemberRng],
) -> Tensor<3> {
    match comm.vocab {
        None => match member_noise(disc, &logits, mode, rngs) {
            Some(noise) => disc.forward_with_noise(logits, noise, mode),
            None => disc.forward(logits, mode),
        },
        Some(k) => {
            let [p, rows, width] = logits.dims();
            // Member p's rows, symbol by symbol: the single run's `[rows, width / K, K]`.
            let symbols = logits.reshape([p, rows * width / k, k]);
            let out = match member_categorical_noise(disc, &symbols, mode, rngs) {
                Some(noise) => disc.forward_categorical_with_noise(symbols, noise, mode),
                None => disc.forward_categorical(symbols, mode),
            };
            out.reshape([p, rows, width])
        }
    }
}

/// [`Comm::send`] for a population: every sender's message, `[P · E, slots, bits]`, and each
/// sending role's unit inputs `[P, E · k, bits]`.
///
/// # Shapes
/// - output: the messages `[P·E, slots, bits]`; the logits, one `[P, E·k, bits]` per sending role
pub(crate) fn send_members(
    comm: &Comm,
    agents: &PopulationAgents,
    disc: &Discretizer,
    inputs: &[MemberInput],
    mode: Mode,
    rngs: &mut [MemberRng],
) -> (Tensor<3>, Vec<Tensor<3>>) {
    let p = rngs.len();
    let e = inputs[0].rows() / comm.role_sizes[0];
    let mut messages = Vec::new();
    let mut logits = Vec::new();
    for ((&k, net), x) in comm.role_sizes.iter().zip(&agents.roles).zip(inputs) {
        if let Some(cnet) = &net.cnet {
            let l = x.cnet(cnet);
            let m = discretize_members(comm, disc, l.clone(), mode, rngs);
            messages.push(m.reshape([p * e, k, comm.bits]));
            logits.push(l);
        }
    }
    let sent = if messages.is_empty() {
        Tensor::zeros([p * e, 1, comm.bits], comm.device())
    } else {
        Tensor::cat(messages, 1)
    };
    (sent, logits)
}

/// [`Comm::act`] for a population: every acting role's A-Net outputs, `[P, E · k, actions]`,
/// from the messages `heard` (`[P · E, slots, bits]`), member p's channel flips from
/// `rngs[p]`.
///
/// # Shapes
/// - `heard`: `[P·E, slots, bits]`
/// - output: per role, `[P, E·k, actions]` for an acting role, `None` for a silent one
pub(crate) fn act_members(
    comm: &Comm,
    agents: &PopulationAgents,
    inputs: &[MemberInput],
    heard: Tensor<3>,
    mode: Mode,
    rngs: &mut [MemberRng],
) -> Vec<Option<Tensor<3>>> {
    let p = rngs.len();
    let delivered = comm
        .links
        .as_ref()
        .map(|links| match comm.channel_in(mode) {
            Some(c) => match comm.vocab {
                Some(k) => c.route_symbols_members(heard, links.clone(), k, rngs),
                None => c.route_members(heard, links.clone(), rngs),
            },
            None => heard.select(1, links.clone()),
        });
    agents
        .roles
        .iter()
        .zip(inputs)
        .zip(&comm.ranges)
        .map(|((net, x), range)| {
            net.anet.as_ref()?;
            let rows = x.rows();
            let received = match (range, &delivered) {
                (Some((start, len, n_in)), Some(all)) => {
                    let mine = if *len == all.dims()[1] {
                        all.clone()
                    } else {
                        all.clone().narrow(1, *start, *len)
                    };
                    mine.reshape([p, rows, n_in * comm.bits])
                }
                _ => Tensor::zeros([p, rows, 0], comm.device()),
            };
            x.anet(net, received)
        })
        .collect()
}

/// `ids`'s module with the parameter values of `values` (matched in visiting order; the same
/// structure): a target network loaded or given back apart from its online network keeps
/// sharing the online network's parameter ids, as a clone does (the soft update matches by id).
pub(crate) fn with_values_of<M: Module>(ids: M, values: &M) -> M {
    struct Collect(Vec<Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let t = param.val().detach();
            let len = t.shape().num_elements();
            self.0.push(t.reshape([len]));
        }
    }
    struct Put(std::vec::IntoIter<Tensor<1>>);
    impl ModuleMapper for Put {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let value = self.0.next().expect("the same structure");
            param.map(|t| {
                let dims = t.dims();
                let require_grad = t.is_require_grad();
                let v = value.reshape(dims).detach();
                if require_grad { v.require_grad() } else { v }
            })
        }
    }
    let mut collect = Collect(Vec::new());
    values.visit(&mut collect);
    ids.map(&mut Put(collect.0.into_iter()))
}
