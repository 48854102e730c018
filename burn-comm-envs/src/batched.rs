//! E episodes stepped at once into preallocated flat buffers.

use crate::env::Environment;
use crate::error::EnvError;
use crate::rng::{EnvRng, splitmix64};
use crate::spec::EnvSpec;

/// E copies of an environment stepped in lockstep (the trainer's batch of parallel episodes).
///
/// Buffers are laid out `[episode, agent, feature]` and allocated once:
/// - observations: `E × N × W` f32, W = the largest physical observation, rows zero-padded;
/// - rewards, terminations, truncations: `E × N`;
/// - available actions: `E × N × A` ([`VecEnv::action_width`], the largest action count; an
///   agent's actions past its own count are unavailable);
/// - links: `E × L`, whether each link of the spec carries a message at this step;
/// - the global state, on demand: `E × S` ([`Environment::state_size`]).
///
/// Episode e has its own RNG, seeded from `(seed, e)`, so a batch is reproducible and each
/// episode's stream does not depend on E. An episode that has ended (terminated, or truncated
/// at its length) is not stepped again until the next reset: its rewards are 0 and its
/// observations stay those of its last step.
#[derive(Clone, Debug)]
pub struct VecEnv<E: Environment> {
    envs: Vec<E>,
    rngs: Vec<EnvRng>,
    width: usize,
    action_width: usize,
    obs: Vec<f32>,
    rewards: Vec<f32>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    ended: Vec<bool>,
    available: Vec<bool>,
    links: Vec<bool>,
    state: Vec<f32>,
    /// Every episode's [`Environment::oracle_return`] since the last reset, where every one
    /// has one.
    oracle: Option<Vec<f32>>,
    scratch_obs: Vec<f64>,
    scratch_rewards: Vec<f64>,
}

/// Borrowed views of the buffers after a step.
#[derive(Debug)]
pub struct BatchStep<'a> {
    /// `[E, N, W]` physical observations.
    pub observations: &'a [f32],
    /// `[E, N]` rewards (0 in an episode that had ended before this step).
    pub rewards: &'a [f32],
    /// `[E, N]` terminations ([`Environment::terminated`]).
    pub terminations: &'a [bool],
    /// `[E, N]` truncations (true at the episode length).
    pub truncations: &'a [bool],
}

/// E episodes of an environment, stepped at once into flat buffers: what the trainers drive.
/// [`VecEnv`] is one for any [`Environment`]; a batched simulator of your own can implement it
/// directly.
///
/// The buffers' layouts are [`VecEnv`]'s. Between a reset and the end of its episodes the
/// trainers call [`BatchEnv::step`] with every episode's actions (those of an ended episode are
/// ignored) until [`BatchEnv::ended`] is true for all.
pub trait BatchEnv: Send {
    /// The static description.
    fn spec(&self) -> &EnvSpec;
    /// E.
    fn n_episodes(&self) -> usize;
    /// W, the row width of the `[E, N, W]` observations.
    fn obs_width(&self) -> usize;
    /// A, the row width of the `[E, N, A]` available actions: the largest action count.
    fn action_width(&self) -> usize;
    /// Starts the episodes of a population: `seeds.len()` blocks of E / P, member p's block
    /// seeded from `seeds[p]` as a batch of E / P episodes reset with that seed would be
    /// ([`VecEnv::seed_members`]); returns the `[E, N, W]` observations.
    fn reset_members(&mut self, seeds: &[u64]) -> &[f32];
    /// One step of every episode that has not ended, with `[E, N]` actions.
    fn step(&mut self, actions: &[usize]) -> BatchStep<'_>;
    /// `[E]`: whether each episode has ended (terminated or truncated).
    fn ended(&self) -> &[bool];
    /// `[E, N, A]`: the actions available now ([`Environment::available_actions`]).
    fn available_actions(&self) -> &[bool];
    /// `[E, L]`: whether each link of `spec().comm.links` carries a message now
    /// ([`Environment::hears`]).
    fn links(&self) -> &[bool];
    /// S, the global state's size ([`Environment::state_size`]).
    fn state_size(&self) -> usize;
    /// `[E, S]`: every episode's global state now ([`Environment::state`]).
    fn states(&mut self) -> &[f32];
    /// Which agents share networks ([`Environment::role_groups`]).
    fn role_groups(&self) -> Option<Vec<usize>>;
    /// Whether every observation is one-hot ([`Environment::one_hot_observations`]).
    fn one_hot_observations(&self) -> bool;
    /// Checks the environment against its contract ([`crate::check_env`]); every problem
    /// found, each naming its check.
    fn check(&self) -> Result<(), Vec<String>>;
    /// Every episode's [`Environment::oracle_return`] since the last reset, `[E]`, where each
    /// has one. Default: None.
    fn oracle_returns(&self) -> Option<&[f32]> {
        None
    }
}

/// RNG seed of episode `e` of a batch reset with `seed`.
pub fn episode_seed(seed: u64, e: usize) -> u64 {
    let mut s = seed ^ (e as u64).wrapping_mul(0xd1b5_4a32_d192_ed03);
    splitmix64(&mut s)
}

impl<E: Environment> VecEnv<E> {
    /// `n_episodes` copies of `env`, RNGs seeded from 0 until `reset(Some(seed))`.
    pub fn new(env: E, n_episodes: usize) -> Result<Self, EnvError> {
        if n_episodes == 0 {
            return Err(EnvError::NoEpisodes);
        }
        let spec = env.spec();
        let (n, width) = (spec.n_agents(), spec.max_obs_size());
        let action_width = spec.action_counts.iter().copied().max().unwrap_or(0);
        let n_links = spec.comm.links.len();
        Ok(Self {
            rngs: (0..n_episodes)
                .map(|e| EnvRng::new(episode_seed(0, e)))
                .collect(),
            width,
            action_width,
            obs: vec![0.0; n_episodes * n * width],
            rewards: vec![0.0; n_episodes * n],
            terminations: vec![false; n_episodes * n],
            truncations: vec![false; n_episodes * n],
            ended: vec![false; n_episodes],
            available: vec![false; n_episodes * n * action_width],
            links: vec![true; n_episodes * n_links],
            state: vec![0.0; n_episodes * env.state_size()],
            oracle: None,
            scratch_obs: vec![0.0; width.max(env.state_size())],
            scratch_rewards: vec![0.0; n],
            envs: vec![env; n_episodes],
        })
    }

    /// The static description.
    pub fn spec(&self) -> &EnvSpec {
        self.envs[0].spec()
    }

    /// E.
    pub fn n_episodes(&self) -> usize {
        self.envs.len()
    }

    /// W, the row width of the observation buffer.
    pub fn obs_width(&self) -> usize {
        self.width
    }

    /// A, the row width of the available-actions buffer (the largest action count).
    pub fn action_width(&self) -> usize {
        self.action_width
    }

    /// The episodes.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// Re-seeds every episode's RNG from `seed` without starting an episode.
    pub fn seed(&mut self, seed: u64) {
        // A population of one.
        self.seed_members(&[seed]);
    }

    /// Re-seeds the episodes of a population: the E episodes are `seeds.len()` equal blocks of
    /// E / P, member p's block seeded from `seeds[p]` exactly as a `VecEnv` of E / P episodes
    /// by [`VecEnv::seed`] — so each member plays the episodes of its single run.
    ///
    /// # Panics
    /// If `seeds` is empty or P does not divide E.
    pub fn seed_members(&mut self, seeds: &[u64]) {
        let e = self.envs.len();
        assert!(
            !seeds.is_empty() && e.is_multiple_of(seeds.len()),
            "VecEnv::seed_members: {} members do not divide {e} episodes",
            seeds.len()
        );
        let per_member = e / seeds.len();
        for (i, rng) in self.rngs.iter_mut().enumerate() {
            *rng = EnvRng::new(episode_seed(seeds[i / per_member], i % per_member));
        }
    }

    /// Starts a new episode in every slot (`Some(seed)` re-seeds all RNGs) and returns the
    /// `[E, N, W]` observations.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f32] {
        if let Some(seed) = seed {
            self.seed(seed);
        }
        for (env, rng) in self.envs.iter_mut().zip(&mut self.rngs) {
            env.reset(rng);
        }
        self.oracle = (self.envs.iter())
            .map(|e| e.oracle_return().map(|v| v as f32))
            .collect();
        self.terminations.fill(false);
        self.truncations.fill(false);
        self.ended.fill(false);
        self.rewards.fill(0.0);
        self.write_observations();
        self.write_masks();
        &self.obs
    }

    /// One step of every episode that has not ended; `actions` is `[E, N]`, one discrete
    /// action per agent (those of an ended episode are ignored).
    ///
    /// # Panics
    /// If `actions` has the wrong length.
    pub fn step(&mut self, actions: &[usize]) -> BatchStep<'_> {
        let n = self.spec().n_agents();
        assert_eq!(
            actions.len(),
            self.envs.len() * n,
            "VecEnv::step: expected E·N = {} actions",
            self.envs.len() * n
        );
        let episodes = self
            .envs
            .iter_mut()
            .zip(&mut self.rngs)
            .zip(&mut self.ended);
        for (e, ((env, rng), ended)) in episodes.enumerate() {
            let rewards = &mut self.rewards[e * n..(e + 1) * n];
            if *ended {
                rewards.fill(0.0);
                continue;
            }
            env.step(&actions[e * n..(e + 1) * n], rng, &mut self.scratch_rewards);
            let (terminated, truncated) = (env.terminated(), env.truncated());
            for (dst, &src) in rewards.iter_mut().zip(&self.scratch_rewards) {
                *dst = src as f32;
            }
            self.terminations[e * n..(e + 1) * n].fill(terminated);
            self.truncations[e * n..(e + 1) * n].fill(truncated);
            *ended = terminated || truncated;
        }
        self.write_observations();
        self.write_masks();
        BatchStep {
            observations: &self.obs,
            rewards: &self.rewards,
            terminations: &self.terminations,
            truncations: &self.truncations,
        }
    }

    /// `[E]`: whether each episode has ended (terminated or truncated).
    pub fn ended(&self) -> &[bool] {
        &self.ended
    }

    /// `[E, N, A]`: the actions available now.
    pub fn available_actions(&self) -> &[bool] {
        &self.available
    }

    /// `[E, L]`: whether each link of the spec carries a message now.
    pub fn links(&self) -> &[bool] {
        &self.links
    }

    /// `[E, S]`: every episode's global state now ([`Environment::state`]).
    pub fn states(&mut self) -> &[f32] {
        let size = self.envs[0].state_size();
        let scratch = &mut self.scratch_obs[..size];
        for (env, row) in self.envs.iter().zip(self.state.chunks_mut(size.max(1))) {
            env.state(scratch);
            for (dst, &src) in row.iter_mut().zip(scratch.iter()) {
                *dst = src as f32;
            }
        }
        &self.state
    }

    fn write_observations(&mut self) {
        let (n, w) = (self.spec().n_agents(), self.width);
        for (e, env) in self.envs.iter().enumerate() {
            for a in 0..n {
                let size = env.spec().obs_sizes[a];
                env.observe(a, &mut self.scratch_obs[..size]);
                let row = &mut self.obs[(e * n + a) * w..(e * n + a + 1) * w];
                for (dst, &src) in row.iter_mut().zip(&self.scratch_obs[..size]) {
                    *dst = src as f32;
                }
                row[size..].fill(0.0);
            }
        }
    }

    /// The available actions and the links of this step, of every episode that has not ended
    /// (an ended one keeps those of its last step).
    fn write_masks(&mut self) {
        let spec = self.envs[0].spec();
        let (n, width, n_links) = (spec.n_agents(), self.action_width, spec.comm.links.len());
        let counts = &spec.action_counts;
        for (e, env) in self.envs.iter().enumerate() {
            if self.ended[e] {
                continue;
            }
            for (a, &count) in counts.iter().enumerate() {
                let row = &mut self.available[(e * n + a) * width..(e * n + a + 1) * width];
                row[count..].fill(false);
                env.available_actions(a, &mut row[..count]);
            }
            for (l, hears) in self.links[e * n_links..(e + 1) * n_links]
                .iter_mut()
                .enumerate()
            {
                *hears = env.hears(l);
            }
        }
    }
}

impl<E: Environment> BatchEnv for VecEnv<E> {
    fn spec(&self) -> &EnvSpec {
        VecEnv::spec(self)
    }

    fn n_episodes(&self) -> usize {
        VecEnv::n_episodes(self)
    }

    fn obs_width(&self) -> usize {
        self.width
    }

    fn action_width(&self) -> usize {
        self.action_width
    }

    fn reset_members(&mut self, seeds: &[u64]) -> &[f32] {
        self.seed_members(seeds);
        self.reset(None)
    }

    fn step(&mut self, actions: &[usize]) -> BatchStep<'_> {
        VecEnv::step(self, actions)
    }

    fn ended(&self) -> &[bool] {
        &self.ended
    }

    fn available_actions(&self) -> &[bool] {
        &self.available
    }

    fn links(&self) -> &[bool] {
        &self.links
    }

    fn state_size(&self) -> usize {
        self.envs[0].state_size()
    }

    fn states(&mut self) -> &[f32] {
        VecEnv::states(self)
    }

    fn role_groups(&self) -> Option<Vec<usize>> {
        self.envs[0].role_groups()
    }

    fn one_hot_observations(&self) -> bool {
        self.envs[0].one_hot_observations()
    }

    fn oracle_returns(&self) -> Option<&[f32]> {
        self.oracle.as_deref()
    }

    fn check(&self) -> Result<(), Vec<String>> {
        crate::check_env(&self.envs[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpe::{MpeEnv, SpeakerListener};

    #[test]
    fn each_member_of_a_population_plays_its_single_runs_episodes() {
        let env = || MpeEnv::new(SpeakerListener::default());
        let (per_member, seeds) = (4, [17u64, 3, 99]);
        let mut population = VecEnv::new(env(), per_member * seeds.len()).unwrap();
        population.seed_members(&seeds);
        let n = population.spec().n_agents();
        let counts = population.spec().action_counts.clone();
        let mut obs = population.reset(None).to_vec();
        let mut singles: Vec<_> = (0..seeds.len())
            .map(|_| VecEnv::new(env(), per_member).unwrap())
            .collect();
        let mut expected: Vec<Vec<f32>> = singles
            .iter_mut()
            .zip(seeds)
            .map(|(v, s)| v.reset(Some(s)).to_vec())
            .collect();
        for step in 0..4 {
            let block = obs.len() / seeds.len();
            for (p, exp) in expected.iter().enumerate() {
                assert_eq!(
                    obs[p * block..(p + 1) * block],
                    exp[..],
                    "member {p}, step {step}"
                );
            }
            // Different actions per member and per episode.
            let actions = |p: usize| -> Vec<usize> {
                (0..per_member * n)
                    .map(|i| (i + p + step) % counts[i % n])
                    .collect()
            };
            let all: Vec<usize> = (0..seeds.len()).flat_map(actions).collect();
            obs = population.step(&all).observations.to_vec();
            expected = singles
                .iter_mut()
                .enumerate()
                .map(|(p, v)| v.step(&actions(p)).observations.to_vec())
                .collect();
        }
    }
}
