//! The presets: one TOML file per experiment of the paper (`presets/*.toml`, compiled into the
//! binary), and the budgets a grid trains them for.

use super::{RunConfig, bad};
use crate::error::TrainError;

/// The experiments that have a preset: the paper's seven, and categorical messages beside them.
pub const PRESETS: [(&str, &str, &str); 8] = [
    (
        "simple-matrix",
        "matrix game N = 3, M = 4, 2 bits (DIAL)",
        include_str!("../../../presets/simple-matrix.toml"),
    ),
    (
        "complex-matrix",
        "matrix game N = 5, M = 256, 8 bits (DIAL)",
        include_str!("../../../presets/complex-matrix.toml"),
    ),
    (
        "complex-matrix-symbols",
        "matrix game N = 5, M = 256, one symbol of K = 256 (DIAL; beyond the paper)",
        include_str!("../../../presets/complex-matrix-symbols.toml"),
    ),
    (
        "error-correction",
        "matrix game N = 10, M = 2, 3 bits, bit flips p = 0.5, k = 1 (DIAL)",
        include_str!("../../../presets/error-correction.toml"),
    ),
    (
        "speaker-listener-dial",
        "MPE speaker listener, 2 bits, 25 steps (DIAL)",
        include_str!("../../../presets/speaker-listener-dial.toml"),
    ),
    (
        "speaker-listener-coma",
        "MPE speaker listener, 2 bits, 25 steps (COMA-DIAL)",
        include_str!("../../../presets/speaker-listener-coma.toml"),
    ),
    (
        "simple-reference-coma",
        "MPE simple reference, 2 bits each way, 25 steps (COMA-DIAL)",
        include_str!("../../../presets/simple-reference-coma.toml"),
    ),
    (
        "parallel-speaker-listener-coma",
        "parallel speaker listener, 2 listeners, 2 bits, 25 steps (COMA-DIAL)",
        include_str!("../../../presets/parallel-speaker-listener-coma.toml"),
    ),
];

/// How long the runs of a grid train, relative to their preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// The presets' iterations: the paper's curves.
    Full,
    /// A tenth of each preset's iterations (at least one evaluation period), for a first look.
    Quick,
    /// Twice each preset's iterations: whether the curves still climb at the presets' budget.
    Double,
}

impl Budget {
    /// The budget's name, as `--budget` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Budget::Full => "full",
            Budget::Quick => "quick",
            Budget::Double => "double",
        }
    }

    /// The iterations of `preset` under this budget.
    pub fn iterations(self, preset: &RunConfig) -> usize {
        match self {
            Budget::Full => preset.iterations,
            Budget::Quick => (preset.iterations / 10).max(preset.eval_every),
            Budget::Double => 2 * preset.iterations,
        }
    }

    /// The budget a run of `config` was trained with: `full`, `quick` or `double` when its
    /// experiment is a preset and its iterations are that budget's, `custom` otherwise.
    pub fn name_of(config: &RunConfig) -> String {
        let Ok(preset) = RunConfig::preset(&config.experiment) else {
            return "custom".into();
        };
        [Budget::Full, Budget::Quick, Budget::Double]
            .into_iter()
            .find(|b| b.iterations(&preset) == config.iterations)
            .map_or_else(|| "custom".into(), |b| b.name().into())
    }
}

impl std::str::FromStr for Budget {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self, TrainError> {
        match s {
            "full" => Ok(Budget::Full),
            "quick" => Ok(Budget::Quick),
            "double" => Ok(Budget::Double),
            other => Err(bad("--budget", "full, quick or double", other)),
        }
    }
}

impl RunConfig {
    /// The preset `name`, with `method` and `seed` set.
    pub fn preset(name: &str) -> Result<Self, TrainError> {
        let (_, _, text) = PRESETS
            .iter()
            .find(|(n, _, _)| *n == name)
            .ok_or_else(|| TrainError::UnknownExperiment(name.to_string()))?;
        Self::read(text, super::Source::Preset(name.to_string()), &[])
    }
}
