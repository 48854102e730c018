//! The extension trait itself.
// The `NdArray` selector names Burn's deprecated NdArray backend, which burn-comm supports.
#![allow(deprecated)]

use burn::backend::{Backend, backend_extension, tensor::FloatTensor};

use super::{composite, noise};

/// Burn backend extension that runs the discretization units.
///
/// Implemented for `Autodiff<B>` (custom backward), Flex and NdArray (single-pass kernels),
/// and the CubeCL backend behind the `wgpu` and `cuda` features (fused elementwise and row
/// kernels, see `cube.rs`).
/// Use it through [`crate::Discretizer`]; the methods here work on backend primitives.
#[backend_extension(
    Autodiff,
    Flex: cfg(feature = "flex"),
    NdArray: cfg(feature = "ndarray"),
    Cube: cfg(any(feature = "wgpu", feature = "cuda"))
)]
pub trait DiscretizeBackend: Backend {
    /// H(x) with H(0) = 0. No gradient.
    fn heaviside(x: FloatTensor<Self>) -> FloatTensor<Self> {
        composite::heaviside::<Self>(x)
    }

    /// H(x + noise). No gradient.
    fn heaviside_shifted(x: FloatTensor<Self>, noise: FloatTensor<Self>) -> FloatTensor<Self> {
        composite::heaviside_shifted::<Self>(x, noise)
    }

    /// Gaussian noise n ~ N(0, σ²) of the shape, dtype and device of `like`, drawn from the
    /// device RNG. No gradient.
    fn gaussian_noise(like: FloatTensor<Self>, std: f32) -> FloatTensor<Self> {
        noise::composite_gaussian::<Self>(like, std)
    }

    /// Logistic(0, 1) noise L = g₁ − g₂ (two Gumbel(0, 1) draws) of the shape, dtype and device
    /// of `like`, drawn from the device RNG. No gradient.
    fn logistic_noise(like: FloatTensor<Self>) -> FloatTensor<Self> {
        noise::composite_logistic::<Self>(like)
    }

    /// Straight-through estimator: forward H(x), backward identity.
    fn ste(x: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::heaviside(x)
    }

    /// DRU / GS training output σ((x + noise)/τ); backward its own derivative.
    fn relaxed(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        composite::relaxed::<Self>(x, noise, temperature)
    }

    /// Input gradient of [`DiscretizeBackend::relaxed`] from its saved output s:
    /// grad · s(1 − s)/τ.
    fn relaxed_backward(
        output: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        composite::relaxed_backward::<Self>(output, grad, temperature)
    }

    /// ST-DRU / ST-GS training output: forward H(x + noise), backward σ'((x + noise)/τ)/τ.
    fn straight_through(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let _ = temperature;
        Self::heaviside_shifted(x, noise)
    }

    /// Forward of [`DiscretizeBackend::straight_through`] together with the saved surrogate
    /// derivative d = σ'((x + noise)/τ)/τ, so that the backward is a single product grad · d.
    fn straight_through_forward(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        composite::straight_through_forward::<Self>(x, noise, temperature)
    }

    // ---- categorical (K-symbol) messages: the last dimension holds the K categories ----

    /// Gumbel(0, 1) noise g = −ln(−ln u) of the shape, dtype and device of `like`, drawn from the
    /// device RNG. No gradient.
    fn gumbel_noise(like: FloatTensor<Self>) -> FloatTensor<Self> {
        noise::composite_gumbel::<Self>(like)
    }

    /// one_hot(argmax x) over the last dimension, ties to the lowest index. No gradient.
    fn one_hot_argmax(x: FloatTensor<Self>) -> FloatTensor<Self> {
        composite::one_hot_argmax::<Self>(x)
    }

    /// one_hot(argmax (x + noise)) over the last dimension. No gradient.
    fn one_hot_argmax_shifted(x: FloatTensor<Self>, noise: FloatTensor<Self>) -> FloatTensor<Self> {
        composite::one_hot_argmax::<Self>(Self::float_add(x, noise))
    }

    /// Categorical STE: forward one_hot(argmax x), backward identity.
    fn categorical_ste(x: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::one_hot_argmax(x)
    }

    /// Categorical DRU / GS training output softmax((x + noise)/τ) over the last dimension;
    /// backward its Jacobian.
    fn categorical_relaxed(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        composite::softmax::<Self>(Self::float_add(x, noise), temperature)
    }

    /// Input gradient of a softmax from its saved output s: s ⊙ (grad − Σ_k grad_k s_k)/τ.
    fn categorical_relaxed_backward(
        output: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        composite::softmax_backward::<Self>(output, grad, temperature)
    }

    /// Categorical ST-DRU / ST-GS training output: forward one_hot(argmax (x + noise)), backward
    /// the Jacobian of softmax((x + noise)/τ).
    fn categorical_straight_through(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let _ = temperature;
        Self::one_hot_argmax_shifted(x, noise)
    }

    /// Forward of [`DiscretizeBackend::categorical_straight_through`] together with the saved
    /// s = softmax((x + noise)/τ) its backward needs.
    fn categorical_straight_through_forward(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let z = Self::float_add(x, noise);
        let hard = composite::one_hot_argmax::<Self>(z.clone());
        (hard, composite::softmax::<Self>(z, temperature))
    }
}
