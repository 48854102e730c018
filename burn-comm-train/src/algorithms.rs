//! The algorithms by the table a configuration holds: `[dial]` trains with DIAL
//! ([`crate::dial::Dial`]), `[coma_dial]` with COMA-DIAL ([`crate::coma_dial::ComaDial`]).
//! The run loop ([`crate::run`]) and the CLI build their trainers here and know neither
//! algorithm.

use burn::tensor::Device;

use crate::coma_dial::ComaDial;
use crate::dial::Dial;
use crate::error::TrainError;
use crate::experiment::config::{Algorithm, RunConfig};
use crate::members::Setup;
use crate::networks::{AgentNets, PaperNets};
use crate::trainer::PopulationTrainer;

/// The trainer `configs` name (all one algorithm) for their P members, equal but for their
/// seeds, with `setup`'s environments and unit, on an autodiff `device`.
pub fn build(
    configs: Vec<RunConfig>,
    device: &Device,
    setup: &Setup,
) -> Result<Box<dyn PopulationTrainer>, TrainError> {
    build_with_nets(configs, device, setup, PaperNets)
}

/// [`build`] with the networks `nets` (yours: [`crate::networks::OwnNets`]).
pub fn build_with_nets<N: AgentNets>(
    configs: Vec<RunConfig>,
    device: &Device,
    setup: &Setup,
    nets: N,
) -> Result<Box<dyn PopulationTrainer>, TrainError> {
    let first = configs
        .first()
        .ok_or_else(|| TrainError::Unsupported("a population needs at least one member".into()))?;
    Ok(match first.algorithm {
        Algorithm::ComaDial(_) => Box::new(ComaDial::build_with(configs, device, setup, nets)?),
        Algorithm::Dial(_) => Box::new(Dial::build_with(configs, device, setup, nets)?),
    })
}

/// [`build`] of one run of `config` with the paper's environments.
pub fn build_one(
    config: RunConfig,
    device: &Device,
) -> Result<Box<dyn PopulationTrainer>, TrainError> {
    build(vec![config], device, &Setup::default())
}

/// Whether the CLI can train `config`'s seeds as one population (`train --seeds`): a built-in
/// unit (a user's own is trained through the library, [`Setup::unit`]).
pub fn supports(config: &RunConfig) -> bool {
    match config.algorithm {
        Algorithm::Dial(_) => Dial::check(config).is_ok(),
        Algorithm::ComaDial(_) => ComaDial::check(config).is_ok(),
    }
}
