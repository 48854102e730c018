//! Errors of the environments' configurations.

use thiserror::Error;

/// An invalid environment configuration; the message names the field and the value.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EnvError {
    /// Fewer than two agents.
    #[error("n_agents (N) must be at least 2, got {0}")]
    TooFewAgents(usize),
    /// Fewer than two values.
    #[error("n_values (M) must be at least 2, got {0}")]
    TooFewValues(usize),
    /// Too few message bits to tell the values apart.
    #[error("bits = {bits} cannot encode n_values = {n_values} (needs at least {needed})")]
    TooFewBits {
        /// Requested bits.
        bits: usize,
        /// M.
        n_values: usize,
        /// ceil(log2 M).
        needed: usize,
    },
    /// Zero episodes in a batch.
    #[error("a batch needs at least one episode, got 0")]
    NoEpisodes,
    /// Zero listeners in the parallel speaker listener.
    #[error("num_listeners must be at least 1, got 0")]
    NoListeners,
    /// Zero message bits for an MPE scenario.
    #[error("message bits must be at least 1, got 0")]
    NoBits,
}
