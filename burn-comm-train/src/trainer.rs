//! What the run loop ([`crate::run`]) needs from a trainer. DIAL
//! ([`crate::dial::Dial`]) and COMA-DIAL ([`crate::coma_dial::ComaDial`]) implement it;
//! [`crate::run::build_trainer`] picks one from the configuration.

use std::path::Path;

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::stats::{EvalResult, IterationStats, Protocol};

/// A trainer the run directory can drive, checkpoint and resume.
pub trait Trainer {
    /// The configuration.
    fn config(&self) -> &RunConfig;
    /// Training iterations done.
    fn iteration(&self) -> usize;
    /// N, the agents of the environment.
    fn n_agents(&self) -> usize;
    /// Environment steps per training iteration (E · T).
    fn env_steps_per_iteration(&self) -> usize;
    /// One training iteration.
    fn train_iteration(&mut self) -> IterationStats;
    /// Fresh greedy episodes, units in evaluation mode.
    fn evaluate(&mut self) -> EvalResult;
    /// The learned protocol of a matrix game (None elsewhere).
    fn protocol(&mut self, _samples: usize) -> Option<Protocol> {
        None
    }
    /// Writes every learned state (networks, targets, optimizers) into `dir`.
    fn save(&self, dir: &Path) -> Result<(), TrainError>;
    /// Restores what `save` wrote, at `iteration`.
    fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError>;
}

/// P runs of one configuration (seeds apart) trained as one computation, member by member
/// equal to the single runs ([`crate::population`]); the run loop drives each member's run
/// directory through [`crate::population::MemberTrainer`].
pub trait PopulationTrainer {
    /// The members' configurations.
    fn configs(&self) -> &[RunConfig];
    /// Training iterations done (every member's).
    fn iteration(&self) -> usize;
    /// N, the agents of the environment.
    fn n_agents(&self) -> usize;
    /// Environment steps per training iteration of one member (E · T).
    fn env_steps_per_iteration(&self) -> usize;
    /// One training iteration of every member.
    fn train_iteration(&mut self) -> Vec<IterationStats>;
    /// Every member's evaluation.
    fn evaluate(&mut self) -> Vec<EvalResult>;
    /// Member `member`'s learned protocol of a matrix game (None elsewhere).
    fn protocol(&mut self, _member: usize, _samples: usize) -> Option<Protocol> {
        None
    }
    /// Writes member `member`'s learned state into `dir`, as its single run would.
    fn save(&self, member: usize, dir: &Path) -> Result<(), TrainError>;
    /// Restores every member from `dirs` (one per member, in order), at `iteration`.
    fn load(&mut self, dirs: &[&Path], iteration: usize) -> Result<(), TrainError>;
}
