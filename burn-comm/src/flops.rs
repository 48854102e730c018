//! The networks' matrix-product FLOPs, counted as they run: what a benchmark divides by its time
//! for GFLOP/s (`burn-comm bench`).
//!
//! Every product x W of an [`Mlp`](crate::agents::Mlp), a [`PopulationMlp`](crate::population::PopulationMlp),
//! a [`PopulationLinear`](crate::population::PopulationLinear) or a recurrent A-Net's GRU gates
//! (six per layer: each gate's input and hidden transform; [`crate::population::PopulationGru`]
//! alike), for x of R rows (all members'
//! rows in a population) and W of `d_in × d_out`, adds
//!
//! - 2 R d_in d_out for the forward pass, and, where the autodiff graph tracks it, the products
//!   its backward pass computes:
//! - 2 R d_in d_out for ∂L/∂W when W is in the graph (`Tensor::is_tracked`: a parameter
//!   with a gradient), and
//! - 2 R d_in d_out for ∂L/∂x when x is in the graph (a hidden layer's input, or a first layer
//!   that reads messages).
//!
//! So a tracked hidden layer counts 6 R d_in d_out, the usual "forward + 2× backward". Not
//! counted: bias additions, activations, the one-hot rows looked up in place of a product
//! (`forward_one_hot`), the GRU's gate arithmetic, and the backward pass of a tracked product
//! whose output never reaches the loss that is backpropagated. One counter per process, for all
//! threads (relaxed atomics: it orders nothing). Tested in `tests/flops.rs`, a process of its own.

use std::sync::atomic::{AtomicU64, Ordering};

static MATMUL_FLOPS: AtomicU64 = AtomicU64::new(0);

/// The matrix-product FLOPs counted since the process started or the last
/// [`reset_matmul_flops`].
pub fn matmul_flops() -> u64 {
    MATMUL_FLOPS.load(Ordering::Relaxed)
}

/// Sets the count back to zero.
pub fn reset_matmul_flops() {
    MATMUL_FLOPS.store(0, Ordering::Relaxed);
}

/// Counts one product of `rows` rows of `d_in` by a `d_in × d_out` matrix; see the module's
/// documentation.
pub(crate) fn count_product(
    rows: usize,
    d_in: usize,
    d_out: usize,
    input_tracked: bool,
    weight_tracked: bool,
) {
    let one = 2 * (rows * d_in * d_out) as u64;
    let passes = 1 + u64::from(input_tracked) + u64::from(weight_tracked);
    MATMUL_FLOPS.fetch_add(one * passes, Ordering::Relaxed);
}

/// [`count_product`] for `x` `[.., rows, d_in]` (every leading dimension's rows) times `w`
/// `[.., d_in, d_out]`.
pub(crate) fn count<const D: usize, const E: usize>(
    x: &burn::tensor::Tensor<D>,
    w: &burn::tensor::Tensor<E>,
) {
    let xd = x.dims();
    let wd = w.dims();
    let rows = xd[..D - 1].iter().product::<usize>();
    count_product(rows, wd[E - 2], wd[E - 1], x.is_tracked(), w.is_tracked());
}
