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
//! Noise comes from `gaussian_noise`, `logistic_noise` and `gumbel_noise`, all drawn in
//! `noise/` (on the CPU backends, a fast generator seeded from the device RNG). Where a device
//! has no extension, the units run as [`crate::reference`]'s plain tensor ops (the one
//! composite layer at the tensor level; `composite.rs` holds the extension's default bodies).
//! Evaluation outputs (`heaviside`, `heaviside_shifted`) carry no gradient: the derivative of H
//! is zero almost everywhere. The noise never receives a gradient.

mod autodiff;
mod composite;
#[cfg(any(feature = "flex", feature = "ndarray"))]
mod cpu;
#[cfg(any(feature = "wgpu", feature = "cuda"))]
mod cube;
mod extension;
#[cfg(feature = "flex")]
mod flex;
pub(crate) mod kernels;
mod linear;
#[cfg(feature = "ndarray")]
mod ndarray;
pub(crate) mod noise;
mod optim;

pub use extension::DiscretizeBackend;
pub use linear::{LinearBackend, linear, linear_composite};
pub use noise::LOGISTIC_EPS;
pub use optim::{OptimBackend, adam_step, adam_step_composite};

use burn::backend::Dispatch;
use burn::tensor::Tensor;

use crate::reference;

/// How the units run on a device: the backend extension's fused kernels, or the composite of
/// plain tensor ops ([`crate::reference`], with the noise drawn from Burn's random primitive), which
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

// Backend-free entry points used by `Discretizer`: the extension where the device has it (the
// dispatch layer routes to the backend of the tensors' device), `reference`'s plain tensor ops
// elsewhere (the noise gets no gradient). The noise draws are in `noise/`.

pub(crate) fn heaviside<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return reference::heaviside(x);
    }
    Tensor::from_dispatch(Dispatch::heaviside(x.into_dispatch()))
}

pub(crate) fn heaviside_shifted<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return reference::heaviside(x + noise.detach());
    }
    Tensor::from_dispatch(Dispatch::heaviside_shifted(
        x.into_dispatch(),
        noise.into_dispatch(),
    ))
}

pub(crate) fn ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return reference::ste(x);
    }
    Tensor::from_dispatch(Dispatch::ste(x.into_dispatch()))
}

pub(crate) fn relaxed<const D: usize>(
    x: Tensor<D>,
    noise: Tensor<D>,
    temperature: f32,
) -> Tensor<D> {
    if composite(&x) {
        return reference::gs(x, noise.detach(), temperature as f64);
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
        return reference::st_gs(x, noise.detach(), temperature as f64);
    }
    Tensor::from_dispatch(Dispatch::straight_through(
        x.into_dispatch(),
        noise.into_dispatch(),
        temperature,
    ))
}

pub(crate) fn one_hot_argmax<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return reference::one_hot_argmax(x);
    }
    Tensor::from_dispatch(Dispatch::one_hot_argmax(x.into_dispatch()))
}

pub(crate) fn one_hot_argmax_shifted<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return reference::one_hot_argmax(x + noise.detach());
    }
    Tensor::from_dispatch(Dispatch::one_hot_argmax_shifted(
        x.into_dispatch(),
        noise.into_dispatch(),
    ))
}

pub(crate) fn categorical_ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if composite(&x) {
        return reference::categorical_ste(x);
    }
    Tensor::from_dispatch(Dispatch::categorical_ste(x.into_dispatch()))
}

pub(crate) fn categorical_relaxed<const D: usize>(
    x: Tensor<D>,
    noise: Tensor<D>,
    temperature: f32,
) -> Tensor<D> {
    if composite(&x) {
        return reference::categorical_gs(x, noise.detach(), temperature as f64);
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
        return reference::categorical_st_gs(x, noise.detach(), temperature as f64);
    }
    Tensor::from_dispatch(Dispatch::categorical_straight_through(
        x.into_dispatch(),
        noise.into_dispatch(),
        temperature,
    ))
}
