//! The matrix communication game of §Matrix Environment (and the error-correction task).
//!
//! N agents each receive a number in [0, M − 1], one-hot. Exactly half of the episodes give
//! every agent the same number (uniform over the M values); the others are uniform over the
//! assignments that are not all equal. After one message round, each agent answers Same (0) or
//! Different (1); the team reward — the number of agents that answered correctly — is given to
//! every agent. Episodes have one step.

use serde::{Deserialize, Serialize};

use crate::env::Environment;
use crate::error::EnvError;
use crate::rng::EnvRng;
use crate::spec::{CommSpec, Delivery, EnvSpec, Link};

/// Action 0: "all agents got the same number".
pub const SAME: usize = 0;
/// Action 1: "the numbers differ".
pub const DIFFERENT: usize = 1;

/// ceil(log2 m), at least 1.
pub fn bits_for(n_values: usize) -> usize {
    (usize::BITS - n_values.saturating_sub(1).leading_zeros()).max(1) as usize
}

/// Configuration of a [`MatrixGame`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MatrixConfig {
    /// N, the number of agents.
    pub n_agents: usize,
    /// M, the number of values.
    pub n_values: usize,
    /// Message bits per agent (default ceil(log2 M)).
    pub bits: usize,
}

impl MatrixConfig {
    /// N agents, M values, ceil(log2 M) bits.
    pub fn new(n_agents: usize, n_values: usize) -> Self {
        Self {
            n_agents,
            n_values,
            bits: bits_for(n_values),
        }
    }

    /// Sets the message bits.
    pub fn with_bits(mut self, bits: usize) -> Self {
        self.bits = bits;
        self
    }

    /// The paper's simple matrix game: N = 3, M = 4 (2 bits).
    pub fn simple() -> Self {
        Self::new(3, 4)
    }

    /// The paper's complex matrix game: N = 5, M = 256 (8 bits).
    pub fn complex() -> Self {
        Self::new(5, 256)
    }

    /// The paper's error-correction task: N = 10, M = 2, 3 bits; the trainer applies the
    /// bit-flip channel (p = 0.5, k = 1) to the messages.
    pub fn error_correction() -> Self {
        Self::new(10, 2).with_bits(3)
    }

    /// Checks N ≥ 2, M ≥ 2, bits ≥ ceil(log2 M).
    pub fn validate(&self) -> Result<(), EnvError> {
        if self.n_agents < 2 {
            return Err(EnvError::TooFewAgents(self.n_agents));
        }
        if self.n_values < 2 {
            return Err(EnvError::TooFewValues(self.n_values));
        }
        let needed = bits_for(self.n_values);
        if self.bits < needed {
            return Err(EnvError::TooFewBits {
                bits: self.bits,
                n_values: self.n_values,
                needed,
            });
        }
        Ok(())
    }

    /// Builds the game.
    pub fn build(&self) -> Result<MatrixGame, EnvError> {
        self.validate()?;
        let n = self.n_agents;
        let links = (0..n)
            .flat_map(|r| {
                (0..n).filter(move |&s| s != r).map(move |s| Link {
                    sender: s,
                    receiver: r,
                })
            })
            .collect();
        let spec = EnvSpec {
            name: "matrix-v0".into(),
            agents: (0..n).map(|i| format!("agent_{i}")).collect(),
            obs_sizes: vec![self.n_values; n],
            action_counts: vec![2; n],
            episode_length: 1,
            comm: CommSpec {
                bits: vec![self.bits; n],
                links,
                delivery: Delivery::SameRound,
                inbox: Default::default(),
            },
        };
        Ok(MatrixGame {
            spec,
            n_values: self.n_values,
            values: vec![0; n],
            same: true,
            t: 0,
        })
    }
}

/// One episode of the matrix game.
#[derive(Clone, Debug)]
pub struct MatrixGame {
    spec: EnvSpec,
    n_values: usize,
    values: Vec<usize>,
    same: bool,
    t: usize,
}

impl MatrixGame {
    /// The numbers the agents received.
    pub fn values(&self) -> &[usize] {
        &self.values
    }

    /// Whether all agents received the same number.
    pub fn all_same(&self) -> bool {
        self.same
    }

    /// Sets the numbers directly (for tests and analysis); `all_same` follows from them.
    ///
    /// # Panics
    /// If the count or a value is out of range.
    pub fn set_values(&mut self, values: &[usize]) {
        assert_eq!(values.len(), self.values.len(), "one value per agent");
        assert!(
            values.iter().all(|&v| v < self.n_values),
            "values must be < M"
        );
        self.values.copy_from_slice(values);
        self.same = values.iter().all(|&v| v == values[0]);
        self.t = 0;
    }

    /// The correct answer of this episode.
    pub fn correct_action(&self) -> usize {
        if self.same { SAME } else { DIFFERENT }
    }
}

impl Environment for MatrixGame {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut EnvRng) {
        self.t = 0;
        self.same = rng.bernoulli(0.5);
        if self.same {
            let v = rng.below(self.n_values);
            self.values.fill(v);
        } else {
            // Uniform over the assignments that are not all equal: rejection sampling.
            loop {
                for v in self.values.iter_mut() {
                    *v = rng.below(self.n_values);
                }
                if self.values.iter().any(|&v| v != self.values[0]) {
                    break;
                }
            }
        }
    }

    fn step(&mut self, actions: &[usize], _rng: &mut EnvRng, rewards: &mut [f64]) {
        assert!(
            actions.iter().all(|&a| a < 2),
            "matrix game actions are 0 (same) or 1 (different)"
        );
        let correct = self.correct_action();
        let reward = actions.iter().filter(|&&a| a == correct).count() as f64;
        rewards.fill(reward);
        self.t += 1;
    }

    fn observe(&self, agent: usize, out: &mut [f64]) {
        out.fill(0.0);
        out[self.values[agent]] = 1.0;
    }

    fn t(&self) -> usize {
        self.t
    }

    fn one_hot_observations(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_default_to_ceil_log2_m() {
        assert_eq!([2, 3, 4, 5, 256, 257].map(bits_for), [1, 2, 2, 3, 8, 9]);
        assert_eq!(MatrixConfig::complex().bits, 8);
        assert_eq!(MatrixConfig::error_correction().bits, 3);
    }

    #[test]
    fn invalid_configs_name_the_value() {
        let msg = |c: MatrixConfig| c.validate().unwrap_err().to_string();
        assert_eq!(
            msg(MatrixConfig::new(1, 4)),
            "n_agents (N) must be at least 2, got 1"
        );
        assert_eq!(
            msg(MatrixConfig::new(3, 1)),
            "n_values (M) must be at least 2, got 1"
        );
        assert_eq!(
            msg(MatrixConfig::new(3, 5).with_bits(2)),
            "bits = 2 cannot encode n_values = 5 (needs at least 3)"
        );
    }

    #[test]
    fn reward_is_the_number_of_correct_answers_for_every_agent() {
        // tab:matrix_env (N = 2): same numbers → (S,S) 2, (S,D) 1, (D,D) 0; different → mirrored.
        let mut game = MatrixConfig::new(2, 4).build().unwrap();
        let mut rng = EnvRng::new(0);
        let mut r = [0.0; 2];
        for (values, actions, expected) in [
            ([1, 1], [SAME, SAME], 2.0),
            ([1, 1], [SAME, DIFFERENT], 1.0),
            ([1, 1], [DIFFERENT, DIFFERENT], 0.0),
            ([0, 3], [DIFFERENT, DIFFERENT], 2.0),
            ([0, 3], [DIFFERENT, SAME], 1.0),
            ([0, 3], [SAME, SAME], 0.0),
        ] {
            game.set_values(&values);
            game.step(&actions, &mut rng, &mut r);
            assert_eq!(r, [expected; 2], "{values:?} {actions:?}");
        }
    }

    #[test]
    fn half_of_the_episodes_are_all_same_and_different_ones_are_uniform() {
        let mut game = MatrixConfig::new(3, 2).build().unwrap();
        let mut rng = EnvRng::new(1);
        let (n, mut same, mut counts) = (40_000, 0, [0usize; 8]);
        for _ in 0..n {
            game.reset(&mut rng);
            if game.all_same() {
                same += 1;
            } else {
                let v = game.values();
                counts[v[0] * 4 + v[1] * 2 + v[2]] += 1;
            }
        }
        // P(same) = 0.5, se = 0.0025.
        assert!((same as f64 / n as f64 - 0.5).abs() < 0.01, "{same}");
        // The 6 not-all-equal assignments of 3 binary values are equally likely (p = 1/6 each).
        let diff = (n - same) as f64;
        assert_eq!(counts[0] + counts[7], 0);
        for &c in &counts[1..7] {
            assert!(
                (c as f64 / diff - 1.0 / 6.0).abs() < 4.0 * (5.0 / 36.0 / diff).sqrt(),
                "{counts:?}"
            );
        }
    }

    #[test]
    fn observations_are_one_hot_and_every_agent_hears_every_other() {
        let mut game = MatrixConfig::simple().build().unwrap();
        game.set_values(&[2, 0, 3]);
        let mut o = [9.0; 4];
        game.observe(0, &mut o);
        assert_eq!(o, [0.0, 0.0, 1.0, 0.0]);
        let comm = &game.spec().comm;
        assert_eq!(comm.senders_of(1), [0, 2]);
        assert_eq!(comm.incoming_bits(1), 4);
        assert_eq!(comm.delivery, Delivery::SameRound);
    }
}
