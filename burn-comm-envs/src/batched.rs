//! E episodes stepped at once into preallocated flat buffers.

use crate::env::Environment;
use crate::error::EnvError;
use crate::rng::{EnvRng, splitmix64};
use crate::spec::EnvSpec;

/// E copies of an environment stepped in lockstep (the trainer's batch of parallel episodes).
///
/// Buffers are laid out `[episode, agent, feature]` and allocated once:
/// - observations: `E × N × W` f32, W = the largest physical observation, rows zero-padded;
/// - rewards, terminations, truncations: `E × N`.
///
/// Episode e has its own RNG, seeded from `(seed, e)`, so a batch is reproducible and each
/// episode's stream does not depend on E.
#[derive(Clone, Debug)]
pub struct VecEnv<E: Environment> {
    envs: Vec<E>,
    rngs: Vec<EnvRng>,
    width: usize,
    obs: Vec<f32>,
    rewards: Vec<f32>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    scratch_obs: Vec<f64>,
    scratch_rewards: Vec<f64>,
}

/// Borrowed views of the buffers after a step.
#[derive(Debug)]
pub struct BatchStep<'a> {
    /// `[E, N, W]` physical observations.
    pub observations: &'a [f32],
    /// `[E, N]` rewards.
    pub rewards: &'a [f32],
    /// `[E, N]` terminations (always false here).
    pub terminations: &'a [bool],
    /// `[E, N]` truncations (true at the episode length).
    pub truncations: &'a [bool],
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
        Ok(Self {
            rngs: (0..n_episodes)
                .map(|e| EnvRng::new(episode_seed(0, e)))
                .collect(),
            width,
            obs: vec![0.0; n_episodes * n * width],
            rewards: vec![0.0; n_episodes * n],
            terminations: vec![false; n_episodes * n],
            truncations: vec![false; n_episodes * n],
            scratch_obs: vec![0.0; width],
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
        self.terminations.fill(false);
        self.truncations.fill(false);
        self.rewards.fill(0.0);
        self.write_observations();
        &self.obs
    }

    /// One step of every episode; `actions` is `[E, N]`, one discrete action per agent.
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
        for (e, (env, rng)) in self.envs.iter_mut().zip(&mut self.rngs).enumerate() {
            env.step(&actions[e * n..(e + 1) * n], rng, &mut self.scratch_rewards);
            let truncated = env.truncated();
            for a in 0..n {
                self.rewards[e * n + a] = self.scratch_rewards[a] as f32;
                self.truncations[e * n + a] = truncated;
            }
        }
        self.write_observations();
        BatchStep {
            observations: &self.obs,
            rewards: &self.rewards,
            terminations: &self.terminations,
            truncations: &self.truncations,
        }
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
