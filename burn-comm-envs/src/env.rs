//! The environment trait and its PettingZoo-style parallel wrapper.

use crate::rng::EnvRng;
use crate::spec::EnvSpec;

/// One episode of a multi-agent environment, stepped in place.
///
/// State is kept in f64; observations and rewards are written in f64 so that they can be
/// compared bit for bit with the reference implementation (the batched [`crate::VecEnv`] writes
/// f32). All agents act at every step (parallel API) until the episode ends: truncated at its
/// length, or terminated before ([`Environment::terminated`]).
///
/// The four required methods are PettingZoo's `reset`, `step` and `observe` with the step
/// count; the others have defaults that describe the paper's environments, and say what a
/// task of your own may need beyond them: an early end, actions that are not always available,
/// links that change from step to step, a global state for a centralised critic, which agents
/// share networks. [`crate::check_env`] checks an implementation against this contract.
pub trait Environment: Clone + Send {
    /// The static description.
    fn spec(&self) -> &EnvSpec;

    /// Starts a new episode, drawing its initial state from `rng`.
    fn reset(&mut self, rng: &mut EnvRng);

    /// Advances one step with one discrete action per agent, in agent order, and writes each
    /// agent's reward. Draws from `rng` only if the environment is stochastic.
    ///
    /// # Panics
    /// If an action is out of range.
    fn step(&mut self, actions: &[usize], rng: &mut EnvRng, rewards: &mut [f64]);

    /// Writes agent `agent`'s physical observation (length `spec().obs_sizes[agent]`).
    fn observe(&self, agent: usize, out: &mut [f64]);

    /// Steps taken since the last reset.
    fn t(&self) -> usize;

    /// Whether the episode was truncated (reached its length).
    fn truncated(&self) -> bool {
        self.t() >= self.spec().episode_length
    }

    /// Whether the episode has ended in a terminal state, at or before its length (PettingZoo's
    /// termination, apart from truncation). Once true it stays true until the next reset, and
    /// the episode is not stepped again. Default: never (every episode runs to its length).
    fn terminated(&self) -> bool {
        false
    }

    /// Which of agent `agent`'s `spec().action_counts[agent]` actions it may take now: writes
    /// `mask[u]` for each action u (at least one must be available). Default: every action.
    fn available_actions(&self, agent: usize, mask: &mut [bool]) {
        let _ = agent;
        mask.fill(true);
    }

    /// Whether link `link` (an index into `spec().comm.links`) carries a message to its
    /// receiver now, before the agents act: the links of this step (with
    /// [`crate::Delivery::NextStep`], the receiver reads what the sender sent at the previous
    /// step; a link that does not carry it delivers zeros). Default: every link, every step.
    fn hears(&self, link: usize) -> bool {
        let _ = link;
        true
    }

    /// The size of the global state ([`Environment::state`]), a centralised critic's input.
    /// Default: the sum of the observation sizes.
    fn state_size(&self) -> usize {
        self.spec().obs_sizes.iter().sum()
    }

    /// Writes the global state (length [`Environment::state_size`]) now. Default: every
    /// agent's physical observation, in agent order (what COMA-DIAL's critic reads: it holds
    /// what each agent does not see, e.g. the speaker's goal).
    fn state(&self, out: &mut [f64]) {
        let mut start = 0;
        for (agent, &size) in self.spec().obs_sizes.iter().enumerate() {
            self.observe(agent, &mut out[start..start + size]);
            start += size;
        }
    }

    /// Which agents share networks: a group index per agent, numbered 0, 1, … in the order of
    /// each group's first agent. The agents of a group must have the same observation size,
    /// message bits, action count and number of incoming links. Default (None): agents alike
    /// in those four share (the paper's roles: all agents of the matrix game, the two of simple
    /// reference, the listeners of the parallel speaker listener).
    fn role_groups(&self) -> Option<Vec<usize>> {
        None
    }

    /// The best return any policy could earn in this episode as it was drawn at reset, per
    /// agent as the rewards are, where the task knows it (the switch riddle's oracle: +1 where
    /// every prisoner is in the room on some day, else 0): the trainers then report returns
    /// normalised by it. Called after [`Environment::reset`]. Default: None.
    fn oracle_return(&self) -> Option<f64> {
        None
    }

    /// Whether every observation is a one-hot vector (one entry 1, every other 0), so that
    /// the trainers look up the first layer's weight rows instead of multiplying (the matrix
    /// games). Default: false.
    fn one_hot_observations(&self) -> bool {
        false
    }
}

/// The result of one parallel step: per-agent arrays in agent order.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResult {
    /// Physical observations after the step.
    pub observations: Vec<Vec<f64>>,
    /// Rewards of the step.
    pub rewards: Vec<f64>,
    /// Whether each agent's episode ended by reaching a terminal state
    /// ([`Environment::terminated`]).
    pub terminations: Vec<bool>,
    /// Whether each agent's episode was cut at the episode length.
    pub truncations: Vec<bool>,
}

/// A single episode with its own seeded RNG, in PettingZoo's parallel form:
/// `reset(seed)` → observations, `step(actions)` → [`StepResult`].
#[derive(Clone, Debug)]
pub struct ParallelEnv<E: Environment> {
    env: E,
    rng: EnvRng,
}

impl<E: Environment> ParallelEnv<E> {
    /// Wraps `env`; its RNG starts from seed 0 until `reset(Some(seed))`.
    pub fn new(env: E) -> Self {
        Self {
            env,
            rng: EnvRng::new(0),
        }
    }

    /// The wrapped environment.
    pub fn env(&self) -> &E {
        &self.env
    }

    /// The static description.
    pub fn spec(&self) -> &EnvSpec {
        self.env.spec()
    }

    /// Starts an episode: `Some(seed)` re-seeds the RNG, `None` continues its stream.
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<Vec<f64>> {
        if let Some(seed) = seed {
            self.rng = EnvRng::new(seed);
        }
        self.env.reset(&mut self.rng);
        self.observations()
    }

    /// One step with one action per agent.
    ///
    /// # Panics
    /// If the number of actions is not N, or the episode has ended (terminated or truncated:
    /// reset first).
    pub fn step(&mut self, actions: &[usize]) -> StepResult {
        let n = self.spec().n_agents();
        assert_eq!(
            actions.len(),
            n,
            "step: expected {n} actions, got {}",
            actions.len()
        );
        assert!(
            !(self.env.terminated() || self.env.truncated()),
            "step: the episode ended at t = {} ({}); reset it first",
            self.env.t(),
            if self.env.terminated() {
                "terminated"
            } else {
                "truncated"
            }
        );
        let mut rewards = vec![0.0; n];
        self.env.step(actions, &mut self.rng, &mut rewards);
        let (terminated, truncated) = (self.env.terminated(), self.env.truncated());
        StepResult {
            observations: self.observations(),
            rewards,
            terminations: vec![terminated; n],
            truncations: vec![truncated; n],
        }
    }

    /// Agent `agent`'s available actions now ([`Environment::available_actions`]).
    pub fn available_actions(&self, agent: usize) -> Vec<bool> {
        let mut mask = vec![false; self.spec().action_counts[agent]];
        self.env.available_actions(agent, &mut mask);
        mask
    }

    /// The global state now ([`Environment::state`]).
    pub fn state(&self) -> Vec<f64> {
        let mut s = vec![0.0; self.env.state_size()];
        self.env.state(&mut s);
        s
    }

    fn observations(&self) -> Vec<Vec<f64>> {
        let spec = self.env.spec();
        (0..spec.n_agents())
            .map(|a| {
                let mut o = vec![0.0; spec.obs_sizes[a]];
                self.env.observe(a, &mut o);
                o
            })
            .collect()
    }
}
