//! Errors of the trainers and the CLI. Every message names the bad value. Bad input — a value
//! out of range, an unknown name, a malformed or unreadable file, a missing checkpoint — is
//! found before anything is written, and the CLI exits with code 2; a failure while running — a
//! file that cannot be written, a run of a grid that failed — exits with code 1
//! ([`TrainError::exit_code`]).

use burn_comm::ConfigError;
use burn_comm_envs::EnvError;
use thiserror::Error;

/// What went wrong, in words that name the value.
#[derive(Debug, Error)]
pub enum TrainError {
    /// The environment's configuration.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The unit's, the channel's or the backend's configuration.
    #[error(transparent)]
    Comm(#[from] ConfigError),
    /// A trainer value out of range.
    #[error("{field} must be {expected}, got {value}")]
    Value {
        /// The field (dotted TOML key).
        field: String,
        /// What was expected.
        expected: String,
        /// What came in.
        value: String,
    },
    /// An `[env] kind` that no registered environment has.
    #[error(
        "env.kind: unknown environment `{kind}`{}; registered: {registered}",
        closest_of(closest)
    )]
    UnknownEnv {
        /// The kind asked for.
        kind: String,
        /// The closest registered names.
        closest: Vec<String>,
        /// Every registered name, comma-separated.
        registered: String,
    },
    /// A registered environment's constructor refused its `[env]` table.
    #[error("environment `{kind}`: {message}")]
    EnvTable {
        /// The environment.
        kind: String,
        /// The key refused (without `env.`), where the refusal names one.
        key: Option<String>,
        /// The constructor's message.
        message: String,
    },
    /// A configuration's value that cannot be read as its key's type (or a key missing or
    /// unknown): `KEY = VALUE (from ORIGIN): PROBLEM`.
    #[error(
        "{key}{} (from {origin}): {problem}",
        value.as_ref().map(|v| format!(" = {v}")).unwrap_or_default()
    )]
    Config {
        /// The dotted key (`unit.noise_std`).
        key: String,
        /// Its value as written, where it has one.
        value: Option<String>,
        /// Where it came from: `--set KEY=VALUE`, `FILE:LINE:COLUMN`, or `preset NAME, line L`.
        origin: String,
        /// What is wrong: what is expected, or `missing`.
        problem: String,
    },
    /// An error about one of a configuration's keys, with the key (where the error's own words
    /// do not start with it) and where its value came from.
    #[error("{}{error} (from {origin})", keyed(key, error))]
    Located {
        /// The dotted key.
        key: String,
        /// `--set KEY=VALUE`, `FILE:LINE:COLUMN`, or `preset NAME, line L`.
        origin: String,
        /// The error.
        error: Box<TrainError>,
    },
    /// A registered environment that breaks its contract (`check_env`'s problems).
    #[error(
        "environment `{kind}` breaks the environment contract (burn_comm_envs::check_env): {}",
        problems.join("; ")
    )]
    EnvContract {
        /// The environment.
        kind: String,
        /// Each problem, starting with the check that found it.
        problems: Vec<String>,
    },
    /// No preset of that name.
    #[error("unknown experiment `{0}` (run `burn-comm list` for the experiments)")]
    UnknownExperiment(String),
    /// A `--set` (or `--sweep`) that does not apply: the argument as typed (`--set KEY=VALUE`),
    /// and why.
    #[error("{0}: {1}")]
    BadSet(String, String),
    /// A TOML or JSON file that does not parse or does not fit the schema.
    #[error("{0}: {1}")]
    Malformed(String, String),
    /// A file that cannot be written (or a directory that cannot be made): a failure while
    /// running.
    #[error("{0}: {1}")]
    Io(String, String),
    /// An input file or directory that cannot be read.
    #[error("{0}: cannot read: {1}")]
    Read(String, String),
    /// A run (of a grid) that failed.
    #[error("{0}")]
    RunFailed(String),
    /// A run directory without a usable checkpoint.
    #[error("{0}: {1}")]
    Checkpoint(String, String),
    /// `--out` already holds files.
    #[error(
        "{0} already exists and is not empty; pass --resume {0} to continue it or --force to start over"
    )]
    OutExists(String),
    /// The experiment's environment or topology is not supported by this trainer.
    #[error("{0}")]
    Unsupported(String),
    /// `reproduce` from a binary built with uncommitted changes, without `--allow-dirty`.
    #[error(
        "this burn-comm was built from a checkout with uncommitted changes (commit {0}), so its runs \
         could not be traced to a commit; commit them and rebuild, or pass --allow-dirty (the report \
         marks such runs)"
    )]
    DirtyBuild(String),
    /// A command line that does not parse (clap's message, with the usage).
    #[error("{0}")]
    Usage(String),
}

impl TrainError {
    /// The CLI's exit code: 1 for a failure while running (`Io`, `RunFailed`), 2 for bad input
    /// (everything else).
    pub fn exit_code(&self) -> u8 {
        match self {
            TrainError::Io(..) | TrainError::RunFailed(..) => 1,
            _ => 2,
        }
    }
}

/// `KEY: ` where `error`'s message does not name `key`.
fn keyed(key: &str, error: &TrainError) -> String {
    match error.to_string().contains(key) {
        true => String::new(),
        false => format!("{key}: "),
    }
}

/// ` (did you mean `a` or `b`?)` for the closest names, or nothing.
fn closest_of(closest: &[String]) -> String {
    match closest {
        [] => String::new(),
        names => format!(
            " (did you mean {}?)",
            names
                .iter()
                .map(|n| format!("`{n}`"))
                .collect::<Vec<_>>()
                .join(" or ")
        ),
    }
}

/// `Io` (a write that failed) from a path and an I/O error.
pub(crate) fn io_err(path: &std::path::Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io(path.display().to_string(), e.to_string())
}

/// `Read` (an input that cannot be read) from a path and an I/O error.
pub(crate) fn read_err(path: &std::path::Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Read(path.display().to_string(), e.to_string())
}
