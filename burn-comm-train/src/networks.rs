//! The agents' networks: every role's C-Net (observation → message logits) and A-Net
//! (observation and received messages → one output per action), every parameter with a member
//! axis `[P, …]` — what the trainers train ([`AgentNets`]).
//!
//! - The paper's ([`PaperNets`], the default): MLPs of the configuration's sizes, and DIAL's
//!   recurrent A-Net; a member's checkpoint is one run's [`Agents`] (`agents.bpk`).
//! - Yours ([`OwnNets`]): a [`NetFactory`] makes one member's networks of each role as
//!   [`MemberNet`]s (a deeper C-Net, a convolution over a grid observation, …); the trainers
//!   stack the members and take them apart parameter by parameter
//!   ([`burn_comm::population::stack_members`]). A member's checkpoint is its networks with
//!   P = 1, and `config.toml` records the factory's name (`networks`).
//!
//! Either way, member p's networks read member p's rows only, so a member trains as the run of
//! its seed alone.

use burn::module::{Module, ModuleVisitor};
use burn::tensor::{Device, Tensor};
use burn_comm::Discretizer;
use burn_comm::population::{
    MemberNet, MemberRng, PopulationANet, PopulationMlp, member_of, stack_members,
};

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::input::MemberInput;
use crate::roles::{Agents, Recurrence, Role, RoleNets, Roles};
use crate::seeding::{EVAL_DEVICE, NETWORKS, stream};

mod sealed {
    pub trait Sealed {}
}

/// The networks a trainer trains: [`PaperNets`], or yours through [`OwnNets`] (implement
/// [`NetFactory`] to bring them).
pub trait AgentNets: sealed::Sealed + Clone + Send + Sync + 'static {
    /// Every role's networks of every member, stacked.
    type Population: Module + 'static;
    /// One member's networks: what its checkpoint holds.
    type Member: Module + 'static;

    /// The name `config.toml` records (`networks`); None for the paper's.
    fn name(&self) -> Option<&str>;

    /// One member's fresh networks for `roles` with the unit `disc` (drawn on the device from a
    /// stream of `seed`; the paper's from the first evaluation's, which
    /// [`AgentNets::skip_draws`] then skips).
    fn init(
        &self,
        with: (&Roles, &Discretizer),
        config: &RunConfig,
        seed: u64,
        device: &Device,
    ) -> Result<Self::Member, TrainError>;

    /// Advances a member's first-evaluation RNG replica past the draws of its networks.
    fn skip_draws(&self, member: &Self::Member, rng: &mut MemberRng);

    /// The members' networks stacked (copies).
    fn stack(&self, members: &[Self::Member]) -> Result<Self::Population, TrainError>;

    /// Member `p`'s networks, in the structure of `template` (its networks at the start).
    fn member(
        &self,
        population: &Self::Population,
        p: usize,
        template: &Self::Member,
    ) -> Self::Member;

    /// Role `role`'s C-Net logits of every member's rows `x` (None: the role sends nothing).
    ///
    /// # Shapes
    /// - output: `[P, rows, message width]`
    fn send(population: &Self::Population, role: usize, x: &MemberInput) -> Option<Tensor<3>>;

    /// Role `role`'s A-Net outputs of every member's rows `x` with what each row `received`
    /// (None: the role does not act).
    ///
    /// # Shapes
    /// - `received`: `[P, rows, n_in · width]`; output: `[P, rows, actions]`
    fn act(
        population: &Self::Population,
        role: usize,
        x: &MemberInput,
        received: Tensor<3>,
    ) -> Option<Tensor<3>>;

    /// Whether these networks can carry a recurrent A-Net's state through an episode
    /// (`[dial] carried_state`: the paper's recurrent A-Net; a factory's networks carry none).
    fn carry_state(&self) -> bool;

    /// One step of role `role`'s recurrent A-Net from its carried `state` (None: zeros, the
    /// episode's first step): its outputs and its new state, one `[P, rows, d_l]` per GRU
    /// layer ([`PopulationANet::step_carried`]). None: the role does not act.
    ///
    /// # Shapes
    /// - `received`: `[P, rows, columns]`; output: `[P, rows, actions]` and the states
    fn act_carried(
        population: &Self::Population,
        role: usize,
        x: &MemberInput,
        received: Tensor<3>,
        state: Option<Vec<Tensor<3>>>,
    ) -> Option<(Tensor<3>, Vec<Tensor<3>>)>;

    /// Role `role`'s C-Net logits of its A-Net's new state `state` (the last GRU layer's:
    /// the message a carried-state agent sends after acting). None: the role sends nothing.
    ///
    /// # Shapes
    /// - `state`: `[P, rows, d_L]`; output: `[P, rows, message width]`
    fn send_from_state(
        population: &Self::Population,
        role: usize,
        state: Tensor<3>,
    ) -> Option<Tensor<3>>;

    /// Visits every A-Net's parameters (COMA-DIAL's L1 penalty).
    fn visit_anets<V: ModuleVisitor>(population: &Self::Population, visitor: &mut V);

    /// The first sending role's C-Net logits of one member's dense rows `x` (a matrix game's
    /// learned protocol).
    ///
    /// # Shapes
    /// - `x`: `[rows, obs]`; output: `[rows, message width]`
    fn first_cnet(member: &Self::Member, x: Tensor<2>) -> Option<Tensor<2>>;
}

/// The shape of one role's networks, as a [`NetFactory`] makes them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RoleShape {
    /// The agents of the role (indices in the environment).
    pub agents: Vec<usize>,
    /// Observation columns: the physical observation and any one-hot agent index after it.
    pub obs: usize,
    /// The width of the message the role sends (0: it sends none; its C-Net's output).
    pub message: usize,
    /// The columns of the messages a member receives (after the observation in its A-Net's
    /// input).
    pub received: usize,
    /// Actions (1: the role does not act).
    pub actions: usize,
}

impl RoleShape {
    fn of(role: &Role, width: usize) -> Self {
        Self {
            agents: role.members.clone(),
            obs: role.obs_size + role.index_cols,
            message: role.bits,
            received: role.n_in * width,
            actions: role.n_actions,
        }
    }
}

/// Your networks: one member's C-Net and A-Net of each role (P = 1), each a [`MemberNet`].
pub trait NetFactory: Clone + Send + Sync + 'static {
    /// A role's C-Net: `role.obs` columns in, `role.message` logits out.
    type CNet: MemberNet;
    /// A role's A-Net: `role.obs + role.received` columns in, `role.actions` outputs out.
    type ANet: MemberNet;
    /// The name `config.toml` records as `networks` (a run is resumed with the same factory).
    fn name(&self) -> &str;
    /// One member's C-Net of a sending role.
    fn cnet(&self, role: &RoleShape, device: &Device) -> Self::CNet;
    /// One member's A-Net of an acting role.
    fn anet(&self, role: &RoleShape, device: &Device) -> Self::ANet;
}

/// The paper's networks: MLPs of the configuration's sizes and DIAL's recurrent A-Net, a
/// member's checkpoint one run's [`Agents`].
#[derive(Clone, Copy, Debug, Default)]
pub struct PaperNets;

impl sealed::Sealed for PaperNets {}

/// The networks of one role, every member's stacked.
#[derive(Module, Debug)]
pub struct PopulationRoleNets {
    /// The C-Nets' MLPs (senders only).
    pub cnet: Option<PopulationMlp>,
    /// The A-Nets (actors only).
    pub anet: Option<PopulationANet>,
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
        let roles = (0..members[0].roles.len())
            .map(|r| {
                let cnets: Option<Vec<_>> = members
                    .iter()
                    .map(|m| m.roles[r].cnet.as_ref().map(|c| c.mlp().clone()))
                    .collect();
                let anets: Option<Vec<_>> =
                    members.iter().map(|m| m.roles[r].anet.clone()).collect();
                PopulationRoleNets {
                    cnet: cnets.map(|m| PopulationMlp::from_members(&m)),
                    anet: anets.map(|m| PopulationANet::from_members(&m)),
                }
            })
            .collect();
        Ok(Self { roles })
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
                cnet: (single.cnet.clone().zip(pop.cnet.as_ref()))
                    .map(|(c, m)| c.with_mlp(m.member(p))),
                anet: (single.anet.as_ref().zip(pop.anet.as_ref())).map(|(a, m)| m.member(p, a)),
            })
            .collect();
        Agents {
            roles,
            disc: template.disc.clone(),
        }
    }
}

impl AgentNets for PaperNets {
    type Population = PopulationAgents;
    type Member = Agents;

    fn name(&self) -> Option<&str> {
        None
    }

    fn init(
        &self,
        (roles, disc): (&Roles, &Discretizer),
        config: &RunConfig,
        seed: u64,
        device: &Device,
    ) -> Result<Agents, TrainError> {
        let (cnet_hidden, anet_hidden, kind) = match (config.dial(), config.coma_dial()) {
            (Some(d), _) => (&d.cnet_hidden, &d.anet_hidden, (d.recurrence(), d.rial)),
            (_, Some(c)) => (&c.cnet_hidden, &c.anet_hidden, (Recurrence::None, false)),
            _ => unreachable!("a configuration has one trainer's table"),
        };
        let unit = config.discretizer();
        let hidden = (&cnet_hidden[..], &anet_hidden[..]);
        let mut agents = roles.init_agents_with(config.bits(), &unit, hidden, kind)?;
        agents.disc = disc.clone();
        // Drawn now, from the first evaluation's stream (which that evaluation skips).
        device.seed(stream(seed, EVAL_DEVICE, 0));
        let _drawn = agents.valid();
        Ok(agents)
    }

    /// Past the draws of `member`'s lazy initialization, in the order `valid()` visits (and
    /// so draws) them: per role the C-Net, then the A-Net — its linear layers Kaiming-uniform
    /// (one word per parameter), a recurrent A-Net's GRU layers after them Xavier-normal
    /// (Burn's GRU default: a variable number of words each).
    fn skip_draws(&self, member: &Agents, rng: &mut MemberRng) {
        for role in &member.roles {
            if let Some(cnet) = &role.cnet {
                rng.skip(cnet.num_params());
            }
            if let Some(anet) = &role.anet {
                rng.skip(anet.mlp().num_params());
                for layer in anet.gru().unwrap_or_default() {
                    rng.skip_normal(layer.num_params());
                }
            }
        }
    }

    fn stack(&self, members: &[Agents]) -> Result<PopulationAgents, TrainError> {
        PopulationAgents::from_members(members)
    }

    fn member(&self, population: &PopulationAgents, p: usize, template: &Agents) -> Agents {
        population.member(p, template)
    }

    fn send(population: &PopulationAgents, role: usize, x: &MemberInput) -> Option<Tensor<3>> {
        population.roles[role].cnet.as_ref().map(|c| x.forward(c))
    }

    fn act(
        population: &PopulationAgents,
        role: usize,
        x: &MemberInput,
        received: Tensor<3>,
    ) -> Option<Tensor<3>> {
        let anet = population.roles[role].anet.as_ref()?;
        Some(x.forward_with(anet, received))
    }

    fn carry_state(&self) -> bool {
        true
    }

    fn act_carried(
        population: &PopulationAgents,
        role: usize,
        x: &MemberInput,
        received: Tensor<3>,
        state: Option<Vec<Tensor<3>>>,
    ) -> Option<(Tensor<3>, Vec<Tensor<3>>)> {
        let anet = population.roles[role].anet.as_ref()?;
        Some(anet.step_carried(x.first_with(&anet.mlp, received), state))
    }

    fn send_from_state(
        population: &PopulationAgents,
        role: usize,
        state: Tensor<3>,
    ) -> Option<Tensor<3>> {
        population.roles[role]
            .cnet
            .as_ref()
            .map(|c| c.forward(state))
    }

    fn visit_anets<V: ModuleVisitor>(population: &PopulationAgents, visitor: &mut V) {
        for role in &population.roles {
            if let Some(anet) = &role.anet {
                anet.mlp.visit(visitor);
                for layer in anet.gru.iter().flatten() {
                    layer.visit(visitor);
                }
            }
        }
    }

    fn first_cnet(member: &Agents, x: Tensor<2>) -> Option<Tensor<2>> {
        let cnet = member.roles.iter().find_map(|r| r.cnet.as_ref())?;
        Some(cnet.forward(x))
    }
}

/// Your networks, made by the factory `F`: one member's of each role, stacked and taken apart
/// parameter by parameter.
#[derive(Clone, Debug)]
pub struct OwnNets<F: NetFactory>(pub F);

impl<F: NetFactory> sealed::Sealed for OwnNets<F> {}

/// The networks of one role made by a [`NetFactory`] (every parameter `[P, …]`).
#[derive(Module, Debug)]
pub struct OwnRoleNets<C: MemberNet, A: MemberNet> {
    /// The C-Net (senders only).
    pub cnet: Option<C>,
    /// The A-Net (actors only).
    pub anet: Option<A>,
}

/// Every role's networks made by a [`NetFactory`]: of one member (P = 1, a checkpoint's) or of
/// all (stacked).
#[derive(Module, Debug)]
pub struct OwnAgents<C: MemberNet, A: MemberNet> {
    /// One entry per role, in the order of [`crate::roles::Roles::all`].
    pub roles: Vec<OwnRoleNets<C, A>>,
}

impl<F: NetFactory> AgentNets for OwnNets<F> {
    type Population = OwnAgents<F::CNet, F::ANet>;
    type Member = OwnAgents<F::CNet, F::ANet>;

    fn name(&self) -> Option<&str> {
        Some(self.0.name())
    }

    fn init(
        &self,
        (roles, _disc): (&Roles, &Discretizer),
        config: &RunConfig,
        seed: u64,
        device: &Device,
    ) -> Result<Self::Member, TrainError> {
        // Seeded first: a factory may draw as it builds (no lazy parameters).
        device.seed(stream(seed, NETWORKS, 0));
        let width = config.bits();
        let roles = (roles.all.iter())
            .map(|r| {
                let shape = RoleShape::of(r, width);
                OwnRoleNets {
                    cnet: r.sends().then(|| self.0.cnet(&shape, device)),
                    anet: r.acts().then(|| self.0.anet(&shape, device)),
                }
            })
            .collect();
        let member = OwnAgents { roles };
        let _drawn = member.valid();
        Ok(member)
    }

    /// Nothing: they are drawn from a stream of their own.
    fn skip_draws(&self, _member: &Self::Member, _rng: &mut MemberRng) {}

    fn stack(&self, members: &[Self::Member]) -> Result<Self::Population, TrainError> {
        Ok(stack_members(members))
    }

    fn member(
        &self,
        population: &Self::Population,
        p: usize,
        _template: &Self::Member,
    ) -> Self::Member {
        member_of(population, p)
    }

    fn send(population: &Self::Population, role: usize, x: &MemberInput) -> Option<Tensor<3>> {
        population.roles[role].cnet.as_ref().map(|c| x.forward(c))
    }

    fn act(
        population: &Self::Population,
        role: usize,
        x: &MemberInput,
        received: Tensor<3>,
    ) -> Option<Tensor<3>> {
        let anet = population.roles[role].anet.as_ref()?;
        Some(x.forward_with(anet, received))
    }

    /// A factory's A-Net is any [`MemberNet`], a function of one step's input: it has no
    /// state to carry.
    fn carry_state(&self) -> bool {
        false
    }

    fn act_carried(
        _population: &Self::Population,
        _role: usize,
        _x: &MemberInput,
        _received: Tensor<3>,
        _state: Option<Vec<Tensor<3>>>,
    ) -> Option<(Tensor<3>, Vec<Tensor<3>>)> {
        unreachable!("a carried state is refused for a factory's networks when the core is built")
    }

    fn send_from_state(
        _population: &Self::Population,
        _role: usize,
        _state: Tensor<3>,
    ) -> Option<Tensor<3>> {
        unreachable!("a carried state is refused for a factory's networks when the core is built")
    }

    fn visit_anets<V: ModuleVisitor>(population: &Self::Population, visitor: &mut V) {
        for anet in population.roles.iter().flat_map(|r| r.anet.as_ref()) {
            anet.visit(visitor);
        }
    }

    fn first_cnet(member: &Self::Member, x: Tensor<2>) -> Option<Tensor<2>> {
        let cnet = member.roles.iter().find_map(|r| r.cnet.as_ref())?;
        let [rows, d] = x.dims();
        let y = cnet.forward(x.reshape([1, rows, d]));
        let out = y.dims()[2];
        Some(y.reshape([rows, out]))
    }
}
