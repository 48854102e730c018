//! The five discretization methods compared by the paper.

use core::fmt;
use core::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::{ConfigError, Mode};

/// A discretization method (the paper's Table "Differences between the discretization methods").
///
/// Serialized, parsed and displayed as `"dru"`, `"ste"`, `"gs"`, `"st-dru"`, `"st-gs"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Discretize/Regularize Unit of DIAL: train σ(x + n), eval H(x).
    Dru,
    /// Straight-through estimator: H(x), identity backward.
    Ste,
    /// Gumbel-Softmax: train σ((x + L)/τ), eval H(x + L).
    Gs,
    /// Straight-through DRU (the paper's unit): train forward H(x + n), backward σ'(x + n).
    StDru,
    /// Straight-through Gumbel-Softmax: train forward H(x + L), backward σ'((x + L)/τ)/τ.
    StGs,
}

impl Method {
    /// All five methods, in the paper's table order.
    pub const ALL: [Method; 5] = [
        Method::Ste,
        Method::Dru,
        Method::Gs,
        Method::StDru,
        Method::StGs,
    ];

    /// The method's name as accepted by [`FromStr`] and written by serde.
    pub fn name(self) -> &'static str {
        match self {
            Method::Dru => "dru",
            Method::Ste => "ste",
            Method::Gs => "gs",
            Method::StDru => "st-dru",
            Method::StGs => "st-gs",
        }
    }

    /// Whether the training output is a bit (0 or 1) rather than a value in (0, 1).
    pub fn is_binary_in_training(self) -> bool {
        matches!(self, Method::Ste | Method::StDru | Method::StGs)
    }

    /// Which noise the unit draws in training: Gaussian N(0, σ_G²), logistic, or none.
    pub fn noise_kind(self) -> NoiseKind {
        match self {
            Method::Ste => NoiseKind::None,
            Method::Dru | Method::StDru => NoiseKind::Gaussian,
            Method::Gs | Method::StGs => NoiseKind::Logistic,
        }
    }

    /// The noise the binary unit takes in `mode`: its training noise, and in evaluation the
    /// logistic noise of GS / ST-GS where `gs_eval_noise` keeps it (none otherwise).
    pub fn noise_kind_in(self, mode: Mode, gs_eval_noise: bool) -> NoiseKind {
        match (mode, self.noise_kind()) {
            (Mode::Train, kind) => kind,
            (Mode::Eval, NoiseKind::Logistic) if gs_eval_noise => NoiseKind::Logistic,
            (Mode::Eval, _) => NoiseKind::None,
        }
    }

    /// [`Method::noise_kind_in`] for K-symbol messages: per-category Gumbel noise where the
    /// binary unit takes logistic noise.
    pub fn categorical_noise_kind_in(self, mode: Mode, gs_eval_noise: bool) -> NoiseKind {
        match self.noise_kind_in(mode, gs_eval_noise) {
            NoiseKind::Logistic => NoiseKind::Gumbel,
            kind => kind,
        }
    }
}

/// A unit's parameters at the current iteration: the configured σ_G and τ (after their
/// schedules) and whether GS-like units keep their noise in evaluation. A custom unit reads
/// what it needs and ignores the rest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnitParams {
    /// σ_G, the noise standard deviation (`unit.noise_std`).
    pub noise_std: f64,
    /// τ, the temperature (`unit.temperature`).
    pub temperature: f64,
    /// Whether noise is kept in evaluation (`unit.gs_eval_noise`).
    pub gs_eval_noise: bool,
}

/// The noise a unit adds to its input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoiseKind {
    /// No noise (STE).
    None,
    /// n ~ N(0, σ_G²) (DRU, ST-DRU).
    Gaussian,
    /// L = g₁ − g₂ ~ Logistic(0, 1), the difference of two Gumbel(0, 1) draws (GS, ST-GS).
    Logistic,
    /// g ~ Gumbel(0, 1) per category (categorical GS, ST-GS).
    Gumbel,
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = ConfigError;

    /// Parses `dru`, `ste`, `gs`, `st-dru`, `st-gs` (case-insensitive; `_` for `-` accepted).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let norm = s.trim().to_ascii_lowercase().replace('_', "-");
        Method::ALL
            .into_iter()
            .find(|m| m.name() == norm)
            .ok_or_else(|| ConfigError::UnknownMethod(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_from_str_display_and_serde() {
        for m in Method::ALL {
            assert_eq!(m.to_string().parse::<Method>().unwrap(), m);
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{}\"", m.name()));
            assert_eq!(serde_json::from_str::<Method>(&json).unwrap(), m);
        }
        assert_eq!("ST_DRU".parse::<Method>().unwrap(), Method::StDru);
    }

    #[test]
    fn unknown_method_error_names_the_value_and_the_choices() {
        let err = "st-ste".parse::<Method>().unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown discretization method `st-ste` (expected one of: dru, ste, gs, st-dru, st-gs)"
        );
    }
}
