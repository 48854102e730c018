//! Communication metrics.

use burn::tensor::Tensor;

/// The paper's communication amplitude: the mean absolute value of the unit's input x
/// (the C-Net output), mean |x| over all elements.
///
/// # Shapes
/// - `x`: any shape; output: `[1]`
pub fn comm_amplitude<const D: usize>(x: Tensor<D>) -> Tensor<1> {
    x.abs().mean()
}
