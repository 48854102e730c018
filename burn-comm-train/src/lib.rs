//! burn-comm-train: DIAL and COMA-DIAL trainers for burn-comm, the `burn-comm` CLI, experiment
//! presets, metrics and checkpoints.
//!
//! - [`config`]: the run configuration (TOML presets, `--set` overrides, validation);
//! - [`dial`]: DIAL with deep Q-learning, on the matrix games and speaker listener;
//! - [`run`]: the run directory — metrics, checkpoints, resume, summary, protocol;
//! - [`env`]: the batched environment a configuration names;
//! - [`bench`]: the training-step benchmark behind `burn-comm bench`.

pub mod bench;
pub mod config;
pub mod dial;
pub mod env;
pub mod error;
pub mod run;

pub use config::RunConfig;
pub use error::TrainError;
