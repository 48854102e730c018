//! Training vs evaluation mode of a unit.

use serde::{Deserialize, Serialize};

/// Whether a unit runs in training or evaluation mode.
///
/// Passed explicitly to every forward: the paper evaluates with the units in evaluation mode
/// while the rest of the graph may still be differentiated, so the mode is not inferred from
/// whether the device is an autodiff device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Training output (regularized or straight-through), with a surrogate gradient.
    #[default]
    Train,
    /// Evaluation output: a bit, no gradient.
    Eval,
}
