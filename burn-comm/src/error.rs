//! Errors of burn-comm's configurations.

use thiserror::Error;

/// An invalid configuration value; the message names the field and the value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// σ_G must be finite and ≥ 0.
    #[error("noise_std (σ_G) must be a finite number ≥ 0, got {0}")]
    NoiseStd(f64),
    /// τ must be finite and > 0.
    #[error("temperature (τ) must be a finite number > 0, got {0}")]
    Temperature(f64),
    /// The bit-flip probability must lie in [0, 1].
    #[error("error_prob (p) must be in [0, 1], got {0}")]
    ErrorProb(f64),
    /// More flips than bits in a message.
    #[error("flips (k) = {flips} exceeds the message size of {bits} bits")]
    TooManyFlips {
        /// Requested flips per corrupted message.
        flips: usize,
        /// Bits per message.
        bits: usize,
    },
    /// A method name that is not one of the five.
    #[error("unknown discretization method `{0}` (expected one of: dru, ste, gs, st-dru, st-gs)")]
    UnknownMethod(String),
    /// A backend name that is not known.
    #[error("unknown backend `{0}` (expected one of: flex, ndarray, wgpu)")]
    UnknownBackend(String),
    /// A backend that was not compiled in.
    #[error("backend `{0}` is not compiled in: rebuild with `--features {0}`")]
    BackendNotCompiled(String),
}
