//! The differentiable message path, the heart of DIAL: every sender's C-Net → the
//! discretization unit → the bit-flip channel (where the experiment has one) → the receivers'
//! A-Nets, in the same round (the matrix games) or at the next step (MPE, zeros at t = 0).
//!
//! One step of either trainer reads, in order:
//! ```text
//! let inputs = roles.observe(&obs, e, width);            // roles.rs
//! let (sent, logits) = comm.send(agents, &inputs, mode); // C-Nets → unit, [E, slots, bits]
//! let heard = in_flight.exchange(sent);                  // same round, or next step
//! let outputs = comm.act(agents, &inputs, heard, mode); // channel → A-Nets, per acting role
//! ```
//! Nothing here is detached: a receiver's loss flows back through its A-Net, the channel
//! (∂m'/∂m = ±1) and the unit's backward into the senders' C-Nets.
//!
//! Senders have slots: senders in role order, members in order. Each acting role's members
//! read their senders' slots (member-major: `links`), routed and corrupted by
//! [`BitFlipChannel::route`] (bits) or [`BitFlipChannel::route_symbols`] (symbols) once per
//! step for all receivers.

use std::sync::Arc;

use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::{BitFlipChannel, Discretizer, Mode, Unit, comm_amplitude};
use burn_comm_envs::{Delivery, EnvSpec};

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::host::read_host;
use crate::roles::{Agents, Input, Roles};

/// Who hears whom, when, and through which channel.
pub(crate) struct Comm {
    /// Per role: its members' links in `links` as (start, length, links per member), for the
    /// acting roles that read messages.
    pub(crate) ranges: Vec<Option<(usize, usize, usize)>>,
    /// Every link's sender slot, all acting roles in order (None: nobody reads).
    pub(crate) links: Option<Tensor<1, Int>>,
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
                "DIAL here needs equal message sizes for all senders, got {:?}",
                comm.bits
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
        let ranges = roles
            .all
            .iter()
            .map(|r| {
                (r.acts() && r.n_in > 0).then(|| {
                    let start = links.len();
                    links.extend(
                        r.members
                            .iter()
                            .flat_map(|&a| comm.senders_of(a))
                            .map(|s| slot_of[s] as i64),
                    );
                    (start, links.len() - start, r.n_in)
                })
            })
            .collect();
        let len = links.len();
        Ok(Self {
            ranges,
            links: (len > 0).then(|| Tensor::from_data(TensorData::new(links, [len]), device)),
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

    /// Every sender's message this step, `[E, slots, bits]`, and the units' inputs (the
    /// logits, for the communication amplitude).
    ///
    /// # Shapes
    /// - `inputs`: one per role, `[E·k, obs]` rows (k the role's agents)
    /// - output: the messages `[E, slots, bits]`; the logits, one `[E·k, bits]` per sending role
    pub(crate) fn send(
        &self,
        agents: &Agents,
        inputs: &[Input],
        mode: Mode,
    ) -> (Tensor<3>, Vec<Tensor<2>>) {
        let e = inputs[0].rows() / self.role_sizes[0];
        let mut messages = Vec::new();
        let mut logits = Vec::new();
        for ((&k, net), x) in self.role_sizes.iter().zip(&agents.roles).zip(inputs) {
            if let Some(cnet) = &net.cnet {
                let l = x.cnet(cnet);
                let m = self.discretize(&agents.disc, l.clone(), mode);
                messages.push(m.reshape([e, k, self.bits]));
                logits.push(l);
            }
        }
        let sent = if messages.is_empty() {
            Tensor::zeros([e, 1, self.bits], &self.device)
        } else {
            Tensor::cat(messages, 1)
        };
        (sent, logits)
    }

    /// The unit applied to message logits `[rows, width]`: elementwise for bits, over each
    /// symbol's K logits for symbols.
    ///
    /// # Shapes
    /// - `logits`: `[rows, width]` (width = bits, or length · K); output: the same shape
    pub(crate) fn discretize(
        &self,
        disc: &Discretizer,
        logits: Tensor<2>,
        mode: Mode,
    ) -> Tensor<2> {
        match self.vocab {
            None => disc.forward(logits, mode),
            Some(k) => {
                let rows = logits.dims()[0];
                let symbols = logits.reshape([rows, self.bits / k, k]);
                disc.forward_categorical(symbols, mode)
                    .reshape([rows, self.bits])
            }
        }
    }

    /// Every acting role's A-Net outputs, `[E·k, actions]`, from the messages `heard` this
    /// step (`[E, slots, bits]`): routed to each receiver through the channel (in `mode`'s
    /// plays; not in training ones where the channel is for evaluation only), then read.
    ///
    /// # Shapes
    /// - `heard`: `[E, slots, bits]`
    /// - output: per role, `[E·k, actions]` for an acting role, `None` for a silent one
    pub(crate) fn act(
        &self,
        agents: &Agents,
        inputs: &[Input],
        heard: Tensor<3>,
        mode: Mode,
    ) -> Vec<Option<Tensor<2>>> {
        let channel = self.channel_in(mode);
        let delivered = self.links.as_ref().map(|links| match channel {
            Some(c) => match self.vocab {
                Some(k) => c.route_symbols(heard, links.clone(), k),
                None => c.route(heard, links.clone()),
            },
            None => heard.select(1, links.clone()),
        });
        agents
            .roles
            .iter()
            .zip(inputs)
            .zip(&self.ranges)
            .map(|((net, x), range)| {
                let anet = net.anet.as_ref()?;
                let rows = x.rows();
                let received = match (range, &delivered) {
                    (Some((start, len, n_in)), Some(all)) => {
                        // The one acting role of every paper experiment reads all links.
                        let mine = if *len == all.dims()[1] {
                            all.clone()
                        } else {
                            all.clone().narrow(1, *start, *len)
                        };
                        mine.reshape([rows, n_in * self.bits])
                    }
                    _ => Tensor::zeros([rows, 0], &self.device),
                };
                Some(x.anet(anet, received))
            })
            .collect()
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

/// Mean |x| over every unit input of the batch, on the device, `[1]` (zero without messages).
///
/// # Shapes
/// - `logits`: any number of `[rows, bits]`; output: `[1]`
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

/// [`adopt_unit`] for every member of a population, checking first that the unit takes its
/// noise (a population draws each member's from the member's own stream; a unit drawing its
/// own from the device RNG cannot be given it). `None`: [`no_custom_unit`] for each.
pub(crate) fn adopt_population_unit(
    configs: &mut [RunConfig],
    unit: Option<&Arc<dyn Unit>>,
) -> Result<(), TrainError> {
    let Some(unit) = unit else {
        return configs.iter().try_for_each(no_custom_unit);
    };
    for config in configs.iter_mut() {
        adopt_unit(config, unit.as_ref())?;
    }
    let Some(first) = configs.first() else {
        return Ok(());
    };
    let symbols = first.message().vocab().is_some();
    let disc = first.discretizer().try_init()?.with_unit(unit.clone());
    if !disc.takes_noise(symbols) {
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
    Ok(())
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

/// The roles of `spec`, the message path between them and fresh networks, as `config` and a
/// trainer's network sizes say (both trainers start this way).
pub(crate) fn wire_agents(
    config: &RunConfig,
    spec: &EnvSpec,
    agent_index: bool,
    cnet_hidden: &[usize],
    anet_hidden: &[usize],
    device: &Device,
) -> Result<(Roles, Comm, Agents), TrainError> {
    let roles = Roles::new(spec, agent_index, config.matrix().is_some(), device);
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
