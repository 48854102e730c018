//! The five units written with plain tensor ops: the composite reference implementation.
//!
//! Works on any Burn backend. The straight-through units use the detach trick
//! `hard.detach() + (soft − soft.detach())`, whose forward value is exactly `hard` and whose
//! gradient is that of `soft`. Unlike the backend extension, a noise tensor that requires a
//! gradient gets one here. The tests compare [`crate::Discretizer`] with these functions, and they
//! are the units' composite path on a device without the backend extension (`backend::unit_path`).
//! They import nothing of the crate but the names of the units.

use burn::tensor::{IndexingUpdateOp, Tensor};

use crate::method::{Method, UnitParams};
use crate::mode::Mode;

/// H(z) = 1 where z > 0, else 0 (no gradient).
pub fn heaviside<const D: usize>(z: Tensor<D>) -> Tensor<D> {
    z.detach().greater_elem(0.0).float()
}

/// `hard` forward, gradient of `soft`.
fn straight_through<const D: usize>(hard: Tensor<D>, soft: Tensor<D>) -> Tensor<D> {
    hard.detach() + (soft.clone() - soft.detach())
}

/// STE training output: H(x), gradient 1.
pub fn ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    straight_through(heaviside(x.clone()), x)
}

/// DRU training output σ(x + n).
pub fn dru<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    burn::tensor::activation::sigmoid(x + noise)
}

/// GS training output σ((x + L)/τ).
pub fn gs<const D: usize>(x: Tensor<D>, logistic: Tensor<D>, temperature: f64) -> Tensor<D> {
    burn::tensor::activation::sigmoid((x + logistic) / temperature)
}

/// ST-DRU training output: H(x + n), gradient of σ(x + n).
pub fn st_dru<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    let z = x + noise;
    straight_through(heaviside(z.clone()), burn::tensor::activation::sigmoid(z))
}

/// ST-GS training output: H(x + L), gradient of σ((x + L)/τ).
pub fn st_gs<const D: usize>(x: Tensor<D>, logistic: Tensor<D>, temperature: f64) -> Tensor<D> {
    let z = x + logistic;
    straight_through(
        heaviside(z.clone()),
        burn::tensor::activation::sigmoid(z / temperature),
    )
}

/// What [`Discretizer::forward_with_noise`](crate::Discretizer::forward_with_noise) computes for
/// `method` with `params` (τ and `gs_eval_noise`; the noise is given), in plain tensor ops.
pub fn forward_with_noise<const D: usize>(
    method: Method,
    params: &UnitParams,
    x: Tensor<D>,
    noise: Tensor<D>,
    mode: Mode,
) -> Tensor<D> {
    let tau = params.temperature;
    match (method, mode) {
        (Method::Ste, Mode::Train) => ste(x),
        (Method::Dru, Mode::Train) => dru(x, noise),
        (Method::Gs, Mode::Train) => gs(x, noise, tau),
        (Method::StDru, Mode::Train) => st_dru(x, noise),
        (Method::StGs, Mode::Train) => st_gs(x, noise, tau),
        (Method::Gs | Method::StGs, Mode::Eval) if params.gs_eval_noise => heaviside(x + noise),
        (_, Mode::Eval) => heaviside(x),
    }
}

// ---- categorical (K-symbol) units: the last dimension holds the K categories ----

/// one_hot(argmax z) over the last dimension, ties to the lowest index (no gradient).
pub fn one_hot_argmax<const D: usize>(z: Tensor<D>) -> Tensor<D> {
    let z = z.detach();
    let index = z.clone().argmax(D - 1);
    let ones = Tensor::ones(index.shape(), (&z.device(), z.dtype()));
    z.zeros_like()
        .scatter(D - 1, index, ones, IndexingUpdateOp::Assign)
}

fn softmax_last<const D: usize>(z: Tensor<D>) -> Tensor<D> {
    burn::tensor::activation::softmax(z, D - 1)
}

/// Categorical STE training output: one_hot(argmax x), gradient the identity.
pub fn categorical_ste<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    straight_through(one_hot_argmax(x.clone()), x)
}

/// Categorical DRU training output softmax(x + n).
pub fn categorical_dru<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    softmax_last(x + noise)
}

/// Categorical GS training output softmax((x + g)/τ), g ~ Gumbel(0, 1).
pub fn categorical_gs<const D: usize>(
    x: Tensor<D>,
    gumbel: Tensor<D>,
    temperature: f64,
) -> Tensor<D> {
    softmax_last((x + gumbel) / temperature)
}

/// Categorical ST-DRU training output: one_hot(argmax(x + n)), gradient of softmax(x + n).
pub fn categorical_st_dru<const D: usize>(x: Tensor<D>, noise: Tensor<D>) -> Tensor<D> {
    let z = x + noise;
    straight_through(one_hot_argmax(z.clone()), softmax_last(z))
}

/// Categorical ST-GS training output: one_hot(argmax(x + g)), gradient of softmax((x + g)/τ).
pub fn categorical_st_gs<const D: usize>(
    x: Tensor<D>,
    gumbel: Tensor<D>,
    temperature: f64,
) -> Tensor<D> {
    let z = x + gumbel;
    straight_through(one_hot_argmax(z.clone()), softmax_last(z / temperature))
}

/// What [`Discretizer::forward_categorical_with_noise`](crate::Discretizer::forward_categorical_with_noise)
/// computes for `method` with `params`, in plain tensor ops.
pub fn forward_categorical_with_noise<const D: usize>(
    method: Method,
    params: &UnitParams,
    x: Tensor<D>,
    noise: Tensor<D>,
    mode: Mode,
) -> Tensor<D> {
    let tau = params.temperature;
    match (method, mode) {
        (Method::Ste, Mode::Train) => categorical_ste(x),
        (Method::Dru, Mode::Train) => categorical_dru(x, noise),
        (Method::Gs, Mode::Train) => categorical_gs(x, noise, tau),
        (Method::StDru, Mode::Train) => categorical_st_dru(x, noise),
        (Method::StGs, Mode::Train) => categorical_st_gs(x, noise, tau),
        (Method::Gs | Method::StGs, Mode::Eval) if params.gs_eval_noise => {
            one_hot_argmax(x + noise)
        }
        (_, Mode::Eval) => one_hot_argmax(x),
    }
}
