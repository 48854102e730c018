//! One run directory: what the run of one seed writes, and the provenance it records.
//!
//! ```text
//! RUN/
//!   config.toml          the resolved configuration (written first)
//!   metrics.csv          one row per evaluation, appended and flushed as it goes
//!   checkpoints/latest   the name of the newest complete checkpoint
//!   checkpoints/iter-N/  what the trainer saves (agents.bpk, …) and state.json
//!   protocol.csv         error correction: the learned code before and after the channel
//!   summary.json         at the end: the final-10 % statistic of the paper's Table 5
//! ```
//!
//! Checkpoints are crash-safe ([`crate::checkpoint`]). Resuming keeps the metrics rows up to the
//! checkpoint and replays the rest: the run's random streams depend only on (seed, iteration)
//! ([`crate::seeding`]), so the replayed rows equal those of an uninterrupted run. A member of a
//! population writes exactly this directory ([`crate::run::Run`] drives them in lock step).

use std::fs::{self, File, OpenOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::checkpoint::{
    CheckpointState, TrainedOn, latest_checkpoint, write_atomic, write_checkpoint,
};
use crate::error::{TrainError, io_err};
use crate::experiment::config::{Budget, RunConfig};
use crate::experiment::metrics::{
    Accumulator, METRICS_SCHEMA, Metrics, mean_std, metrics_header, metrics_row, parse_metrics,
    unit_field,
};
use crate::stats::EvalResult;

/// The fraction of training iterations at the end whose evaluations make the summary.
pub const FINAL_FRACTION: f64 = 0.1;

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
pub(crate) fn log_config(config: &RunConfig, dir: &Path) {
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

/// The configuration of run directory `dir` (with `eval_episodes` in place of its own,
/// where given).
pub(crate) fn config_of(dir: &Path, eval_episodes: Option<usize>) -> Result<RunConfig, TrainError> {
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

/// One member's run directory and what its loop keeps open: the metrics file, the training
/// statistics since the last evaluation, the wall time so far, the CPUs it trained on.
pub(crate) struct RunDir {
    dir: PathBuf,
    config: RunConfig,
    wall_offset: f64,
    trained_on: TrainedOn,
    metrics: Option<File>,
    acc: Accumulator,
    start: Instant,
}

impl RunDir {
    /// A new run of `config` in `dir` (refused unless empty or `force`d: the caller checked,
    /// [`refuse_non_empty`]), emptied first: `config.toml` and the metrics header of `n_agents`.
    pub(crate) fn create(
        config: &RunConfig,
        dir: &Path,
        n_agents: usize,
        device: &Device,
    ) -> Result<Self, TrainError> {
        let non_empty = fs::read_dir(dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(false);
        if non_empty {
            fs::remove_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        fs::create_dir_all(dir.join("checkpoints")).map_err(|e| io_err(dir, e))?;
        write_atomic(&dir.join("config.toml"), config.to_toml().as_bytes())?;
        let run = Self::at(dir, config, 0.0, current_cpu(device));
        write_atomic(&run.metrics_path(), metrics_header(n_agents).as_bytes())?;
        Ok(run)
    }

    /// `dir` at its newest checkpoint (iteration and wall time), touching no file.
    pub(crate) fn open(
        dir: &Path,
        config: &RunConfig,
        device: &Device,
    ) -> Result<(Self, PathBuf, usize), TrainError> {
        let (ckpt, state) = latest_checkpoint(dir)?;
        // A run resumed on another CPU records both: the checkpoint says what trained the
        // iterations it holds (those after it, if it crashed, are trained again here).
        let now = current_cpu(device);
        let trained_on = match &state.trained_on {
            Some(before) => before.then(&now),
            None => legacy_trained_on(dir, &now),
        };
        let run = Self::at(dir, config, state.wall_time_s, trained_on);
        Ok((run, ckpt, state.iteration))
    }

    fn at(dir: &Path, config: &RunConfig, wall_offset: f64, trained_on: TrainedOn) -> Self {
        Self {
            dir: dir.to_path_buf(),
            config: config.clone(),
            wall_offset,
            trained_on,
            metrics: None,
            acc: Accumulator::default(),
            start: Instant::now(),
        }
    }

    /// The directory.
    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    fn metrics_path(&self) -> PathBuf {
        self.dir.join("metrics.csv")
    }

    /// Drops the metrics rows after `iteration` (the checkpoint resumed from), migrating a file
    /// of an older schema first; one with other columns is refused, untouched.
    pub(crate) fn keep_rows_to(&self, iteration: usize, n_agents: usize) -> Result<(), TrainError> {
        let path = self.metrics_path();
        let today: Vec<String> = metrics_header(n_agents)
            .trim_end()
            .split(',')
            .map(str::to_string)
            .collect();
        let fill = |column: &str, it: usize| unit_field(&self.config, column, it);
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
        metrics.rows = metrics
            .rows
            .into_iter()
            .zip(its)
            .filter(|(_, r)| *r <= iteration)
            .map(|(row, _)| row)
            .collect();
        write_atomic(&path, metrics.to_csv().as_bytes())?;
        tracing::debug!(iteration, dir = %self.dir.display(), "resumed");
        Ok(())
    }

    /// Opens the metrics file for appending, the loop's clock from now.
    pub(crate) fn begin(&mut self) -> Result<(), TrainError> {
        let path = self.metrics_path();
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| io_err(&path, e))?;
        (self.metrics, self.start) = (Some(file), Instant::now());
        Ok(())
    }

    /// Adds an iteration's training statistics to those of the next row.
    pub(crate) fn add(&mut self, stats: &crate::stats::IterationStats) {
        self.acc.add(stats);
    }

    /// Appends (and flushes) the row of the evaluation `r` at iteration `it` (`steps` env steps)
    /// with the training statistics since the last row (none at iteration 0).
    pub(crate) fn write_row(
        &mut self,
        it: usize,
        steps: usize,
        r: &EvalResult,
    ) -> Result<(), TrainError> {
        tracing::debug!(
            iteration = it,
            team_return = r.team_mean,
            team_std = r.team_std,
            comm_amplitude = r.comm_amplitude,
            train_loss = self.acc.mean_loss(),
            "evaluation"
        );
        let unit = &self.config.unit;
        let unit = (unit.noise_std.at(it), unit.temperature.at(it));
        let train = (it > 0).then_some(&self.acc);
        let row = metrics_row(it, steps, self.wall(), r, train, unit);
        let path = self.metrics_path();
        let file = self.metrics.as_mut().expect("begun");
        use std::io::Write as _;
        file.write_all(row.as_bytes())
            .and_then(|_| file.flush())
            .map_err(|e| io_err(&path, e))?;
        self.acc = Accumulator::default();
        Ok(())
    }

    /// A checkpoint at `iteration`: `save` writes the trainer's files into its directory.
    pub(crate) fn checkpoint(
        &self,
        iteration: usize,
        save: impl FnOnce(&Path) -> Result<(), TrainError>,
    ) -> Result<(), TrainError> {
        let state = CheckpointState {
            iteration,
            wall_time_s: self.wall(),
            trained_on: Some(self.trained_on.clone()),
        };
        write_checkpoint(&self.dir.join("checkpoints"), &state, save)
    }

    /// Writes `protocol.csv`.
    pub(crate) fn write_protocol(&self, csv: &str) -> Result<(), TrainError> {
        write_atomic(&self.dir.join("protocol.csv"), csv.as_bytes())
    }

    /// The run's summary from its metrics file, written to `summary.json`.
    pub(crate) fn finish(&self) -> Result<Summary, TrainError> {
        let summary = self.summary()?;
        let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
        write_atomic(&self.dir.join("summary.json"), json.as_bytes())?;
        Ok(summary)
    }

    fn wall(&self) -> f64 {
        self.wall_offset + self.start.elapsed().as_secs_f64()
    }

    fn summary(&self) -> Result<Summary, TrainError> {
        let cfg = &self.config;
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
            wall_time_s: self.wall(),
        })
    }
}
