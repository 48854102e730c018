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
        reference::forward_with_noise(
            unit.method(),
            &unit.params(),
            xt.clone(),
            noise.clone(),
            Mode::Train,
        )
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

/// [`forward_backward`] for categorical messages ([`Discretizer::forward_categorical_with_noise`],
/// or [`reference::forward_categorical_with_noise`] with `use_reference`), over the last
/// dimension.
pub fn forward_backward_categorical<const D: usize>(
    unit: &Discretizer,
    logits: &Tensor<D>,
    noise: &Tensor<D>,
    use_reference: bool,
) -> Tensor<D> {
    let xt = logits.clone().require_grad();
    let out = if use_reference {
        reference::forward_categorical_with_noise(
            unit.method(),
            &unit.params(),
            xt.clone(),
            noise.clone(),
            Mode::Train,
        )
    } else {
        unit.forward_categorical_with_noise(xt.clone(), noise.clone(), Mode::Train)
    };
    let grads = out.backward();
    let grad = xt.grad(&grads).expect("logits require a gradient");
    logits.device().sync().expect("the device runs");
    grad
}

/// [`forward_backward_categorical`] with the unit drawing its own noise, as PyTorch's
/// `F.gumbel_softmax` does.
pub fn forward_backward_categorical_sampling<const D: usize>(
    unit: &Discretizer,
    logits: &Tensor<D>,
) -> Tensor<D> {
    let xt = logits.clone().require_grad();
    let grads = unit.forward_categorical(xt.clone(), Mode::Train).backward();
    let grad = xt.grad(&grads).expect("logits require a gradient");
    logits.device().sync().expect("the device runs");
    grad
}

/// Brings the process's allocator to the steady state of a long run before anything is timed:
/// allocates, touches and frees one 16 MiB block.
///
/// With glibc's malloc, freeing a block that was mapped with mmap raises the dynamic mmap
/// threshold to its size (at most 32 MiB on 64-bit) and the trim threshold to twice that, so
/// later buffers up to that size come from the heap and are reused; before, every tensor buffer
/// above 128 KiB is mapped afresh and page-faulted on first touch (1 000 faults per 4 MB buffer,
/// several buffers per call). A timing taken before that is the allocator's cold start, not the
/// unit's cost: measured in one sitting on flex, ST-DRU forward + backward on 10⁶ elements took
/// 4.7 ms in `burn-comm bench --units` without this and 2.1 ms with it (or with
/// `MALLOC_MMAP_THRESHOLD_` and `MALLOC_TRIM_THRESHOLD_` raised), the 2.0 ms of `cargo bench`,
/// whose memory-bandwidth probe had freed two 16 MiB buffers first. Both benchmarks call this.
pub fn settle_allocator() {
    let block = vec![1u8; 16 << 20];
    std::hint::black_box(&block);
    drop(block);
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
