//! `burn-comm reproduce`: the paper's grid — experiments × methods × seeds — as independent run
//! directories `OUT/runs/EXPERIMENT/METHOD/seed-S`, J single-threaded processes at a time;
//! finished runs are skipped and interrupted ones resumed from their checkpoint.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use burn_comm::Method;

use crate::error::TrainError;
use crate::experiment::config::{PRESETS, RunConfig};
use crate::experiment::run::Summary;

/// How long each run trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// The presets' iterations: the paper's curves.
    Full,
    /// A tenth of each preset's iterations, for a first look.
    Quick,
}

impl std::str::FromStr for Budget {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self, TrainError> {
        match s {
            "full" => Ok(Budget::Full),
            "quick" => Ok(Budget::Quick),
            other => Err(TrainError::Value {
                field: "--budget".into(),
                expected: "full or quick".into(),
                value: other.into(),
            }),
        }
    }
}

/// Where a run of the grid stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobState {
    /// `summary.json` is there.
    Finished,
    /// A checkpoint is there: resume.
    Interrupted,
    /// Nothing usable: start (over).
    New,
}

/// One (experiment, method, seed) run of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// The preset.
    pub experiment: String,
    /// The method.
    pub method: Method,
    /// The seed.
    pub seed: u64,
    /// Its run directory.
    pub dir: PathBuf,
    /// Its training iterations.
    pub iterations: usize,
}

impl Job {
    /// Where the run stands on disk.
    pub fn state(&self) -> JobState {
        if self.dir.join("summary.json").is_file() {
            JobState::Finished
        } else if self.dir.join("checkpoints/latest").is_file() {
            JobState::Interrupted
        } else {
            JobState::New
        }
    }

    /// The `burn-comm` arguments that bring the run to its end (None when it is finished).
    pub fn args(&self) -> Option<Vec<String>> {
        let dir = self.dir.display().to_string();
        match self.state() {
            JobState::Finished => None,
            JobState::Interrupted => Some(vec![
                "train".into(),
                "--resume".into(),
                dir,
                "--quiet".into(),
            ]),
            JobState::New => Some(vec![
                "train".into(),
                "--experiment".into(),
                self.experiment.clone(),
                "--method".into(),
                self.method.to_string(),
                "--seed".into(),
                self.seed.to_string(),
                "--iterations".into(),
                self.iterations.to_string(),
                "--out".into(),
                dir,
                "--force".into(),
                "--quiet".into(),
            ]),
        }
    }
}

/// `all` or a comma-separated list of presets.
pub fn parse_experiments(list: &str) -> Result<Vec<String>, TrainError> {
    if list == "all" {
        return Ok(PRESETS.iter().map(|p| p.0.to_string()).collect());
    }
    list.split(',')
        .map(|e| {
            let e = e.trim();
            PRESETS
                .iter()
                .find(|p| p.0 == e)
                .map(|p| p.0.to_string())
                .ok_or_else(|| TrainError::UnknownExperiment(e.to_string()))
        })
        .collect()
}

/// `all` or a comma-separated list of methods.
pub fn parse_methods(list: &str) -> Result<Vec<Method>, TrainError> {
    if list == "all" {
        return Ok(Method::ALL.to_vec());
    }
    list.split(',')
        .map(|m| m.parse::<Method>().map_err(TrainError::from))
        .collect()
}

/// The grid: every experiment × method × seed 0..seeds, under `out/runs`.
pub fn plan(
    experiments: &[String],
    methods: &[Method],
    seeds: usize,
    budget: Budget,
    out: &Path,
) -> Result<Vec<Job>, TrainError> {
    if seeds == 0 {
        return Err(TrainError::Value {
            field: "--seeds".into(),
            expected: "at least 1".into(),
            value: "0".into(),
        });
    }
    let mut jobs = Vec::new();
    for exp in experiments {
        let preset = RunConfig::preset(exp)?;
        let iterations = match budget {
            Budget::Full => preset.iterations,
            Budget::Quick => (preset.iterations / 10).max(preset.eval_every),
        };
        for &method in methods {
            for seed in 0..seeds as u64 {
                jobs.push(Job {
                    experiment: exp.clone(),
                    method,
                    seed,
                    dir: out
                        .join("runs")
                        .join(exp)
                        .join(method.to_string())
                        .join(format!("seed-{seed}")),
                    iterations,
                });
            }
        }
    }
    Ok(jobs)
}

/// One shell command per unfinished job (`exe` = the burn-comm binary).
pub fn job_lines(jobs: &[Job], exe: &Path) -> Vec<String> {
    jobs.iter()
        .filter_map(|j| j.args())
        .map(|args| {
            let mut line = shell_quote(&exe.display().to_string());
            for a in args {
                line.push(' ');
                line.push_str(&shell_quote(&a));
            }
            line
        })
        .collect()
}

fn shell_quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_./=:".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// What happened to one job.
#[derive(Debug)]
pub enum Outcome {
    /// Already finished before this call.
    Skipped,
    /// Trained to the end now.
    Done(Summary),
    /// The process failed; its stderr.
    Failed(String),
}

/// Runs the unfinished jobs with `exe`, `parallel` at a time (each single-threaded), calling
/// `report` as each ends.
pub fn run_jobs(
    jobs: &[Job],
    exe: &Path,
    parallel: usize,
    mut report: impl FnMut(&Job, &Outcome, Duration),
) -> Vec<Outcome> {
    let mut outcomes: Vec<Option<Outcome>> = jobs.iter().map(|_| None).collect();
    let mut queue: Vec<usize> = Vec::new();
    for (i, j) in jobs.iter().enumerate() {
        if j.state() == JobState::Finished {
            report(j, &Outcome::Skipped, Duration::ZERO);
            outcomes[i] = Some(Outcome::Skipped);
        } else {
            queue.push(i);
        }
    }
    queue.reverse();
    let mut running: Vec<(usize, Child, Instant)> = Vec::new();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < parallel.max(1) {
            let Some(i) = queue.pop() else { break };
            let args = jobs[i].args().unwrap_or_default();
            if let Some(parent) = jobs[i].dir.parent() {
                let _ = std::fs::create_dir_all(parent);
            }
            match Command::new(exe)
                .args(&args)
                .env("RAYON_NUM_THREADS", "1")
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
            {
                Ok(child) => running.push((i, child, Instant::now())),
                Err(e) => {
                    let o = Outcome::Failed(format!("cannot start {}: {e}", exe.display()));
                    report(&jobs[i], &o, Duration::ZERO);
                    outcomes[i] = Some(o);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
        let mut k = 0;
        while k < running.len() {
            let finished = running[k].1.try_wait().ok().flatten();
            match finished {
                Some(status) => {
                    let (i, child, started) = running.swap_remove(k);
                    let out = child.wait_with_output().ok();
                    let o = if status.success() {
                        match read_summary(&jobs[i].dir) {
                            Some(s) => Outcome::Done(s),
                            None => Outcome::Failed("finished without summary.json".into()),
                        }
                    } else {
                        let err = out
                            .map(|o| String::from_utf8_lossy(&o.stderr).trim().to_string())
                            .unwrap_or_default();
                        Outcome::Failed(err)
                    };
                    report(&jobs[i], &o, started.elapsed());
                    outcomes[i] = Some(o);
                }
                None => k += 1,
            }
        }
    }
    outcomes
        .into_iter()
        .map(|o| o.unwrap_or(Outcome::Skipped))
        .collect()
}

fn read_summary(dir: &Path) -> Option<Summary> {
    let text = std::fs::read_to_string(dir.join("summary.json")).ok()?;
    serde_json::from_str(&text).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_names_every_cell_and_the_quick_budget_is_a_tenth() {
        let out = Path::new("/tmp/x");
        let jobs = plan(
            &parse_experiments("simple-matrix,speaker-listener-coma").unwrap(),
            &parse_methods("ste,st-dru").unwrap(),
            3,
            Budget::Quick,
            out,
        )
        .unwrap();
        assert_eq!(jobs.len(), 2 * 2 * 3);
        assert_eq!(jobs[0].dir, out.join("runs/simple-matrix/ste/seed-0"));
        assert_eq!(jobs[0].iterations, 500);
        assert_eq!(parse_experiments("all").unwrap().len(), PRESETS.len());
        assert!(
            parse_experiments("nope")
                .unwrap_err()
                .to_string()
                .contains("nope")
        );
        assert!(
            parse_methods("ste,xx")
                .unwrap_err()
                .to_string()
                .contains("xx")
        );
        assert_eq!(shell_quote("a b"), "'a b'");
    }
}
