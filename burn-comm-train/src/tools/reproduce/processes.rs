//! The grid's runs as processes: the unfinished jobs batched (one per run, or a cell's new
//! seeds as populations), their command lines for a scheduler, and the runs themselves, J
//! processes at a time, each process's progress read from its members' metrics files.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::{Job, JobState};
use crate::run::Summary;

/// One process of the grid: the jobs (indices into the plan) it brings to their end and its
/// `burn-comm` arguments.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// The jobs, in seed order.
    pub jobs: Vec<usize>,
    /// The arguments.
    pub args: Vec<String>,
}

/// The unfinished jobs as processes: one per job or, with `population` > 1, the new runs of
/// each cell (experiment, method, sweep value) in populations of up to `population` seeds
/// (`train --seeds`, each seed's run directory exactly its single run's) where a population can
/// train the cell (see [`crate::algorithms::supports`]). Interrupted runs resume one
/// by one (a member's checkpoint resumes as a single run).
pub fn batches(jobs: &[Job], population: usize) -> Vec<Batch> {
    let mut out: Vec<Batch> = Vec::new();
    // Open populations by cell directory: the index into `out`.
    let mut open: Vec<(PathBuf, usize)> = Vec::new();
    for (i, job) in jobs.iter().enumerate() {
        let Some(args) = job.args() else { continue };
        let pooled = population > 1
            && job.state() == JobState::New
            && job
                .planned_config()
                .is_ok_and(|c| crate::algorithms::supports(&c));
        let cell = job.dir.parent().map(Path::to_path_buf);
        let (true, Some(cell)) = (pooled, cell) else {
            out.push(Batch {
                jobs: vec![i],
                args,
            });
            continue;
        };
        match open
            .iter()
            .find(|(c, b)| *c == cell && out[*b].jobs.len() < population)
        {
            Some(&(_, b)) => out[b].jobs.push(i),
            None => {
                open.push((cell, out.len()));
                out.push(Batch {
                    jobs: vec![i],
                    args: Vec::new(),
                });
            }
        }
    }
    for (cell, b) in open {
        let batch = &mut out[b];
        let seeds: Vec<String> = batch
            .jobs
            .iter()
            .map(|&i| jobs[i].seed.to_string())
            .collect();
        let first = &jobs[batch.jobs[0]];
        batch.args = if batch.jobs.len() == 1 {
            first.args().expect("unfinished")
        } else {
            let flag = ["--seeds".to_string(), seeds.join(",")];
            first.new_args(&flag, cell.display().to_string())
        };
    }
    out
}

/// One shell command per process of the unfinished jobs (`exe` = the burn-comm binary; see
/// [`batches`]).
pub fn job_lines(jobs: &[Job], exe: &Path, population: usize) -> Vec<String> {
    batches(jobs, population)
        .into_iter()
        .map(|b| b.args)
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

pub(super) fn shell_quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_./=:,".contains(c))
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
    Done(Box<Summary>),
    /// The process failed; its stderr.
    Failed(String),
}

/// A new evaluation row of a running job (read from its `metrics.csv` as it grows).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Training iterations done.
    pub iteration: usize,
    /// The evaluation's team return.
    pub team_return: f64,
    /// Training iterations per second since the previous row.
    pub iterations_per_s: f64,
}

/// The rows of `dir/metrics.csv` after the first `seen`, as progress (with the row before
/// them for the rate).
fn new_rows(dir: &Path, seen: usize) -> Vec<Progress> {
    let Ok(m) = crate::experiment::metrics::Metrics::read(&dir.join("metrics.csv")) else {
        return Vec::new();
    };
    let (Ok(its), Ok(ret), Ok(wall)) = (
        m.iterations(),
        m.values("eval_return_mean"),
        m.values("wall_time_s"),
    ) else {
        return Vec::new();
    };
    (seen..its.len())
        .map(|i| {
            let rate = match i.checked_sub(1) {
                Some(p) if wall[i] > wall[p] => (its[i] - its[p]) as f64 / (wall[i] - wall[p]),
                _ => f64::NAN,
            };
            Progress {
                iteration: its[i],
                team_return: ret[i],
                iterations_per_s: rate,
            }
        })
        .collect()
}

/// Runs the unfinished jobs with `exe`, `parallel` processes at a time (each single-threaded;
/// `population` > 1: a cell's new runs as populations, see [`batches`]), calling `report` as
/// each job ends and `progress` for each evaluation row a running job writes.
pub fn run_jobs(
    jobs: &[Job],
    exe: &Path,
    parallel: usize,
    population: usize,
    mut report: impl FnMut(&Job, &Outcome, Duration),
    mut progress: impl FnMut(&Job, Progress),
) -> Vec<Outcome> {
    let mut outcomes: Vec<Option<Outcome>> = jobs.iter().map(|_| None).collect();
    for (i, j) in jobs.iter().enumerate() {
        if j.state() == JobState::Finished {
            report(j, &Outcome::Skipped, Duration::ZERO);
            outcomes[i] = Some(Outcome::Skipped);
        }
    }
    let mut queue = batches(jobs, population);
    queue.reverse();
    let mut running: Vec<Running> = Vec::new();
    let mut polled = Instant::now();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < parallel.max(1) {
            let Some(batch) = queue.pop() else { break };
            match spawn(jobs, exe, &batch) {
                Ok(child) => running.push(child),
                Err(e) => {
                    for &i in &batch.jobs {
                        let o = Outcome::Failed(e.clone());
                        report(&jobs[i], &o, Duration::ZERO);
                        outcomes[i] = Some(o);
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
        if polled.elapsed() >= Duration::from_secs(1) {
            polled = Instant::now();
            for r in running.iter_mut() {
                r.poll(jobs, &mut progress);
            }
        }
        let mut k = 0;
        while k < running.len() {
            match running[k].child.try_wait().ok().flatten() {
                Some(status) => {
                    let done = running.swap_remove(k);
                    for (i, o, took) in done.finish(jobs, status.success(), &mut progress) {
                        report(&jobs[i], &o, took);
                        outcomes[i] = Some(o);
                    }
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

/// A running process: its batch, the child, its start, and the rows seen per job
/// (`usize::MAX`: not looked at yet).
struct Running {
    batch: Batch,
    child: Child,
    started: Instant,
    seen: Vec<usize>,
}

/// Starts `batch`'s process (single-threaded, stderr kept for the failure message).
fn spawn(jobs: &[Job], exe: &Path, batch: &Batch) -> Result<Running, String> {
    for &i in &batch.jobs {
        if let Some(parent) = jobs[i].dir.parent() {
            let _ = std::fs::create_dir_all(parent);
        }
    }
    let child = Command::new(exe)
        .args(&batch.args)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    // Resumed runs keep their rows up to the checkpoint: report only new ones.
    Ok(Running {
        batch: batch.clone(),
        child,
        started: Instant::now(),
        seen: vec![usize::MAX; batch.jobs.len()],
    })
}

impl Running {
    /// Reports the evaluation rows each job has written since the last look.
    fn poll(&mut self, jobs: &[Job], progress: &mut impl FnMut(&Job, Progress)) {
        for (&i, seen) in self.batch.jobs.iter().zip(self.seen.iter_mut()) {
            if *seen == usize::MAX {
                // The first look: what the run had before this call is not news.
                *seen = new_rows(&jobs[i].dir, 0).len();
                continue;
            }
            let rows = new_rows(&jobs[i].dir, *seen);
            *seen += rows.len();
            for p in rows {
                progress(&jobs[i], p);
            }
        }
    }

    /// The ended process's last rows, then each job's outcome and time.
    fn finish(
        self,
        jobs: &[Job],
        success: bool,
        progress: &mut impl FnMut(&Job, Progress),
    ) -> Vec<(usize, Outcome, Duration)> {
        for (&i, &seen) in self.batch.jobs.iter().zip(&self.seen) {
            if seen != usize::MAX {
                for p in new_rows(&jobs[i].dir, seen) {
                    progress(&jobs[i], p);
                }
            }
        }
        let out = self.child.wait_with_output().ok();
        let err = out
            .map(|o| String::from_utf8_lossy(&o.stderr).trim().to_string())
            .unwrap_or_default();
        let took = self.started.elapsed();
        self.batch
            .jobs
            .iter()
            .map(|&i| {
                let o = if success {
                    match Summary::read(&jobs[i].dir) {
                        Some(s) => Outcome::Done(Box::new(s)),
                        None => Outcome::Failed("finished without summary.json".into()),
                    }
                } else {
                    Outcome::Failed(err.clone())
                };
                (i, o, took)
            })
            .collect()
    }
}
