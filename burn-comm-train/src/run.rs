//! The run loop: one trainer of P ≥ 1 members driven through P run directories in lock step
//! (a single run is P = 1). Member p's directory is what the run of its seed alone writes
//! (`run_dir.rs`): `config.toml`, `metrics.csv`, `checkpoints/`, `summary.json`,
//! `protocol.csv`; `eval`, `report`, `plot` read it as any run.
//!
//! ```text
//! loop: train_iteration (every member) → each member's statistics
//!       every eval_every: evaluate (every member) → each member's metrics row
//!       every checkpoint_every: each member's checkpoint
//! end:  each member's protocol (error correction) and summary.json
//! ```
//!
//! The loop knows nothing of the algorithm: it drives any [`PopulationTrainer`], built from the
//! members' configurations by [`crate::algorithms::build`] or by you.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use burn::tensor::Device;
use burn_comm::Unit;

use crate::algorithms;
use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::members::Setup;
pub(crate) use crate::run_dir::config_of;
pub use crate::run_dir::{FINAL_FRACTION, Summary};
use crate::run_dir::{RunDir, log_config, refuse_non_empty};
use crate::stats::EvalResult;
use crate::trainer::PopulationTrainer;

/// Draws of the protocol's message distributions per input value.
pub const PROTOCOL_SAMPLES: usize = 1000;

/// What the loop reports as it goes.
#[derive(Clone, Debug)]
pub enum Event<'a> {
    /// A training iteration finished (1-based count).
    Iteration(usize),
    /// An evaluation at `iteration` (after that many training iterations).
    Eval(usize, &'a EvalResult),
}

/// A trainer and its members' run directories.
pub struct Run {
    trainer: Box<dyn PopulationTrainer>,
    members: Vec<RunDir>,
}

impl Run {
    /// Starts a new run of `config` in `dir` (the paper's environments): refuses a non-empty
    /// `dir` unless `force` (which empties it).
    pub fn create(
        config: RunConfig,
        dir: &Path,
        force: bool,
        device: &Device,
    ) -> Result<Self, TrainError> {
        Self::create_members(
            vec![config],
            &[dir.to_path_buf()],
            force,
            device,
            &Setup::default(),
        )
    }

    /// [`Run::create`] with a user's own unit in place of `config.method` (where `unit` is
    /// set): `config.toml` records its name as `unit.custom`, `report` shows it by name.
    pub fn create_with_unit(
        config: RunConfig,
        dir: &Path,
        force: bool,
        device: &Device,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        let setup = Setup::with_unit(unit);
        Self::create_members(vec![config], &[dir.to_path_buf()], force, device, &setup)
    }

    /// Starts the members of `configs` (equal but for their seeds) as one population, member p
    /// in `dirs[p]`, with `setup`'s environments and unit: refuses a non-empty directory unless
    /// `force`, before anything is written.
    pub fn create_members(
        configs: Vec<RunConfig>,
        dirs: &[PathBuf],
        force: bool,
        device: &Device,
        setup: &Setup,
    ) -> Result<Self, TrainError> {
        assert_eq!(configs.len(), dirs.len(), "one directory per member");
        for (config, dir) in configs.iter().zip(dirs) {
            config.validate()?;
            refuse_non_empty(dir, force)?;
            log_config(config, dir);
        }
        let trainer = algorithms::build(configs, device, setup)?;
        Self::start(trainer, dirs, force, device)
    }

    /// Starts a built `trainer` (at iteration 0) in `dirs` (one per member): refuses a
    /// non-empty directory unless `force` (which empties it), before anything is written.
    pub fn start(
        trainer: Box<dyn PopulationTrainer>,
        dirs: &[PathBuf],
        force: bool,
        device: &Device,
    ) -> Result<Self, TrainError> {
        assert_eq!(
            trainer.configs().len(),
            dirs.len(),
            "one directory per member"
        );
        for dir in dirs {
            refuse_non_empty(dir, force)?;
        }
        let n_agents = trainer.n_agents();
        let members = (trainer.configs().iter().zip(dirs))
            .map(|(config, dir)| RunDir::create(config, dir, n_agents, device))
            .collect::<Result<_, _>>()?;
        Ok(Self { trainer, members })
    }

    /// Opens `dir` at its newest checkpoint, keeping the metrics rows up to it. A metrics file
    /// of an older schema is migrated first; one with other columns is refused, untouched.
    pub fn resume(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        Self::resume_members(&[dir.to_path_buf()], device, &Setup::default())
    }

    /// [`Run::resume`] of a run that trained a user's own unit, given again as `unit`.
    pub fn resume_with_unit(
        dir: &Path,
        device: &Device,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        Self::resume_members(&[dir.to_path_buf()], device, &Setup::with_unit(unit))
    }

    /// Opens every member's run directory at its newest checkpoint (all at one iteration) as
    /// one population with `setup`'s environments and unit, keeping each metrics file's rows
    /// up to it. Nothing is touched before every member has loaded.
    pub fn resume_members(
        dirs: &[PathBuf],
        device: &Device,
        setup: &Setup,
    ) -> Result<Self, TrainError> {
        let configs = dirs
            .iter()
            .map(|d| config_of(d, None))
            .collect::<Result<Vec<_>, _>>()?;
        Self::resume_trainer(algorithms::build(configs, device, setup)?, dirs, device)
    }

    /// A built `trainer` (of the configurations in `dirs`) at every member's newest checkpoint
    /// (all at one iteration), each metrics file's rows kept up to it. Nothing is touched
    /// before every member has loaded.
    pub fn resume_trainer(
        trainer: Box<dyn PopulationTrainer>,
        dirs: &[PathBuf],
        device: &Device,
    ) -> Result<Self, TrainError> {
        let run = Self::load(trainer, dirs, device)?;
        let (it, n_agents) = (run.iteration(), run.trainer.n_agents());
        for m in &run.members {
            m.keep_rows_to(it, n_agents)?;
        }
        Ok(run)
    }

    /// Opens `dir` at its newest checkpoint without touching any file (for `eval`).
    pub fn open(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        Self::open_members(&[dir.to_path_buf()], device, None, &Setup::default())
    }

    /// [`Run::open`] of every member in `dirs` with `eval_episodes` evaluation episodes instead
    /// of the runs' (where given), with `setup`'s environments and unit.
    pub fn open_members(
        dirs: &[PathBuf],
        device: &Device,
        eval_episodes: Option<usize>,
        setup: &Setup,
    ) -> Result<Self, TrainError> {
        let configs = dirs
            .iter()
            .map(|d| config_of(d, eval_episodes))
            .collect::<Result<Vec<_>, _>>()?;
        let trainer = algorithms::build(configs, device, setup)?;
        Self::load(trainer, dirs, device)
    }

    /// A built `trainer` (of the configurations in `dirs`) loaded from every member's newest
    /// checkpoint, all at one iteration.
    pub fn load(
        mut trainer: Box<dyn PopulationTrainer>,
        dirs: &[PathBuf],
        device: &Device,
    ) -> Result<Self, TrainError> {
        let mut members = Vec::with_capacity(dirs.len());
        let mut checkpoints = Vec::with_capacity(dirs.len());
        for (config, dir) in trainer.configs().iter().zip(dirs) {
            let (member, ckpt, iteration) = RunDir::open(dir, config, device)?;
            members.push(member);
            checkpoints.push((ckpt, iteration));
        }
        let iteration = checkpoints[0].1;
        if let Some((ckpt, it)) = checkpoints.iter().find(|(_, it)| *it != iteration) {
            return Err(TrainError::Checkpoint(
                ckpt.display().to_string(),
                format!(
                    "a population resumes its members from one iteration; this checkpoint is at \
                     {it}, another member's at {iteration}: resume the members one by one \
                     (train --resume DIR)"
                ),
            ));
        }
        let paths: Vec<&Path> = checkpoints.iter().map(|(c, _)| c.as_path()).collect();
        trainer.load(&paths, iteration)?;
        Ok(Self { trainer, members })
    }

    /// The trainer.
    pub fn trainer(&mut self) -> &mut dyn PopulationTrainer {
        self.trainer.as_mut()
    }

    /// The members' configurations.
    pub fn configs(&self) -> &[RunConfig] {
        self.trainer.configs()
    }

    /// Training iterations done.
    pub fn iteration(&self) -> usize {
        self.trainer.iteration()
    }

    /// The members' run directories.
    pub fn dirs(&self) -> Vec<&Path> {
        self.members.iter().map(RunDir::dir).collect()
    }

    /// The first member's run directory (a single run's).
    pub fn dir(&self) -> &Path {
        self.members[0].dir()
    }

    /// Every member's evaluation now (fresh greedy episodes), writing nothing.
    pub fn evaluate(&mut self) -> Vec<EvalResult> {
        self.trainer.evaluate()
    }

    /// Trains every member to the configured iterations (or stops after `stop_after`, as a
    /// crash would, without a final checkpoint), evaluating, logging and checkpointing on the
    /// way: `report(member, event)` hears each member's events. Returns the members' summaries.
    pub fn train(
        &mut self,
        stop_after: Option<usize>,
        mut report: impl FnMut(usize, Event<'_>),
    ) -> Result<Option<Vec<Summary>>, TrainError> {
        for m in &mut self.members {
            m.begin()?;
        }
        if self.iteration() == 0 {
            self.evaluate_into_rows(&mut report)?;
        }
        let config = &self.trainer.configs()[0];
        let (iterations, eval_every, checkpoint_every) = (
            config.iterations,
            config.eval_every,
            config.checkpoint_every,
        );
        while self.iteration() < iterations {
            if stop_after.is_some_and(|s| self.iteration() >= s) {
                return Ok(None);
            }
            let stats = self.trainer.train_iteration();
            let it = self.iteration();
            for (p, (m, s)) in self.members.iter_mut().zip(&stats).enumerate() {
                m.add(s);
                report(p, Event::Iteration(it));
            }
            if it.is_multiple_of(eval_every) || it == iterations {
                self.evaluate_into_rows(&mut report)?;
                let due = checkpoint_every > 0 && it.is_multiple_of(checkpoint_every);
                if due || it == iterations {
                    self.checkpoint()?;
                }
            }
        }
        self.finish().map(Some)
    }

    /// Every member's evaluation now, each into its metrics row.
    fn evaluate_into_rows(
        &mut self,
        report: &mut impl FnMut(usize, Event<'_>),
    ) -> Result<(), TrainError> {
        let it = self.iteration();
        let steps = it * self.trainer.env_steps_per_iteration();
        let evaluations = self.trainer.evaluate();
        for (p, (m, r)) in self.members.iter_mut().zip(&evaluations).enumerate() {
            m.write_row(it, steps, r)?;
            report(p, Event::Eval(it, r));
        }
        Ok(())
    }

    /// Every member's checkpoint.
    fn checkpoint(&self) -> Result<(), TrainError> {
        let it = self.iteration();
        for (p, m) in self.members.iter().enumerate() {
            m.checkpoint(it, |dir| self.trainer.save(p, dir))?;
        }
        Ok(())
    }

    /// After the last iteration, for every member: the learned protocol (error correction)
    /// and `summary.json`.
    fn finish(&mut self) -> Result<Vec<Summary>, TrainError> {
        let mut summaries = Vec::with_capacity(self.members.len());
        for p in 0..self.members.len() {
            // The learned protocol of the error-correction experiment (a matrix game with the
            // bit-flip channel); other matrix games would write M × 2^bits rows (complex:
            // 131 072).
            let has_channel = self.trainer.configs()[p].channel.is_some();
            let protocol = has_channel
                .then(|| self.trainer.protocol(p, PROTOCOL_SAMPLES))
                .flatten();
            if let Some(protocol) = protocol {
                self.members[p].write_protocol(&protocol.to_csv())?;
            }
            summaries.push(self.members[p].finish()?);
        }
        Ok(summaries)
    }
}

/// The run directories of a population's directory `dir` (`seed-S`), in seed order.
pub fn member_dirs(dir: &Path) -> Result<Vec<PathBuf>, TrainError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| TrainError::Read(dir.display().to_string(), e.to_string()))?;
    let mut members: Vec<(u64, PathBuf)> = entries
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let seed = name.strip_prefix("seed-")?.parse().ok()?;
            e.path()
                .join("config.toml")
                .is_file()
                .then(|| (seed, e.path()))
        })
        .collect();
    members.sort();
    if members.is_empty() {
        return Err(TrainError::Checkpoint(
            dir.display().to_string(),
            "not a run directory (no config.toml) nor a --seeds directory (no seed-S/config.toml)"
                .into(),
        ));
    }
    Ok(members.into_iter().map(|(_, d)| d).collect())
}
