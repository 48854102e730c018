//! `burn-comm`: train, evaluate and benchmark discrete communication learning (DIAL and
//! COMA-DIAL) on the paper's experiments.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use burn::tensor::Device;
use burn_comm::Method;
use burn_comm::device::{BackendKind, default_cpu_device};
use burn_comm_train::experiment::config::PRESETS;
use burn_comm_train::experiment::run::{Event, Run, Summary};
use burn_comm_train::population::PopulationRun;
use burn_comm_train::{RunConfig, TrainError};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

/// `println!` that ends the process quietly (exit 0) when stdout has been closed, as in
/// `burn-comm list | head`, instead of panicking on the broken pipe. Everything the command
/// writes to files is flushed as it goes, so nothing is lost by stopping here.
macro_rules! say {
    () => { say!("") };
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($arg)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            panic!("failed printing to stdout: {e}");
        }
    }};
}

/// Learn discrete communication between agents with backpropagation (DIAL, COMA-DIAL), as in Vanneste
/// et al., "An In-Depth Analysis of Discretization Methods for Communication Learning using
/// Backpropagation with Multi-Agent Reinforcement Learning".
#[derive(Parser, Debug)]
#[command(
    name = "burn-comm",
    version,
    after_help = "Examples:\n  burn-comm list\n  burn-comm train --experiment simple-matrix --method st-dru --seed 0\n  burn-comm train --experiment error-correction --method ste --set dial.learning_rate=0.0005\n  burn-comm train --resume runs/simple-matrix-st-dru-s0\n  burn-comm train --experiment complex-matrix --method st-dru --seeds 0-4 --out runs/complex-st-dru\n  burn-comm eval runs/simple-matrix-st-dru-s0 --episodes 1000\n\nExit codes:\n  0  success\n  1  a failure while running (a file that cannot be written, a run of a grid that failed)\n  2  bad input: a value out of range, an unknown name or key, a malformed or unreadable file, a missing checkpoint, a non-empty --out; nothing was written\n\nLogs: RUST_LOG=burn_comm_train=debug shows the resolved configuration, checkpoint writes and evaluations on stderr."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train one run into a run directory (config.toml, metrics.csv, checkpoints/, summary.json).
    Train(TrainArgs),
    /// Evaluate a run directory's latest checkpoint (greedy, units in evaluation mode).
    Eval {
        /// The run directory.
        dir: PathBuf,
        /// Evaluation episodes (default: the run's eval_episodes).
        #[arg(long)]
        episodes: Option<usize>,
        /// Backend: cpu (the default CPU one) or a compiled-in backend.
        #[arg(long, default_value = "cpu", value_parser = device_parser())]
        device: String,
    },
    /// List the experiments (presets) and the discretization methods.
    List,
    /// Run the paper's grid (experiments × methods × seeds, × a sweep's values) as run
    /// directories under OUT/runs, J processes at a time; finished runs of the same
    /// configuration are skipped, interrupted ones resumed, runs of another configuration
    /// refused (or, with --force, retrained).
    #[command(
        after_help = "Examples:\n  burn-comm reproduce --seeds 5 --jobs 2 --out my-results\n  burn-comm reproduce --seeds 5 --population 5 --jobs 2 --out my-results\n  burn-comm reproduce --experiments simple-matrix --methods st-dru,dru --seeds 3 \\\n      --sweep unit.noise_std=0.5,1,2 --out sweeps\n  burn-comm reproduce --seeds 5 --out my-results --emit-jobs jobs.txt"
    )]
    Reproduce {
        /// Experiments: all, or a comma-separated list of presets.
        #[arg(long, default_value = "all")]
        experiments: String,
        /// Methods: all, or a comma-separated list.
        #[arg(long, default_value = "all")]
        methods: String,
        /// Seeds per cell (0..N).
        #[arg(long, default_value_t = 5)]
        seeds: usize,
        /// Processes at a time (each single-threaded).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Train each cell's seeds as populations of up to P (one process each, `train --seeds`;
        /// every seed's run directory exactly its single run's): DIAL and COMA-DIAL cells, bit or
        /// symbol messages, MLP or recurrent A-Nets, Adam or RMSprop; resumed runs go one by
        /// one.
        #[arg(long, default_value_t = 1, value_name = "P")]
        population: usize,
        /// full: the presets' iterations (the paper's curves); quick: a tenth of them.
        #[arg(long, default_value = "full", value_parser = ["full", "quick"])]
        budget: String,
        /// The results directory.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Write the unfinished runs as one shell command per line to FILE instead of running
        /// them (for a cluster's array jobs); aggregate afterwards with `burn-comm report`.
        #[arg(long, value_name = "FILE")]
        emit_jobs: Option<PathBuf>,
        /// Sweep a configuration key over values: every (experiment, method, seed) runs once
        /// per value, under runs/EXPERIMENT/METHOD/KEY=VALUE/seed-S (repeatable: the cartesian
        /// product).
        #[arg(long = "sweep", value_name = "KEY=V1,V2,...")]
        sweeps: Vec<String>,
        /// Override a configuration key in every run, e.g. --set eval_episodes=10
        /// (repeatable; recorded in each config.toml, not in the label).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Retrain runs whose directory holds another configuration or a finished run.
        #[arg(long)]
        force: bool,
    },
    /// Write TABLE.md, the figures and REPORT.md from the run directories below DIR, grouped
    /// by (experiment, method, label) as their config.toml says.
    Report {
        /// The results directory (run directories anywhere below it).
        dir: PathBuf,
        /// Where to write (default: DIR).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Bootstrap resamples per point of the 95 % bands (the paper: 25).
        #[arg(long, default_value_t = 25)]
        resamples: usize,
    },
    /// Plot learning curves of one or more run directories into a PNG or SVG.
    #[command(
        after_help = "Examples:\n  burn-comm plot runs/simple-matrix-st-dru-s0\n  burn-comm plot results/runs/complex-matrix/ste/seed-0 results/runs/complex-matrix/st-dru/seed-0 --out ste-vs-st-dru.svg\n  burn-comm plot RUN --metric train_comm_amplitude --out amplitude.png"
    )]
    Plot {
        /// Run directories (each with a metrics.csv).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// The image: .png or .svg.
        #[arg(long, default_value = "plot.png")]
        out: PathBuf,
        /// The metrics.csv column to plot against the iteration.
        #[arg(long, default_value = "eval_return_mean")]
        metric: String,
    },
    /// Print a shell completion script, e.g. `burn-comm completions bash > ~/.local/share/bash-completion/completions/burn-comm`.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Rewrite the metrics.csv files below DIR written by older versions in today's columns
    /// (adding the empty columns they lack); files of unknown columns are named and left as
    /// they are.
    Migrate {
        /// A run directory or a results directory.
        dir: PathBuf,
    },
    /// Measure training iterations/s and episodes/s per backend and batch size.
    Bench {
        /// Experiments (presets), comma-separated.
        #[arg(
            long,
            default_value = "simple-matrix,complex-matrix",
            value_delimiter = ','
        )]
        experiments: Vec<String>,
        /// E values, comma-separated.
        #[arg(long, default_value = "32,256", value_delimiter = ',')]
        episodes: Vec<usize>,
        /// Backends, comma-separated (compiled-in ones only).
        #[arg(long, default_value = "flex,ndarray", value_delimiter = ',', value_parser = device_parser())]
        devices: Vec<String>,
        /// Timed iterations per cell.
        #[arg(long, default_value_t = 200)]
        iterations: usize,
        /// Untimed iterations per cell before the timed ones (on wgpu they compile the kernels).
        #[arg(long, default_value_t = 20)]
        warmup: usize,
        /// Also time each unit's forward + backward on this many elements, per backend
        /// (extension vs composite reference); 0: not.
        #[arg(long, default_value_t = 0)]
        units: usize,
        /// With --units: the categorical units on messages of one symbol from K, i.e.
        /// [units / K, K] logits (compare: tools/torch_categorical_bench.py).
        #[arg(long)]
        vocab: Option<usize>,
        /// Skip the training benchmark (with --units: only the units).
        #[arg(long)]
        no_training: bool,
        /// Time populations of these sizes instead (P seeds trained as one, `train --seeds`),
        /// each against a single run of the same cell: member-iterations per second, both ways
        /// (DIAL experiments), e.g. --population 1,5,25.
        #[arg(long, value_delimiter = ',')]
        population: Vec<usize>,
    },
}

#[derive(clap::Args, Debug)]
struct TrainArgs {
    /// The experiment: a preset name (see `burn-comm list`).
    #[arg(long, default_value = "simple-matrix", conflicts_with_all = ["config", "resume"])]
    experiment: String,
    /// Your own configuration file instead of a preset (same keys as the presets).
    #[arg(long, conflicts_with = "resume")]
    config: Option<PathBuf>,
    /// The discretization method (default: the preset's).
    #[arg(long, conflicts_with = "resume", value_parser = method_parser())]
    method: Option<Method>,
    /// The run's seed (default: the preset's).
    #[arg(long, conflicts_with_all = ["resume", "seeds"])]
    seed: Option<u64>,
    /// Train several seeds as one population (one batched computation, each seed exactly its
    /// single run): a range and/or a list, e.g. 0-4 or 0,3,7. Writes OUT/seed-S for each, as
    /// --seed S would (default OUT: runs/EXPERIMENT-METHOD); --resume OUT resumes them all.
    #[arg(long, value_name = "SEEDS", conflicts_with = "resume")]
    seeds: Option<String>,
    /// Training iterations (default: the preset's).
    #[arg(long, conflicts_with = "resume")]
    iterations: Option<usize>,
    /// The run directory (default: runs/EXPERIMENT-METHOD-sSEED); with --seeds, the directory
    /// of the seeds' run directories.
    #[arg(long, conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Override any configuration key, e.g. --set dial.learning_rate=0.0005 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE", conflicts_with = "resume")]
    sets: Vec<String>,
    /// A name for what sets this run apart from its preset (report shows each
    /// (experiment, method, label) as its own cell).
    #[arg(long, conflicts_with = "resume")]
    label: Option<String>,
    /// Continue the run in DIR from its latest checkpoint (a --seeds directory: every seed's
    /// run, as one population).
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    /// Start over in a non-empty --out directory (deletes what is there).
    #[arg(long)]
    force: bool,
    /// Backend: cpu (the default CPU one) or a compiled-in backend.
    #[arg(long, default_value = "cpu", value_parser = device_parser())]
    device: String,
    /// No progress bar and no summary line.
    #[arg(long, short)]
    quiet: bool,
    /// Stop after this many iterations without a final checkpoint, as a crash would (testing).
    #[arg(long, hide = true)]
    stop_after: Option<usize>,
}

/// `--method`: the five units by name, listed in `--help` and completions.
fn method_parser() -> impl clap::builder::TypedValueParser<Value = Method> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(Method::ALL.map(Method::name))
        .map(|s| s.parse::<Method>().expect("a listed method"))
}

/// `--device`: `cpu` and the backends compiled into this binary.
fn device_parser() -> clap::builder::PossibleValuesParser {
    let names = BackendKind::compiled().into_iter().map(|b| b.name());
    clap::builder::PossibleValuesParser::new(std::iter::once("cpu").chain(names))
}

/// Logs for `RUST_LOG` (e.g. `RUST_LOG=burn_comm_train=debug`: configuration, checkpoints,
/// evaluations), on stderr; only warnings without it.
fn init_logs() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
}

fn device(name: &str) -> Result<Device, TrainError> {
    let plain = if name.trim().eq_ignore_ascii_case("cpu") {
        default_cpu_device()
    } else {
        name.parse::<BackendKind>()?.device()?
    };
    Ok(plain.autodiff())
}

/// The configuration `args` name (a preset or a file, with the flags and --set applied).
fn train_config(args: &TrainArgs) -> Result<RunConfig, TrainError> {
    let mut sets = args.sets.clone();
    if let Some(m) = args.method {
        sets.push(format!("method=\"{m}\""));
    }
    if let Some(s) = args.seed {
        sets.push(format!("seed={s}"));
    }
    if let Some(n) = args.iterations {
        sets.push(format!("iterations={n}"));
    }
    let mut config = match &args.config {
        Some(path) => RunConfig::load(path, &sets)?,
        None => {
            let preset = PRESETS
                .iter()
                .find(|(n, _, _)| *n == args.experiment)
                .ok_or_else(|| TrainError::UnknownExperiment(args.experiment.clone()))?;
            RunConfig::from_toml(preset.2, &sets, &format!("preset {}", preset.0))?
        }
    };
    if args.label.is_some() {
        config.label = args.label.clone();
        config.validate()?;
    }
    Ok(config)
}

/// `--seeds`: ranges `A-B` and single seeds, comma-separated, each seed once.
fn parse_seeds(text: &str) -> Result<Vec<u64>, TrainError> {
    let bad = |why: &str| TrainError::Value {
        field: "--seeds".into(),
        expected: format!("seeds and ranges such as 0-4 or 0,3,7 ({why})"),
        value: text.to_string(),
    };
    let mut seeds = Vec::new();
    for part in text.split(',').map(str::trim) {
        let number = |s: &str| s.trim().parse::<u64>().map_err(|_| bad("not a seed"));
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (number(a)?, number(b)?);
                if a > b {
                    return Err(bad("a range from high to low"));
                }
                seeds.extend(a..=b);
            }
            None => seeds.push(number(part)?),
        }
    }
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != seeds.len() {
        return Err(bad("a seed twice"));
    }
    Ok(seeds)
}

/// The run directories of a population's directory `dir` (`seed-S`), in seed order.
fn member_dirs(dir: &Path) -> Result<Vec<PathBuf>, TrainError> {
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

/// The progress bar of a run (hidden off a terminal or with --quiet).
fn progress_bar(quiet: bool, len: usize, prefix: String) -> ProgressBar {
    if quiet || !std::io::stdout().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} it ({per_sec}, eta {eta}) {msg}",
        )
        .expect("valid template"),
    );
    bar.set_prefix(prefix);
    bar
}

/// Off a terminal (a cluster's log), one line per evaluation on stderr instead of the bar.
struct EvalLines {
    name: String,
    iterations: usize,
    last: (usize, std::time::Instant),
}

impl EvalLines {
    fn print(&mut self, it: usize, team_return: f32) {
        let done = it - self.last.0;
        let rate = done as f64 / self.last.1.elapsed().as_secs_f64().max(1e-9);
        self.last = (it, std::time::Instant::now());
        let rate = if done > 0 {
            format!(" ({rate:.1} it/s)")
        } else {
            String::new()
        };
        eprintln!(
            "{}: iteration {it}/{}: eval return {team_return:.3}{rate}",
            self.name, self.iterations
        );
    }
}

fn print_summary(s: &Summary, dir: &Path) {
    say!(
        "{} {} seed {}: final-10% eval return {:.3} ± {:.3} ({} evaluations), best {:.3}, {:.1} s → {}",
        s.experiment,
        s.method,
        s.seed,
        s.final_return_mean,
        s.final_return_std,
        s.final_evaluations,
        s.best_return,
        s.wall_time_s,
        dir.display()
    );
}

fn train(args: TrainArgs) -> Result<(), TrainError> {
    let dev = device(&args.device)?;
    let population = match (&args.resume, &args.seeds) {
        (Some(dir), _) if !dir.join("config.toml").is_file() && dir.is_dir() => {
            Some(PopulationRun::resume(&member_dirs(dir)?, &dev)?)
        }
        (None, Some(seeds)) => {
            let seeds = parse_seeds(seeds)?;
            let config = train_config(&args)?;
            let out = args.out.clone().unwrap_or_else(|| {
                Path::new("runs").join(format!("{}-{}", config.experiment, config.method))
            });
            let configs: Vec<RunConfig> = seeds
                .iter()
                .map(|&s| {
                    let mut c = config.clone();
                    c.seed = s;
                    c
                })
                .collect();
            let dirs: Vec<PathBuf> = seeds
                .iter()
                .map(|s| out.join(format!("seed-{s}")))
                .collect();
            Some(PopulationRun::create(configs, &dirs, args.force, &dev)?)
        }
        _ => None,
    };
    if let Some(run) = population {
        return train_population(run, &args);
    }
    let mut run = if let Some(dir) = &args.resume {
        Run::resume(dir, &dev)?
    } else {
        let config = train_config(&args)?;
        let out = args.out.clone().unwrap_or_else(|| {
            Path::new("runs").join(format!(
                "{}-{}-s{}",
                config.experiment, config.method, config.seed
            ))
        });
        Run::create(config, &out, args.force, &dev)?
    };
    let cfg = run.trainer().config().clone();
    let prefix = format!("{} {} s{}", cfg.experiment, cfg.method, cfg.seed);
    let bar = progress_bar(args.quiet, cfg.iterations, prefix);
    bar.set_position(run.trainer().iteration() as u64);
    let mut lines = (!args.quiet && bar.is_hidden()).then(|| EvalLines {
        name: format!("{} {} seed {}", cfg.experiment, cfg.method, cfg.seed),
        iterations: cfg.iterations,
        last: (run.trainer().iteration(), std::time::Instant::now()),
    });
    let summary = run.train(args.stop_after, |event| match event {
        Event::Iteration(it) => bar.set_position(it as u64),
        Event::Eval(it, r) => {
            bar.set_message(format!("eval return {:.3}", r.team_mean));
            if let Some(lines) = &mut lines {
                lines.print(it, r.team_mean);
            }
        }
    })?;
    bar.finish_and_clear();
    if let Some(s) = summary
        && !args.quiet
    {
        print_summary(&s, run.dir());
    }
    Ok(())
}

/// `train --seeds`: the population's members in lock step, one bar for all.
fn train_population(mut run: PopulationRun, args: &TrainArgs) -> Result<(), TrainError> {
    let configs: Vec<RunConfig> = (0..run.dirs().len())
        .map(|p| run.member(p).config().clone())
        .collect();
    let cfg = &configs[0];
    let seeds: Vec<String> = configs.iter().map(|c| c.seed.to_string()).collect();
    let prefix = format!(
        "{} {} seeds {}",
        cfg.experiment,
        cfg.method,
        seeds.join(",")
    );
    let bar = progress_bar(args.quiet, cfg.iterations, prefix);
    let start = run.member(0).iteration();
    bar.set_position(start as u64);
    let mut lines: Vec<EvalLines> = configs
        .iter()
        .filter(|_| !args.quiet && bar.is_hidden())
        .map(|c| EvalLines {
            name: format!("{} {} seed {}", c.experiment, c.method, c.seed),
            iterations: c.iterations,
            last: (start, std::time::Instant::now()),
        })
        .collect();
    let summaries = run.train(args.stop_after, |member, event| match event {
        Event::Iteration(it) if member == 0 => bar.set_position(it as u64),
        Event::Iteration(_) => {}
        Event::Eval(it, r) => {
            if member == 0 {
                bar.set_message(format!("seed {} eval return {:.3}", cfg.seed, r.team_mean));
            }
            if let Some(lines) = lines.get_mut(member) {
                lines.print(it, r.team_mean);
            }
        }
    })?;
    bar.finish_and_clear();
    if let Some(summaries) = summaries
        && !args.quiet
    {
        for (s, dir) in summaries.iter().zip(run.dirs()) {
            print_summary(s, dir);
        }
    }
    Ok(())
}

fn eval(dir: &Path, episodes: Option<usize>, device_name: &str) -> Result<(), TrainError> {
    let dev = device(device_name)?;
    let mut run = Run::open_with(dir, &dev, episodes)?;
    let it = run.trainer().iteration();
    let r = run.trainer().evaluate();
    say!(
        "{} at iteration {it}: team return {:.4} ± {:.4} (std over {} episodes), per agent {:?}, \
         communication amplitude {:.4}",
        dir.display(),
        r.team_mean,
        r.team_std,
        run.trainer().config().eval_episodes,
        r.per_agent,
        r.comm_amplitude
    );
    Ok(())
}

fn list() {
    say!("experiments (presets; burn-comm train --experiment NAME):");
    for (name, what, _) in PRESETS {
        say!("  {name:<24} {what}");
    }
    say!("methods (--method NAME):");
    for m in Method::ALL {
        say!("  {m}");
    }
    let compiled: Vec<String> = BackendKind::compiled()
        .iter()
        .map(|b| b.to_string())
        .collect();
    say!("devices (--device NAME): cpu, {}", compiled.join(", "));
}

/// `bench --population`: every (backend, experiment, E, P) cell, single run vs population.
fn bench_populations(plan: &BenchPlan<'_>) -> Result<(), TrainError> {
    if let Some(&p) = plan.population.iter().find(|&&p| p == 0) {
        return Err(TrainError::Value {
            field: "--population".into(),
            expected: "at least 1".into(),
            value: p.to_string(),
        });
    }
    say!(
        "training iterations, a single run vs a population of P seeds (train --seeds): ms per \
         iteration and member-iterations/s"
    );
    say!(
        "{:<24} {:<8} {:>5} {:>4} {:>10} {:>10} {:>12} {:>12} {:>9} {:>12}",
        "experiment",
        "backend",
        "E",
        "P",
        "single ms",
        "pop. ms",
        "single m-it/s",
        "pop. m-it/s",
        "speed-up",
        "pop. GFLOP/s"
    );
    for name in plan.devices {
        let dev = device(name)?;
        for exp in plan.experiments {
            for &e in plan.episodes {
                for &p in plan.population {
                    let r = burn_comm_train::tools::bench::bench_population(
                        exp,
                        name,
                        &dev,
                        e,
                        p,
                        plan.warmup,
                        plan.iterations,
                    )?;
                    say!(
                        "{:<24} {:<8} {:>5} {:>4} {:>10.3} {:>10.3} {:>12.0} {:>12.0} {:>8.2}× {:>12.2}",
                        r.experiment,
                        r.backend,
                        r.episodes,
                        r.members,
                        r.ms_single,
                        r.ms_population,
                        r.single_member_iterations_per_s(),
                        r.population_member_iterations_per_s(),
                        r.speed_up(),
                        r.gflops_population()
                    );
                }
            }
        }
    }
    Ok(())
}

/// What `burn-comm bench` measures.
struct BenchPlan<'a> {
    experiments: &'a [String],
    episodes: &'a [usize],
    devices: &'a [String],
    iterations: usize,
    warmup: usize,
    units: usize,
    vocab: Option<usize>,
    training: bool,
    population: &'a [usize],
}

fn bench(plan: BenchPlan<'_>) -> Result<(), TrainError> {
    let (devices, units) = (plan.devices, plan.units);
    if plan.iterations == 0 {
        return Err(TrainError::Value {
            field: "--iterations".into(),
            expected: "at least 1".into(),
            value: "0".into(),
        });
    }
    if let Some(&e) = plan.episodes.iter().find(|&&e| e == 0) {
        return Err(TrainError::Value {
            field: "--episodes".into(),
            expected: "at least 1".into(),
            value: e.to_string(),
        });
    }
    for name in devices {
        let dev = device(name)?;
        if let Some(id) = adapter(&dev) {
            say!("{name}: {id}");
        }
    }
    if let Some(k) = plan.vocab.filter(|&k| k < 2 || units < k) {
        return Err(TrainError::Value {
            field: "--vocab".into(),
            expected: "at least 2, with --units at least K".into(),
            value: k.to_string(),
        });
    }
    if units > 0 {
        let shape = match plan.vocab {
            Some(k) => format!("[{}, {k}] categorical logits", units / k),
            None => format!("[{units}, 1]"),
        };
        say!(
            "\nunits: forward + backward on {shape}, median ms (extension vs composite \
             reference at fixed noise; and the extension drawing its own noise)"
        );
        say!(
            "{:<8} {:<7} {:>12} {:>12} {:>9} {:>14}",
            "backend",
            "unit",
            "extension",
            "reference",
            "speed-up",
            "with sampling"
        );
        for name in devices {
            let dev = device(name)?;
            let reps = (100_000_000 / units).clamp(5, 200);
            for u in burn_comm_train::tools::bench::bench_units(&dev, units, plan.vocab, reps) {
                say!(
                    "{:<8} {:<7} {:>12.3} {:>12.3} {:>8.1}× {:>14.3}",
                    name,
                    u.method.to_string(),
                    u.ms_extension,
                    u.ms_reference,
                    u.ms_reference / u.ms_extension,
                    u.ms_sampling
                );
            }
        }
        say!();
    }
    if !plan.training {
        return Ok(());
    }
    if !plan.population.is_empty() {
        return bench_populations(&plan);
    }
    say!(
        "{:<32} {:<8} {:>6} {:>10} {:>12} {:>12} {:>12} {:>10} {:>8}",
        "experiment",
        "backend",
        "E",
        "ms/iter",
        "fwd-only ms",
        "episodes/s",
        "env-steps/s",
        "MFLOP/it",
        "GFLOP/s"
    );
    for name in devices {
        let dev = device(name)?;
        for exp in plan.experiments {
            for &e in plan.episodes {
                let r = burn_comm_train::tools::bench::bench_training(
                    exp,
                    name,
                    &dev,
                    e,
                    plan.warmup,
                    plan.iterations,
                )?;
                let fwd = if r.ms_forward.is_nan() {
                    "—".to_string()
                } else {
                    format!("{:.3}", r.ms_forward)
                };
                say!(
                    "{:<32} {:<8} {:>6} {:>10.3} {:>12} {:>12.0} {:>12.0} {:>10.1} {:>8.2}",
                    r.experiment,
                    r.backend,
                    r.episodes,
                    r.ms_per_iteration,
                    fwd,
                    r.episodes_per_s,
                    r.env_steps_per_s,
                    r.flops_per_iteration / 1e6,
                    r.gflops()
                );
            }
        }
    }
    Ok(())
}

/// The adapter behind a GPU device (its name and driver), where the backend reports one.
fn adapter(device: &burn::tensor::Device) -> Option<String> {
    #[cfg(feature = "wgpu")]
    if !burn_comm::device::is_cpu(device) {
        return device.identity().map(|id| format!("{id:?}"));
    }
    let _ = device;
    None
}

#[allow(clippy::too_many_arguments)]
/// What `burn-comm reproduce` was asked for.
struct ReproduceArgs<'a> {
    experiments: &'a str,
    methods: &'a str,
    seeds: usize,
    jobs: usize,
    population: usize,
    budget: &'a str,
    out: &'a Path,
    emit_jobs: Option<&'a Path>,
    sweeps: &'a [String],
    sets: &'a [String],
    force: bool,
}

fn reproduce(args: ReproduceArgs<'_>) -> Result<(), TrainError> {
    use burn_comm_train::tools::reproduce::{
        Grid, JobState, Outcome, check_plan, job_lines, parse_experiments, parse_methods,
        parse_sweeps, plan, run_jobs,
    };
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
        parse_experiments(args.experiments)?,
        parse_methods(args.methods)?,
    );
    let sweep = parse_sweeps(args.sweeps)?;
    let grid = plan(
        &Grid {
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
    let exe = std::env::current_exe()
        .map_err(|e| TrainError::Io("the burn-comm binary".into(), e.to_string()))?;
    let finished = grid
        .iter()
        .filter(|j| j.state() == JobState::Finished)
        .count();
    if let Some(file) = args.emit_jobs {
        let lines = job_lines(&grid, &exe, args.population);
        let mut text = lines.join("\n");
        text.push('\n');
        burn_comm_train::checkpoint::write_atomic(file, text.as_bytes())?;
        say!(
            "{} of {} runs unfinished: one command per line in {}",
            lines.len(),
            grid.len(),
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
    let processes = burn_comm_train::tools::reproduce::batches(&grid, args.population).len();
    say!(
        "{} runs planned in {}: {finished} already finished, {} to run in {processes} \
         processes, {} at a time",
        grid.len(),
        args.out.display(),
        grid.len() - finished,
        args.jobs
    );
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
        &grid,
        &exe,
        args.jobs,
        args.population,
        |job, outcome, took| {
            let name = job.name();
            let line = match outcome {
                Outcome::Skipped => format!("skipped {name} (finished)"),
                Outcome::Done(s) => format!(
                    "done    {name}: final-10% return {:.3} ± {:.3} in {:.0} s",
                    s.final_return_mean,
                    s.final_return_std,
                    took.as_secs_f64()
                ),
                Outcome::Failed(e) => format!("FAILED  {name}: {e}"),
            };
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

fn report(dir: &Path, out: &Path, resamples: usize) -> Result<(), TrainError> {
    let files = burn_comm_train::tools::report::write_report(dir, out, resamples)?;
    for f in files.written {
        say!("wrote {}", f.display());
    }
    for s in files.skipped {
        say!("skipped {}: {}", s.dir.display(), s.reason);
    }
    Ok(())
}

fn migrate(dir: &Path) -> Result<(), TrainError> {
    let mut stack = vec![dir.to_path_buf()];
    let (mut changed, mut same) = (0, 0);
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d)
            .map_err(|e| TrainError::Read(d.display().to_string(), e.to_string()))?;
        for entry in entries.flatten() {
            if entry.path().is_dir() && entry.file_name() != "checkpoints" {
                stack.push(entry.path());
            }
        }
        let path = d.join("metrics.csv");
        if path.is_file() {
            if burn_comm_train::experiment::metrics::migrate_file(&path)? {
                say!("migrated {}", path.display());
                changed += 1;
            } else {
                same += 1;
            }
        }
    }
    say!("{changed} metrics files migrated, {same} already in today's columns");
    Ok(())
}

fn main() -> ExitCode {
    // Before anything allocates: each iteration's freed buffers stay for the next one.
    burn_comm_train::allocator::keep_freed_memory();
    let cli = Cli::parse();
    init_logs();
    let result = match cli.command {
        Command::Train(args) => train(args),
        Command::Eval {
            dir,
            episodes,
            device,
        } => eval(&dir, episodes, &device),
        Command::List => {
            list();
            Ok(())
        }
        Command::Reproduce {
            experiments,
            methods,
            seeds,
            jobs,
            population,
            budget,
            out,
            emit_jobs,
            sweeps,
            sets,
            force,
        } => reproduce(ReproduceArgs {
            experiments: &experiments,
            methods: &methods,
            seeds,
            jobs,
            population,
            budget: &budget,
            out: &out,
            emit_jobs: emit_jobs.as_deref(),
            sweeps: &sweeps,
            sets: &sets,
            force,
        }),
        Command::Report {
            dir,
            out,
            resamples,
        } => report(&dir, out.as_deref().unwrap_or(&dir), resamples),
        Command::Plot { dirs, out, metric } => {
            burn_comm_train::tools::plot::plot_runs(&dirs, &out, &metric)
                .map(|()| say!("wrote {}", out.display()))
        }
        Command::Migrate { dir } => migrate(&dir),
        Command::Completions { shell } => {
            let mut cmd = <Cli as clap::CommandFactory>::command();
            clap_complete::generate(shell, &mut cmd, "burn-comm", &mut std::io::stdout());
            Ok(())
        }
        Command::Bench {
            experiments,
            episodes,
            devices,
            iterations,
            warmup,
            units,
            vocab,
            no_training,
            population,
        } => bench(BenchPlan {
            experiments: &experiments,
            episodes: &episodes,
            devices: &devices,
            iterations,
            warmup,
            units,
            vocab,
            training: !no_training,
            population: &population,
        }),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
