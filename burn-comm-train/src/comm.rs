//! The differentiable message path, the heart of DIAL, for P members at once: every
//! sender's C-Net → the discretization unit → the bit-flip channel (where the experiment has
//! one) → the receivers' A-Nets, in the same round (the matrix games) or at the next step
//! (MPE, zeros at t = 0). A single run is P = 1.
//!
//! One step of either trainer's play reads, in order:
//! ```text
//! let inputs = roles.observe(&obs, pe, width);           // roles.rs, then split per member
//! let mut draws = Draws::Streams { rngs, tape };         // the members' streams (kept on a tape)
//! let (sent, logits) = send_members(&comm, &agents, &disc, &inputs, mode, &mut draws);
//! let heard = in_flight.exchange(sent);                  // same round, or next step
//! let outputs = act_members(&comm, &agents, &inputs, heard, mode, &mut draws);
//! ```
//! and the learning pass over all steps, on the steps' inputs side by side and the tape:
//! ```text
//! let (outputs, logits) = pass_members(&comm, &agents, &disc, (&inputs, steps), mode, &mut tape.over_steps(p));
//! ```
//! Nothing here is detached: a receiver's loss flows back through its A-Net, the channel
//! (∂m'/∂m = ±1) and the unit's backward into the senders' C-Nets.
//!
//! Senders have slots: senders in role order, members in order. Each acting role's members
//! read their senders' slots (member-major: `links`), routed and corrupted as
//! [`BitFlipChannel::route_members`] (bits: the flip mask through `Draws`) or
//! [`BitFlipChannel::route_symbols_members`] (symbols) do, once per step for all receivers.
//!
//! The rows of a batch are member-major: P blocks of E episodes, member p's episodes
//! `p · E .. (p + 1) · E`, each block episode-major, then the role's agents
//! ([`crate::roles`]). A role's rows are `[P · E · k, ..]` as observed and `[P, E · k, ..]`
//! here, the same memory: a reshape, never a copy; over all steps, `[P, T · E · k, ..]`, member
//! p's steps one after another. Member p's networks read member p's rows
//! only; its unit noise and channel flips come from its own stream ([`MemberRng`]), drawn as
//! the device RNG seeded with its stream would draw them.

use std::sync::Arc;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::nn::gru::Gru;
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::population::{
    MemberRng, PopulationGru, PopulationMlp, member_categorical_noise, member_noise,
};
use burn_comm::{BitFlipChannel, Discretizer, Mode, Unit};
use burn_comm_envs::{BatchEnv, Delivery, EnvSpec};

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::roles::{Agents, Input, RoleNets, Roles};

/// Who hears whom, when, and through which channel.
pub(crate) struct Comm {
    /// Per role: its members' links in `links` as (start, length, links per member), for the
    /// acting roles that read messages.
    pub(crate) ranges: Vec<Option<(usize, usize, usize)>>,
    /// Every link's sender slot, all acting roles in order (None: nobody reads).
    pub(crate) links: Option<Tensor<1, Int>>,
    /// Each entry of `links`: its index in the spec's links (whose step masks say whether it
    /// carries a message: [`LinkMasks`]).
    link_entries: Vec<usize>,
    /// L, the links of the spec.
    n_spec_links: usize,
    /// Members per role.
    pub(crate) role_sizes: Vec<usize>,
    /// Sender slots.
    pub(crate) n_slots: usize,
    /// The message vector's width: bits, or symbols · K.
    pub(crate) bits: usize,
    /// K for symbol messages (one-hots of K side by side), None for bits.
    pub(crate) vocab: Option<usize>,
    /// Same round or next step.
    pub(crate) delivery: Delivery,
    /// The bit-flip channel, where the experiment has one.
    pub(crate) channel: Option<BitFlipChannel>,
    /// The channel corrupts evaluation messages only (training messages arrive intact).
    channel_eval_only: bool,
    device: Device,
}

impl Comm {
    /// The links of `spec` among `roles`, for messages of `bits` bits (or `bits / K` symbols
    /// from a vocabulary of K = `vocab`).
    pub(crate) fn new(
        spec: &EnvSpec,
        roles: &Roles,
        bits: usize,
        vocab: Option<usize>,
        channel: Option<BitFlipChannel>,
        channel_eval_only: bool,
        device: &Device,
    ) -> Result<Self, TrainError> {
        let comm = &spec.comm;
        if comm.bits.iter().any(|&b| b != 0 && b != bits) {
            return Err(TrainError::Unsupported(format!(
                "environment `{}` declares senders of {:?} bits (EnvSpec.comm.bits) for messages \
                 {bits} wide ([env] bits, or vocab_size · message_length): every sender sends \
                 one message of that width",
                spec.name, comm.bits
            )));
        }
        let mut slot_of = vec![usize::MAX; spec.n_agents()];
        let mut n_slots = 0;
        for r in roles.all.iter().filter(|r| r.sends()) {
            for &a in &r.members {
                slot_of[a] = n_slots;
                n_slots += 1;
            }
        }
        let mut links: Vec<i64> = Vec::new();
        let mut link_entries = Vec::new();
        let ranges = roles
            .all
            .iter()
            .map(|r| {
                (r.acts() && r.n_in > 0).then(|| {
                    let start = links.len();
                    for &a in &r.members {
                        let incoming = comm
                            .links
                            .iter()
                            .enumerate()
                            .filter(|(_, l)| l.receiver == a);
                        for (i, l) in incoming {
                            links.push(slot_of[l.sender] as i64);
                            link_entries.push(i);
                        }
                    }
                    (start, links.len() - start, r.n_in)
                })
            })
            .collect();
        let len = links.len();
        Ok(Self {
            ranges,
            links: (len > 0).then(|| Tensor::from_data(TensorData::new(links, [len]), device)),
            link_entries,
            n_spec_links: comm.links.len(),
            role_sizes: roles.all.iter().map(|r| r.members.len()).collect(),
            n_slots,
            bits,
            vocab,
            delivery: comm.delivery,
            channel,
            channel_eval_only,
            device: device.clone(),
        })
    }

    /// The device of the message tensors.
    pub(crate) fn device(&self) -> &Device {
        &self.device
    }

    /// Messages in flight for `e` episodes (nothing sent yet).
    pub(crate) fn in_flight(&self, e: usize) -> InFlight {
        InFlight {
            delivery: self.delivery,
            pending: Tensor::zeros([e, self.n_slots.max(1), self.bits], &self.device),
        }
    }
}

impl Comm {
    /// The channel messages pass through in `mode`'s plays (none in training ones where the
    /// channel is for evaluation only).
    pub(crate) fn channel_in(&self, mode: Mode) -> Option<&BitFlipChannel> {
        self.channel
            .as_ref()
            .filter(|_| !(self.channel_eval_only && mode == Mode::Train))
    }
}

/// The messages between two steps: what receivers read now, given what was just sent.
pub(crate) struct InFlight {
    delivery: Delivery,
    /// Sent at t − 1 (next-step delivery).
    pending: Tensor<3>,
}

impl InFlight {
    /// What receivers read this step when `sent` was just sent: `sent` itself in the same
    /// round, otherwise the previous step's messages (zeros at t = 0), keeping `sent` for the
    /// next step.
    ///
    /// # Shapes
    /// - `sent`, output: `[E, slots, bits]`
    pub(crate) fn exchange(&mut self, sent: Tensor<3>) -> Tensor<3> {
        match self.delivery {
            Delivery::SameRound => sent,
            Delivery::NextStep => std::mem::replace(&mut self.pending, sent),
        }
    }
}

/// The links a play's receivers heard at each step, where some link was silent (an
/// environment whose links change from step to step: [`burn_comm_envs::Environment::hears`]).
#[derive(Default)]
pub(crate) struct LinkMasks {
    /// Per step: `[P · E, entries]` (1: heard, 0: silent) where some entry was silent.
    steps: Vec<Option<Vec<f32>>>,
    /// P and P · E.
    members: usize,
    episodes: usize,
}

impl LinkMasks {
    /// Records the links of a step from the environment's `[P · E, L]` `links` and returns the
    /// step's mask of the delivered messages, `[P · E, entries, 1]`; None where every entry is
    /// heard.
    pub(crate) fn push(&mut self, comm: &Comm, links: &[bool], p: usize) -> Option<Tensor<3>> {
        let (entries, n_links) = (&comm.link_entries, comm.n_spec_links);
        if entries.is_empty() {
            return None;
        }
        let pe = links.len() / n_links;
        (self.members, self.episodes) = (p, pe);
        let mask: Vec<f32> = (0..pe)
            .flat_map(|e| entries.iter().map(move |&l| (e, l)))
            .map(|(e, l)| if links[e * n_links + l] { 1.0 } else { 0.0 })
            .collect();
        let silent = mask.contains(&0.0);
        let tensor = silent.then(|| {
            let data = TensorData::new(mask.clone(), [pe, entries.len(), 1]);
            Tensor::from_data(data, comm.device())
        });
        self.steps.push(silent.then_some(mask));
        tensor
    }

    /// Every step's mask side by side, `[P · T · E, entries, 1]` (member-major, then step,
    /// then episode: the rows of a pass over all steps); None where every link was heard.
    pub(crate) fn over_steps(&self, comm: &Comm) -> Option<Tensor<3>> {
        if self.steps.iter().all(Option::is_none) {
            return None;
        }
        let (p, pe, n) = (self.members, self.episodes, comm.link_entries.len());
        let heard = vec![1.0; pe * n];
        let e = pe / p;
        let mut all = Vec::with_capacity(self.steps.len() * pe * n);
        for m in 0..p {
            for step in &self.steps {
                let step = step.as_ref().unwrap_or(&heard);
                all.extend_from_slice(&step[m * e * n..(m + 1) * e * n]);
            }
        }
        let rows = all.len() / n;
        Some(Tensor::from_data(
            TensorData::new(all, [rows, n, 1]),
            comm.device(),
        ))
    }
}

/// The unit at training iteration `it`: σ_G and τ from the config's schedules, and the user's
/// own unit of `current`, if it has one, kept in place of the method.
pub(crate) fn unit_at(config: &RunConfig, current: &Discretizer, it: usize) -> Discretizer {
    let unit = config.discretizer_at(it).try_init();
    let unit = unit.expect("the schedules are validated with the config");
    match current.custom_unit() {
        Some(custom) => unit.with_unit(custom.clone()),
        None => unit,
    }
}

/// Checks that a user's unit fits `config` (a name, and a categorical form for symbol
/// messages) and records its name as `unit.custom`.
pub(crate) fn adopt_unit(config: &mut RunConfig, unit: &dyn Unit) -> Result<(), TrainError> {
    if config.message().vocab().is_some() && !unit.categorical() {
        return Err(TrainError::Unsupported(format!(
            "unit `{}` has no categorical form (Unit::categorical is false), and env.vocab_size \
             asks for symbol messages",
            unit.name()
        )));
    }
    config.unit.custom = Some(unit.name().to_string());
    config.validate()
}

/// [`adopt_unit`] for every member of a population, checking that the unit takes its noise
/// where there are several members (a population draws each member's from the member's own
/// stream; a unit drawing its own from the device RNG cannot be given it). `None`:
/// [`no_custom_unit`] for each. Returns whether the unit draws its own noise (then a single
/// run: the trainer seeds the device RNG with the run's streams for it).
pub(crate) fn adopt_population_unit(
    configs: &mut [RunConfig],
    unit: Option<&Arc<dyn Unit>>,
) -> Result<bool, TrainError> {
    let Some(unit) = unit else {
        configs.iter().try_for_each(no_custom_unit)?;
        return Ok(false);
    };
    for config in configs.iter_mut() {
        adopt_unit(config, unit.as_ref())?;
    }
    let Some(first) = configs.first() else {
        return Ok(false);
    };
    let symbols = first.message().vocab().is_some();
    let disc = first.discretizer().try_init()?.with_unit(unit.clone());
    let own_noise = !disc.takes_noise(symbols);
    if own_noise && configs.len() > 1 {
        let (form, kind, forward) = match symbols {
            false => ("", "noise_kind", "forward_with_noise"),
            true => (
                "categorical ",
                "categorical_noise_kind",
                "forward_categorical_with_noise",
            ),
        };
        return Err(TrainError::Unsupported(format!(
            "unit `{}` draws its own {form}noise (Unit::{kind} is None), which a population \
             cannot give each member from its own stream; say which noise it takes in \
             Unit::{kind} (Some(NoiseKind::None) for none) and use it in Unit::{forward}, or \
             train its seeds as single runs",
            unit.name()
        )));
    }
    Ok(own_noise)
}

/// Puts the user's `unit` (where given) in each member's networks.
pub(crate) fn put_unit(members: &mut [Agents], unit: Option<&Arc<dyn Unit>>) {
    if let Some(unit) = unit {
        for m in members {
            m.disc = m.disc.clone().with_unit(unit.clone());
        }
    }
}

/// Refuses a config naming a user's unit when none is given (a binary cannot rebuild it).
pub(crate) fn no_custom_unit(config: &RunConfig) -> Result<(), TrainError> {
    match &config.unit.custom {
        Some(name) => Err(TrainError::Unsupported(format!(
            "this run trained the user's own unit `{name}` (unit.custom), which is not built \
             in; build it through the library with `Dial::with_unit` / `ComaDial::with_unit` \
             (or `Run::create_with_unit` / `Run::resume_with_unit`; seeds as a population: \
             `PopulationRun::create_with_unit` / `resume_with_unit`)"
        ))),
        None => Ok(()),
    }
}

/// The roles of `env`, the message path between them and fresh networks, as `config` and a
/// trainer's network sizes say (both trainers start this way).
pub(crate) fn wire_agents(
    config: &RunConfig,
    env: &dyn BatchEnv,
    agent_index: bool,
    cnet_hidden: &[usize],
    anet_hidden: &[usize],
    device: &Device,
) -> Result<(Roles, Comm, Agents), TrainError> {
    let spec = env.spec();
    let groups = env.role_groups();
    let one_hot = env.one_hot_observations();
    let roles = Roles::new(spec, groups.as_deref(), agent_index, one_hot, device);
    let channel = config.channel_config().map(|c| c.try_init()).transpose()?;
    let vocab = config.message().vocab();
    let eval_only = config.channel.as_ref().is_some_and(|c| c.eval_only);
    let comm = Comm::new(
        spec,
        &roles,
        config.bits(),
        vocab,
        channel,
        eval_only,
        device,
    )?;
    let recurrent_anet = config.dial().is_some_and(|d| d.recurrent_anet);
    let agents = roles.init_agents_with(
        config.bits(),
        &config.discretizer(),
        cnet_hidden,
        anet_hidden,
        recurrent_anet,
    )?;
    Ok((roles, comm, agents))
}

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

    /// The steps' inputs side by side: per member, step after step (`[P, T · rows, ..]`).
    pub(crate) fn cat_steps(steps: Vec<MemberInput>) -> Self {
        let mut dense = Vec::new();
        let (mut index, mut rest, mut one_hot_width) = (Vec::new(), Vec::new(), 0);
        for step in steps {
            match step {
                MemberInput::Dense(x) => dense.push(x),
                MemberInput::OneHot {
                    index: i,
                    width,
                    rest: r,
                } => {
                    index.push(i);
                    rest.extend(r);
                    one_hot_width = width;
                }
            }
        }
        if !dense.is_empty() {
            return MemberInput::Dense(Tensor::cat(dense, 1));
        }
        MemberInput::OneHot {
            index: Tensor::cat(index, 1),
            width: one_hot_width,
            rest: (!rest.is_empty()).then(|| Tensor::cat(rest, 1)),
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

/// Where a pass's random draws — the unit's noise, the channel's flip masks — come from.
pub(crate) enum Draws<'a> {
    /// Member p's from `rngs[p]`, now; written to `tape` (one step's draws, in draw order)
    /// where one is given.
    Streams {
        rngs: &'a mut [MemberRng],
        tape: Option<&'a mut Vec<Option<Tensor<3>>>>,
    },
    /// A played batch's draws over all its steps, in draw order ([`Tape::over_steps`]).
    Replay {
        n_members: usize,
        draws: std::vec::IntoIter<Option<Tensor<3>>>,
    },
}

impl<'a> Draws<'a> {
    /// Draws from the members' streams, kept nowhere.
    pub(crate) fn streams(rngs: &'a mut [MemberRng]) -> Self {
        Draws::Streams { rngs, tape: None }
    }

    /// P.
    fn n_members(&self) -> usize {
        match self {
            Draws::Streams { rngs, .. } => rngs.len(),
            Draws::Replay { n_members, .. } => *n_members,
        }
    }

    /// The next draw, shaped `dims`: `draw` on the streams (and onto the tape), or the
    /// tape's next.
    fn next<const D: usize>(
        &mut self,
        dims: [usize; D],
        draw: impl FnOnce(&mut [MemberRng]) -> Option<Tensor<D>>,
    ) -> Option<Tensor<D>> {
        match self {
            Draws::Streams { rngs, tape } => {
                let d = draw(rngs);
                if let Some(tape) = tape {
                    let p = rngs.len();
                    tape.push(d.clone().map(|t| {
                        // `[P, .., last]`, member-major, as `[P, rest, last]`.
                        let last = dims[D - 1];
                        t.reshape([p, dims.iter().product::<usize>() / (p * last), last])
                    }));
                }
                d
            }
            Draws::Replay { draws, .. } => {
                let d = draws.next().expect("a replay draws as its play drew");
                d.map(|t| t.reshape(dims))
            }
        }
    }

    /// The channel's flip mask for `message`, `[P · rows, .., bits]`.
    fn flip_mask(&mut self, channel: &BitFlipChannel, message: &Tensor<3>) -> Tensor<3> {
        let draw = |rngs: &mut [MemberRng]| Some(channel.sample_member_flip_mask(message, rngs));
        self.next(message.dims(), draw).expect("a flip mask")
    }
}

/// Every step's draws of a played batch (each `[P, rows, last]`), for its replay.
#[derive(Default)]
pub(crate) struct Tape {
    steps: Vec<Vec<Option<Tensor<3>>>>,
}

impl Tape {
    /// The next step's draws, to write.
    pub(crate) fn step(&mut self) -> &mut Vec<Option<Tensor<3>>> {
        self.steps.push(Vec::new());
        self.steps.last_mut().expect("just pushed")
    }

    /// The draws of all steps at once, in the draw order of one step: each draw's steps side
    /// by side, `[P, T · rows, last]` (member-major, then step-major: the rows of a pass over
    /// all steps).
    pub(crate) fn over_steps(self, n_members: usize) -> Draws<'static> {
        let n_draws = self.steps.first().map_or(0, Vec::len);
        let mut columns: Vec<Vec<Tensor<3>>> = vec![Vec::new(); n_draws];
        let mut present = vec![true; n_draws];
        for step in self.steps {
            for (i, d) in step.into_iter().enumerate() {
                match d {
                    Some(t) => columns[i].push(t),
                    None => present[i] = false,
                }
            }
        }
        let draws: Vec<Option<Tensor<3>>> = columns
            .into_iter()
            .zip(present)
            .map(|(c, here)| (here && !c.is_empty()).then(|| Tensor::cat(c, 1)))
            .collect();
        Draws::Replay {
            n_members,
            draws: draws.into_iter(),
        }
    }
}

/// The unit on every member's logits `[P, rows, width]`, member p's noise from `draws`:
/// elementwise for bits, over each symbol's K logits for symbols (`[P, rows, length, K]` as
/// `[P, rows · length, K]`).
///
/// # Shapes
/// - `logits`: `[P, rows, width]`; output: the same shape
fn discretize_members(
    comm: &Comm,
    disc: &Discretizer,
    logits: Tensor<3>,
    mode: Mode,
    draws: &mut Draws<'_>,
) -> Tensor<3> {
    match comm.vocab {
        None => {
            let noise = draws.next(logits.dims(), |rngs| {
                member_noise(disc, &logits, mode, rngs)
            });
            match noise {
                Some(noise) => disc.forward_with_noise(logits, noise, mode),
                None => disc.forward(logits, mode),
            }
        }
        Some(k) => {
            let [p, rows, width] = logits.dims();
            // Member p's rows, symbol by symbol: the single run's `[rows, width / K, K]`.
            let symbols = logits.reshape([p, rows * width / k, k]);
            let noise = draws.next(symbols.dims(), |rngs| {
                member_categorical_noise(disc, &symbols, mode, rngs)
            });
            let out = match noise {
                Some(noise) => disc.forward_categorical_with_noise(symbols, noise, mode),
                None => disc.forward_categorical(symbols, mode),
            };
            out.reshape([p, rows, width])
        }
    }
}

/// Every sender's message, `[P · E, slots, bits]`, and each sending role's unit inputs
/// `[P, E · k, bits]`; E: the episodes of a step, or T · E in a pass over all steps.
///
/// # Shapes
/// - output: the messages `[P·E, slots, bits]`; the logits, one `[P, E·k, bits]` per sending role
pub(crate) fn send_members(
    comm: &Comm,
    agents: &PopulationAgents,
    disc: &Discretizer,
    inputs: &[MemberInput],
    mode: Mode,
    draws: &mut Draws<'_>,
) -> (Tensor<3>, Vec<Tensor<3>>) {
    let p = draws.n_members();
    let e = inputs[0].rows() / comm.role_sizes[0];
    let mut messages = Vec::new();
    let mut logits = Vec::new();
    for ((&k, net), x) in comm.role_sizes.iter().zip(&agents.roles).zip(inputs) {
        if let Some(cnet) = &net.cnet {
            let l = x.cnet(cnet);
            let m = discretize_members(comm, disc, l.clone(), mode, draws);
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

/// Every acting role's A-Net outputs, `[P, E · k, actions]`, from the messages `heard`
/// (`[P · E, slots, bits]`), member p's channel flips from `draws`; on a link that `links`
/// silences (0) the receiver reads zeros.
///
/// # Shapes
/// - `heard`: `[P·E, slots, bits]`; `links`: `[P·E, entries, 1]`
/// - output: per role, `[P, E·k, actions]` for an acting role, `None` for a silent one
pub(crate) fn act_members(
    comm: &Comm,
    agents: &PopulationAgents,
    inputs: &[MemberInput],
    (heard, links): (Tensor<3>, Option<Tensor<3>>),
    mode: Mode,
    draws: &mut Draws<'_>,
) -> Vec<Option<Tensor<3>>> {
    let p = draws.n_members();
    let delivered = delivered_members(comm, heard, mode, draws);
    let delivered = match (delivered, links) {
        (Some(d), Some(mask)) => Some(d * mask),
        (d, _) => d,
    };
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

/// What every link delivers of the messages `heard`: routed to its receiver, through the
/// channel in `mode` (member p's flips from `draws`), `[P · E, entries, bits]`; None where
/// nobody reads.
fn delivered_members(
    comm: &Comm,
    heard: Tensor<3>,
    mode: Mode,
    draws: &mut Draws<'_>,
) -> Option<Tensor<3>> {
    comm.links.as_ref().map(|links| {
        let links = links.clone();
        let Some(c) = comm.channel_in(mode) else {
            return heard.select(1, links);
        };
        if let Some(k) = comm.vocab {
            let Draws::Streams { rngs, .. } = draws else {
                unreachable!("symbol channels are not replayed (Comm::replays)")
            };
            return c.route_symbols_members(heard, links, k, rngs);
        }
        // Per receiver: one mask over the routed copies; shared: one per sender's message.
        let mut corrupt = |m: Tensor<3>| {
            let mask = draws.flip_mask(c, &m);
            c.forward_with_mask(m, mask)
        };
        match c.per_receiver() {
            true => corrupt(heard.select(1, links)),
            false => corrupt(heard).select(1, links),
        }
    })
}

/// One pass over all `steps` steps of a played batch at once: every sending role's C-Net on
/// every step's observations, the unit, the delivery (a step's messages into the next step's
/// A-Nets, zeros into the first; or the same step's), the channel and every acting role's
/// A-Net, with the draws of `draws` — what the step-by-step play computes, as one graph. The
/// agents carry nothing else from one step to the next.
///
/// # Shapes
/// - `inputs`: per role, `[P, T·E·k, ..]` (member-major, then step-major:
///   [`MemberInput::cat_steps`])
/// - output: per role `[P, T·E·k, actions]` (`None`: a silent role); per sending role the
///   logits `[P, T·E·k, bits]`
pub(crate) fn pass_members(
    comm: &Comm,
    agents: &PopulationAgents,
    disc: &Discretizer,
    (inputs, steps, links): (&[MemberInput], usize, Option<Tensor<3>>),
    mode: Mode,
    draws: &mut Draws<'_>,
) -> (Vec<Option<Tensor<3>>>, Vec<Tensor<3>>) {
    let (sent, logits) = send_members(comm, agents, disc, inputs, mode, draws);
    let heard = match comm.delivery {
        Delivery::SameRound => sent,
        Delivery::NextStep => {
            let [rows, slots, bits] = sent.dims();
            let p = draws.n_members();
            let width = rows / (p * steps) * slots * bits;
            let first = Tensor::zeros([p, 1, width], comm.device());
            if steps == 1 {
                first.reshape([rows, slots, bits])
            } else {
                let earlier = sent.reshape([p, steps, width]).narrow(1, 0, steps - 1);
                Tensor::cat(vec![first, earlier], 1).reshape([rows, slots, bits])
            }
        }
    };
    let outputs = act_members(comm, agents, inputs, (heard, links), mode, draws);
    (outputs, logits)
}

/// What a play or a pass reads: the roles, the message path, the networks and the unit.
#[derive(Clone, Copy)]
pub(crate) struct Nets<'a> {
    pub(crate) roles: &'a Roles,
    pub(crate) comm: &'a Comm,
    pub(crate) agents: &'a PopulationAgents,
    pub(crate) disc: &'a Discretizer,
}

/// One step of a play: every role's inputs and every role's A-Net outputs (`None`: a silent
/// role), `[P, E · k, ..]`.
pub(crate) struct Step {
    pub(crate) inputs: Vec<MemberInput>,
    pub(crate) outputs: Vec<Option<Tensor<3>>>,
}

impl<'a> Nets<'a> {
    /// The roles, the message path, the networks and the unit of a play or a pass.
    pub(crate) fn of(
        roles: &'a Roles,
        comm: &'a Comm,
        agents: &'a PopulationAgents,
        disc: &'a Discretizer,
    ) -> Self {
        Nets {
            roles,
            comm,
            agents,
            disc,
        }
    }

    /// These networks' roles, message path and unit with `agents`.
    pub(crate) fn with(self, agents: &'a PopulationAgents) -> Self {
        Nets { agents, ..self }
    }

    /// One step of a play of `pe` episodes (`P · E`) from their `[P · E, N, W]` observations
    /// `obs` (row width `width`): every role's inputs, the senders' messages (their unit inputs
    /// appended to `logits`) into `in_flight`, what the receivers read through the channel, the
    /// A-Nets; member p's draws from `rngs[p]`, written to `tape` where one is given.
    pub(crate) fn step(
        &self,
        (obs, pe, width): (&[f32], usize, usize),
        in_flight: &mut InFlight,
        links: Option<Tensor<3>>,
        mode: Mode,
        (rngs, tape): (&mut [MemberRng], Option<&mut Tape>),
        logits: &mut Vec<Tensor<3>>,
    ) -> Step {
        let Nets {
            roles,
            comm,
            agents,
            disc,
        } = *self;
        let p = rngs.len();
        let inputs: Vec<MemberInput> = roles
            .observe(obs, pe, width)
            .into_iter()
            .map(|x| MemberInput::split(x, p))
            .collect();
        let mut draws = Draws::Streams {
            rngs,
            tape: tape.map(Tape::step),
        };
        let (sent, sent_logits) = send_members(comm, agents, disc, &inputs, mode, &mut draws);
        logits.extend(sent_logits);
        let heard = in_flight.exchange(sent);
        let outputs = act_members(comm, agents, &inputs, (heard, links), mode, &mut draws);
        Step { inputs, outputs }
    }

    /// [`pass_members`] on these networks, with every step's link masks (`links`).
    pub(crate) fn pass(
        &self,
        (inputs, steps): (&[MemberInput], usize),
        links: Option<Tensor<3>>,
        mode: Mode,
        draws: &mut Draws<'_>,
    ) -> (Vec<Option<Tensor<3>>>, Vec<Tensor<3>>) {
        let inputs = (inputs, steps, links);
        pass_members(self.comm, self.agents, self.disc, inputs, mode, draws)
    }
}

/// How a training iteration builds its graph.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum LearningPass {
    /// The play builds it, step by step: one-step episodes (whose play is the pass) and plays
    /// whose draws cannot be replayed ([`Comm::replays`]).
    StepByStep,
    /// The play runs without a graph and keeps its draws on a [`Tape`]; then one pass over all
    /// its steps ([`pass_members`]) builds the graph.
    OverSteps,
}

impl Comm {
    /// The learning pass of a training play of `steps` steps with `disc`.
    pub(crate) fn learning_pass(&self, disc: &Discretizer, steps: usize) -> LearningPass {
        match steps > 1 && self.replays(disc, Mode::Train) {
            true => LearningPass::OverSteps,
            false => LearningPass::StepByStep,
        }
    }

    /// Whether a play in `mode` with `disc` can be replayed from its tape as one pass over
    /// its steps ([`pass_members`]): every draw is taken from the members' streams, i.e. the
    /// unit takes its noise (a user's unit drawing its own cannot be given the same again)
    /// and no symbol channel corrupts (its replacements are not kept).
    pub(crate) fn replays(&self, disc: &Discretizer, mode: Mode) -> bool {
        disc.takes_noise(self.vocab.is_some())
            && !(self.vocab.is_some() && self.channel_in(mode).is_some())
    }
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
