//! The trainers' interface: DIAL ([`crate::dial::Dial`]) and COMA-DIAL
//! ([`crate::coma_dial::ComaDial`]) train P ≥ 1 members as one [`PopulationTrainer`] (a single
//! run is P = 1), the contract the run loop ([`crate::run::Run`]) drives into the members' run
//! directories. [`crate::algorithms::build`] picks the algorithm from the configuration.

use std::path::Path;

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::stats::{EvalResult, IterationStats, Protocol};

/// P ≥ 1 runs of one configuration (seeds apart) trained as one computation, each member
/// within rounding the run of its seed alone; the run loop drives member p's run directory
/// with member p's part of every result.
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
    /// Writes member `member`'s learned state into `dir`.
    fn save(&self, member: usize, dir: &Path) -> Result<(), TrainError>;
    /// Restores every member from `dirs` (one per member, in order), at `iteration`.
    fn load(&mut self, dirs: &[&Path], iteration: usize) -> Result<(), TrainError>;
}
