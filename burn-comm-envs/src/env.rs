//! The environment trait and its PettingZoo-style parallel wrapper.

use crate::rng::EnvRng;
use crate::spec::EnvSpec;

/// One episode of a multi-agent environment, stepped in place.
///
/// State is kept in f64; observations and rewards are written in f64 so that they can be
/// compared bit for bit with the reference implementation (the batched [`crate::VecEnv`] writes
/// f32). All agents act at every step (parallel API).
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
}

/// The result of one parallel step: per-agent arrays in agent order.
#[derive(Clone, Debug, PartialEq)]
pub struct StepResult {
    /// Physical observations after the step.
    pub observations: Vec<Vec<f64>>,
    /// Rewards of the step.
    pub rewards: Vec<f64>,
    /// Whether each agent's episode ended by reaching a terminal state (never, here).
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
    pub fn step(&mut self, actions: &[usize]) -> StepResult {
        let n = self.spec().n_agents();
        assert_eq!(
            actions.len(),
            n,
            "step: expected {n} actions, got {}",
            actions.len()
        );
        let mut rewards = vec![0.0; n];
        self.env.step(actions, &mut self.rng, &mut rewards);
        let truncated = self.env.truncated();
        StepResult {
            observations: self.observations(),
            rewards,
            terminations: vec![false; n],
            truncations: vec![truncated; n],
        }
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
