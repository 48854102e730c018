//! The discretization units as a Burn backend extension with custom backward passes.
//!
//! [`DiscretizeBackend`] declares the units' primitive operations. Its default bodies compose
//! Burn's primitive ops, so any listed backend works; Flex and NdArray override them with
//! single-pass kernels on the raw buffers (see `cpu.rs` and `kernels.rs`), the CubeCL backend
//! (wgpu) with fused CubeCL kernels (see `cube.rs`), and `Autodiff<B>` implements the custom
//! backward of each unit as one autodiff node (see `autodiff.rs`).
//!
//! The five units of the paper reduce to three differentiable operations and two constant ones:
//!
//! | unit   | train forward          | backward (d/dx)               | op                        |
//! |--------|------------------------|-------------------------------|---------------------------|
//! | STE    | H(x)                   | 1                             | [`DiscretizeBackend::ste`] |
//! | DRU    | σ(x + n)               | σ'(x + n)                     | `relaxed(x, n, 1)`        |
//! | GS     | σ((x + L)/τ)           | σ'((x + L)/τ)/τ               | `relaxed(x, L, τ)`        |
//! | ST-DRU | H(x + n)               | σ'(x + n)                     | `straight_through(x, n, 1)` |
//! | ST-GS  | H(x + L)               | σ'((x + L)/τ)/τ               | `straight_through(x, L, τ)` |
//!
//! Noise comes from `gaussian_noise` and `logistic_noise` (on the CPU backends, a fast
//! generator seeded from the device RNG; see `noise.rs`).
//! Evaluation outputs (`heaviside`, `heaviside_shifted`) carry no gradient: the derivative of H
//! is zero almost everywhere. The noise never receives a gradient.

mod autodiff;
#[cfg(any(feature = "flex", feature = "ndarray"))]
mod cpu;
#[cfg(any(feature = "wgpu", feature = "cuda"))]
mod cube;
mod extension;
#[cfg(feature = "flex")]
mod flex;
pub(crate) mod kernels;
#[cfg(feature = "ndarray")]
mod ndarray;
pub(crate) mod noise;

pub use extension::DiscretizeBackend;

use burn::backend::{
    Backend, Dispatch, TensorMetadata, get_or_init_device_settings, tensor::FloatTensor,
};
use burn::tensor::{Distribution, Tensor};

/// In the composite logistic noise, uniform draws are clamped to [ε, 1 − ε]:
/// |L| ≤ ln((1 − ε)/ε) ≈ 16.1.
pub const LOGISTIC_EPS: f32 = 1e-7;

/// Default bodies composed from Burn's primitive ops (any backend).
pub(crate) mod composite {
    use super::*;

    pub(crate) fn heaviside<B: Backend>(z: FloatTensor<B>) -> FloatTensor<B> {
        let dtype = z.dtype();
        let bool_dtype = get_or_init_device_settings::<B>(&z.device()).bool_dtype;
        let mask = B::float_greater_elem(z, 0f32.into(), bool_dtype);
        B::bool_into_float(mask, dtype.into())
    }

    pub(crate) fn gaussian_noise<B: Backend>(like: FloatTensor<B>, std: f32) -> FloatTensor<B> {
        let (shape, device, dtype) = (like.shape(), like.device(), like.dtype().into());
        if std == 0.0 {
            B::float_zeros(shape, &device, dtype)
        } else {
            B::float_random(shape, Distribution::Normal(0.0, std as f64), &device, dtype)
        }
    }

    pub(crate) fn logistic_noise<B: Backend>(like: FloatTensor<B>) -> FloatTensor<B> {
        let (shape, device, dtype) = (like.shape(), like.device(), like.dtype().into());
        logistic_from_uniform::<B>(B::float_random(
            shape,
            Distribution::Default,
            &device,
            dtype,
        ))
    }

    /// L = ln u − ln(1 − u) with u clamped to [ε, 1 − ε], ε = [`LOGISTIC_EPS`].
    pub(crate) fn logistic_from_uniform<B: Backend>(u: FloatTensor<B>) -> FloatTensor<B> {
        let u = B::float_clamp(u, LOGISTIC_EPS.into(), (1.0 - LOGISTIC_EPS).into());
        let one_minus_u = B::float_add_scalar(B::float_neg(u.clone()), 1f32.into());
        B::float_sub(B::float_log(u), B::float_log(one_minus_u))
    }

    pub(crate) fn heaviside_shifted<B: Backend>(
        x: FloatTensor<B>,
        noise: FloatTensor<B>,
    ) -> FloatTensor<B> {
        heaviside::<B>(B::float_add(x, noise))
    }

    pub(crate) fn relaxed_backward<B: Backend>(
        output: FloatTensor<B>,
        grad: FloatTensor<B>,
        temperature: f32,
    ) -> FloatTensor<B> {
        B::float_div_scalar(B::sigmoid_backward(output, grad), temperature.into())
    }

    pub(crate) fn relaxed<B: Backend>(
        x: FloatTensor<B>,
        noise: FloatTensor<B>,
        temperature: f32,
    ) -> FloatTensor<B> {
        let z = B::float_div_scalar(B::float_add(x, noise), temperature.into());
        B::sigmoid(z)
    }

    pub(crate) fn straight_through_forward<B: Backend>(
        x: FloatTensor<B>,
        noise: FloatTensor<B>,
        temperature: f32,
    ) -> (FloatTensor<B>, FloatTensor<B>) {
        let z = B::float_add(x, noise);
        let out = heaviside::<B>(z.clone());
        let s = B::sigmoid(B::float_div_scalar(z, temperature.into()));
        let one_minus_s = B::float_add_scalar(B::float_neg(s.clone()), 1f32.into());
        let d = B::float_mul(s, one_minus_s);
        (out, B::float_div_scalar(d, temperature.into()))
    }

    /// g = −ln(−ln u) with u clamped to [ε, 1 − ε], ε = [`LOGISTIC_EPS`].
    pub(crate) fn gumbel_noise<B: Backend>(like: FloatTensor<B>) -> FloatTensor<B> {
        let (shape, device, dtype) = (like.shape(), like.device(), like.dtype().into());
        let u = B::float_random(shape, Distribution::Default, &device, dtype);
        let u = B::float_clamp(u, LOGISTIC_EPS.into(), (1.0 - LOGISTIC_EPS).into());
        B::float_neg(B::float_log(B::float_neg(B::float_log(u))))
    }

    /// one_hot(argmax z) over the last dimension, ties to the lowest index on every backend: the
    /// maxima m = (z ≥ max z), then the first of them, m ⊙ (cumsum(m) = 1) (a backend's own
    /// argmax may break ties otherwise).
    pub(crate) fn one_hot_argmax<B: Backend>(z: FloatTensor<B>) -> FloatTensor<B> {
        let (shape, device, dtype) = (z.shape(), z.device(), z.dtype());
        let last = shape.num_dims() - 1;
        let bool_dtype = get_or_init_device_settings::<B>(&device).bool_dtype;
        let max = B::float_expand(B::float_max_dim(z.clone(), last), shape);
        let maxima = B::bool_into_float(B::float_greater_equal(z, max, bool_dtype), dtype.into());
        let first = B::float_equal_elem(
            B::float_cumsum(maxima.clone(), last),
            1f32.into(),
            bool_dtype,
        );
        B::float_mul(maxima, B::bool_into_float(first, dtype.into()))
    }

    /// softmax(z/τ) over the last dimension, max-subtracted.
    pub(crate) fn softmax<B: Backend>(z: FloatTensor<B>, temperature: f32) -> FloatTensor<B> {
        let last = z.shape().num_dims() - 1;
        let z = B::float_div_scalar(z, temperature.into());
        let max = B::float_max_dim(z.clone(), last);
        let e = B::float_exp(B::float_sub(z, max));
        let sum = B::float_sum_dim(e.clone(), last);
        B::float_div(e, sum)
    }

    pub(crate) fn softmax_backward<B: Backend>(
        s: FloatTensor<B>,
        grad: FloatTensor<B>,
        temperature: f32,
    ) -> FloatTensor<B> {
        let last = s.shape().num_dims() - 1;
        let dot = B::float_sum_dim(B::float_mul(s.clone(), grad.clone()), last);
        let centered = B::float_sub(grad, dot);
        B::float_div_scalar(B::float_mul(s, centered), temperature.into())
    }
}

/// How the units run on a device: the backend extension's fused kernels, or the composite of
/// plain tensor ops ([`crate::reference`], with the noise drawn by `Tensor::random`), which
/// works on any Burn backend.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnitPath {
    /// The extension: one autodiff node per unit, single-pass CPU kernels or fused CubeCL ones.
    Fused,
    /// Plain tensor ops: the same values and gradients, a few more graph nodes.
    Composite,
}

thread_local! {
    static FORCE_COMPOSITE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Makes this thread's units take the composite path even where the extension exists (`true`)
/// or not (`false`); returns the previous setting. For tests and comparisons.
pub fn force_composite(on: bool) -> bool {
    FORCE_COMPOSITE.with(|c| c.replace(on))
}

/// The path the units take on `device`: [`UnitPath::Fused`] on the backends the extension is
/// implemented for in this build — Flex and NdArray (features `flex`, `ndarray`) and every
/// CubeCL runtime (feature `wgpu`: wgpu, Vulkan, Metal, CUDA, ROCm, the CubeCL CPU runtime),
/// with or without autodiff — and [`UnitPath::Composite`] on any other (LibTorch, Remote, a
/// CubeCL runtime in a build without our `wgpu` feature), where the extension would panic. The
/// choice reads the device's kind; it never calls the extension to find out.
pub fn unit_path(device: &burn::tensor::Device) -> UnitPath {
    if FORCE_COMPOSITE.with(|c| c.get()) {
        return UnitPath::Composite;
    }
    use burn::backend::DispatchDevice;
    let plain = device.clone().without_autodiff();
    #[allow(unreachable_patterns)] // all variants may be covered in some feature sets
    let fused = match plain.as_dispatch() {
        #[cfg(feature = "flex")]
        DispatchDevice::Flex(_) => true,
        #[cfg(feature = "ndarray")]
        DispatchDevice::NdArray(_) => true,
        #[cfg(any(feature = "wgpu", feature = "cuda"))]
        DispatchDevice::Cube(_) => true,
        _ => false,
    };
    if fused {
        UnitPath::Fused
    } else {
        UnitPath::Composite
    }
}

fn composite<const D: usize>(x: &Tensor<D>) -> bool {
    unit_path(&x.device()) == UnitPath::Composite
}

/// The composite path at the tensor level (any backend): the noise never gets a gradient.
mod tensor_composite {
    use burn::tensor::{Distribution, Tensor, TensorCreationOptions};

    use super::LOGISTIC_EPS;
    use crate::reference;

    fn options<const D: usize>(like: &Tensor<D>) -> TensorCreationOptions {
        TensorCreationOptions::new(like.device()).with_dtype(like.dtype())
    }

    pub(super) fn gaussian_noise<const D: usize>(like: Tensor<D>, std: f32) -> Tensor<D> {
        if std == 0.0 {
            return like.zeros_like();
        }
        let options = options(&like);
        Tensor::random(like.shape(), Distribution::Normal(0.0, std as f64), options)
    }

    pub(super) fn logistic_noise<const D: usize>(like: Tensor<D>) -> Tensor<D> {
        let options = options(&like);
        let u = Tensor::<D>::random(like.shape(), Distribution::Default, options)
            .clamp(LOGISTIC_EPS, 1.0 - LOGISTIC_EPS);
        u.clone().log() - u.neg().add_scalar(1.0).log()
    }

    pub(super) fn heaviside<const D: usize>(x: Tensor<D>) -> Tensor<D> {
        reference::heaviside(x)
    }

    pub(super) fn heaviside_shifted<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
        reference::heaviside(x + noise.detach())
    }

    pub(super) fn ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
        reference::ste(x)
    }

    pub(super) fn relaxed<const D: usize>(x: Tensor<D>, noise: Tensor<D>, tau: f32) -> Tensor<D> {
        reference::gs(x, noise.detach(), tau as f64)
    }

    pub(super) fn straight_through<const D: usize>(
        x: Tensor<D>,
        noise: Tensor<D>,
        tau: f32,
    ) -> Tensor<D> {
        reference::st_gs(x, noise.detach(), tau as f64)
    }

    pub(super) fn gumbel_noise<const D: usize>(like: Tensor<D>) -> Tensor<D> {
        let options = options(&like);
        let u = Tensor::<D>::random(like.shape(), Distribution::Default, options)
            .clamp(LOGISTIC_EPS, 1.0 - LOGISTIC_EPS);
        u.log().neg().log().neg()
    }

    pub(super) fn one_hot_argmax<const D: usize>(x: Tensor<D>) -> Tensor<D> {
        reference::one_hot_argmax(x)
    }

    pub(super) fn categorical_ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
        reference::categorical_ste(x)
    }

    pub(super) fn categorical_relaxed<const D: usize>(
        x: Tensor<D>,
        noise: Tensor<D>,
        tau: f32,
    ) -> Tensor<D> {
        reference::categorical_gs(x, noise.detach(), tau as f64)
    }

    pub(super) fn categorical_straight_through<const D: usize>(
        x: Tensor<D>,
        noise: Tensor<D>,
        tau: f32,
    ) -> Tensor<D> {
        reference::categorical_st_gs(x, noise.detach(), tau as f64)
    }
}

// Backend-free entry points used by `Discretizer`: the extension where the device has it (the
// dispatch layer routes to the backend of the tensors' device), the composite path elsewhere.

pub(crate) fn heaviside<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::heaviside(x);
    }
    Tensor::from_dispatch(Dispatch::heaviside(x.into_dispatch()))
}

pub(crate) fn heaviside_shifted<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::heaviside_shifted(x, noise);
    }
    Tensor::from_dispatch(Dispatch::heaviside_shifted(
        x.into_dispatch(),
        noise.into_dispatch(),
    ))
}

pub(crate) fn gaussian_noise<const D: usize>(like: Tensor<D>, std: f32) -> Tensor<D> {
    if composite(&like) {
        return tensor_composite::gaussian_noise(like, std);
    }
    Tensor::from_dispatch(Dispatch::gaussian_noise(like.into_dispatch(), std))
}

pub(crate) fn logistic_noise<const D: usize>(like: Tensor<D>) -> Tensor<D> {
    if composite(&like) {
        return tensor_composite::logistic_noise(like);
    }
    Tensor::from_dispatch(Dispatch::logistic_noise(like.into_dispatch()))
}

pub(crate) fn ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::ste(x);
    }
    Tensor::from_dispatch(Dispatch::ste(x.into_dispatch()))
}

pub(crate) fn relaxed<const D: usize>(
    x: Tensor<D>,
    noise: Tensor<D>,
    temperature: f32,
) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::relaxed(x, noise, temperature);
    }
    Tensor::from_dispatch(Dispatch::relaxed(
        x.into_dispatch(),
        noise.into_dispatch(),
        temperature,
    ))
}

pub(crate) fn straight_through<const D: usize>(
    x: Tensor<D>,
    noise: Tensor<D>,
    temperature: f32,
) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::straight_through(x, noise, temperature);
    }
    Tensor::from_dispatch(Dispatch::straight_through(
        x.into_dispatch(),
        noise.into_dispatch(),
        temperature,
    ))
}

pub(crate) fn gumbel_noise<const D: usize>(like: Tensor<D>) -> Tensor<D> {
    if composite(&like) {
        return tensor_composite::gumbel_noise(like);
    }
    Tensor::from_dispatch(Dispatch::gumbel_noise(like.into_dispatch()))
}

pub(crate) fn one_hot_argmax<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::one_hot_argmax(x);
    }
    Tensor::from_dispatch(Dispatch::one_hot_argmax(x.into_dispatch()))
}

pub(crate) fn one_hot_argmax_shifted<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::one_hot_argmax(x + noise.detach());
    }
    Tensor::from_dispatch(Dispatch::one_hot_argmax_shifted(
        x.into_dispatch(),
        noise.into_dispatch(),
    ))
}

pub(crate) fn categorical_ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::categorical_ste(x);
    }
    Tensor::from_dispatch(Dispatch::categorical_ste(x.into_dispatch()))
}

pub(crate) fn categorical_relaxed<const D: usize>(
    x: Tensor<D>,
    noise: Tensor<D>,
    temperature: f32,
) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::categorical_relaxed(x, noise, temperature);
    }
    Tensor::from_dispatch(Dispatch::categorical_relaxed(
        x.into_dispatch(),
        noise.into_dispatch(),
        temperature,
    ))
}

pub(crate) fn categorical_straight_through<const D: usize>(
    x: Tensor<D>,
    noise: Tensor<D>,
    temperature: f32,
) -> Tensor<D> {
    if composite(&x) {
        return tensor_composite::categorical_straight_through(x, noise, temperature);
    }
    Tensor::from_dispatch(Dispatch::categorical_straight_through(
        x.into_dispatch(),
        noise.into_dispatch(),
        temperature,
    ))
}

#[cfg(all(test, feature = "flex"))]
mod tests {
    use burn::backend::flex::Flex;
    use burn::tensor::{Shape, TensorData};

    use super::cpu::CpuBuffers;
    use super::{Backend, composite, kernels};

    fn tensor<B: Backend>(v: &[f32], k: usize) -> burn::backend::tensor::FloatTensor<B> {
        let data = TensorData::new(v.to_vec(), Shape::new([v.len() / k, k]));
        B::float_from_data(data, &Default::default())
    }

    /// The default bodies (what a backend without its own kernels runs) agree with the CPU kernels.
    #[test]
    fn categorical_default_bodies_match_the_cpu_kernels() {
        let x = [
            0.0f32, 0.0, 0.0, -1.0, 2.5, 2.5, 3.0, -7.0, 0.5, 1e4, -1e4, 0.0,
        ];
        let g = [
            0.5f32, -1.0, 2.0, 0.0, 1.0, -0.25, 0.3, 0.2, 0.1, -0.5, 0.0, 4.0,
        ];
        let hard = composite::one_hot_argmax::<Flex>(tensor::<Flex>(&x, 3));
        assert_eq!(
            Flex::f32s(&hard).to_vec(),
            kernels::one_hot_argmax_into(&x, None, 3)
        );
        let s = composite::softmax::<Flex>(tensor::<Flex>(&x, 3), 0.5);
        let expected = kernels::softmax_into(&x, &[0.0; 12], 0.5, 3);
        for (a, b) in Flex::f32s(&s).iter().zip(&expected) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        let back = composite::softmax_backward::<Flex>(s, tensor::<Flex>(&g, 3), 0.5);
        let expected = kernels::softmax_backward_into(&expected, &g, 0.5, 3);
        for (a, b) in Flex::f32s(&back).iter().zip(&expected) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }
}
