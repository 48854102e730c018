//! A run directory and the training loop that fills it.
//!
//! ```text
//! RUN/
//!   config.toml          the resolved configuration (written first)
//!   metrics.csv          one row per evaluation, appended and flushed as it goes
//!   checkpoints/latest   the name of the newest complete checkpoint
//!   checkpoints/iter-N/  agents.bpk, target.bpk, optimizer.bpk, state.json
//!   protocol.csv         error correction: the learned code before and after the channel
//!   summary.json         at the end: the final-10 % statistic of the paper's Table 5
//! ```
//!
//! Checkpoints are crash-safe ([`crate::checkpoint`]). Resuming keeps the metrics rows up to the
//! checkpoint and replays the rest: the run's random streams depend only on (seed, iteration)
//! ([`crate::seeding`]), so the replayed rows equal those of an uninterrupted run.

use std::fs::{self, File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::tensor::Device;
use burn_comm::Unit;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{
    CheckpointState, TrainedOn, latest_checkpoint, write_atomic, write_checkpoint,
};
use crate::coma_dial::ComaDial;
use crate::dial::Dial;
use crate::error::{TrainError, io_err};
use crate::experiment::config::{Algorithm, Budget, RunConfig};
use crate::experiment::metrics::{
    Accumulator, METRICS_SCHEMA, Metrics, mean_std, metrics_header, metrics_row, parse_metrics,
    unit_field,
};
use crate::members::Setup;
use crate::stats::EvalResult;
use crate::trainer::{MemberTrainer, PopulationTrainer, Trainer};

/// The fraction of training iterations at the end whose evaluations make the summary.
pub const FINAL_FRACTION: f64 = 0.1;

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

/// The Table 5 statistic of one run (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The experiment.
    pub experiment: String,
    /// The unit: a method (`st-dru`, …) or a user's own unit's name.
    pub method: String,
    /// The seed.
    pub seed: u64,
    /// The run's label (a sweep's combination), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    /// Training iterations planned (the configuration's).
    #[serde(alias = "iterations")]
    pub planned_iterations: usize,
    /// Training iterations done (the last metrics row's).
    #[serde(default)]
    pub completed_iterations: Option<usize>,
    /// The budget, relative to the preset: `full`, `quick` or `custom`.
    #[serde(default)]
    pub budget: Option<String>,
    /// The burn-comm version that trained the run.
    #[serde(default)]
    pub burn_comm_version: Option<String>,
    /// The git commit of the checkout it was built from (`-dirty`: with uncommitted changes
    /// to tracked files at build time; absent when not built from a checkout).
    #[serde(default)]
    pub git_commit: Option<String>,
    /// The CPU's SIMD level that Flex dispatched on ([`burn_comm::device::cpu_simd_level`]):
    /// bit-equal re-runs hold on the same level only. A run resumed on other CPUs names each
    /// (`x86-64-v3+x86-64-v4`), carried through its checkpoints. Absent in runs trained (in
    /// part) on a GPU or before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_simd: Option<String>,
    /// The CPU's cache geometry that Flex's matrix products blocked by
    /// ([`burn_comm::device::cpu_caches`]): bit-equal re-runs need it equal too. Joined by `+`
    /// as `cpu_simd` is; absent where `cpu_simd` is, and in runs trained (in part) before it was
    /// recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_caches: Option<String>,
    /// The machine that trained the run ([`burn_comm::device::machine`]: CPU model, logical
    /// CPUs, system), joined by `+` as `cpu_simd` is; absent where `cpu_simd` is, and in runs
    /// trained (in part) before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub machine: Option<String>,
    /// [`RunConfig::hash`] of `config.toml`.
    #[serde(default)]
    pub config_hash: Option<String>,
    /// The version of the `metrics.csv` columns ([`METRICS_SCHEMA`]).
    #[serde(default)]
    pub metrics_schema: Option<u32>,
    /// Evaluations at iterations ≥ (1 − 0.1) · iterations.
    pub final_evaluations: usize,
    /// Mean of their team returns.
    pub final_return_mean: f64,
    /// Their standard deviation (population).
    pub final_return_std: f64,
    /// The best evaluated team return of the run.
    pub best_return: f64,
    /// Wall-clock seconds of training and evaluation.
    pub wall_time_s: f64,
}

impl Summary {
    /// The `summary.json` of run directory `dir`, if it has a readable one.
    pub fn read(dir: &Path) -> Option<Summary> {
        let text = fs::read_to_string(dir.join("summary.json")).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// [`burn_comm::device::cpu_simd_level`] and [`burn_comm::device::cpu_caches`] where `device`
/// is a CPU one (neither on a GPU).
fn current_cpu(device: &Device) -> TrainedOn {
    if !burn_comm::device::is_cpu(device) {
        return TrainedOn::default();
    }
    TrainedOn {
        cpu_simd: Some(burn_comm::device::cpu_simd_level().to_string()),
        cpu_caches: burn_comm::device::cpu_caches(),
        machine: Some(burn_comm::device::machine()),
    }
}

/// What trained a run resumed from a checkpoint that does not record it (one written before
/// [`CheckpointState::trained_on`]), then `now`: the `summary.json` of a finished run trained
/// further tells the machines of its iterations so far (a field it lacks stays unknown); a
/// crashed run of that age has none, and those machines are unknown.
fn legacy_trained_on(dir: &Path, now: &TrainedOn) -> TrainedOn {
    let before = Summary::read(dir).map(|s| TrainedOn {
        cpu_simd: s.cpu_simd,
        cpu_caches: s.cpu_caches,
        machine: s.machine,
    });
    before.unwrap_or_default().then(now)
}

/// The resolved configuration, for `RUST_LOG=burn_comm_train=debug`.
fn log_config(config: &RunConfig, dir: &Path) {
    tracing::debug!(
        dir = %dir.display(),
        experiment = %config.experiment,
        method = %config.method,
        seed = config.seed,
        iterations = config.iterations,
        label = ?config.label,
        hash = %config.hash(),
        "configuration resolved"
    );
    tracing::trace!("configuration:\n{}", config.to_toml());
}

/// The trainer `config` names (DIAL or COMA-DIAL) for one run, on an autodiff `device`.
pub fn build_trainer(config: RunConfig, device: &Device) -> Result<Box<dyn Trainer>, TrainError> {
    build_trainer_with(config, device, None)
}

/// [`build_trainer`] with a user's own unit in place of `config.method` (where `unit` is set).
pub fn build_trainer_with(
    config: RunConfig,
    device: &Device,
    unit: Option<Arc<dyn Unit>>,
) -> Result<Box<dyn Trainer>, TrainError> {
    let one = build_population_with(vec![config], device, unit)?;
    Ok(Box::new(MemberTrainer::single(one)))
}

/// The trainer `configs` name for their P members (equal but for their seeds).
pub fn build_population(
    configs: Vec<RunConfig>,
    device: &Device,
) -> Result<Box<dyn PopulationTrainer>, TrainError> {
    build_population_with(configs, device, None)
}

/// [`build_population`] with a user's own unit in place of the method (where `unit` is set).
pub fn build_population_with(
    configs: Vec<RunConfig>,
    device: &Device,
    unit: Option<Arc<dyn Unit>>,
) -> Result<Box<dyn PopulationTrainer>, TrainError> {
    build_population_in(configs, device, &Setup::with_unit(unit))
}

/// The trainer `configs` name for their P members, with `setup`'s environments and unit.
pub fn build_population_in(
    configs: Vec<RunConfig>,
    device: &Device,
    setup: &Setup,
) -> Result<Box<dyn PopulationTrainer>, TrainError> {
    let coma = configs
        .first()
        .is_some_and(|c| matches!(c.algorithm, Algorithm::ComaDial(_)));
    Ok(match coma {
        true => Box::new(ComaDial::build(configs, device, setup)?),
        false => Box::new(Dial::build(configs, device, setup)?),
    })
}

/// Refuses a non-empty `dir` unless `force`.
pub(crate) fn refuse_non_empty(dir: &Path, force: bool) -> Result<(), TrainError> {
    let non_empty = fs::read_dir(dir)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if non_empty && !force {
        return Err(TrainError::OutExists(dir.display().to_string()));
    }
    Ok(())
}

/// An open training loop of a [`Run`]: the metrics file, the training statistics since the
/// last evaluation, the start time.
pub(crate) struct Progress {
    metrics: File,
    acc: Accumulator,
    start: Instant,
}

/// A run directory with its training state.
pub struct Run {
    dir: PathBuf,
    trainer: Box<dyn Trainer>,
    wall_offset: f64,
    /// The CPUs the run was trained on, for its checkpoints and `summary.json`.
    trained_on: TrainedOn,
}

impl Run {
    /// Starts a new run in `dir`: refuses a non-empty `dir` unless `force` (which empties it).
    pub fn create(
        config: RunConfig,
        dir: &Path,
        force: bool,
        device: &Device,
    ) -> Result<Self, TrainError> {
        Self::create_with_unit(config, dir, force, device, None)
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
        config.validate()?;
        refuse_non_empty(dir, force)?;
        log_config(&config, dir);
        let trainer = build_trainer_with(config, device, unit)?;
        Self::create_with_trainer(trainer, dir, device)
    }

    /// Starts a new run in `dir` with a built `trainer` (at iteration 0), emptying `dir` first
    /// (the caller has refused a non-empty one unless forced: [`refuse_non_empty`]).
    pub(crate) fn create_with_trainer(
        trainer: Box<dyn Trainer>,
        dir: &Path,
        device: &Device,
    ) -> Result<Self, TrainError> {
        let non_empty = fs::read_dir(dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(false);
        if non_empty {
            fs::remove_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        fs::create_dir_all(dir.join("checkpoints")).map_err(|e| io_err(dir, e))?;
        write_atomic(
            &dir.join("config.toml"),
            trainer.config().to_toml().as_bytes(),
        )?;
        let header = metrics_header(trainer.n_agents());
        let run = Self {
            dir: dir.to_path_buf(),
            trainer,
            wall_offset: 0.0,
            trained_on: current_cpu(device),
        };
        write_atomic(&run.metrics_path(), header.as_bytes())?;
        Ok(run)
    }

    /// Opens `dir` at its newest checkpoint, keeping the metrics rows up to it. A metrics file
    /// of an older schema is migrated first; one with other columns is refused, untouched.
    pub fn resume(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        Self::resume_with_unit(dir, device, None)
    }

    /// [`Run::resume`] of a run that trained a user's own unit, given again as `unit`.
    pub fn resume_with_unit(
        dir: &Path,
        device: &Device,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        let run = Self::open_with_unit(dir, device, None, unit)?;
        run.keep_rows_to_checkpoint()
    }

    /// [`Run::resume`] with a built `trainer` of `dir`'s configuration ([`Run::config_of`]).
    pub(crate) fn resume_with_trainer(
        dir: &Path,
        device: &Device,
        trainer: Box<dyn Trainer>,
    ) -> Result<Self, TrainError> {
        Self::open_trainer(dir, device, trainer)?.keep_rows_to_checkpoint()
    }

    /// Drops the metrics rows after the checkpoint the trainer was loaded from (migrating a
    /// file of an older schema first; one with other columns is refused, untouched).
    fn keep_rows_to_checkpoint(self) -> Result<Self, TrainError> {
        let run = self;
        let dir = run.dir.clone();
        let path = run.metrics_path();
        let today: Vec<String> = metrics_header(run.trainer.n_agents())
            .trim_end()
            .split(',')
            .map(str::to_string)
            .collect();
        let config = run.trainer.config().clone();
        let fill = |column: &str, it: usize| unit_field(&config, column, it);
        let mut metrics = Metrics::read(&path)?
            .migrate_filling(&today, fill)
            .map_err(|e| {
                TrainError::Malformed(
                    path.display().to_string(),
                    format!("cannot resume: {e}; rows of another shape are never appended"),
                )
            })?;
        let its = metrics
            .iterations()
            .map_err(|e| TrainError::Malformed(path.display().to_string(), e))?;
        let it = run.trainer.iteration();
        metrics.rows = metrics
            .rows
            .into_iter()
            .zip(its)
            .filter(|(_, r)| *r <= it)
            .map(|(row, _)| row)
            .collect();
        write_atomic(&path, metrics.to_csv().as_bytes())?;
        tracing::debug!(iteration = it, dir = %dir.display(), "resumed");
        Ok(run)
    }

    /// Opens `dir` at its newest checkpoint without touching any file (for `eval`).
    pub fn open(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        Self::open_with(dir, device, None)
    }

    /// [`Run::open`] with `eval_episodes` evaluation episodes instead of the run's (for `eval`).
    pub fn open_with(
        dir: &Path,
        device: &Device,
        eval_episodes: Option<usize>,
    ) -> Result<Self, TrainError> {
        Self::open_with_unit(dir, device, eval_episodes, None)
    }

    fn open_with_unit(
        dir: &Path,
        device: &Device,
        eval_episodes: Option<usize>,
        unit: Option<Arc<dyn Unit>>,
    ) -> Result<Self, TrainError> {
        let config = Self::config_of(dir, eval_episodes)?;
        let trainer = build_trainer_with(config, device, unit)?;
        Self::open_trainer(dir, device, trainer)
    }

    /// The configuration of run directory `dir` (with `eval_episodes` in place of its own,
    /// where given).
    pub(crate) fn config_of(
        dir: &Path,
        eval_episodes: Option<usize>,
    ) -> Result<RunConfig, TrainError> {
        let config_path = dir.join("config.toml");
        if !config_path.is_file() {
            return Err(TrainError::Checkpoint(
                dir.display().to_string(),
                "not a run directory (no config.toml)".into(),
            ));
        }
        let mut config = RunConfig::load(&config_path, &[])?;
        if let Some(n) = eval_episodes {
            config.eval_episodes = n;
            config.validate()?;
        }
        log_config(&config, dir);
        Ok(config)
    }

    /// `dir` at its newest checkpoint, loaded into `trainer` (built from `dir`'s configuration).
    fn open_trainer(
        dir: &Path,
        device: &Device,
        mut trainer: Box<dyn Trainer>,
    ) -> Result<Self, TrainError> {
        let (ckpt, state) = latest_checkpoint(dir)?;
        trainer.load(&ckpt, state.iteration)?;
        // A run resumed on another CPU records both: the checkpoint says what trained the
        // iterations it holds (those after it, if it crashed, are trained again here).
        let now = current_cpu(device);
        let trained_on = match &state.trained_on {
            Some(before) => before.then(&now),
            None => legacy_trained_on(dir, &now),
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            trainer,
            wall_offset: state.wall_time_s,
            trained_on,
        })
    }

    /// The trainer.
    pub fn trainer(&mut self) -> &mut dyn Trainer {
        self.trainer.as_mut()
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn metrics_path(&self) -> PathBuf {
        self.dir.join("metrics.csv")
    }

    /// Trains to the configured number of iterations (or stops after `stop_after`, as a crash
    /// would, without a final checkpoint), evaluating, logging and checkpointing on the way.
    pub fn train(
        &mut self,
        stop_after: Option<usize>,
        mut report: impl FnMut(Event<'_>),
    ) -> Result<Option<Summary>, TrainError> {
        let mut progress = self.begin(&mut report)?;
        while !self.done() {
            if stop_after.is_some_and(|s| self.trainer.iteration() >= s) {
                return Ok(None);
            }
            self.advance(&mut progress, &mut report)?;
        }
        self.finish(progress).map(Some)
    }

    /// Whether the configured iterations are done.
    pub(crate) fn done(&self) -> bool {
        self.trainer.iteration() >= self.trainer.config().iterations
    }

    /// Opens the metrics file for appending; a run at iteration 0 evaluates first.
    pub(crate) fn begin(
        &mut self,
        report: &mut impl FnMut(Event<'_>),
    ) -> Result<Progress, TrainError> {
        let start = Instant::now();
        let metrics_path = self.metrics_path();
        let mut metrics = OpenOptions::new()
            .append(true)
            .open(&metrics_path)
            .map_err(|e| io_err(&metrics_path, e))?;
        if self.trainer.iteration() == 0 {
            let r = self.trainer.evaluate();
            self.write_row(&mut metrics, &r, None, start)?;
            report(Event::Eval(0, &r));
        }
        Ok(Progress {
            metrics,
            acc: Accumulator::default(),
            start,
        })
    }

    /// One training iteration, then the evaluation, metrics row and checkpoint where due.
    pub(crate) fn advance(
        &mut self,
        progress: &mut Progress,
        report: &mut impl FnMut(Event<'_>),
    ) -> Result<(), TrainError> {
        let cfg = self.trainer.config();
        let (eval_every, checkpoint_every, iterations) =
            (cfg.eval_every, cfg.checkpoint_every, cfg.iterations);
        let s = self.trainer.train_iteration();
        progress.acc.add(&s);
        let it = self.trainer.iteration();
        report(Event::Iteration(it));
        if it.is_multiple_of(eval_every) || it == iterations {
            let r = self.trainer.evaluate();
            tracing::debug!(
                iteration = it,
                team_return = r.team_mean,
                team_std = r.team_std,
                comm_amplitude = r.comm_amplitude,
                train_loss = progress.acc.mean_loss(),
                "evaluation"
            );
            let start = progress.start;
            self.write_row(&mut progress.metrics, &r, Some(&progress.acc), start)?;
            progress.acc = Accumulator::default();
            report(Event::Eval(it, &r));
            let due = checkpoint_every > 0 && it.is_multiple_of(checkpoint_every);
            if due || it == iterations {
                self.checkpoint(start)?;
            }
        }
        Ok(())
    }

    /// After the last iteration: the learned protocol (error correction) and `summary.json`.
    pub(crate) fn finish(&mut self, progress: Progress) -> Result<Summary, TrainError> {
        let start = progress.start;
        // The learned protocol of the error-correction experiment (a matrix game with the
        // bit-flip channel); other matrix games would write M × 2^bits rows (complex: 131 072).
        let has_channel = self.trainer.config().channel.is_some();
        let protocol = has_channel
            .then(|| self.trainer.protocol(PROTOCOL_SAMPLES))
            .flatten();
        if let Some(p) = protocol {
            write_atomic(&self.dir.join("protocol.csv"), p.to_csv().as_bytes())?;
        }
        let summary = self.summary(start)?;
        let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
        write_atomic(&self.dir.join("summary.json"), json.as_bytes())?;
        Ok(summary)
    }

    fn wall(&self, start: Instant) -> f64 {
        self.wall_offset + start.elapsed().as_secs_f64()
    }

    fn write_row(
        &self,
        file: &mut File,
        r: &EvalResult,
        train: Option<&Accumulator>,
        start: Instant,
    ) -> Result<(), TrainError> {
        let it = self.trainer.iteration();
        let steps = it * self.trainer.env_steps_per_iteration();
        let unit = &self.trainer.config().unit;
        let unit = (unit.noise_std.at(it), unit.temperature.at(it));
        let row = metrics_row(it, steps, self.wall(start), r, train, unit);
        let path = self.metrics_path();
        use std::io::Write as _;
        file.write_all(row.as_bytes())
            .and_then(|_| file.flush())
            .map_err(|e| io_err(&path, e))
    }

    fn checkpoint(&self, start: Instant) -> Result<(), TrainError> {
        let state = CheckpointState {
            iteration: self.trainer.iteration(),
            wall_time_s: self.wall(start),
            trained_on: Some(self.trained_on.clone()),
        };
        write_checkpoint(&self.dir.join("checkpoints"), &state, |dir| {
            self.trainer.save(dir)
        })
    }

    fn summary(&self, start: Instant) -> Result<Summary, TrainError> {
        let cfg = self.trainer.config();
        let path = self.metrics_path();
        let text = fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
        let rows = parse_metrics(&text)
            .map_err(|e| TrainError::Malformed(path.display().to_string(), e))?;
        let from = ((1.0 - FINAL_FRACTION) * cfg.iterations as f64).ceil() as usize;
        let finals: Vec<f64> = rows
            .iter()
            .filter(|(it, _)| *it >= from && *it > 0)
            .map(|(_, r)| *r)
            .collect();
        let (mean, std) = mean_std(&finals);
        Ok(Summary {
            experiment: cfg.experiment.clone(),
            method: cfg.unit_name(),
            seed: cfg.seed,
            label: cfg.label.clone(),
            planned_iterations: cfg.iterations,
            completed_iterations: rows.last().map(|r| r.0),
            budget: Some(Budget::name_of(cfg)),
            burn_comm_version: Some(env!("CARGO_PKG_VERSION").to_string()),
            git_commit: option_env!("BURN_COMM_GIT_COMMIT").map(str::to_string),
            cpu_simd: self.trained_on.cpu_simd.clone(),
            cpu_caches: self.trained_on.cpu_caches.clone(),
            machine: self.trained_on.machine.clone(),
            config_hash: Some(cfg.hash()),
            metrics_schema: Some(METRICS_SCHEMA),
            final_evaluations: finals.len(),
            final_return_mean: mean,
            final_return_std: std,
            best_return: rows.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max),
            wall_time_s: self.wall(start),
        })
    }
}
