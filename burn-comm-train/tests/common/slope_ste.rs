//! The tests' user's unit, also included by path from the workspace's tests/learning.rs.

use burn::tensor::Tensor;
use burn_comm::{Mode, Unit, UnitParams, reference};

/// A user's unit: straight-through with a sigmoid-slope surrogate, forward H(x), backward
/// σ'(x/τ)/τ. It draws no noise and does not say so (`Unit::noise_kind` is `None`).
#[derive(Debug)]
pub struct SlopeSte;

impl Unit for SlopeSte {
    fn name(&self) -> &str {
        "slope-ste"
    }
    fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
        let hard = reference::heaviside(x.clone());
        match mode {
            Mode::Eval => hard,
            Mode::Train => {
                let soft = burn::tensor::activation::sigmoid(x / p.temperature);
                hard + (soft.clone() - soft.detach())
            }
        }
    }
}
