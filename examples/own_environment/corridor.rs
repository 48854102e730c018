//! The corridor: a task of our own, written against burn-comm's environment contract alone.
//!
//! A guide sees which of the corridor's cells is the goal; a walker, who sees only the cell it
//! stands on (the middle one at first), steps left or right, or stops. Stopping on the goal
//! earns both 1 and ends the episode; stopping anywhere else ends it with 0; after cells + 1
//! steps it is cut. The guide sends bits to the walker, read one step later. The walker cannot
//! step past either end (those actions are unavailable there). Without messages the walker can
//! only guess where to stop: no policy of its own does better than 1 / cells.

use burn_comm_envs::{EnvRng, EnvSpec, Environment};
use burn_comm_train::experiment::registry::{EnvTable, EnvTableError, Registry};

const LEFT: usize = 0;
const RIGHT: usize = 1;

#[derive(Clone, Debug)]
pub struct Corridor {
    spec: EnvSpec,
    cells: usize,
    goal: usize,
    at: usize,
    t: usize,
    stopped: bool,
}

impl Corridor {
    /// `cells` cells, the guide sending `bits` bits.
    pub fn new(cells: usize, bits: usize) -> Self {
        let spec = EnvSpec::new("corridor", cells + 1)
            .with_agent("guide", cells, 1)
            .with_agent("walker", cells, 3)
            .with_link(0, 1, bits);
        let (goal, at, t, stopped) = (0, cells / 2, 0, false);
        Self {
            spec,
            cells,
            goal,
            at,
            t,
            stopped,
        }
    }

    /// `[env] kind = "corridor"`, `cells = N` (default 5), the message from `[env] bits`.
    pub fn from_table(table: &EnvTable) -> Result<Self, EnvTableError> {
        let cells: usize = table.get_or("cells", 5)?;
        if cells < 2 {
            return Err(table.bad("cells", "at least 2", cells));
        }
        Ok(Self::new(cells, table.message().width()))
    }

    /// The best return without messages: the walker guesses one cell.
    pub fn no_communication_level(&self) -> f64 {
        1.0 / self.cells as f64
    }
}

impl Environment for Corridor {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, rng: &mut EnvRng) {
        (self.goal, self.at) = (rng.below(self.cells), self.cells / 2);
        (self.t, self.stopped) = (0, false);
    }
    fn step(&mut self, actions: &[usize], _rng: &mut EnvRng, rewards: &mut [f64]) {
        match actions[1] {
            LEFT => self.at -= 1,
            RIGHT => self.at += 1,
            _ => self.stopped = true,
        }
        rewards.fill(f64::from(u8::from(self.stopped && self.at == self.goal)));
        self.t += 1;
    }
    fn observe(&self, agent: usize, out: &mut [f64]) {
        out.fill(0.0);
        out[if agent == 0 { self.goal } else { self.at }] = 1.0;
    }
    fn t(&self) -> usize {
        self.t
    }
    fn terminated(&self) -> bool {
        self.stopped
    }
    fn available_actions(&self, agent: usize, mask: &mut [bool]) {
        mask.fill(true);
        if agent == 1 {
            (mask[LEFT], mask[RIGHT]) = (self.at > 0, self.at + 1 < self.cells);
        }
    }
    fn one_hot_observations(&self) -> bool {
        true
    }
}

/// The paper's environments and presets, the corridor, and a preset of it.
pub fn registry() -> Registry {
    Registry::paper()
        .env("corridor", Corridor::from_table)
        .preset(
            "corridor-dial",
            "the corridor, 5 cells, 3 bits (DIAL)",
            PRESET,
        )
}

/// `corridor-dial`: every hyperparameter visible, DIAL's the speaker-listener preset's.
const PRESET: &str = r#"
experiment = "corridor-dial"
method = "st-dru"
seed = 0
iterations = 1500
eval_every = 50
eval_episodes = 100
checkpoint_every = 500

[env]
kind = "corridor"
bits = 3
cells = 5

[unit]
noise_std = 2.0
temperature = 1.0
gs_eval_noise = true

[dial]
episodes_per_iteration = 64
optimizer = "adam"
learning_rate = 0.001
epsilon = 0.05
gamma = 0.9
target_update = 0.01
grad_clip_norm = 10.0
cnet_hidden = [64]
anet_hidden = [128, 128]
agent_index = false
"#;
