//! A discretization unit of your own, trained by the library's trainers without forking it.

use core::fmt;

use burn::tensor::Tensor;

use crate::Mode;

/// The unit's parameters at the current iteration: the configured σ_G and τ (after their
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

/// A discretization unit defined outside burn-comm: a train and an eval forward built from
/// tensor ops (or a custom backward of your own backend extension). Hand it to
/// [`Discretizer::with_unit`](crate::Discretizer::with_unit), or to the trainers
/// (`Dial::with_unit`, `ComaDial::with_unit` in burn-comm-train); the report shows it by
/// [`Unit::name`].
///
/// ```
/// use burn::tensor::Tensor;
/// use burn_comm::{Mode, Unit, UnitParams, reference};
///
/// /// Straight-through with a sigmoid-slope surrogate: forward H(x), backward σ'(x/τ)/τ.
/// #[derive(Debug)]
/// struct SlopeSte;
///
/// impl Unit for SlopeSte {
///     fn name(&self) -> &str {
///         "slope-ste"
///     }
///     fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
///         let hard = reference::heaviside(x.clone());
///         match mode {
///             Mode::Eval => hard,
///             Mode::Train => {
///                 let soft = burn::tensor::activation::sigmoid(x / p.temperature);
///                 hard + (soft.clone() - soft.detach())
///             }
///         }
///     }
/// }
/// ```
pub trait Unit: fmt::Debug + Send + Sync {
    /// The unit's name in configs, metrics and reports (kebab-case; not one of the five).
    fn name(&self) -> &str;

    /// Message bits from C-Net outputs, elementwise.
    ///
    /// # Shapes
    /// - `x`: `[rows, bits]`; output: the same shape.
    fn forward(&self, x: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2>;

    /// Whether the unit has a categorical form ([`Unit::forward_categorical`]).
    fn categorical(&self) -> bool {
        false
    }

    /// One-hot (or relaxed) symbols from logits over the last dimension (K categories).
    /// Only called where [`Unit::categorical`] is true.
    ///
    /// # Shapes
    /// - `logits`: `[rows, K]`; output: the same shape.
    fn forward_categorical(&self, logits: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2> {
        let _ = (logits, mode, params);
        unreachable!("unit `{}` has no categorical form", self.name())
    }
}
