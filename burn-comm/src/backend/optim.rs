//! Adam's step as one pass over each parameter buffer: the backend extension [`OptimBackend`],
//! with a single-pass kernel on the raw buffers of Flex and NdArray and the same ops composed
//! from Burn's primitives elsewhere ([`adam_step_composite`], which the tests compare it with).
//!
//! For every element of a `[P, n]` parameter θ, its gradient g and Adam's moments m, v, with
//! member p's bias-corrected factor f_p = √(1 − β₂ᵗ) / (1 − β₁ᵗ), ε̂_p = ε √(1 − β₂ᵗ) and
//! learning rate α_p:
//!
//! m ← β₁ m + (1 − β₁) g,  v ← β₂ v + (1 − β₂) g²,  θ ← θ − α_p · (f_p m) / (√v + ε̂_p)
//!
//! (m = (1 − β₁) g and v = (1 − β₂) g² at the first step). Each is computed in f32 with the
//! operations, and the roundings, of the tensor ops Burn's Adam applies one after another, so
//! the kernel's results are those of the composite bit for bit (tested); what it saves is the
//! dozen intermediate tensors and passes over memory.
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

/// The single-pass kernel on f32 buffers: (θ, m, v) after the step; `moments` None at the first.
///
/// # Shapes
/// - `param`, `grad`, the moments and the outputs: `P · n` row-major; `columns`: `P · 3`
pub(crate) fn adam_kernel(
    param: &[f32],
    grad: &[f32],
    moments: Option<(&[f32], &[f32])>,
    columns: &[f32],
    (beta_1, beta_2): (f32, f32),
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (one_minus_1, one_minus_2) = (1.0 - beta_1, 1.0 - beta_2);
    let n = param.len() / (columns.len() / 3);
    let (mut out, mut m_out, mut v_out) = (
        Vec::with_capacity(param.len()),
        Vec::with_capacity(param.len()),
        Vec::with_capacity(param.len()),
    );
    for (row, c) in columns.chunks(3).enumerate() {
        let (factor, eps, lr) = (c[0], c[1], c[2]);
        let span = row * n..(row + 1) * n;
        for i in span {
            let g = grad[i];
            let (m, v) = match moments {
                Some((m, v)) => (
                    m[i] * beta_1 + g * one_minus_1,
                    v[i] * beta_2 + (g * g) * one_minus_2,
                ),
                None => (g * one_minus_1, (g * g) * one_minus_2),
            };
            let direction = (m * factor) / (v.sqrt() + eps);
            out.push(param[i] - direction * lr);
            m_out.push(m);
            v_out.push(v);
        }
    }
    (out, m_out, v_out)
}

/// The CPU backends' [`OptimBackend::adam_step`]: the kernel on f32 buffers, the composite on
/// any other dtype.
#[cfg(any(feature = "flex", feature = "ndarray"))]
#[allow(clippy::too_many_arguments)]
fn adam_on_cpu<B: super::cpu::CpuBuffers>(
    param: FloatTensor<B>,
    grad: FloatTensor<B>,
    moment_1: FloatTensor<B>,
    moment_2: FloatTensor<B>,
    columns: FloatTensor<B>,
    beta_1: f32,
    beta_2: f32,
    first: bool,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    use burn::tensor::DType;
    if [&param, &grad, &moment_1, &moment_2, &columns]
        .iter()
        .any(|t| t.dtype() != DType::F32)
    {
        return composite::<B>(
            param, grad, moment_1, moment_2, columns, beta_1, beta_2, first,
        );
    }
    let (m, v) = (B::f32s(&moment_1), B::f32s(&moment_2));
    let (out, m, v) = adam_kernel(
        &B::f32s(&param),
        &B::f32s(&grad),
        (!first).then(|| (m.as_ref(), v.as_ref())),
        &B::f32s(&columns),
        (beta_1, beta_2),
    );
    (
        B::from_vec(out, &param),
        B::from_vec(m, &param),
        B::from_vec(v, &param),
    )
}

macro_rules! impl_optim_on_cpu {
    ($backend:ty) => {
        impl OptimBackend for $backend {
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
                adam_on_cpu::<Self>(
                    param, grad, moment_1, moment_2, columns, beta_1, beta_2, first,
                )
            }
        }
    };
}

#[cfg(feature = "flex")]
impl_optim_on_cpu!(burn::backend::flex::Flex);
#[cfg(feature = "ndarray")]
impl_optim_on_cpu!(burn::backend::ndarray::NdArray);
#[cfg(any(feature = "wgpu", feature = "cuda"))]
impl OptimBackend for burn::backend::Cube {}
impl<B: OptimBackend, C: burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy>
    OptimBackend for burn::backend::autodiff::Autodiff<B, C>
{
}

/// Adam's step of `[P, n]` parameters (see the module's equations): the single-pass kernel on
/// Flex and NdArray, [`adam_step_composite`] on any other device (and where
/// [`super::force_composite`] is on). `moments` is None before the first step; `columns` is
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
    use burn::tensor::{Distribution, TensorData};

    fn bits(t: Tensor<2>) -> Vec<u32> {
        let v = t.into_data().try_into_vec_as::<f32>().unwrap();
        v.into_iter().map(f32::to_bits).collect()
    }

    fn steps_equal_on(device: burn::tensor::Device) {
        let (p, n) = (3, 257);
        let random = || Tensor::<2>::random([p, n], Distribution::Normal(0.0, 1.0), &device);
        let (param, grad, m) = (random(), random(), random());
        let v = random().abs();
        let columns = Tensor::<2>::from_data(
            TensorData::new(
                vec![0.9, 1e-8, 1e-3, 1.3, 2e-8, 0.0, 3.1, 1e-7, 5e-4],
                [p, 3],
            ),
            &device,
        );
        for moments in [None, Some((m.clone(), v.clone()))] {
            let run = |fused: bool| {
                let before = crate::backend::force_composite(!fused);
                let out = adam_step(
                    param.clone(),
                    grad.clone(),
                    moments.clone(),
                    columns.clone(),
                    (0.9, 0.999),
                );
                crate::backend::force_composite(before);
                out
            };
            let (fused, composite) = (run(true), run(false));
            assert_eq!(bits(fused.0), bits(composite.0), "parameters");
            assert_eq!(bits(fused.1), bits(composite.1), "first moments");
            assert_eq!(bits(fused.2), bits(composite.2), "second moments");
        }
    }

    #[cfg(feature = "flex")]
    #[test]
    fn the_flex_kernel_is_the_composite_adam_step_bit_for_bit() {
        steps_equal_on(burn::tensor::Device::flex());
    }

    #[cfg(feature = "ndarray")]
    #[test]
    fn the_ndarray_kernel_is_the_composite_adam_step_bit_for_bit() {
        steps_equal_on(burn::tensor::Device::ndarray());
    }

    #[test]
    fn a_step_by_hand_matches_the_equations() {
        // g = 2, m = 1, v = 4, β = (0.5, 0.75), f = 1, ε̂ = 0, α = 0.1:
        // m' = 0.5 + 1 = 1.5, v' = 3 + 1 = 4, θ' = 1 − 0.1 · 1.5 / 2 = 0.925.
        let (out, m, v) = adam_kernel(
            &[1.0],
            &[2.0],
            Some((&[1.0], &[4.0])),
            &[1.0, 0.0, 0.1],
            (0.5, 0.75),
        );
        assert_eq!((m[0], v[0]), (1.5, 4.0));
        assert!((out[0] - 0.925).abs() < 1e-7, "{}", out[0]);
    }
}
