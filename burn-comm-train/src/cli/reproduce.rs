//! `burn-comm reproduce`: the paper's grid of runs (or its job lines for a scheduler).

use std::io::IsTerminal;
use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};

use crate::TrainError;
use crate::tools::reproduce::{
    Grid, Job, JobState, Outcome, batches, check_plan, job_lines, parse_experiments, parse_methods,
    parse_sweeps, plan, run_jobs,
};

/// What `burn-comm reproduce` was asked for.
pub(super) struct ReproduceArgs<'a> {
    pub(super) registry: &'a crate::experiment::registry::Registry,
    pub(super) experiments: &'a str,
    pub(super) methods: &'a str,
    pub(super) seeds: usize,
    pub(super) jobs: usize,
    pub(super) population: usize,
    pub(super) budget: &'a str,
    pub(super) out: &'a Path,
    pub(super) emit_jobs: Option<&'a Path>,
    pub(super) sweeps: &'a [String],
    pub(super) sets: &'a [String],
    pub(super) force: bool,
    pub(super) allow_dirty: bool,
}

/// This binary's commit (`BURN_COMM_GIT_COMMIT`, marked `-dirty` when built with uncommitted
/// changes to tracked files).
pub(super) const BUILT_FROM: Option<&str> = option_env!("BURN_COMM_GIT_COMMIT");

/// Refuses a grid from a binary built with uncommitted changes (`commit` marked `-dirty`)
/// unless `allow_dirty`: a results directory should name commits one can check out again.
fn check_clean(commit: Option<&str>, allow_dirty: bool) -> Result<(), TrainError> {
    match commit {
        Some(c) if c.ends_with("-dirty") && !allow_dirty => Err(TrainError::DirtyBuild(c.into())),
        _ => Ok(()),
    }
}

pub(super) fn reproduce(args: ReproduceArgs<'_>) -> Result<(), TrainError> {
    let grid = planned_grid(&args)?;
    check_clean(BUILT_FROM, args.allow_dirty)?;
    let exe = std::env::current_exe()
        .map_err(|e| TrainError::Io("the burn-comm binary".into(), e.to_string()))?;
    let finished = grid
        .iter()
        .filter(|j| j.state() == JobState::Finished)
        .count();
    if let Some(file) = args.emit_jobs {
        let lines = job_lines(&grid, &exe, args.population);
        // One line per command, none for a finished grid (`wc -l` counts the array's tasks).
        let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
        crate::checkpoint::write_atomic(file, text.as_bytes())?;
        say!(
            "{} of {} runs unfinished: {} command{}, one per line in {}",
            grid.len() - finished,
            grid.len(),
            lines.len(),
            if lines.len() == 1 { "" } else { "s" },
            file.display()
        );
        return Ok(());
    }
    if finished == grid.len() {
        say!(
            "{finished} of {} runs already finished in {}: nothing to run (`burn-comm report {}` \
             writes the table and figures; --force retrains)",
            grid.len(),
            args.out.display(),
            args.out.display()
        );
        return Ok(());
    }
    let processes = batches(&grid, args.population).len();
    say!(
        "{} runs planned in {}: {finished} already finished, {} to run in {processes} \
         processes, {} at a time",
        grid.len(),
        args.out.display(),
        grid.len() - finished,
        args.jobs
    );
    let outcomes = run_grid(&grid, &exe, &args);
    let failed = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Failed(_)))
        .count();
    if failed > 0 {
        return Err(TrainError::RunFailed(format!(
            "{failed} of {} runs failed (see above); rerun the same command to retry them",
            grid.len()
        )));
    }
    say!(
        "{} runs complete in {}; `burn-comm report {}` writes the table and figures",
        grid.len(),
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

/// The grid `args` name, checked against what the output directory holds.
fn planned_grid(args: &ReproduceArgs<'_>) -> Result<Vec<Job>, TrainError> {
    for (field, value) in [("--jobs", args.jobs), ("--population", args.population)] {
        if value == 0 {
            return Err(TrainError::Value {
                field: field.into(),
                expected: "at least 1".into(),
                value: "0".into(),
            });
        }
    }
    let (experiments, methods) = (
        parse_experiments(args.experiments, args.registry)?,
        parse_methods(args.methods)?,
    );
    let sweep = parse_sweeps(args.sweeps)?;
    let grid = plan(
        &Grid {
            registry: args.registry,
            experiments: &experiments,
            methods: &methods,
            seeds: args.seeds,
            budget: args.budget.parse()?,
            sets: args.sets,
            sweep: &sweep,
            force: args.force,
        },
        args.out,
    )?;
    check_plan(&grid)?;
    Ok(grid)
}

/// Runs the grid's unfinished jobs, `args.jobs` processes at a time, with a progress bar on a
/// terminal (a line per evaluation on stderr elsewhere).
fn run_grid(grid: &[Job], exe: &Path, args: &ReproduceArgs<'_>) -> Vec<Outcome> {
    let bar = if std::io::stdout().is_terminal() {
        ProgressBar::new(grid.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} runs (eta {eta})",
        )
        .expect("valid template"),
    );
    let lines = bar.is_hidden();
    let outcomes = run_jobs(
        grid,
        exe,
        args.jobs,
        args.population,
        |job, outcome, took| {
            let line = outcome_line(job, outcome, took);
            if bar.is_hidden() {
                say!("{line}");
            } else {
                bar.println(line);
            }
            bar.inc(1);
        },
        |job, p| {
            if lines {
                let rate = if p.iterations_per_s.is_finite() {
                    format!(" ({:.1} it/s)", p.iterations_per_s)
                } else {
                    String::new()
                };
                eprintln!(
                    "{}: iteration {}/{}: eval return {:.3}{rate}",
                    job.name(),
                    p.iteration,
                    job.iterations,
                    p.team_return
                );
            }
        },
    );
    bar.finish_and_clear();
    outcomes
}

/// A job's line when it ends: skipped, done with its final-10 % return, or failed.
fn outcome_line(job: &Job, outcome: &Outcome, took: std::time::Duration) -> String {
    let name = job.name();
    match outcome {
        Outcome::Skipped => format!("skipped {name} (finished)"),
        Outcome::Done(s) => format!(
            "done    {name}: final-10% return {:.3} ± {:.3} in {:.0} s",
            s.final_return_mean,
            s.final_return_std,
            took.as_secs_f64()
        ),
        Outcome::Failed(e) => format!("FAILED  {name}: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::check_clean;
    use crate::TrainError;

    #[test]
    fn a_grid_from_a_dirty_build_is_refused_with_exit_code_2_unless_allowed() {
        let dirty = "0123456789abcdef0123456789abcdef01234567-dirty";
        let err = check_clean(Some(dirty), false).unwrap_err();
        assert!(matches!(&err, TrainError::DirtyBuild(c) if c == dirty));
        assert_eq!(err.exit_code(), 2);
        let message = err.to_string();
        assert!(
            message.contains(dirty) && message.contains("--allow-dirty"),
            "{message}"
        );
        assert!(check_clean(Some(dirty), true).is_ok());
        assert!(check_clean(Some("0123456789abcdef0123456789abcdef01234567"), false).is_ok());
        assert!(
            check_clean(None, false).is_ok(),
            "not built from a checkout"
        );
    }
}
