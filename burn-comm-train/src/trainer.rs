//! What the run loop needs from a trainer; [`build`] picks DIAL or COMA-DIAL from the config.

use std::path::Path;

use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::Device;

use crate::coma_dial::ComaDial;
use crate::config::{Algorithm, RunConfig};
use crate::dial::Dial;
use crate::error::{TrainError, io_err};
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

/// Writes `module` to `dir/name` (Burn's burnpack format).
pub(crate) fn save_module<M: Module>(module: &M, dir: &Path, name: &str) -> Result<(), TrainError> {
    let path = dir.join(name);
    module
        .clone()
        .save_file(&path)
        .map_err(|e| io_err(&path, e))
}

/// Loads `dir/name` into `module`; a missing or corrupt file is a checkpoint error naming it.
pub(crate) fn load_module<M: Module>(module: M, dir: &Path, name: &str) -> Result<M, TrainError> {
    let path = dir.join(name);
    module.try_load_file(&path).map_err(|e| corrupt(&path, &e))
}

/// Writes an optimizer's state to `dir/name`.
pub(crate) fn save_optim(
    optim: &ModuleOptimizer,
    dir: &Path,
    name: &str,
) -> Result<(), TrainError> {
    let path = dir.join(name);
    optim.save(&path).map_err(|e| io_err(&path, e))
}

/// Loads `dir/name` into the optimizer in `slot` (keeping its configuration and groups).
pub(crate) fn load_optim(
    slot: &mut ModuleOptimizer,
    dir: &Path,
    name: &str,
) -> Result<(), TrainError> {
    let path = dir.join(name);
    let optim = std::mem::replace(slot, AdamConfig::new().init());
    *slot = optim.load(&path).map_err(|e| corrupt(&path, &e))?;
    Ok(())
}

fn corrupt(path: &Path, e: &dyn std::fmt::Display) -> TrainError {
    TrainError::Checkpoint(path.display().to_string(), format!("cannot load: {e}"))
}
