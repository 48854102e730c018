//! The run directories of a population, trained in lock step: member p's directory is what
//! the run of its seed alone writes (`config.toml`, `metrics.csv`, `checkpoints/`,
//! `summary.json`, `protocol.csv`), so `eval`, `report`, `plot` read it as any run.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use burn::tensor::Device;
use burn_comm::Unit;

use crate::coma_dial::ComaDial;
use crate::dial::Dial;
use crate::error::TrainError;
use crate::experiment::config::{Algorithm, RunConfig};
use crate::run::{Event, Run, Summary, build_population_with, refuse_non_empty};
use crate::trainer::{MemberTrainer, Trainer};

/// Whether `config`'s seeds can train as a population (`train --seeds`); see
/// [`crate::run::build_population`] for the reason where not.
pub fn supports(config: &RunConfig) -> bool {
    match config.algorithm {
        Algorithm::Dial(_) => Dial::check(config).is_ok(),
        Algorithm::ComaDial(_) => ComaDial::check(config).is_ok(),
    }
}

/// The members' run directories of one population.
pub struct PopulationRun {
    runs: Vec<Run>,
}

impl PopulationRun {
    /// Starts one run per config in `dirs` (one each): refuses a non-empty directory unless
    /// `force`, before anything is written.
    pub fn create(
        configs: Vec<RunConfig>,
        dirs: &[PathBuf],
        force: bool,
        device: &Device,
    ) -> Result<Self, TrainError> {
        Self::create_with_unit(configs, dirs, force, device, None)
    }

    /// [`PopulationRun::create`] with a user's own unit in place of the method (where `unit`
    /// is set), as [`Run::create_with_unit`] starts one run: each member's directory is the
    /// single run's of its seed with that unit. The unit must take its noise
    /// ([`burn_comm::Unit::noise_kind`]; one that draws its own is refused, before anything is
    /// written).
    pub fn create_with_unit(
        configs: Vec<RunConfig>,
        dirs: &[PathBuf],
        force: bool,
        device: &Device,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        assert_eq!(configs.len(), dirs.len(), "one directory per member");
        for dir in dirs {
            refuse_non_empty(dir, force)?;
        }
        let members = MemberTrainer::split(build_population_with(configs, device, unit)?);
        let runs = members
            .into_iter()
            .zip(dirs)
            .map(|(m, dir)| Run::create_with_trainer(Box::new(m), dir, device))
            .collect::<Result<_, _>>()?;
        Ok(Self { runs })
    }

    /// Opens every member's run directory at its newest checkpoint (all at one iteration),
    /// keeping each metrics file's rows up to it.
    pub fn resume(dirs: &[PathBuf], device: &Device) -> Result<Self, TrainError> {
        Self::resume_with_unit(dirs, device, None)
    }

    /// [`PopulationRun::resume`] of members that trained a user's own unit, given again as
    /// `unit` (as [`Run::resume_with_unit`]).
    pub fn resume_with_unit(
        dirs: &[PathBuf],
        device: &Device,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        let configs = dirs
            .iter()
            .map(|d| Run::config_of(d, None))
            .collect::<Result<Vec<_>, _>>()?;
        let members = MemberTrainer::split(build_population_with(configs, device, unit)?);
        let runs = members
            .into_iter()
            .zip(dirs)
            .map(|(m, dir)| Run::resume_with_trainer(dir, device, Box::new(m)))
            .collect::<Result<_, _>>()?;
        Ok(Self { runs })
    }

    /// The members' run directories.
    pub fn dirs(&self) -> Vec<&Path> {
        self.runs.iter().map(Run::dir).collect()
    }

    /// Member `member`'s trainer.
    pub fn member(&mut self, member: usize) -> &mut dyn Trainer {
        self.runs[member].trainer()
    }

    /// Trains every member to the configured iterations (or stops after `stop_after`, as a
    /// crash would), as [`Run::train`] trains one: `report(member, event)` hears each member's
    /// events. Returns the members' summaries.
    pub fn train(
        &mut self,
        stop_after: Option<usize>,
        mut report: impl FnMut(usize, Event<'_>),
    ) -> Result<Option<Vec<Summary>>, TrainError> {
        let mut progress = Vec::with_capacity(self.runs.len());
        for (p, run) in self.runs.iter_mut().enumerate() {
            progress.push(run.begin(&mut |e| report(p, e))?);
        }
        while !self.runs[0].done() {
            if stop_after.is_some_and(|s| self.runs[0].trainer().iteration() >= s) {
                return Ok(None);
            }
            for (p, (run, progress)) in self.runs.iter_mut().zip(&mut progress).enumerate() {
                run.advance(progress, &mut |e| report(p, e))?;
            }
        }
        let mut summaries = Vec::with_capacity(self.runs.len());
        for (run, progress) in self.runs.iter_mut().zip(progress) {
            summaries.push(run.finish(progress)?);
        }
        Ok(Some(summaries))
    }
}
