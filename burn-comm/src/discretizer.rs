//! The discretization unit as a Burn module.

use std::sync::Arc;

use burn::config::Config;
use burn::module::Module;
use burn::tensor::Tensor;

use crate::method::NoiseKind;
use crate::{ConfigError, Method, Mode, Unit, UnitParams, backend, unit};

/// Configuration of a [`Discretizer`].
///
/// ```
/// use burn_comm::{DiscretizerConfig, Method};
/// let config = DiscretizerConfig::new(Method::StDru).with_noise_std(0.5);
/// assert!(config.validate().is_ok());
/// assert!(DiscretizerConfig::new(Method::Gs).with_temperature(0.0).validate().is_err());
/// ```
#[derive(Config, Debug, PartialEq)]
pub struct DiscretizerConfig {
    /// Which of the five units.
    pub method: Method,
    /// σ_G, standard deviation of the Gaussian noise n ~ N(0, σ_G²) of DRU and ST-DRU.
    /// The original DIAL uses 2.
    #[config(default = 2.0)]
    pub noise_std: f64,
    /// τ, the softmax temperature of GS and ST-GS.
    #[config(default = 1.0)]
    pub temperature: f64,
    /// Whether GS and ST-GS keep their Gumbel noise in evaluation, H(x + L), as the paper does
    /// (and blames for their evaluation errors); `false` gives the deterministic H(x), as EGG does.
    #[config(default = true)]
    pub gs_eval_noise: bool,
}

impl DiscretizerConfig {
    /// Checks σ_G ≥ 0 and τ > 0 (both finite).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(ConfigError::NoiseStd(self.noise_std));
        }
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return Err(ConfigError::Temperature(self.temperature));
        }
        Ok(())
    }

    /// Builds the unit, or returns the validation error.
    pub fn try_init(&self) -> Result<Discretizer, ConfigError> {
        self.validate()?;
        Ok(Discretizer {
            method: self.method,
            noise_std: self.noise_std,
            temperature: self.temperature,
            gs_eval_noise: self.gs_eval_noise,
            custom: None,
        })
    }

    /// Builds the unit.
    ///
    /// # Panics
    /// If the configuration is invalid (see [`DiscretizerConfig::validate`]); use
    /// [`DiscretizerConfig::try_init`] for user input.
    pub fn init(&self) -> Discretizer {
        self.try_init()
            .unwrap_or_else(|err| panic!("invalid DiscretizerConfig: {err}"))
    }
}

/// A discretization unit: turns C-Net outputs x into (surrogate-differentiable) message bits.
///
/// Elementwise, one bit per element; bit = 1 where the argument is > 0, so H(0) = 0.
/// With n ~ N(0, σ_G²), L ~ Logistic(0, 1), σ the sigmoid and τ the temperature:
///
/// | method | [`Mode::Train`] forward | backward d/dx          | [`Mode::Eval`]     |
/// |--------|-------------------------|------------------------|--------------------|
/// | STE    | H(x)                    | 1                      | H(x)               |
/// | DRU    | σ(x + n)                | σ'(x + n)              | H(x)               |
/// | GS     | σ((x + L)/τ)            | σ'((x + L)/τ)/τ        | H(x + L) (or H(x)) |
/// | ST-DRU | H(x + n)                | σ'(x + n)              | H(x)               |
/// | ST-GS  | H(x + L)                | σ'((x + L)/τ)/τ        | H(x + L) (or H(x)) |
///
/// GS is written with the identity softmax((log σ(x) + g₁)/τ, (log(1 − σ(x)) + g₂)/τ)\[0\]
/// = σ((x + L)/τ) with L = g₁ − g₂, and one_hot(argmax\[gᵢ + log πᵢ\])\[0\] = H(x + L).
/// Evaluation outputs carry no gradient (H' = 0 almost everywhere); the noise never gets one.
///
/// [`Discretizer::forward_categorical`] gives the same five units over K-symbol vocabularies
/// (one-hot messages over the last dimension); [`Discretizer::with_unit`] puts a user's own
/// [`Unit`] in place of the built-in method.
///
/// The unit has no parameters; it is a [`Module`] so that it can be a field of any model.
#[derive(Module, Debug)]
pub struct Discretizer {
    #[module(skip)]
    method: Method,
    noise_std: f64,
    temperature: f64,
    gs_eval_noise: bool,
    /// A user's own unit, in place of `method` where set.
    #[module(skip)]
    custom: Option<Arc<dyn Unit>>,
}

impl Discretizer {
    /// The unit's built-in method (the configured one; see [`Discretizer::custom_unit`] for a
    /// user's own unit in its place).
    pub fn method(&self) -> Method {
        self.method
    }

    /// This unit with a user's own [`Unit`] in place of the built-in method, keeping σ_G, τ
    /// and `gs_eval_noise`, which the unit receives as [`UnitParams`].
    pub fn with_unit(mut self, unit: Arc<dyn Unit>) -> Self {
        self.custom = Some(unit);
        self
    }

    /// The user's own unit, if one replaces the built-in method.
    pub fn custom_unit(&self) -> Option<&Arc<dyn Unit>> {
        self.custom.as_ref()
    }

    /// The unit's name: the user's unit's, or the method's (`"st-dru"`, …).
    pub fn name(&self) -> &str {
        match &self.custom {
            Some(unit) => unit.name(),
            None => self.method.name(),
        }
    }

    /// σ_G, τ and `gs_eval_noise`, as a user's unit receives them.
    pub fn params(&self) -> UnitParams {
        UnitParams {
            noise_std: self.noise_std,
            temperature: self.temperature,
            gs_eval_noise: self.gs_eval_noise,
        }
    }

    /// σ_G.
    pub fn noise_std(&self) -> f64 {
        self.noise_std
    }

    /// τ.
    pub fn temperature(&self) -> f64 {
        self.temperature
    }

    /// Whether GS / ST-GS keep their noise in evaluation.
    pub fn gs_eval_noise(&self) -> bool {
        self.gs_eval_noise
    }

    /// Which noise the unit adds in `mode` (none for STE, and in evaluation except GS / ST-GS
    /// with `gs_eval_noise`); a user's own unit's [`Unit::noise_kind`] (none where it draws
    /// its own).
    pub fn noise_kind(&self, mode: Mode) -> NoiseKind {
        match &self.custom {
            Some(unit) => unit
                .noise_kind(mode, &self.params())
                .unwrap_or(NoiseKind::None),
            None => self.builtin_noise_kind(mode),
        }
    }

    /// Whether the unit's noise is drawn for it ([`Discretizer::sample_noise`]) and can be
    /// given ([`Discretizer::forward_with_noise`]): every built-in unit, and a user's own unit
    /// that says which noise it takes ([`Unit::noise_kind`] and, for symbols,
    /// [`Unit::categorical_noise_kind`]). A population trains only such units: it draws each
    /// member's noise from the member's own stream.
    pub fn takes_noise(&self, categorical: bool) -> bool {
        let Some(unit) = &self.custom else {
            return true;
        };
        let p = self.params();
        [Mode::Train, Mode::Eval]
            .into_iter()
            .all(|mode| match categorical {
                false => unit.noise_kind(mode, &p).is_some(),
                true => unit.categorical_noise_kind(mode, &p).is_some(),
            })
    }

    fn builtin_noise_kind(&self, mode: Mode) -> NoiseKind {
        self.method.noise_kind_in(mode, self.gs_eval_noise)
    }

    /// Draws the noise `forward` would use for `x` in `mode` from the device RNG
    /// (seed it with `device.seed(..)`): n ~ N(0, σ_G²) or L ~ Logistic(0, 1), or `None`.
    /// The same seed and the same order of draws give the same noise; on Flex and NdArray the
    /// RNG is one per process, so draws from other threads change the stream.
    ///
    /// On the CPU backends a 64-bit seed is drawn from the device RNG and a fast generator
    /// makes the draws (Gaussian |n| ≤ 5.9σ_G, logistic |L| ≤ 16.6); see
    /// [`DiscretizeBackend`](crate::backend::DiscretizeBackend).
    pub fn sample_noise<const D: usize>(&self, x: &Tensor<D>, mode: Mode) -> Option<Tensor<D>> {
        // (The binary built-in units never draw per-category Gumbel noise.)
        unit::sample_noise(self.noise_kind(mode), x, &self.params())
    }

    /// Applies the unit, drawing its noise from the device RNG (a user's own unit that draws
    /// its own: its [`Unit::forward`]).
    ///
    /// # Shapes
    /// - `x`: any shape `[..]` (C-Net outputs, one element per bit)
    /// - output: the same shape
    pub fn forward<const D: usize>(&self, x: Tensor<D>, mode: Mode) -> Tensor<D> {
        if let Some(unit) = &self.custom {
            let p = self.params();
            if unit.noise_kind(mode, &p).is_none() {
                return on_rows(x, |rows| unit.forward(rows, mode, &p));
            }
        }
        match self.sample_noise(&x, mode) {
            Some(noise) => self.forward_with_noise(x, noise, mode),
            None => self.apply(x, None, mode),
        }
    }

    /// Applies the unit with explicit noise: n ~ N(0, σ_G²) for DRU / ST-DRU, L ~ Logistic(0, 1)
    /// for GS / ST-GS, a user's own unit's [`Unit::noise_kind`] (ignored where the method or
    /// mode uses none, and by a user's own unit that draws its own). The noise gets no
    /// gradient.
    ///
    /// # Shapes
    /// - `x`, `noise`, output: the same shape `[..]`
    ///
    /// # Panics
    /// If `noise` does not have the shape of `x`.
    pub fn forward_with_noise<const D: usize>(
        &self,
        x: Tensor<D>,
        noise: Tensor<D>,
        mode: Mode,
    ) -> Tensor<D> {
        assert_eq!(
            x.shape(),
            noise.shape(),
            "Discretizer::forward_with_noise: noise must have the shape of x"
        );
        if let Some(unit) = &self.custom {
            let p = self.params();
            return match unit.noise_kind(mode, &p) {
                None => self.forward(x, mode),
                Some(NoiseKind::None) => self.apply(x, None, mode),
                Some(_) => self.apply(x, Some(noise), mode),
            };
        }
        self.apply(x, Some(noise), mode)
    }

    /// Which noise the categorical unit adds in `mode`: n ~ N(0, σ_G²) per category for DRU /
    /// ST-DRU, g ~ Gumbel(0, 1) per category for GS / ST-GS (in evaluation only with
    /// `gs_eval_noise`), none for STE; a user's own unit's [`Unit::categorical_noise_kind`]
    /// (none where it draws its own).
    pub fn categorical_noise_kind(&self, mode: Mode) -> NoiseKind {
        if let Some(unit) = &self.custom {
            let kind = unit.categorical_noise_kind(mode, &self.params());
            return kind.unwrap_or(NoiseKind::None);
        }
        self.method
            .categorical_noise_kind_in(mode, self.gs_eval_noise)
    }

    /// Draws the noise `forward_categorical` would use for `logits` in `mode` from the device
    /// RNG (on the CPU backends through the same fast generator as the bits; Gumbel draws
    /// −2.8 ≤ g ≤ 16.6).
    pub fn sample_categorical_noise<const D: usize>(
        &self,
        logits: &Tensor<D>,
        mode: Mode,
    ) -> Option<Tensor<D>> {
        unit::sample_noise(self.categorical_noise_kind(mode), logits, &self.params())
    }

    /// Applies the unit to categorical messages, drawing its noise from the device RNG: one
    /// symbol from a vocabulary of K per row of the last dimension, one autodiff node per call.
    /// With n ~ N(0, σ_G²) and g ~ Gumbel(0, 1) per category and S(z) = softmax(z) over the
    /// last dimension:
    ///
    /// | method | [`Mode::Train`] forward  | backward               | [`Mode::Eval`]         |
    /// |--------|--------------------------|------------------------|------------------------|
    /// | STE    | one_hot(argmax x)        | identity               | one_hot(argmax x)      |
    /// | DRU    | S(x + n)                 | Jacobian of S(x + n)   | one_hot(argmax x)      |
    /// | GS     | S((x + g)/τ)             | Jacobian of S((x+g)/τ) | one_hot(argmax(x + g)) |
    /// | ST-DRU | one_hot(argmax(x + n))   | Jacobian of S(x + n)   | one_hot(argmax x)      |
    /// | ST-GS  | one_hot(argmax(x + g))   | Jacobian of S((x+g)/τ) | one_hot(argmax(x + g)) |
    ///
    /// (GS / ST-GS evaluate one_hot(argmax x) with `gs_eval_noise = false`.) Ties break to the
    /// lowest index. K = 2 and the binary units: GS with logits [x, 0] is the binary GS (g₁ − g₂
    /// is the logistic L), its first category σ((x + L)/τ); DRU is not, since both categories
    /// get noise: [x + n₁, n₂] is the binary DRU with noise n₁ − n₂ ~ N(0, 2σ_G²).
    ///
    /// # Shapes
    /// - `logits`: `[.., K]` with K ≥ 2; output: the same shape.
    ///
    /// # Panics
    /// If the last dimension is smaller than 2.
    pub fn forward_categorical<const D: usize>(&self, logits: Tensor<D>, mode: Mode) -> Tensor<D> {
        check_vocab(&logits);
        if let Some(unit) = &self.custom {
            let p = self.params();
            if unit.categorical_noise_kind(mode, &p).is_none() {
                return on_rows(logits, |rows| unit.forward_categorical(rows, mode, &p));
            }
        }
        let noise = self.sample_categorical_noise(&logits, mode);
        self.apply_categorical(logits, noise, mode)
    }

    /// [`Discretizer::forward_categorical`] with explicit noise (n ~ N(0, σ_G²) for DRU /
    /// ST-DRU, g ~ Gumbel(0, 1) for GS / ST-GS; ignored where the method or mode uses none).
    ///
    /// # Shapes
    /// - `logits`, `noise`, output: `[.., K]` with K ≥ 2.
    ///
    /// # Panics
    /// If `noise` does not have the shape of `logits`, or K < 2.
    pub fn forward_categorical_with_noise<const D: usize>(
        &self,
        logits: Tensor<D>,
        noise: Tensor<D>,
        mode: Mode,
    ) -> Tensor<D> {
        assert_eq!(
            logits.shape(),
            noise.shape(),
            "Discretizer::forward_categorical_with_noise: noise must have the shape of logits"
        );
        check_vocab(&logits);
        if let Some(unit) = &self.custom {
            let p = self.params();
            return match unit.categorical_noise_kind(mode, &p) {
                None => self.forward_categorical(logits, mode),
                Some(NoiseKind::None) => self.apply_categorical(logits, None, mode),
                Some(_) => self.apply_categorical(logits, Some(noise), mode),
            };
        }
        self.apply_categorical(logits, Some(noise), mode)
    }

    fn apply_categorical<const D: usize>(
        &self,
        x: Tensor<D>,
        noise: Option<Tensor<D>>,
        mode: Mode,
    ) -> Tensor<D> {
        if let Some(unit) = &self.custom {
            let p = self.params();
            return on_rows_with(x, noise, |x, n| {
                unit.forward_categorical_with_noise(x, n, mode, &p)
            });
        }
        let tau = self.temperature as f32;
        let needs = |noise: Option<Tensor<D>>| {
            noise.expect("a noisy unit was called without noise; use forward_categorical")
        };
        match (self.method, mode, self.categorical_noise_kind(mode)) {
            (Method::Ste, Mode::Train, _) => backend::categorical_ste(x),
            (Method::Dru, Mode::Train, _) => backend::categorical_relaxed(x, needs(noise), 1.0),
            (Method::StDru, Mode::Train, _) => {
                backend::categorical_straight_through(x, needs(noise), 1.0)
            }
            (Method::Gs, Mode::Train, _) => backend::categorical_relaxed(x, needs(noise), tau),
            (Method::StGs, Mode::Train, _) => {
                backend::categorical_straight_through(x, needs(noise), tau)
            }
            (_, Mode::Eval, NoiseKind::Gumbel) => backend::one_hot_argmax_shifted(x, needs(noise)),
            (_, Mode::Eval, _) => backend::one_hot_argmax(x),
        }
    }

    fn apply<const D: usize>(
        &self,
        x: Tensor<D>,
        noise: Option<Tensor<D>>,
        mode: Mode,
    ) -> Tensor<D> {
        if let Some(unit) = &self.custom {
            let p = self.params();
            return on_rows_with(x, noise, |x, n| unit.forward_with_noise(x, n, mode, &p));
        }
        let tau = self.temperature as f32;
        let needs = |noise: Option<Tensor<D>>| {
            noise.expect("a noisy unit was called without noise; use forward or forward_with_noise")
        };
        match (self.method, mode, self.builtin_noise_kind(mode)) {
            (Method::Ste, Mode::Train, _) => backend::ste(x),
            (Method::Dru, Mode::Train, _) => backend::relaxed(x, needs(noise), 1.0),
            (Method::StDru, Mode::Train, _) => backend::straight_through(x, needs(noise), 1.0),
            (Method::Gs, Mode::Train, _) => backend::relaxed(x, needs(noise), tau),
            (Method::StGs, Mode::Train, _) => backend::straight_through(x, needs(noise), tau),
            (_, Mode::Eval, NoiseKind::Logistic) => backend::heaviside_shifted(x, needs(noise)),
            (_, Mode::Eval, _) => backend::heaviside(x),
        }
    }
}

fn check_vocab<const D: usize>(logits: &Tensor<D>) {
    let k = logits.dims()[D - 1];
    assert!(
        k >= 2,
        "a categorical unit needs K ≥ 2 categories in the last dimension, got {k}"
    );
}

/// Runs a `[rows, last]` function on a tensor of any rank (a user's unit sees rank 2).
fn on_rows<const D: usize>(x: Tensor<D>, f: impl FnOnce(Tensor<2>) -> Tensor<2>) -> Tensor<D> {
    on_rows_with(x, None, |x, _| f(x))
}

/// [`on_rows`] of `x` with its noise (the same shape) beside it.
fn on_rows_with<const D: usize>(
    x: Tensor<D>,
    noise: Option<Tensor<D>>,
    f: impl FnOnce(Tensor<2>, Option<Tensor<2>>) -> Tensor<2>,
) -> Tensor<D> {
    let dims = x.dims();
    let last = dims[D - 1];
    let rows = x.shape().num_elements() / last.max(1);
    f(
        x.reshape([rows, last]),
        noise.map(|n| n.reshape([rows, last])),
    )
    .reshape(dims)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_values_give_errors_that_name_the_value() {
        let base = DiscretizerConfig::new(Method::StDru);
        let msg = |c: DiscretizerConfig| c.validate().unwrap_err().to_string();
        assert_eq!(
            msg(base.clone().with_noise_std(-0.5)),
            "noise_std (σ_G) must be a finite number ≥ 0, got -0.5"
        );
        assert_eq!(
            msg(base.clone().with_noise_std(f64::NAN)),
            "noise_std (σ_G) must be a finite number ≥ 0, got NaN"
        );
        assert_eq!(
            msg(base.clone().with_temperature(0.0)),
            "temperature (τ) must be a finite number > 0, got 0"
        );
        assert_eq!(
            msg(base.clone().with_temperature(f64::NAN)),
            "temperature (τ) must be a finite number > 0, got NaN"
        );
        assert!(base.with_noise_std(0.0).validate().is_ok());
    }

    #[test]
    #[should_panic = "invalid DiscretizerConfig: temperature (τ) must be a finite number > 0, got -1"]
    fn init_panics_on_an_invalid_config() {
        DiscretizerConfig::new(Method::Gs)
            .with_temperature(-1.0)
            .init();
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = DiscretizerConfig::new(Method::Dru);
        assert_eq!(
            (c.noise_std, c.temperature, c.gs_eval_noise),
            (2.0, 1.0, true)
        );
    }

    #[test]
    fn config_survives_a_json_save_load_round_trip() {
        let dir = std::env::temp_dir().join(format!("burn-comm-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("disc.json");
        for m in Method::ALL {
            let c = DiscretizerConfig::new(m)
                .with_noise_std(0.75)
                .with_temperature(0.5)
                .with_gs_eval_noise(false);
            c.save(&path).unwrap();
            assert_eq!(DiscretizerConfig::load(&path).unwrap(), c);
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"st-gs\""), "{text}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn noise_kind_follows_method_and_mode() {
        let gs = DiscretizerConfig::new(Method::Gs).init();
        assert_eq!(gs.noise_kind(Mode::Eval), NoiseKind::Logistic);
        let gs_det = DiscretizerConfig::new(Method::StGs)
            .with_gs_eval_noise(false)
            .init();
        assert_eq!(gs_det.noise_kind(Mode::Eval), NoiseKind::None);
        let st_dru = DiscretizerConfig::new(Method::StDru).init();
        assert_eq!(st_dru.noise_kind(Mode::Train), NoiseKind::Gaussian);
        assert_eq!(st_dru.noise_kind(Mode::Eval), NoiseKind::None);
    }
}
