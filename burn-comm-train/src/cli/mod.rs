//! The `burn-comm` command line: one module per command, each testable in process through
//! [`run`]; `src/bin/burn-comm.rs` is [`main`].

use std::path::PathBuf;
use std::process::ExitCode;

use crate::TrainError;
use crate::experiment::registry::Registry;
use clap::{Parser, Subcommand};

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
mod bench;
mod common;
mod report;
mod reproduce;
mod train;

use self::common::*;
use self::train::TrainArgs;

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
        /// full: the presets' iterations (the paper's curves); quick: a tenth of them; double:
        /// twice them (whether the curves still climb).
        #[arg(long, default_value = "full", value_parser = ["full", "quick", "double"])]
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
        /// Run (or emit) the grid although this binary was built from a checkout with
        /// uncommitted changes: its runs record the commit marked `-dirty`, which no one can
        /// check out again, and the report marks them.
        #[arg(long)]
        allow_dirty: bool,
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
    /// Print COMA-DIAL's training diagnostics of the finished runs below each DIR as a Markdown
    /// table, one row per (experiment, method, label): final return, policy entropy, greedy
    /// actions, critic loss, actor learning rate and the critic's Q spread, means over seeds.
    #[command(
        after_help = "Example:\n  burn-comm diagnose results/ablations/speaker-listener-coma-learning-rate"
    )]
    Diagnose {
        /// Results or run directories (run directories anywhere below them).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
    },
    /// Re-run run directories from what they record (configuration, seed, commit, iterations)
    /// and compare every metrics.csv column but the wall time: "identical", or each differing
    /// column's largest difference and the first iteration where the two part. Exit 1 where a
    /// run differs.
    #[command(after_help = "Examples:
  burn-comm verify runs/simple-matrix-st-dru-s0
  burn-comm verify results/runs/simple-matrix/ste/seed-{0,1,2,3,4} --together --iterations 500 --any-commit")]
    Verify {
        /// Finished run directories (config.toml, metrics.csv, summary.json).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Verify the rows up to this iteration only (a multiple of eval_every).
        #[arg(long)]
        iterations: Option<usize>,
        /// Compare although a run's commit is not this binary's.
        #[arg(long)]
        any_commit: bool,
        /// Re-run the directories as the one population they were trained in (train --seeds,
        /// reproduce --population): a member's mean columns are its population's.
        #[arg(long)]
        together: bool,
        /// Backend: cpu (the default CPU one) or a compiled-in backend.
        #[arg(long, default_value = "cpu", value_parser = device_parser())]
        device: String,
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

/// The CLI of the paper's environments and presets: [`main_with`] with [`Registry::paper`].
pub fn main() -> ExitCode {
    main_with(Registry::paper())
}

/// The CLI with `registry`'s environments and presets (yours beside the paper's): parses the
/// process's arguments, runs the command, and turns an error into its message on stderr and its
/// exit code (2 for bad input). A binary of your own is one line:
///
/// ```no_run
/// # use burn_comm_train::experiment::registry::Registry;
/// # fn my_task(_: &burn_comm_train::experiment::registry::EnvTable)
/// #     -> Result<burn_comm_envs::matrix::MatrixGame, burn_comm_train::experiment::registry::EnvTableError> { todo!() }
/// fn main() -> std::process::ExitCode {
///     burn_comm_train::cli::main_with(Registry::paper().env("my-task", my_task))
/// }
/// ```
pub fn main_with(registry: Registry) -> ExitCode {
    // Before anything allocates: each iteration's freed buffers stay for the next one.
    crate::allocator::keep_freed_memory();
    let cli = Cli::parse();
    init_logs();
    match dispatch(cli, &registry) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// Runs the command line `args` (the program's name first) in this process, as `burn-comm`
/// does; a command line that does not parse is clap's message as [`TrainError::Usage`].
pub fn run<I, T>(args: I) -> Result<(), TrainError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    run_with(&Registry::paper(), args)
}

/// [`run`] with `registry`'s environments and presets.
pub fn run_with<I, T>(registry: &Registry, args: I) -> Result<(), TrainError>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version: their text, as the binary prints it.
            say!("{}", e.to_string().trim_end());
            return Ok(());
        }
        Err(e) => return Err(TrainError::Usage(e.to_string())),
    };
    dispatch(cli, registry)
}

fn dispatch(cli: Cli, registry: &Registry) -> Result<(), TrainError> {
    match cli.command {
        Command::Train(args) => train::train(args, registry),
        Command::Eval {
            dir,
            episodes,
            device,
        } => train::eval(&dir, episodes, &device, registry),
        Command::List => {
            train::list(registry);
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
            allow_dirty,
        } => reproduce::reproduce(reproduce::ReproduceArgs {
            registry,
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
            allow_dirty,
        }),
        Command::Report {
            dir,
            out,
            resamples,
        } => report::report(&dir, out.as_deref().unwrap_or(&dir), resamples),
        Command::Plot { dirs, out, metric } => crate::tools::plot::plot_runs(&dirs, &out, &metric)
            .map(|()| say!("wrote {}", out.display())),
        Command::Migrate { dir } => report::migrate(&dir),
        Command::Diagnose { dirs } => report::diagnose(&dirs),
        Command::Verify {
            dirs,
            iterations,
            any_commit,
            together,
            device,
        } => {
            let options = crate::tools::verify::VerifyOptions {
                iterations,
                any_commit,
                together,
            };
            report::verify(&dirs, &options, &device, registry)
        }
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
        } => bench::bench(bench::BenchPlan {
            experiments: &experiments,
            setup: crate::members::Setup {
                registry: registry.clone(),
                unit: None,
            },
            episodes: &episodes,
            devices: &devices,
            iterations,
            warmup,
            units,
            vocab,
            training: !no_training,
            population: &population,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_runs_in_process() {
        run(["burn-comm", "list"]).unwrap();
        run(["burn-comm", "--help"]).unwrap();
    }

    /// `--method rial` trains DIAL's experiments by RIAL (recorded as `[dial] rial`, reported
    /// as `rial`) and is refused, by name, for COMA-DIAL's, with nothing written.
    #[test]
    fn method_rial_trains_a_dial_experiment_and_is_refused_for_coma_dial() {
        let _turn = burn_comm::device::rng_lock();
        let out = std::env::temp_dir().join(format!("cli-rial-{}", std::process::id()));
        let run_dir = out.join("run").display().to_string();
        let train = |experiment: &str| {
            let args = [
                "burn-comm",
                "train",
                "--experiment",
                experiment,
                "--method",
                "rial",
            ];
            let rest = ["--iterations", "2", "--out", &run_dir, "--quiet"];
            run(args.into_iter().chain(rest))
        };
        let e = train("speaker-listener-coma").unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(
            e.to_string().contains("--method") && e.to_string().contains("rial"),
            "{e}"
        );
        assert!(!out.exists(), "nothing written");
        train("simple-matrix").unwrap();
        let config = std::fs::read_to_string(out.join("run/config.toml")).unwrap();
        assert!(config.contains("rial = true"), "{config}");
        let summary = std::fs::read_to_string(out.join("run/summary.json")).unwrap();
        assert!(summary.contains("\"method\": \"rial\""), "{summary}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_command_line_that_does_not_parse_is_bad_input() {
        let e = run(["burn-comm", "train", "--no-such-flag"]).unwrap_err();
        assert!(
            matches!(&e, TrainError::Usage(m) if m.contains("--no-such-flag")),
            "{e}"
        );
        assert_eq!(e.exit_code(), 2);
    }

    #[test]
    fn an_unknown_experiment_is_named_and_nothing_is_written() {
        let out = std::env::temp_dir().join(format!("cli-unknown-{}", std::process::id()));
        let out_arg = out.display().to_string();
        let args = [
            "burn-comm",
            "train",
            "--experiment",
            "no-such",
            "--out",
            &out_arg,
        ];
        let e = run(args).unwrap_err();
        assert!(
            matches!(&e, TrainError::UnknownExperiment(n) if n == "no-such"),
            "{e}"
        );
        assert_eq!(e.exit_code(), 2);
        assert!(!out.exists());
    }

    #[test]
    fn diagnose_names_a_missing_directory() {
        let e = run(["burn-comm", "diagnose", "/no/such/results"]).unwrap_err();
        assert!(e.to_string().contains("/no/such/results"), "{e}");
        assert_eq!(e.exit_code(), 2);
    }
}
