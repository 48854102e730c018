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
//! A checkpoint is written into a temporary directory and renamed into place, then `latest` is
//! replaced by write-then-rename, so a crash leaves the previous checkpoint usable. Resuming
//! keeps the metrics rows up to the checkpoint and replays the rest: the run's random streams
//! depend only on (seed, iteration), so the replayed rows equal those of an uninterrupted run.

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::error::{TrainError, io_err};
use crate::trainer::{Trainer, build};
use crate::wiring::EvalResult;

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

/// The saved state of a checkpoint (`state.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct CheckpointState {
    iteration: usize,
    wall_time_s: f64,
}

/// The Table 5 statistic of one run (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The experiment.
    pub experiment: String,
    /// The method.
    pub method: String,
    /// The seed.
    pub seed: u64,
    /// Training iterations.
    pub iterations: usize,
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

/// A run directory with its training state.
pub struct Run {
    dir: PathBuf,
    dial: Box<dyn Trainer>,
    wall_offset: f64,
}

impl Run {
    /// Starts a new run in `dir`: refuses a non-empty `dir` unless `force` (which empties it).
    pub fn create(
        config: RunConfig,
        dir: &Path,
        force: bool,
        device: &Device,
    ) -> Result<Self, TrainError> {
        config.validate()?;
        let non_empty = fs::read_dir(dir)
            .map(|mut d| d.next().is_some())
            .unwrap_or(false);
        if non_empty && !force {
            return Err(TrainError::OutExists(dir.display().to_string()));
        }
        let dial = build(config, device)?;
        if non_empty {
            fs::remove_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        fs::create_dir_all(dir.join("checkpoints")).map_err(|e| io_err(dir, e))?;
        write_atomic(&dir.join("config.toml"), dial.config().to_toml().as_bytes())?;
        let run = Self {
            dir: dir.to_path_buf(),
            dial,
            wall_offset: 0.0,
        };
        write_atomic(&run.metrics_path(), run.metrics_header().as_bytes())?;
        Ok(run)
    }

    /// Opens `dir` at its newest checkpoint, keeping the metrics rows up to it.
    pub fn resume(dir: &Path, device: &Device) -> Result<Self, TrainError> {
        let run = Self::open(dir, device)?;
        let metrics = run.metrics_path();
        let text = fs::read_to_string(&metrics).map_err(|e| io_err(&metrics, e))?;
        let it = run.dial.iteration();
        let mut kept = String::new();
        for (i, line) in text.lines().enumerate() {
            let row_it = line.split(',').next().and_then(|f| f.parse::<usize>().ok());
            if i == 0 || row_it.is_some_and(|r| r <= it) {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        write_atomic(&metrics, kept.as_bytes())?;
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
        let latest = dir.join("checkpoints").join("latest");
        let name = fs::read_to_string(&latest).map_err(|_| {
            TrainError::Checkpoint(
                dir.display().to_string(),
                "no checkpoint to resume from (checkpoints/latest is missing)".into(),
            )
        })?;
        let ckpt = dir.join("checkpoints").join(name.trim());
        let state_path = ckpt.join("state.json");
        let state: CheckpointState = fs::read_to_string(&state_path)
            .map_err(|e| TrainError::Checkpoint(state_path.display().to_string(), e.to_string()))
            .and_then(|s| {
                serde_json::from_str(&s).map_err(|e| {
                    TrainError::Checkpoint(state_path.display().to_string(), e.to_string())
                })
            })?;
        let mut dial = build(config, device)?;
        dial.load(&ckpt, state.iteration)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            dial,
            wall_offset: state.wall_time_s,
        })
    }

    /// The trainer.
    pub fn trainer(&mut self) -> &mut dyn Trainer {
        self.dial.as_mut()
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn metrics_path(&self) -> PathBuf {
        self.dir.join("metrics.csv")
    }

    fn metrics_header(&self) -> String {
        let n = self.dial.n_agents();
        let mut h = String::from(
            "iteration,env_steps,wall_time_s,eval_return_mean,eval_return_std,\
             eval_return_agent_sum,eval_comm_amplitude,train_loss,train_return,\
             train_comm_amplitude,train_critic_loss,actor_lr",
        );
        for a in 0..n {
            h.push_str(&format!(",eval_return_agent_{a}"));
        }
        h.push('\n');
        h
    }

    /// Trains to the configured number of iterations (or stops after `stop_after`, as a crash
    /// would, without a final checkpoint), evaluating, logging and checkpointing on the way.
    pub fn train(
        &mut self,
        stop_after: Option<usize>,
        mut report: impl FnMut(Event<'_>),
    ) -> Result<Option<Summary>, TrainError> {
        let cfg = self.dial.config().clone();
        let start = Instant::now();
        let metrics_path = self.metrics_path();
        let mut metrics = OpenOptions::new()
            .append(true)
            .open(&metrics_path)
            .map_err(|e| io_err(&metrics_path, e))?;
        let mut acc = Accumulator::default();
        if self.dial.iteration() == 0 {
            let r = self.dial.evaluate();
            self.write_row(&mut metrics, &r, None, start)?;
            report(Event::Eval(0, &r));
        }
        while self.dial.iteration() < cfg.iterations {
            if stop_after.is_some_and(|s| self.dial.iteration() >= s) {
                return Ok(None);
            }
            let s = self.dial.train_iteration();
            acc.add(&s);
            let it = self.dial.iteration();
            report(Event::Iteration(it));
            if it.is_multiple_of(cfg.eval_every) || it == cfg.iterations {
                let r = self.dial.evaluate();
                self.write_row(&mut metrics, &r, Some(&acc), start)?;
                acc = Accumulator::default();
                report(Event::Eval(it, &r));
                let due = cfg.checkpoint_every > 0 && it.is_multiple_of(cfg.checkpoint_every);
                if due || it == cfg.iterations {
                    self.checkpoint(start)?;
                }
            }
        }
        // The learned protocol of the error-correction experiment (a matrix game with the
        // bit-flip channel); other matrix games would write M × 2^bits rows (complex: 131 072).
        let protocol = cfg
            .channel
            .as_ref()
            .and_then(|_| self.dial.protocol(PROTOCOL_SAMPLES));
        if let Some(p) = protocol {
            write_atomic(&self.dir.join("protocol.csv"), protocol_csv(&p).as_bytes())?;
        }
        let summary = self.summary(start)?;
        let json = serde_json::to_string_pretty(&summary).expect("summary serializes");
        write_atomic(&self.dir.join("summary.json"), json.as_bytes())?;
        Ok(Some(summary))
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
        let it = self.dial.iteration();
        let mut row = format!(
            "{it},{},{:.3},{},{},{},{}",
            it * self.dial.env_steps_per_iteration(),
            self.wall(start),
            r.team_mean,
            r.team_std,
            r.sum_mean,
            r.comm_amplitude
        );
        match train {
            Some(acc) => row.push_str(&acc.fields()),
            None => row.push_str(",,,,,"),
        }
        for a in &r.per_agent {
            row.push_str(&format!(",{a}"));
        }
        row.push('\n');
        let path = self.metrics_path();
        file.write_all(row.as_bytes())
            .and_then(|_| file.flush())
            .map_err(|e| io_err(&path, e))
    }

    fn checkpoint(&self, start: Instant) -> Result<(), TrainError> {
        let it = self.dial.iteration();
        let root = self.dir.join("checkpoints");
        let name = format!("iter-{it:08}");
        let tmp = root.join(format!(".tmp-{name}"));
        if tmp.exists() {
            fs::remove_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        }
        fs::create_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        self.dial.save(&tmp)?;
        let state = CheckpointState {
            iteration: it,
            wall_time_s: self.wall(start),
        };
        let json = serde_json::to_string(&state).expect("state serializes");
        fs::write(tmp.join("state.json"), json).map_err(|e| io_err(&tmp, e))?;
        let dest = root.join(&name);
        if dest.exists() {
            fs::remove_dir_all(&dest).map_err(|e| io_err(&dest, e))?;
        }
        fs::rename(&tmp, &dest).map_err(|e| io_err(&dest, e))?;
        write_atomic(&root.join("latest"), name.as_bytes())?;
        // Older checkpoints are no longer needed once `latest` names the new one.
        for entry in fs::read_dir(&root).map_err(|e| io_err(&root, e))?.flatten() {
            let n = entry.file_name().to_string_lossy().to_string();
            if n.starts_with("iter-") && n != name {
                fs::remove_dir_all(entry.path()).map_err(|e| io_err(&entry.path(), e))?;
            }
        }
        Ok(())
    }

    fn summary(&self, start: Instant) -> Result<Summary, TrainError> {
        let cfg = self.dial.config();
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
            method: cfg.method.to_string(),
            seed: cfg.seed,
            iterations: cfg.iterations,
            final_evaluations: finals.len(),
            final_return_mean: mean,
            final_return_std: std,
            best_return: rows.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max),
            wall_time_s: self.wall(start),
        })
    }
}

/// Means of the training statistics since the previous metrics row.
#[derive(Default)]
struct Accumulator {
    n: usize,
    loss: f64,
    ret: f64,
    amp: f64,
    critic: Option<f64>,
    lr: Option<f64>,
}

impl Accumulator {
    fn add(&mut self, s: &crate::wiring::IterationStats) {
        self.n += 1;
        self.loss += s.loss as f64;
        self.ret += s.team_return as f64;
        self.amp += s.comm_amplitude as f64;
        if let Some(c) = s.critic_loss {
            *self.critic.get_or_insert(0.0) += c as f64;
        }
        if let Some(l) = s.actor_lr {
            *self.lr.get_or_insert(0.0) += l as f64;
        }
    }

    /// `,loss,return,amplitude,critic_loss,actor_lr` (empty where not measured).
    fn fields(&self) -> String {
        let n = self.n.max(1) as f64;
        let opt = |v: Option<f64>| v.map(|v| (v / n).to_string()).unwrap_or_default();
        format!(
            ",{},{},{},{},{}",
            self.loss / n,
            self.ret / n,
            self.amp / n,
            opt(self.critic),
            opt(self.lr)
        )
    }
}

/// (iteration, eval_return_mean) of every row of a metrics file.
pub fn parse_metrics(text: &str) -> Result<Vec<(usize, f64)>, String> {
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let it = f.first().and_then(|v| v.parse().ok());
            let ret = f.get(3).and_then(|v| v.parse().ok());
            it.zip(ret)
                .ok_or_else(|| format!("row {} is malformed: {line}", i + 1))
        })
        .collect()
}

/// Mean and population standard deviation (NaN for an empty sample).
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// `input,stage,message,count,fraction` rows; the message is written bit 0 first.
fn protocol_csv(p: &crate::dial::Protocol) -> String {
    let mut out = String::from("input,stage,message,count,fraction\n");
    for (stage, table) in [("sent", &p.sent), ("received", &p.received)] {
        for (v, counts) in table.iter().enumerate() {
            let total: usize = counts.iter().sum();
            for (code, &c) in counts.iter().enumerate() {
                let bits: String = (0..p.bits)
                    .map(|i| if code >> i & 1 == 1 { '1' } else { '0' })
                    .collect();
                out.push_str(&format!(
                    "{v},{stage},{bits},{c},{}\n",
                    c as f64 / total.max(1) as f64
                ));
            }
        }
    }
    out
}

/// Writes `bytes` to a temporary file beside `path`, then renames it over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let mut f = File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(|e| io_err(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_of_a_known_sample() {
        assert_eq!(mean_std(&[1.0, 3.0]), (2.0, 1.0));
        assert!(mean_std(&[]).0.is_nan());
    }

    #[test]
    fn metrics_rows_parse_and_malformed_rows_are_named() {
        let text = "iteration,env_steps,w,ret\n0,0,0.1,1.5\n100,6400,2.0,2.5\n";
        assert_eq!(parse_metrics(text).unwrap(), vec![(0, 1.5), (100, 2.5)]);
        let err = parse_metrics("h\n0,0,0.1,x\n").unwrap_err();
        assert!(err.contains("row 1"), "{err}");
    }

    #[test]
    fn the_protocol_csv_lists_every_code_for_every_input() {
        let p = crate::dial::Protocol {
            bits: 2,
            sent: vec![vec![4, 0, 0, 0], vec![0, 0, 0, 4]],
            received: vec![vec![2, 1, 1, 0], vec![0, 1, 1, 2]],
        };
        let csv = protocol_csv(&p);
        assert_eq!(csv.lines().count(), 1 + 2 * 2 * 4);
        assert!(csv.contains("1,sent,11,4,1\n"));
        assert!(csv.contains("0,received,10,1,0.25\n"));
    }
}
