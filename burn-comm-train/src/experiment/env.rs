//! The batched environment of a run, whichever the configuration names.

use burn_comm_envs::matrix::MatrixGame;
use burn_comm_envs::mpe::{MpeEnv, SimpleReference, SpeakerListener};
use burn_comm_envs::{BatchStep, EnvSpec, VecEnv};

use crate::error::TrainError;
use crate::experiment::config::EnvConfig;

/// E parallel episodes of one of the paper's environments.
#[derive(Clone, Debug)]
pub enum TrainEnv {
    /// A matrix game.
    Matrix(VecEnv<MatrixGame>),
    /// mpe2's speaker listener, or the parallel speaker listener.
    SpeakerListener(VecEnv<MpeEnv<SpeakerListener>>),
    /// mpe2's simple reference.
    SimpleReference(VecEnv<MpeEnv<SimpleReference>>),
}

/// Calls `$body` with `$v` bound to the inner `VecEnv`, whichever the variant.
macro_rules! each {
    ($self:expr, $v:ident => $body:expr) => {
        match $self {
            TrainEnv::Matrix($v) => $body,
            TrainEnv::SpeakerListener($v) => $body,
            TrainEnv::SimpleReference($v) => $body,
        }
    };
}

impl TrainEnv {
    /// `n_episodes` parallel episodes of `config`.
    pub fn new(config: &EnvConfig, n_episodes: usize) -> Result<Self, TrainError> {
        let bits = config.message().width();
        Ok(match *config {
            EnvConfig::Matrix {
                n_agents, n_values, ..
            } => {
                let game = burn_comm_envs::matrix::MatrixConfig::new(n_agents, n_values)
                    .with_bits(bits)
                    .build()?;
                TrainEnv::Matrix(VecEnv::new(game, n_episodes)?)
            }
            EnvConfig::SpeakerListener { .. } => {
                no_bits(bits)?;
                let env = MpeEnv::new(SpeakerListener::new(bits));
                TrainEnv::SpeakerListener(VecEnv::new(env, n_episodes)?)
            }
            EnvConfig::ParallelSpeakerListener { listeners, .. } => {
                no_bits(bits)?;
                let env = MpeEnv::new(SpeakerListener::parallel(listeners, bits)?);
                TrainEnv::SpeakerListener(VecEnv::new(env, n_episodes)?)
            }
            EnvConfig::SimpleReference { .. } => {
                no_bits(bits)?;
                let env = MpeEnv::new(SimpleReference::new(bits));
                TrainEnv::SimpleReference(VecEnv::new(env, n_episodes)?)
            }
        })
    }

    /// The static description.
    pub fn spec(&self) -> &EnvSpec {
        each!(self, v => v.spec())
    }

    /// E.
    pub fn n_episodes(&self) -> usize {
        each!(self, v => v.n_episodes())
    }

    /// W, the row width of the `[E, N, W]` observations.
    pub fn obs_width(&self) -> usize {
        each!(self, v => v.obs_width())
    }

    /// Starts every episode from `seed` and returns the `[E, N, W]` observations.
    pub fn reset(&mut self, seed: u64) -> &[f32] {
        each!(self, v => v.reset(Some(seed)))
    }

    /// Starts the episodes of a population, `seeds.len()` blocks of E / P, member p's block
    /// from `seeds[p]` as its single run's E / P episodes ([`VecEnv::seed_members`]).
    pub fn reset_members(&mut self, seeds: &[u64]) -> &[f32] {
        each!(self, v => {
            v.seed_members(seeds);
            v.reset(None)
        })
    }

    /// One step of every episode with `[E, N]` actions.
    pub fn step(&mut self, actions: &[usize]) -> BatchStep<'_> {
        each!(self, v => v.step(actions))
    }
}

fn no_bits(bits: usize) -> Result<(), TrainError> {
    if bits == 0 {
        return Err(burn_comm_envs::EnvError::NoBits.into());
    }
    Ok(())
}
