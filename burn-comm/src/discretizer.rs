//! The discretization unit as a Burn module.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::Tensor;

use crate::method::NoiseKind;
use crate::{ConfigError, Method, Mode, backend};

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
/// The unit has no parameters; it is a [`Module`] so that it can be a field of any model.
#[derive(Module, Debug)]
pub struct Discretizer {
    #[module(skip)]
    method: Method,
    noise_std: f64,
    temperature: f64,
    gs_eval_noise: bool,
}

impl Discretizer {
    /// The unit's method.
    pub fn method(&self) -> Method {
        self.method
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
    /// with `gs_eval_noise`).
    pub fn noise_kind(&self, mode: Mode) -> NoiseKind {
        match (mode, self.method.noise_kind()) {
            (Mode::Train, kind) => kind,
            (Mode::Eval, NoiseKind::Logistic) if self.gs_eval_noise => NoiseKind::Logistic,
            (Mode::Eval, _) => NoiseKind::None,
        }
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
        let like = x.clone().detach();
        match self.noise_kind(mode) {
            NoiseKind::None => None,
            NoiseKind::Gaussian => Some(backend::gaussian_noise(like, self.noise_std as f32)),
            NoiseKind::Logistic => Some(backend::logistic_noise(like)),
        }
    }

    /// Applies the unit, drawing its noise from the device RNG.
    ///
    /// # Shapes
    /// - `x`: any shape `[..]` (C-Net outputs, one element per bit)
    /// - output: the same shape
    pub fn forward<const D: usize>(&self, x: Tensor<D>, mode: Mode) -> Tensor<D> {
        match self.sample_noise(&x, mode) {
            Some(noise) => self.forward_with_noise(x, noise, mode),
            None => self.apply(x, None, mode),
        }
    }

    /// Applies the unit with explicit noise: n ~ N(0, σ_G²) for DRU / ST-DRU, L ~ Logistic(0, 1)
    /// for GS / ST-GS (ignored where the method or mode uses none). The noise gets no gradient.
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
        self.apply(x, Some(noise), mode)
    }

    fn apply<const D: usize>(
        &self,
        x: Tensor<D>,
        noise: Option<Tensor<D>>,
        mode: Mode,
    ) -> Tensor<D> {
        let tau = self.temperature as f32;
        let needs = |noise: Option<Tensor<D>>| {
            noise.expect("a noisy unit was called without noise; use forward or forward_with_noise")
        };
        match (self.method, mode, self.noise_kind(mode)) {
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
