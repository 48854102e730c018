//! Every noise draw of the units, in one place.
//!
//! - [`gaussian_noise`], [`logistic_noise`], [`gumbel_noise`]: the tensor-level draws a unit
//!   takes (through [`crate::unit::sample_noise`] and [`crate::Discretizer`]): the backend
//!   extension where the device has it, else the composite draws below on the dispatch backend.
//! - `composite_gaussian`, `composite_logistic`, `composite_gumbel`: the draws from Burn's
//!   random primitive, the extension's default bodies (any backend).
//! - `fast`: the CPU backends' generator, seeded from the device RNG (and replayed on the host
//!   for a population's members, `crate::population`).
//!
//! Noise never receives a gradient.

pub(crate) mod fast;

use burn::backend::{Backend, Dispatch, TensorMetadata, tensor::FloatTensor};
use burn::tensor::{Distribution, Tensor};

use super::{DiscretizeBackend, UnitPath, unit_path};

/// In the composite logistic and Gumbel noise, uniform draws are clamped to [ε, 1 − ε]:
/// |L| ≤ ln((1 − ε)/ε) ≈ 16.1.
pub const LOGISTIC_EPS: f32 = 1e-7;

/// n ~ N(0, σ²) from the device RNG; zeros (nothing drawn) for σ = 0.
pub(crate) fn composite_gaussian<B: Backend>(like: FloatTensor<B>, std: f32) -> FloatTensor<B> {
    let (shape, device, dtype) = (like.shape(), like.device(), like.dtype().into());
    if std == 0.0 {
        B::float_zeros(shape, &device, dtype)
    } else {
        B::float_random(shape, Distribution::Normal(0.0, std as f64), &device, dtype)
    }
}

/// L = ln u − ln(1 − u) with u ~ U[0, 1) clamped to [ε, 1 − ε], ε = [`LOGISTIC_EPS`].
pub(crate) fn composite_logistic<B: Backend>(like: FloatTensor<B>) -> FloatTensor<B> {
    let u = clamped_uniform::<B>(like);
    let one_minus_u = B::float_add_scalar(B::float_neg(u.clone()), 1f32.into());
    B::float_sub(B::float_log(u), B::float_log(one_minus_u))
}

/// g = −ln(−ln u) with u ~ U[0, 1) clamped to [ε, 1 − ε], ε = [`LOGISTIC_EPS`].
pub(crate) fn composite_gumbel<B: Backend>(like: FloatTensor<B>) -> FloatTensor<B> {
    let u = clamped_uniform::<B>(like);
    B::float_neg(B::float_log(B::float_neg(B::float_log(u))))
}

fn clamped_uniform<B: Backend>(like: FloatTensor<B>) -> FloatTensor<B> {
    let (shape, device, dtype) = (like.shape(), like.device(), like.dtype().into());
    let u = B::float_random(shape, Distribution::Default, &device, dtype);
    B::float_clamp(u, LOGISTIC_EPS.into(), (1.0 - LOGISTIC_EPS).into())
}

fn fused<const D: usize>(like: &Tensor<D>) -> bool {
    unit_path(&like.device()) == UnitPath::Fused
}

/// n ~ N(0, σ²) shaped like `like`, from the device RNG (no gradient).
pub(crate) fn gaussian_noise<const D: usize>(like: Tensor<D>, std: f32) -> Tensor<D> {
    let fused = fused(&like);
    let like = like.into_dispatch();
    Tensor::from_dispatch(if fused {
        Dispatch::gaussian_noise(like, std)
    } else {
        composite_gaussian::<Dispatch>(like, std)
    })
}

/// L ~ Logistic(0, 1) shaped like `like`, from the device RNG (no gradient).
pub(crate) fn logistic_noise<const D: usize>(like: Tensor<D>) -> Tensor<D> {
    let fused = fused(&like);
    let like = like.into_dispatch();
    Tensor::from_dispatch(if fused {
        Dispatch::logistic_noise(like)
    } else {
        composite_logistic::<Dispatch>(like)
    })
}

/// g ~ Gumbel(0, 1) shaped like `like`, from the device RNG (no gradient).
pub(crate) fn gumbel_noise<const D: usize>(like: Tensor<D>) -> Tensor<D> {
    let fused = fused(&like);
    let like = like.into_dispatch();
    Tensor::from_dispatch(if fused {
        Dispatch::gumbel_noise(like)
    } else {
        composite_gumbel::<Dispatch>(like)
    })
}
