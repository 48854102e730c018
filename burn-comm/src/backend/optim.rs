//! Adam's step as one pass over each parameter buffer: the backend extension [`OptimBackend`],
//! with a single-pass kernel on Flex that writes the new moments and parameters into the
//! buffers of the old moments and the gradient (where it holds them alone), and the same ops
//! composed from Burn's primitives elsewhere ([`adam_step_composite`], which the tests compare
//! it with).
//!
//! For every element of a `[P, n]` parameter θ, its gradient g and Adam's moments m, v, with
//! member p's bias-corrected factor f_p = √(1 − β₂ᵗ) / (1 − β₁ᵗ), ε̂_p = ε √(1 − β₂ᵗ) and
//! learning rate α_p:
//!
//! m ← β₁ m + (1 − β₁) g,  v ← β₂ v + (1 − β₂) g²,  θ ← θ − α_p · (f_p m) / (√v + ε̂_p)
//!
//! (m = (1 − β₁) g and v = (1 − β₂) g² at the first step). Each is computed in f32 with the
//! operations, and the roundings, of the tensor ops Burn's Adam applies one after another, so
//! the kernel's results are those of the composite bit for bit (tested); what it saves is a
//! dozen passes over memory. It allocates nothing: Flex's own elementwise ops also reuse a
//! buffer they hold alone, and a kernel that allocated its three outputs was slower than them
//! (BENCHMARKS.md).
#![allow(deprecated)] // the `NdArray` selector names Burn's deprecated NdArray backend

use burn::backend::{Backend, Dispatch, TensorMetadata, backend_extension, tensor::FloatTensor};
use burn::tensor::Tensor;

/// Burn backend extension that runs an optimizer's elementwise step in one pass.
#[backend_extension(
    Autodiff,
    Flex: cfg(feature = "flex"),
    NdArray: cfg(feature = "ndarray"),
    Cube: cfg(any(feature = "wgpu", feature = "cuda"))
)]
pub trait OptimBackend: Backend {
    /// One Adam step of `param` (`[P, n]`) with the gradient `grad` and the moments
    /// `moment_1`, `moment_2` (`[P, n]`; zeros of the shape before the first step, with
    /// `first`); `columns` is `[P, 3]`: per member f_p, ε̂_p, α_p. Returns the new parameter and
    /// moments.
    #[allow(clippy::too_many_arguments)] // the step's inputs, as the tensor ops take them
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        columns: FloatTensor<Self>,
        beta_1: f32,
        beta_2: f32,
        first: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composite::<Self>(
            param, grad, moment_1, moment_2, columns, beta_1, beta_2, first,
        )
    }
}

/// The step in Burn's primitive ops, in the order Burn's Adam applies them.
#[allow(clippy::too_many_arguments)]
fn composite<B: Backend>(
    param: FloatTensor<B>,
    grad: FloatTensor<B>,
    moment_1: FloatTensor<B>,
    moment_2: FloatTensor<B>,
    columns: FloatTensor<B>,
    beta_1: f32,
    beta_2: f32,
    first: bool,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let p = param.shape().dims::<2>()[0];
    let column = |c: usize| B::float_slice(columns.clone(), &[(0..p).into(), (c..c + 1).into()]);
    let new_1 = B::float_mul_scalar(grad.clone(), (1.0 - beta_1).into());
    let square = B::float_mul(grad.clone(), grad);
    let new_2 = B::float_mul_scalar(square, (1.0 - beta_2).into());
    let (m, v) = if first {
        (new_1, new_2)
    } else {
        (
            B::float_add(B::float_mul_scalar(moment_1, beta_1.into()), new_1),
            B::float_add(B::float_mul_scalar(moment_2, beta_2.into()), new_2),
        )
    };
    let denominator = B::float_add(B::float_sqrt(v.clone()), column(1));
    let direction = B::float_div(B::float_mul(m.clone(), column(0)), denominator);
    let updated = B::float_sub(param, B::float_mul(direction, column(2)));
    (updated, m, v)
}

/// The single-pass kernel: after the step, `m`, `v` hold the new moments and `grad` the new
/// parameters (`param` is read only).
///
/// # Shapes
/// - `param`, `grad`, `m`, `v`: `P · n` row-major; `columns`: `P · 3`
#[cfg_attr(not(feature = "flex"), allow(dead_code))] // the kernel runs on Flex's buffers
pub(crate) fn adam_kernel(
    param: &[f32],
    grad: &mut [f32],
    (m, v): (&mut [f32], &mut [f32]),
    columns: &[f32],
    (beta_1, beta_2): (f32, f32),
) {
    let (one_minus_1, one_minus_2) = (1.0 - beta_1, 1.0 - beta_2);
    let n = param.len() / (columns.len() / 3);
    for (row, c) in columns.chunks(3).enumerate() {
        let (factor, eps, lr) = (c[0], c[1], c[2]);
        let span = row * n..(row + 1) * n;
        let rows = param[span.clone()].iter().zip(&mut grad[span.clone()]);
        for ((theta, g), (m, v)) in rows.zip(m[span.clone()].iter_mut().zip(&mut v[span])) {
            *m = *m * beta_1 + *g * one_minus_1;
            *v = *v * beta_2 + (*g * *g) * one_minus_2;
            let direction = (*m * factor) / (v.sqrt() + eps);
            *g = theta - direction * lr;
        }
    }
}

/// Flex's [`OptimBackend::adam_step`] after the first step: the kernel in the buffers of the
/// gradient and the moments where they are f32, contiguous and held alone; otherwise (and at
/// the first step) the composite.
#[cfg(feature = "flex")]
mod flex_kernel {
    use burn::backend::flex::{Flex, FlexTensor};
    use burn::backend::{TensorMetadata, tensor::FloatTensor};
    use burn::tensor::DType;

    use super::{OptimBackend, adam_kernel, composite};

    fn plain(t: &FlexTensor) -> bool {
        t.dtype() == DType::F32 && t.layout().is_contiguous() && t.layout().start_offset() == 0
    }

    /// `t`'s f32 elements, mutably, where `t` holds its buffer alone, contiguously from 0.
    fn own(t: &mut FlexTensor) -> Option<&mut [f32]> {
        let n = t.shape().num_elements();
        if !plain(t) {
            return None;
        }
        t.try_storage_mut::<f32>()?.get_mut(..n)
    }

    impl OptimBackend for Flex {
        fn adam_step(
            param: FloatTensor<Self>,
            mut grad: FloatTensor<Self>,
            mut moment_1: FloatTensor<Self>,
            mut moment_2: FloatTensor<Self>,
            columns: FloatTensor<Self>,
            beta_1: f32,
            beta_2: f32,
            first: bool,
        ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
            let readable = !first && plain(&param) && plain(&columns);
            let done = readable && {
                let (p, c) = (param.as_slice::<f32>(), columns.as_slice::<f32>());
                match (p, c, own(&mut grad), own(&mut moment_1), own(&mut moment_2)) {
                    (Some(p), Some(c), Some(g), Some(m), Some(v)) => {
                        adam_kernel(p, g, (m, v), c, (beta_1, beta_2));
                        true
                    }
                    _ => false,
                }
            };
            if done {
                return (grad, moment_1, moment_2);
            }
            composite::<Self>(
                param, grad, moment_1, moment_2, columns, beta_1, beta_2, first,
            )
        }
    }
}

#[cfg(feature = "ndarray")]
impl OptimBackend for burn::backend::ndarray::NdArray {}
#[cfg(any(feature = "wgpu", feature = "cuda"))]
impl OptimBackend for burn::backend::Cube {}
impl<B: OptimBackend, C: burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy>
    OptimBackend for burn::backend::autodiff::Autodiff<B, C>
{
}

/// Adam's step of `[P, n]` parameters (see the module's equations): the single-pass kernel on
/// Flex, [`adam_step_composite`] on any other device (and where [`super::force_composite`] is
/// on). `moments` is None before the first step; `columns` is
/// `[P, 3]`: per member f_p, ε̂_p, α_p. Returns the new parameters and moments (no autodiff:
/// pass inner tensors).
///
/// # Shapes
/// - `param`, `grad`, the moments and the outputs: `[P, n]`; `columns`: `[P, 3]`
pub fn adam_step(
    param: Tensor<2>,
    grad: Tensor<2>,
    moments: Option<(Tensor<2>, Tensor<2>)>,
    columns: Tensor<2>,
    (beta_1, beta_2): (f32, f32),
) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let device = param.device();
    if super::unit_path(&device) != super::UnitPath::Fused || !crate::device::is_cpu(&device) {
        return adam_step_composite(param, grad, moments, columns, (beta_1, beta_2));
    }
    let first = moments.is_none();
    let (m, v) = moments.unwrap_or_else(|| (grad.clone(), grad.clone()));
    let (out, m, v) = Dispatch::adam_step(
        param.into_dispatch(),
        grad.into_dispatch(),
        m.into_dispatch(),
        v.into_dispatch(),
        columns.into_dispatch(),
        beta_1,
        beta_2,
        first,
    );
    (
        Tensor::from_dispatch(out),
        Tensor::from_dispatch(m),
        Tensor::from_dispatch(v),
    )
}

/// [`adam_step`] in plain tensor ops, in the order Burn's Adam applies them: the reference the
/// kernel is tested against, and the path of every device without it.
///
/// # Shapes
/// - as [`adam_step`]
pub fn adam_step_composite(
    param: Tensor<2>,
    grad: Tensor<2>,
    moments: Option<(Tensor<2>, Tensor<2>)>,
    columns: Tensor<2>,
    (beta_1, beta_2): (f32, f32),
) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let new_1 = grad.clone().mul_scalar(1.0 - beta_1);
    let new_2 = grad.square().mul_scalar(1.0 - beta_2);
    let (m, v) = match moments {
        Some((m, v)) => (
            m.mul_scalar(beta_1).add(new_1),
            v.mul_scalar(beta_2).add(new_2),
        ),
        None => (new_1, new_2),
    };
    let p = columns.dims()[0];
    let column = |c: usize| columns.clone().slice([0..p, c..c + 1]);
    let direction = m
        .clone()
        .mul(column(0))
        .div(v.clone().sqrt().add(column(1)));
    (param - direction.mul(column(2)), m, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    fn bits(t: Tensor<2>) -> Vec<u32> {
        let v = t.into_data().try_into_vec_as::<f32>().unwrap();
        v.into_iter().map(f32::to_bits).collect()
    }

    /// Host data of a `[3, 257]` step: θ, g, m, v (v ≥ 0) and the `[3, 3]` constants.
    fn step_data() -> (Vec<Vec<f32>>, Vec<f32>) {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut normal = |abs: bool| -> Vec<f32> {
            (0..3 * 257)
                .map(|_| {
                    // xorshift64*: values in (−1, 1)
                    state ^= state >> 12;
                    state ^= state << 25;
                    state ^= state >> 27;
                    let u = (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32
                        / (1u64 << 24) as f32;
                    let x = 2.0 * u - 1.0;
                    if abs { x.abs() } else { x }
                })
                .collect()
        };
        let data = vec![normal(false), normal(false), normal(false), normal(true)];
        let columns = vec![0.9, 1e-8, 1e-3, 1.3, 2e-8, 0.0, 3.1, 1e-7, 5e-4];
        (data, columns)
    }

    fn steps_equal_on(device: burn::tensor::Device) {
        let (data, columns) = step_data();
        // Fresh tensors each time: the kernel works in buffers its inputs hold alone.
        let t = |v: &[f32], dims: [usize; 2]| {
            Tensor::<2>::from_data(TensorData::new(v.to_vec(), dims), &device)
        };
        let (pn, c3) = ([3, 257], [3, 3]);
        let run = |fused: bool, first: bool| {
            let before = crate::backend::force_composite(!fused);
            let moments = (!first).then(|| (t(&data[2], pn), t(&data[3], pn)));
            let out = adam_step(
                t(&data[0], pn),
                t(&data[1], pn),
                moments,
                t(&columns, c3),
                (0.9, 0.999),
            );
            crate::backend::force_composite(before);
            (bits(out.0), bits(out.1), bits(out.2))
        };
        for first in [true, false] {
            assert_eq!(run(true, first), run(false, first), "first step: {first}");
        }
        // The kernel itself, on the host, against the composite.
        let (theta, grad, mut m, mut v) = (&data[0], &data[1], data[2].clone(), data[3].clone());
        let mut g = grad.clone();
        adam_kernel(theta, &mut g, (&mut m, &mut v), &columns, (0.9, 0.999));
        let want = run(false, false);
        let host = |x: Vec<f32>| x.into_iter().map(f32::to_bits).collect::<Vec<_>>();
        assert_eq!((host(g), host(m), host(v)), want, "the kernel on the host");
    }

    #[cfg(feature = "flex")]
    #[test]
    fn the_flex_kernel_is_the_composite_adam_step_bit_for_bit() {
        steps_equal_on(burn::tensor::Device::flex());
    }

    // NdArray runs the extension's default body, Burn's primitives in the same order.
    #[cfg(feature = "ndarray")]
    #[test]
    #[allow(deprecated)] // Burn's NdArray backend, supported here
    fn the_ndarray_step_is_the_composite_adam_step_bit_for_bit() {
        steps_equal_on(burn::tensor::Device::ndarray());
    }

    #[test]
    fn a_step_by_hand_matches_the_equations() {
        // g = 2, m = 1, v = 4, β = (0.5, 0.75), f = 1, ε̂ = 0, α = 0.1:
        // m' = 0.5 + 1 = 1.5, v' = 3 + 1 = 4, θ' = 1 − 0.1 · 1.5 / 2 = 0.925.
        let (mut g, mut m, mut v) = ([2.0], [1.0], [4.0]);
        adam_kernel(
            &[1.0],
            &mut g,
            (&mut m, &mut v),
            &[1.0, 0.0, 0.1],
            (0.5, 0.75),
        );
        assert_eq!((m[0], v[0]), (1.5, 4.0));
        assert!((g[0] - 0.925).abs() < 1e-7, "{}", g[0]);
    }
}
