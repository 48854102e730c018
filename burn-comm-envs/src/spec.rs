//! What an environment declares about itself: agents, sizes, actions, communication topology.

/// When a message reaches its receivers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Delivery {
    /// In the same round, before the receivers act (the matrix game's single message round).
    SameRound,
    /// At the next step: a message sent at step t is read at step t + 1; receivers read zeros
    /// at t = 0 (MPE, as in mpe2 and the original DIAL).
    NextStep,
}

/// How a receiver reads the messages of its incoming links.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Inbox {
    /// One slot per incoming link, side by side in the order of the links (the paper's
    /// environments): the receiver knows which sender each message came from.
    #[default]
    PerLink,
    /// One slot: the sum of what the incoming links deliver at the step. A link that does not
    /// carry ([`crate::Environment::hears`]) delivers zeros, so a receiver that hears one
    /// sender at a time reads that sender's message without learning which link carried it
    /// (the switch riddle: the prisoner in the room hears whoever was in it the day before,
    /// possibly itself). Every sender of the environment sends the same number of bits.
    Summed,
}

/// A directed message link: `sender` → `receiver`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Link {
    /// Sending agent (index in [`EnvSpec::agents`]).
    pub sender: usize,
    /// Receiving agent.
    pub receiver: usize,
}

/// The communication topology. Messages are not part of the environment: they are tensors
/// owned by the trainer, so that gradients flow through them. This only says who talks to whom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CommSpec {
    /// Bits each sending agent emits per step (0 for agents that do not send).
    pub bits: Vec<usize>,
    /// Who receives from whom, in a fixed order: a receiver reads its incoming messages in the
    /// order of the links that name it.
    pub links: Vec<Link>,
    /// When messages are delivered.
    pub delivery: Delivery,
    /// How a receiver reads its incoming links: side by side, or summed into one slot.
    pub inbox: Inbox,
}

impl CommSpec {
    /// The senders whose messages `receiver` reads, in order.
    pub fn senders_of(&self, receiver: usize) -> Vec<usize> {
        self.links
            .iter()
            .filter(|l| l.receiver == receiver)
            .map(|l| l.sender)
            .collect()
    }

    /// Total incoming message bits of `receiver`: the sum over its links, or one message's
    /// bits where the inbox sums them ([`Inbox::Summed`]).
    pub fn incoming_bits(&self, receiver: usize) -> usize {
        let senders = self.senders_of(receiver);
        let bits = senders.iter().map(|&s| self.bits[s]);
        match self.inbox {
            Inbox::PerLink => bits.sum(),
            Inbox::Summed => bits.max().unwrap_or(0),
        }
    }

    /// The message slots `receiver` reads per step: one per incoming link, or one (none
    /// without links) where the inbox sums them.
    pub fn slots_of(&self, receiver: usize) -> usize {
        let links = self.senders_of(receiver).len();
        match self.inbox {
            Inbox::PerLink => links,
            Inbox::Summed => links.min(1),
        }
    }
}

/// The static description of an environment (PettingZoo's spaces, flattened).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnvSpec {
    /// Registry name, e.g. `"matrix-v0"`, `"speaker-listener-v0"`.
    pub name: String,
    /// Agent names in the fixed order used by every per-agent array.
    pub agents: Vec<String>,
    /// Size of each agent's physical observation (without messages).
    pub obs_sizes: Vec<usize>,
    /// Number of discrete actions of each agent (1 for an agent that only communicates).
    pub action_counts: Vec<usize>,
    /// Steps per episode; every episode is truncated there (no termination).
    pub episode_length: usize,
    /// Who sends how many bits to whom, and when.
    pub comm: CommSpec,
}

impl EnvSpec {
    /// A spec named `name` with episodes of `episode_length` steps, no agents yet, messages
    /// delivered at the next step: add the agents ([`EnvSpec::with_agent`]) and who hears whom
    /// ([`EnvSpec::with_link`]).
    ///
    /// ```
    /// use burn_comm_envs::EnvSpec;
    /// // A guide that sees 5 values and sends 2 bits to a walker with 3 actions.
    /// let spec = EnvSpec::new("corridor", 6)
    ///     .with_agent("guide", 5, 1)
    ///     .with_agent("walker", 5, 3)
    ///     .with_link(0, 1, 2);
    /// assert_eq!((spec.n_agents(), spec.comm.bits.clone()), (2, vec![2, 0]));
    /// ```
    pub fn new(name: &str, episode_length: usize) -> Self {
        Self {
            name: name.to_string(),
            agents: Vec::new(),
            obs_sizes: Vec::new(),
            action_counts: Vec::new(),
            episode_length,
            comm: CommSpec {
                bits: Vec::new(),
                links: Vec::new(),
                delivery: Delivery::NextStep,
                inbox: Inbox::PerLink,
            },
        }
    }

    /// This spec with one more agent: its name, physical observation size and action count (1
    /// for an agent that only communicates); it sends nothing until a link says so.
    pub fn with_agent(mut self, name: &str, obs_size: usize, actions: usize) -> Self {
        self.agents.push(name.to_string());
        self.obs_sizes.push(obs_size);
        self.action_counts.push(actions);
        self.comm.bits.push(0);
        self
    }

    /// This spec with a link `sender` → `receiver` (agent indices), the sender sending `bits`
    /// bits per step (one message for all its receivers). A link from an agent to itself
    /// needs next-step delivery: the agent reads at t + 1 what it sent at t.
    pub fn with_link(mut self, sender: usize, receiver: usize, bits: usize) -> Self {
        if let Some(b) = self.comm.bits.get_mut(sender) {
            *b = bits;
        }
        self.comm.links.push(Link { sender, receiver });
        self
    }

    /// This spec with messages delivered `delivery` (default: at the next step).
    pub fn with_delivery(mut self, delivery: Delivery) -> Self {
        self.comm.delivery = delivery;
        self
    }

    /// This spec with receivers reading their incoming links as `inbox` says (default: one
    /// slot per link).
    pub fn with_inbox(mut self, inbox: Inbox) -> Self {
        self.comm.inbox = inbox;
        self
    }

    /// Number of agents, N.
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    /// The largest physical observation: the row width of the batched observation buffer.
    pub fn max_obs_size(&self) -> usize {
        self.obs_sizes.iter().copied().max().unwrap_or(0)
    }
}
