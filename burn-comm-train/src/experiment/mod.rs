//! What a run is made of: its resolved configuration ([`config`]), the environments and
//! presets it can name ([`registry`]), the schedules of the unit's σ_G and τ ([`schedule`])
//! and the metrics it records ([`metrics`]). The bottom layer: nothing here imports a trainer;
//! the run directory and loop that train a configuration are [`crate::run`].

pub mod config;
pub mod metrics;
pub mod registry;
pub mod schedule;
