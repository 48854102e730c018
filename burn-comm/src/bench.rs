//! Timing helpers shared by the units benchmark (`benches/units.rs`) and `burn-comm bench
//! --units`: one forward + backward of a unit, synchronized with its device.

use std::time::Instant;

use burn::tensor::Tensor;

use crate::{Discretizer, Mode, reference};

/// One training-mode forward of `unit` at fixed `noise` (the extension, or the composite
/// [`mod@reference`] with `use_reference`), its backward from the sum of the output, and the input
/// gradient. Ends with `device.sync()`, so an asynchronous backend (wgpu) is timed to the end
/// of its work.
pub fn forward_backward<const D: usize>(
    unit: &Discretizer,
    x: &Tensor<D>,
    noise: &Tensor<D>,
    use_reference: bool,
) -> Tensor<D> {
    let xt = x.clone().require_grad();
    let out = if use_reference {
        reference::forward_with_noise(unit, xt.clone(), noise.clone(), Mode::Train)
    } else {
        unit.forward_with_noise(xt.clone(), noise.clone(), Mode::Train)
    };
    let grads = out.backward();
    let grad = xt.grad(&grads).expect("x requires a gradient");
    x.device().sync().expect("the device runs");
    grad
}

/// [`forward_backward`] with the unit drawing its own noise (as PyTorch's reference does).
pub fn forward_backward_sampling<const D: usize>(unit: &Discretizer, x: &Tensor<D>) -> Tensor<D> {
    let xt = x.clone().require_grad();
    let grads = unit.forward(xt.clone(), Mode::Train).backward();
    let grad = xt.grad(&grads).expect("x requires a gradient");
    x.device().sync().expect("the device runs");
    grad
}

/// Median seconds of `reps` calls of `f`, after `reps / 10` (at least one) untimed calls.
pub fn median_seconds<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    for _ in 0..reps.div_ceil(10).max(1) {
        f();
    }
    let mut v: Vec<f64> = (0..reps.max(1))
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
