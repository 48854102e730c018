//! `burn-comm reproduce`: the paper's grid — experiments × methods × seeds, optionally × the
//! values of a sweep — as independent run directories `OUT/runs/EXPERIMENT/METHOD/seed-S` (a
//! sweep adds a level, `OUT/runs/EXPERIMENT/METHOD/LABEL/seed-S`), J single-threaded processes
//! at a time.
//!
//! Before anything runs, every planned run is compared with what its directory holds: a
//! finished run of the same configuration is skipped, an interrupted one resumed from its
//! checkpoint; a run of another configuration (another budget, another sweep value, changed
//! preset values) is refused, naming the keys that differ, unless `--force` retrains it.

mod processes;

use std::path::{Path, PathBuf};

use burn_comm::Method;

use crate::error::TrainError;
use crate::experiment::config::{Budget, Override, PRESETS, RunConfig, Source};
use crate::experiment::registry::Registry;

pub use processes::{Batch, Outcome, Progress, batches, job_lines, run_jobs};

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

/// One (experiment, method, sweep label, seed) run of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// The preset.
    pub experiment: String,
    /// The preset's TOML text.
    pub preset: String,
    /// The method.
    pub method: Method,
    /// The seed.
    pub seed: u64,
    /// `--set` overrides of every run of the grid (not part of the label).
    pub sets: Vec<String>,
    /// The sweep combination's label and its `--set` overrides (None: the preset itself).
    pub sweep: Option<Combination>,
    /// Its run directory.
    pub dir: PathBuf,
    /// Its training iterations.
    pub iterations: usize,
    /// Retrain even when the directory holds a finished run or another configuration.
    pub force: bool,
}

impl Job {
    /// The configuration this job trains, resolved as `burn-comm train` resolves its arguments.
    pub fn planned_config(&self) -> Result<RunConfig, TrainError> {
        let mut overrides: Vec<Override> = self.sets.iter().map(Override::set).collect();
        overrides.extend(
            self.sweep
                .iter()
                .flat_map(|c| c.sets.iter().map(Override::sweep)),
        );
        overrides.push(Override::from_flag(
            "--methods",
            format!("method=\"{}\"", self.method),
        ));
        overrides.push(Override::from_flag(
            "--seeds",
            format!("seed={}", self.seed),
        ));
        let iterations = format!("iterations={}", self.iterations);
        overrides.push(Override::from_flag("--budget", iterations));
        let source = Source::Preset(self.experiment.clone());
        let mut config = RunConfig::read(&self.preset, source, &overrides)?;
        config.label = self.sweep.as_ref().map(|c| c.label.clone());
        config.validate()?;
        Ok(config)
    }

    /// Where the run stands on disk.
    pub fn state(&self) -> JobState {
        if self.force {
            JobState::New
        } else if self.dir.join("summary.json").is_file() {
            JobState::Finished
        } else if self.dir.join("checkpoints/latest").is_file() {
            JobState::Interrupted
        } else {
            JobState::New
        }
    }

    /// How the configuration in the run directory differs from the planned one (empty: the
    /// same, or nothing there yet).
    pub fn mismatch(&self) -> Result<Vec<String>, TrainError> {
        let path = self.dir.join("config.toml");
        if self.force || !path.is_file() || self.state() == JobState::New {
            return Ok(Vec::new());
        }
        let there = RunConfig::load(&path, &[])?;
        // How often checkpoints are written changes nothing that is learned.
        Ok(there
            .differences(&self.planned_config()?)
            .into_iter()
            .filter(|d| !d.starts_with("checkpoint_every:"))
            .collect())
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
            JobState::New => Some(self.new_args(&["--seed".into(), self.seed.to_string()], dir)),
        }
    }

    /// The `burn-comm train` arguments of a new run of this job's cell: `seeds` (`--seed S`
    /// or `--seeds LIST`), `out` (the run's directory, or the cell's for `--seeds`).
    fn new_args(&self, seeds: &[String], out: String) -> Vec<String> {
        let mut args: Vec<String> = vec![
            "train".into(),
            "--experiment".into(),
            self.experiment.clone(),
            "--method".into(),
            self.method.to_string(),
        ];
        args.extend(seeds.iter().cloned());
        args.extend(["--iterations".into(), self.iterations.to_string()]);
        for set in self
            .sets
            .iter()
            .chain(self.sweep.iter().flat_map(|c| &c.sets))
        {
            args.extend(["--set".into(), set.clone()]);
        }
        if let Some(c) = &self.sweep {
            args.extend(["--label".into(), c.label.clone()]);
        }
        args.extend(["--out".into(), out, "--force".into(), "--quiet".into()]);
        args
    }

    /// `experiment method [label] seed S`, for messages.
    pub fn name(&self) -> String {
        match &self.sweep {
            Some(c) => format!(
                "{} {} {} seed {}",
                self.experiment, self.method, c.label, self.seed
            ),
            None => format!("{} {} seed {}", self.experiment, self.method, self.seed),
        }
    }
}

/// One combination of a sweep's values: its label (`unit.noise_std=0.5` or, for several keys,
/// `unit.noise_std=0.5,dial.learning_rate=0.001`) and the `--set` overrides it applies.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Combination {
    /// The label, also the directory level under `runs/EXPERIMENT/METHOD/`.
    pub label: String,
    /// `KEY=VALUE` overrides.
    pub sets: Vec<String>,
}

/// The cartesian product of `--sweep KEY=V1,V2,...` arguments, in the order given (the last
/// key varies fastest). Values may be TOML arrays (`anet_hidden=[64,64],[128]`).
pub fn parse_sweeps(sweeps: &[String]) -> Result<Vec<Combination>, TrainError> {
    if sweeps.is_empty() {
        return Ok(Vec::new());
    }
    let mut combos = vec![Combination {
        label: String::new(),
        sets: Vec::new(),
    }];
    for sweep in sweeps {
        let bad = |why: &str| TrainError::BadSet(format!("--sweep {sweep}"), why.to_string());
        let (key, values) = sweep
            .split_once('=')
            .ok_or_else(|| bad("expects KEY=V1,V2,..."))?;
        let key = key.trim();
        let values = split_values(values);
        if key.is_empty() || values.iter().any(|v| v.is_empty()) {
            return Err(bad("expects KEY=V1,V2,... with no empty key or value"));
        }
        combos = combos
            .into_iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let set = format!("{key}={v}");
                    let label = if c.label.is_empty() {
                        set.clone()
                    } else {
                        format!("{},{set}", c.label)
                    };
                    let mut sets = c.sets.clone();
                    sets.push(set);
                    Combination { label, sets }
                })
            })
            .collect();
    }
    Ok(combos)
}

/// Splits `v1,v2,...` at the commas outside brackets.
fn split_values(values: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth) = (Vec::new(), String::new(), 0i32);
    for ch in values.chars() {
        match ch {
            '[' => depth += 1,
            ']' => depth -= 1,
            ',' if depth == 0 => {
                out.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    out.push(cur.trim().to_string());
    out
}

/// `all` or a comma-separated list of `registry`'s presets.
pub fn parse_experiments(list: &str, registry: &Registry) -> Result<Vec<String>, TrainError> {
    let presets = registry.presets();
    if list == "all" {
        // The paper's grid: its presets (a user's own are named).
        let paper = presets.iter().filter(|p| is_paper_preset(&p.name));
        return Ok(paper.map(|p| p.name.clone()).collect());
    }
    list.split(',')
        .map(|e| Ok(registry.find_preset(e.trim())?.name.clone()))
        .collect()
}

/// Whether `name` is one of the paper's presets.
fn is_paper_preset(name: &str) -> bool {
    PRESETS.iter().any(|p| p.0 == name)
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

/// What `reproduce` runs.
#[derive(Clone, Debug)]
pub struct Grid<'a> {
    /// Where the presets come from.
    pub registry: &'a Registry,
    /// The presets.
    pub experiments: &'a [String],
    /// The methods.
    pub methods: &'a [Method],
    /// Seeds 0..seeds.
    pub seeds: usize,
    /// The budget.
    pub budget: Budget,
    /// `--set` overrides of every run.
    pub sets: &'a [String],
    /// The sweep's combinations (empty: no sweep).
    pub sweep: &'a [Combination],
    /// Retrain whatever the directories hold.
    pub force: bool,
}

/// Every run of `grid` under `out/runs`, each configuration resolved and validated (a bad
/// sweep key or value is an error before anything runs).
pub fn plan(grid: &Grid<'_>, out: &Path) -> Result<Vec<Job>, TrainError> {
    if grid.seeds == 0 {
        return Err(TrainError::Value {
            field: "--seeds".into(),
            expected: "at least 1".into(),
            value: "0".into(),
        });
    }
    let combos: Vec<Option<&Combination>> = if grid.sweep.is_empty() {
        vec![None]
    } else {
        grid.sweep.iter().map(Some).collect()
    };
    let mut jobs = Vec::new();
    for exp in grid.experiments {
        let text = &grid.registry.find_preset(exp)?.toml;
        let preset = RunConfig::read(text, Source::Preset(exp.to_string()), &[])?;
        let iterations = grid.budget.iterations(&preset);
        for &method in grid.methods {
            for combo in &combos {
                let mut dir = out.join("runs").join(exp).join(method.to_string());
                if let Some(c) = combo {
                    dir = dir.join(&c.label);
                }
                for seed in 0..grid.seeds as u64 {
                    let job = Job {
                        experiment: exp.clone(),
                        preset: text.clone(),
                        method,
                        seed,
                        sets: grid.sets.to_vec(),
                        sweep: combo.cloned(),
                        dir: dir.join(format!("seed-{seed}")),
                        iterations,
                        force: grid.force,
                    };
                    job.planned_config()?;
                    jobs.push(job);
                }
            }
        }
    }
    Ok(jobs)
}

/// Refuses a plan whose directories hold runs of another configuration, naming each and the
/// keys that differ (the first few).
pub fn check_plan(jobs: &[Job]) -> Result<(), TrainError> {
    let mut conflicts = Vec::new();
    for job in jobs {
        let diff = job.mismatch()?;
        if !diff.is_empty() {
            conflicts.push(format!("{}: {}", job.dir.display(), diff.join("; ")));
        }
    }
    if conflicts.is_empty() {
        return Ok(());
    }
    let n = conflicts.len();
    conflicts.truncate(3);
    Err(TrainError::Unsupported(format!(
        "{n} run directories hold another configuration than this plan (there vs planned): {}{}; \
         pass --force to retrain them, or --out a new folder",
        conflicts.join(" | "),
        if n > 3 { " | …" } else { "" }
    )))
}

#[cfg(test)]
mod tests {
    use super::processes::shell_quote;
    use super::*;

    fn grid<'a>(
        experiments: &'a [String],
        methods: &'a [Method],
        sweep: &'a [Combination],
    ) -> Grid<'a> {
        static PAPER: std::sync::LazyLock<Registry> = std::sync::LazyLock::new(Registry::paper);
        Grid {
            registry: &PAPER,
            experiments,
            methods,
            seeds: 3,
            budget: Budget::Quick,
            sets: &[],
            sweep,
            force: false,
        }
    }

    #[test]
    fn the_grid_names_every_cell_and_the_quick_budget_is_a_tenth() {
        let out = Path::new("/tmp/x");
        let exps =
            parse_experiments("simple-matrix,speaker-listener-coma", &Registry::paper()).unwrap();
        let methods = parse_methods("ste,st-dru").unwrap();
        let jobs = plan(&grid(&exps, &methods, &[]), out).unwrap();
        assert_eq!(jobs.len(), 2 * 2 * 3);
        assert_eq!(jobs[0].dir, out.join("runs/simple-matrix/ste/seed-0"));
        assert_eq!(jobs[0].iterations, 500);
        assert_eq!(
            parse_experiments("all", &Registry::paper()).unwrap().len(),
            PRESETS.len()
        );
        assert!(
            parse_experiments("nope", &Registry::paper())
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

    #[test]
    fn populations_take_a_cells_new_seeds_in_groups_of_up_to_p() {
        let out = Path::new("/nonexistent/grid");
        let exps =
            parse_experiments("simple-matrix,complex-matrix-symbols", &Registry::paper()).unwrap();
        let methods = parse_methods("ste").unwrap();
        let mut g = grid(&exps, &methods, &[]);
        g.seeds = 5;
        let jobs = plan(&g, out).unwrap();
        let b = batches(&jobs, 2);
        // Seeds {0, 1}, {2, 3}, {4} of each cell, bits and symbols alike.
        let groups: Vec<Vec<usize>> = b.iter().map(|b| b.jobs.clone()).collect();
        assert_eq!(
            groups,
            vec![
                vec![0, 1],
                vec![2, 3],
                vec![4],
                vec![5, 6],
                vec![7, 8],
                vec![9]
            ]
        );
        let cell = out.join("runs/simple-matrix/ste").display().to_string();
        let at = |args: &[String], flag: &str| {
            let i = args.iter().position(|a| a == flag).unwrap();
            args[i + 1].clone()
        };
        assert_eq!(at(&b[0].args, "--seeds"), "0,1");
        assert_eq!(at(&b[0].args, "--out"), cell);
        // A population of one is the single run's command.
        assert_eq!(b[2].args, jobs[4].args().unwrap());
        assert_eq!(batches(&jobs, 1).len(), jobs.len());
        // RMSprop and the recurrent A-Net pool too (a user's own unit cannot be planned:
        // `unit.custom` is not a `--set` key; the library trains it).
        let sets = [
            "dial.optimizer=rmsprop".to_string(),
            "dial.recurrent_anet=true".to_string(),
        ];
        let exps = parse_experiments("simple-matrix", &Registry::paper()).unwrap();
        let mut g = grid(&exps, &methods, &[]);
        g.seeds = 5;
        g.sets = &sets;
        let jobs = plan(&g, out).unwrap();
        let c = jobs[0].planned_config().unwrap();
        assert!(c.dial().is_some_and(|d| d.recurrent_anet));
        let groups: Vec<Vec<usize>> = batches(&jobs, 5).iter().map(|b| b.jobs.clone()).collect();
        assert_eq!(groups, vec![vec![0, 1, 2, 3, 4]]);
    }

    #[test]
    fn a_sweep_is_the_cartesian_product_with_one_label_per_combination() {
        let sweep = parse_sweeps(&[
            "unit.noise_std=0.5,2".to_string(),
            "dial.anet_hidden=[64,64],[32]".to_string(),
        ])
        .unwrap();
        let labels: Vec<&str> = sweep.iter().map(|c| c.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "unit.noise_std=0.5,dial.anet_hidden=[64,64]",
                "unit.noise_std=0.5,dial.anet_hidden=[32]",
                "unit.noise_std=2,dial.anet_hidden=[64,64]",
                "unit.noise_std=2,dial.anet_hidden=[32]",
            ]
        );
        assert_eq!(
            sweep[1].sets,
            ["unit.noise_std=0.5", "dial.anet_hidden=[32]"]
        );
        let exps = parse_experiments("simple-matrix", &Registry::paper()).unwrap();
        let methods = parse_methods("ste").unwrap();
        let jobs = plan(&grid(&exps, &methods, &sweep), Path::new("/o")).unwrap();
        assert_eq!(jobs.len(), 4 * 3);
        assert_eq!(
            jobs[3].dir,
            Path::new("/o/runs/simple-matrix/ste/unit.noise_std=0.5,dial.anet_hidden=[32]/seed-0")
        );
        let config = jobs[3].planned_config().unwrap();
        assert_eq!(config.unit.noise_std, 0.5);
        assert_eq!(config.dial().unwrap().anet_hidden, [32]);
        assert_eq!(config.label.as_deref(), Some(sweep[1].label.as_str()));
        // A bad key or value is refused before anything runs.
        for bad in ["unit.nois_std=1", "unit.noise_std=-1"] {
            let sweep = parse_sweeps(&[bad.to_string()]).unwrap();
            assert!(
                plan(&grid(&exps, &methods, &sweep), Path::new("/o")).is_err(),
                "{bad}"
            );
        }
        assert!(
            parse_sweeps(&[]).unwrap().is_empty(),
            "no sweep: the presets alone"
        );
        assert!(parse_sweeps(&["unit.noise_std".to_string()]).is_err());
        assert!(parse_sweeps(&["unit.noise_std=1,".to_string()]).is_err());
    }
}
