//! Errors of the trainers and the CLI. Every message names the bad value; all of them are the
//! user's to fix, and the CLI exits with code 2 on each.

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
    /// No preset of that name.
    #[error("unknown experiment `{0}` (run `burn-comm list` for the experiments)")]
    UnknownExperiment(String),
    /// A `--set` that does not apply.
    #[error("--set {0}: {1}")]
    BadSet(String, String),
    /// A TOML or JSON file that does not parse or does not fit the schema.
    #[error("{0}: {1}")]
    Malformed(String, String),
    /// A file that cannot be read or written.
    #[error("{0}: {1}")]
    Io(String, String),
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
}

/// `Io` from a path and an I/O error.
pub(crate) fn io_err(path: &std::path::Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io(path.display().to_string(), e.to_string())
}
