//! An experiment: its resolved configuration ([`config`]), the batched environment it names
//! ([`mod@env`]), and the run directory that trains it and records what it did ([`run`],
//! [`metrics`]).

pub mod config;
pub mod env;
pub mod metrics;
pub mod run;
