//! burn-comm-train: DIAL and COMA-DIAL trainers for burn-comm, the `burn-comm` CLI, experiment
//! presets, metrics and checkpoints.
//!
//! - [`config`]: the run configuration (TOML presets, `--set` overrides, validation);
//! - [`dial`]: DIAL with deep Q-learning, on the matrix games and speaker listener;
//! - [`coma_dial`]: COMA-DIAL, a counterfactual critic with DIAL communication (MPE);
//! - [`trainer`]: what the run loop drives, and the choice between the two;
//! - [`run`]: the run directory — metrics, checkpoints, resume, summary, protocol;
//! - [`env`]: the batched environment a configuration names;
//! - [`wiring`]: roles, message routing and delivery, random streams, evaluation statistics;
//! - [`reproduce`], [`report`]: the paper's grid of runs, and its table and figures;
//! - [`response`]: the units' response histograms (the paper's Figures DRU_response …);
//! - [`bench`]: the training-step benchmark behind `burn-comm bench`.

pub mod bench;
pub mod coma_dial;
pub mod config;
pub mod dial;
pub mod env;
pub mod error;
pub mod report;
pub mod reproduce;
pub mod response;
pub mod run;
pub mod trainer;
pub mod wiring;

pub use config::RunConfig;
pub use error::TrainError;
