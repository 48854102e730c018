//! An experiment: its resolved configuration ([`config`]), the batched environment it names
//! ([`mod@env`]), the schedules of the unit's σ_G and τ ([`schedule`]), and the run directory
//! that trains it and records what it did ([`run`], [`metrics`]).

pub mod config;
pub mod env;
pub mod metrics;
pub mod run;
pub mod schedule;
