//! The five units written with plain tensor ops: the composite reference implementation.
//!
//! Works on any Burn backend. The straight-through units use the detach trick
//! `hard.detach() + (soft − soft.detach())`, whose forward value is exactly `hard` and whose
//! gradient is that of `soft`. Unlike the backend extension, a noise tensor that requires a
//! gradient gets one here. The tests compare [`crate::Discretizer`] with these functions.

use burn::tensor::{IndexingUpdateOp, Tensor};

use crate::{Discretizer, DiscretizerConfig, Method, Mode, NoiseKind, Unit, UnitParams, unit};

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

/// What [`Discretizer::forward_with_noise`] computes, in plain tensor ops.
pub fn forward_with_noise<const D: usize>(
    unit: &Discretizer,
    x: Tensor<D>,
    noise: Tensor<D>,
    mode: Mode,
) -> Tensor<D> {
    let tau = unit.temperature();
    match (unit.method(), mode) {
        (Method::Ste, Mode::Train) => ste(x),
        (Method::Dru, Mode::Train) => dru(x, noise),
        (Method::Gs, Mode::Train) => gs(x, noise, tau),
        (Method::StDru, Mode::Train) => st_dru(x, noise),
        (Method::StGs, Mode::Train) => st_gs(x, noise, tau),
        (Method::Gs | Method::StGs, Mode::Eval) if unit.gs_eval_noise() => heaviside(x + noise),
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

/// What [`Discretizer::forward_categorical_with_noise`] computes, in plain tensor ops.
pub fn forward_categorical_with_noise<const D: usize>(
    unit: &Discretizer,
    x: Tensor<D>,
    noise: Tensor<D>,
    mode: Mode,
) -> Tensor<D> {
    let tau = unit.temperature();
    match (unit.method(), mode) {
        (Method::Ste, Mode::Train) => categorical_ste(x),
        (Method::Dru, Mode::Train) => categorical_dru(x, noise),
        (Method::Gs, Mode::Train) => categorical_gs(x, noise, tau),
        (Method::StDru, Mode::Train) => categorical_st_dru(x, noise),
        (Method::StGs, Mode::Train) => categorical_st_gs(x, noise, tau),
        (Method::Gs | Method::StGs, Mode::Eval) if unit.gs_eval_noise() => {
            one_hot_argmax(x + noise)
        }
        (_, Mode::Eval) => one_hot_argmax(x),
    }
}

// ---- the five as a user's own unit ----

/// One of the five units written as a user's own [`Unit`] with these plain tensor ops: what a
/// unit of your own looks like when it takes its noise ([`Unit::noise_kind`]), and the unit
/// the tests train in place of the built-in method — the library draws it the same noise as
/// the built-in unit, so it trains (single runs and populations alike) as the method does, up
/// to the rounding of the composite ops. Named `reference-<method>` (`reference-st-dru`, …).
#[derive(Clone, Debug)]
pub struct ReferenceUnit {
    method: Method,
    name: String,
}

impl ReferenceUnit {
    /// `method` in plain tensor ops.
    pub fn new(method: Method) -> Self {
        Self {
            method,
            name: format!("reference-{}", method.name()),
        }
    }

    /// The built-in unit of the same method with `params`.
    fn builtin(&self, params: &UnitParams) -> Discretizer {
        DiscretizerConfig::new(self.method)
            .with_noise_std(params.noise_std)
            .with_temperature(params.temperature)
            .with_gs_eval_noise(params.gs_eval_noise)
            .init()
    }
}

impl Unit for ReferenceUnit {
    fn name(&self) -> &str {
        &self.name
    }

    fn noise_kind(&self, mode: Mode, params: &UnitParams) -> Option<NoiseKind> {
        Some(self.builtin(params).noise_kind(mode))
    }

    fn forward_with_noise(
        &self,
        x: Tensor<2>,
        noise: Option<Tensor<2>>,
        mode: Mode,
        params: &UnitParams,
    ) -> Tensor<2> {
        // STE and the deterministic evaluations read no noise.
        let noise = noise.unwrap_or_else(|| x.zeros_like());
        forward_with_noise(&self.builtin(params), x, noise, mode)
    }

    fn forward(&self, x: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2> {
        let noise = self.noise_kind(mode, params);
        let noise = noise.and_then(|kind| unit::sample_noise(kind, &x, params));
        self.forward_with_noise(x, noise, mode, params)
    }

    fn categorical(&self) -> bool {
        true
    }

    fn categorical_noise_kind(&self, mode: Mode, params: &UnitParams) -> Option<NoiseKind> {
        Some(self.builtin(params).categorical_noise_kind(mode))
    }

    fn forward_categorical_with_noise(
        &self,
        logits: Tensor<2>,
        noise: Option<Tensor<2>>,
        mode: Mode,
        params: &UnitParams,
    ) -> Tensor<2> {
        let noise = noise.unwrap_or_else(|| logits.zeros_like());
        forward_categorical_with_noise(&self.builtin(params), logits, noise, mode)
    }

    fn forward_categorical(&self, logits: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2> {
        let noise = self.categorical_noise_kind(mode, params);
        let noise = noise.and_then(|kind| unit::sample_noise(kind, &logits, params));
        self.forward_categorical_with_noise(logits, noise, mode, params)
    }
}
