//! The switch riddle of Foerster et al. (2016), *Learning to Communicate with Deep Multi-Agent
//! Reinforcement Learning*, written against burn-comm's environment contract alone, with the
//! rules of the DIAL code's game (`switch/switch_game.py` of its PyTorch port).
//!
//! n prisoners; on each of 4n − 6 days one of them, drawn uniformly and independently of the
//! other days, is in the interrogation room. The prisoner in the room sees that it is there (its
//! observation is 1; everyone else's is 0) and hears one bit: the message the prisoner who was in
//! the room the day before sent (possibly itself; nothing on the first day). It may do nothing
//! or tell the warden that every prisoner has been in the room; the others can only do nothing.
//! Telling ends the episode: +1 for every prisoner when all n have been in the room by that day
//! (that day included), −1 otherwise. An episode nobody ends is cut after the last day with 0.
//!
//! The oracle of an episode ([`SwitchRiddle::oracle_return`]) is the best any protocol can do on
//! that draw: +1 where every prisoner is in the room on some day (a prisoner who knew would tell
//! on the last day), 0 otherwise. Returns are reported normalised by it, as the DIAL paper does.
//!
//! Every prisoner sends one bit at every step over a link to every prisoner, itself included;
//! a link carries only from yesterday's prisoner in the room to today's ([`Environment::hears`]),
//! and the receiver sums its links into one slot ([`Inbox::Summed`]), so it hears the message
//! without learning who sent it, as in the DIAL code.

use burn_comm_envs::{EnvRng, EnvSpec, Environment, Inbox};

/// Doing nothing: the only action of a prisoner outside the room.
pub const NOTHING: usize = 0;
/// Telling the warden that every prisoner has been in the room (ends the episode).
pub const TELL: usize = 1;

/// The reward for all when the prisoner who tells is right.
pub const ALL_LIVE: f64 = 1.0;
/// The reward for all when the prisoner who tells is wrong.
pub const ALL_DIE: f64 = -1.0;

/// A riddle the rules do not define.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RiddleError {
    /// Fewer than two prisoners (with one the riddle is trivial and has 4n − 6 < 1 days).
    #[error("n_agents = {0}: the switch riddle needs at least 2 prisoners")]
    TooFewPrisoners(usize),
    /// A message of another width than the riddle's one bit.
    #[error("bits = {0}: the switch riddle's message is 1 bit (the light bulb)")]
    MessageWidth(usize),
}

/// One episode of the switch riddle with n prisoners.
#[derive(Clone, Debug)]
pub struct SwitchRiddle {
    spec: EnvSpec,
    n_agents: usize,
    /// The prisoner in the room on each day, drawn at reset.
    in_room: Vec<usize>,
    /// Days played.
    t: usize,
    /// Whether someone told.
    told: bool,
}

impl SwitchRiddle {
    /// The riddle with `n_agents` prisoners and messages of `bits` bits (the rules define 1).
    pub fn new(n_agents: usize, bits: usize) -> Result<Self, RiddleError> {
        if n_agents < 2 {
            return Err(RiddleError::TooFewPrisoners(n_agents));
        }
        if bits != 1 {
            return Err(RiddleError::MessageWidth(bits));
        }
        let days = 4 * n_agents - 6;
        let mut spec = EnvSpec::new("switch-riddle", days).with_inbox(Inbox::Summed);
        for a in 0..n_agents {
            spec = spec.with_agent(&format!("prisoner_{a}"), 1, 2);
        }
        for receiver in 0..n_agents {
            for sender in 0..n_agents {
                spec = spec.with_link(sender, receiver, 1);
            }
        }
        Ok(Self {
            spec,
            n_agents,
            in_room: vec![0; days],
            t: 0,
            told: false,
        })
    }

    /// The number of prisoners, n.
    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    /// The days of an episode, 4n − 6.
    pub fn days(&self) -> usize {
        self.in_room.len()
    }

    /// The prisoner in the room on each day of this episode.
    pub fn in_room(&self) -> &[usize] {
        &self.in_room
    }

    /// This episode with the prisoners in the room on each day given (a hand-worked episode).
    ///
    /// # Panics
    /// If `in_room` has not one prisoner (< n) per day.
    pub fn with_days(mut self, in_room: &[usize]) -> Self {
        assert_eq!(in_room.len(), self.days(), "one prisoner per day");
        assert!(in_room.iter().all(|&a| a < self.n_agents), "prisoners < n");
        self.in_room = in_room.to_vec();
        (self.t, self.told) = (0, false);
        self
    }

    /// Whether every prisoner has been in the room on one of the days `..=day`.
    pub fn all_have_been_in(&self, day: usize) -> bool {
        let mut been = vec![false; self.n_agents];
        for &a in &self.in_room[..=day.min(self.days() - 1)] {
            been[a] = true;
        }
        been.iter().all(|&b| b)
    }

    /// The best return any protocol can reach on this episode's draw: [`ALL_LIVE`] where every
    /// prisoner is in the room on some day, 0 otherwise (the DIAL code's `god_strategy_reward`).
    pub fn oracle_return(&self) -> f64 {
        match self.all_have_been_in(self.days() - 1) {
            true => ALL_LIVE,
            false => 0.0,
        }
    }

    /// The link from `sender` to `receiver` (the spec's index: links grouped by receiver).
    pub fn link(&self, sender: usize, receiver: usize) -> usize {
        receiver * self.n_agents + sender
    }
}

impl Environment for SwitchRiddle {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut EnvRng) {
        for day in &mut self.in_room {
            *day = rng.below(self.n_agents);
        }
        (self.t, self.told) = (0, false);
    }

    fn step(&mut self, actions: &[usize], _rng: &mut EnvRng, rewards: &mut [f64]) {
        let today = self.t;
        let reward = match actions[self.in_room[today]] {
            TELL if self.all_have_been_in(today) => ALL_LIVE,
            TELL => ALL_DIE,
            _ => 0.0,
        };
        self.told = actions[self.in_room[today]] == TELL;
        rewards.fill(reward);
        self.t += 1;
    }

    fn observe(&self, agent: usize, out: &mut [f64]) {
        let today = self.in_room[self.t.min(self.days() - 1)];
        out[0] = f64::from(u8::from(agent == today && !self.truncated()));
    }

    fn t(&self) -> usize {
        self.t
    }

    fn terminated(&self) -> bool {
        self.told
    }

    fn available_actions(&self, agent: usize, mask: &mut [bool]) {
        let in_room = self.in_room[self.t.min(self.days() - 1)] == agent;
        mask[NOTHING] = true;
        mask[TELL] = in_room;
    }

    fn hears(&self, link: usize) -> bool {
        let (receiver, sender) = (link / self.n_agents, link % self.n_agents);
        let t = self.t;
        t > 0 && t < self.days() && self.in_room[t - 1] == sender && self.in_room[t] == receiver
    }

    /// [`SwitchRiddle::oracle_return`]: the trainers report returns normalised by it.
    fn oracle_return(&self) -> Option<f64> {
        Some(SwitchRiddle::oracle_return(self))
    }

    /// Who is in the room today (one-hot), who has been in so far (today included), and the
    /// fraction of the days played: what a centralised critic needs to value a state.
    fn state_size(&self) -> usize {
        2 * self.n_agents + 1
    }

    fn state(&self, out: &mut [f64]) {
        let n = self.n_agents;
        out.fill(0.0);
        let today = self.t.min(self.days() - 1);
        if !self.truncated() {
            out[self.in_room[today]] = 1.0;
        }
        for &a in &self.in_room[..=today] {
            out[n + a] = 1.0;
        }
        out[2 * n] = self.t as f64 / self.days() as f64;
    }
}

/// `[env] kind = "switch-riddle"`: `n_agents` prisoners (default 3), the message from `[env]
/// bits` (the riddle defines 1).
pub fn from_table(
    table: &burn_comm_train::experiment::registry::EnvTable,
) -> Result<SwitchRiddle, burn_comm_train::experiment::registry::EnvTableError> {
    let n_agents: usize = table.get_or("n_agents", 3)?;
    let bits = table.message().width();
    SwitchRiddle::new(n_agents, bits).map_err(|e| match e {
        RiddleError::TooFewPrisoners(n) => table.bad("n_agents", "at least 2", n),
        RiddleError::MessageWidth(b) => table.bad("bits", "1 (the riddle's light bulb)", b),
    })
}

/// The paper's environments and presets, the switch riddle, and its presets
/// `switch-riddle-3` and `switch-riddle-4` ([`preset`]).
pub fn registry() -> burn_comm_train::experiment::registry::Registry {
    let registry =
        burn_comm_train::experiment::registry::Registry::paper().env("switch-riddle", from_table);
    let describe = |n: usize, episodes: usize| {
        format!(
            "the switch riddle with {n} prisoners, DIAL with agents that remember, the DIAL \
             code's settings ({episodes} iterations of 32 episodes)"
        )
    };
    registry
        .preset("switch-riddle-3", &describe(3, 5001), &preset(3, 5001))
        .preset("switch-riddle-4", &describe(4, 50001), &preset(4, 50001))
}

/// The DIAL code's switch riddle (its `config/switch_{3,4}_dial.json`) for `n_agents` prisoners
/// and `iterations` iterations, in burn-comm's terms. Taken from it: 32 episodes per iteration
/// (`bs`), RMSprop at 5e-4 with momentum 0.05, ε = 0.05, γ = 1, σ_G = 2 (`game_comm_sigma`),
/// gradients clipped at 10, 1-bit messages, parameter sharing with the agent's index
/// (`model_know_share`), the last action as an input (`model_action_aware`) and two GRU layers
/// of 128 (`model_rnn_size`, `model_rnn_layers`) whose state runs through the episode.
/// Differences, burn-comm's own: the target network follows θ by a soft update of 0.01 per
/// iteration (the DIAL code copies θ every 100 episodes, `step_target`); the C-Net is an MLP of
/// one hidden layer of 128 on the GRU's state, and Q is one linear layer on it (the DIAL code's
/// one head, a hidden layer of 128 with batch normalisation, gives both); the loss is a mean over
/// steps (the DIAL code sums them); clipping is per parameter tensor (the DIAL code's is over all
/// parameters). Evaluation: 256 greedy episodes every 50 iterations.
pub fn preset(n_agents: usize, iterations: usize) -> String {
    format!(
        r#"experiment = "switch-riddle-{n_agents}"
method = "dru"
seed = 0
iterations = {iterations}
eval_every = 50
eval_episodes = 256
checkpoint_every = 1000

[env]
kind = "switch-riddle"
n_agents = {n_agents}
bits = 1

[unit]
noise_std = 2.0
temperature = 1.0
gs_eval_noise = true

[dial]
episodes_per_iteration = 32
optimizer = "rmsprop"
rmsprop_momentum = 0.05
learning_rate = 0.0005
epsilon = 0.05
gamma = 1.0
target_update = 0.01
grad_clip_norm = 10.0
cnet_hidden = [128]
anet_hidden = [128, 128]
agent_index = true
recurrent_anet = true
carried_state = true
"#
    )
}
