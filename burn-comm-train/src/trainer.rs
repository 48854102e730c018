//! What the run loop needs from a trainer; [`build`] picks DIAL or COMA-DIAL from the config.

use std::path::Path;

use burn::tensor::Device;

use crate::coma_dial::ComaDial;
use crate::config::{Algorithm, RunConfig};
use crate::dial::Dial;
use crate::error::TrainError;
use crate::wiring::{EvalResult, IterationStats, Protocol};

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
    fn protocol(&mut self, samples: usize) -> Option<Protocol>;
    /// Writes every learned state (networks, targets, optimizers) into `dir`.
    fn save(&self, dir: &Path) -> Result<(), TrainError>;
    /// Restores what `save` wrote, at `iteration`.
    fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError>;
}

/// The trainer `config` names, on an autodiff `device`.
pub fn build(config: RunConfig, device: &Device) -> Result<Box<dyn Trainer>, TrainError> {
    Ok(match config.algorithm() {
        Algorithm::Dial => Box::new(Dial::new(config, device)?),
        Algorithm::ComaDial => Box::new(ComaDial::new(config, device)?),
    })
}
