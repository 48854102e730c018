//! A discretization unit of your own, trained by the library's trainers without forking it.

use core::fmt;

use burn::tensor::Tensor;

use crate::backend::noise;
pub use crate::method::UnitParams;
use crate::method::{Method, NoiseKind};
use crate::mode::Mode;
use crate::reference;

/// A discretization unit defined outside burn-comm: a train and an eval forward built from
/// tensor ops (or a custom backward of your own backend extension). Hand it to
/// [`Discretizer::with_unit`](crate::Discretizer::with_unit), or to the trainers
/// (`Dial::with_unit`, `ComaDial::with_unit` in burn-comm-train); the report shows it by
/// [`Unit::name`].
///
/// # Noise
/// A unit that draws its noise itself in [`Unit::forward`] (the default: [`Unit::noise_kind`]
/// is `None`) trains in single runs. A unit that says which noise it takes
/// ([`Unit::noise_kind`] is `Some`) gets it drawn by the library and passed to
/// [`Unit::forward_with_noise`] — drawn as the built-in units' noise is, from the device RNG
/// in a single run and from each member's own stream in a population
/// (`PopulationRun::create_with_unit` in burn-comm-train), so that member k trains exactly as
/// the single run of seed k. A unit without noise says `Some(NoiseKind::None)` and keeps only
/// `forward`.
///
/// ```
/// use burn::tensor::Tensor;
/// use burn_comm::{Mode, Unit, UnitParams, reference};
///
/// /// Straight-through with a sigmoid-slope surrogate: forward H(x), backward σ'(x/τ)/τ.
/// #[derive(Debug)]
/// struct SlopeSte;
///
/// impl Unit for SlopeSte {
///     fn name(&self) -> &str {
///         "slope-ste"
///     }
///     fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
///         let hard = reference::heaviside(x.clone());
///         match mode {
///             Mode::Eval => hard,
///             Mode::Train => {
///                 let soft = burn::tensor::activation::sigmoid(x / p.temperature);
///                 hard + (soft.clone() - soft.detach())
///             }
///         }
///     }
/// }
/// ```
///
/// A noisy unit, straight-through over the Gaussian noise of ST-DRU with the same slope
/// surrogate (forward H(x + n), backward σ'((x + n)/τ)/τ, n ~ N(0, σ_G²); H(x) in evaluation):
///
/// ```
/// use burn::tensor::Tensor;
/// use burn_comm::{Mode, NoiseKind, Unit, UnitParams, reference, unit};
///
/// #[derive(Debug)]
/// struct NoisySlopeSte;
///
/// impl Unit for NoisySlopeSte {
///     fn name(&self) -> &str {
///         "noisy-slope-ste"
///     }
///     fn noise_kind(&self, mode: Mode, _: &UnitParams) -> Option<NoiseKind> {
///         Some(match mode {
///             Mode::Train => NoiseKind::Gaussian,
///             Mode::Eval => NoiseKind::None,
///         })
///     }
///     fn forward_with_noise(
///         &self,
///         x: Tensor<2>,
///         noise: Option<Tensor<2>>,
///         _mode: Mode,
///         p: &UnitParams,
///     ) -> Tensor<2> {
///         match noise {
///             None => reference::heaviside(x),
///             Some(n) => {
///                 let z = x + n;
///                 let soft = burn::tensor::activation::sigmoid(z.clone() / p.temperature);
///                 reference::heaviside(z) + (soft.clone() - soft.detach())
///             }
///         }
///     }
///     // Called by your own code only: the library draws the noise itself.
///     fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
///         let noise = self.noise_kind(mode, p).and_then(|k| unit::sample_noise(k, &x, p));
///         self.forward_with_noise(x, noise, mode, p)
///     }
/// }
/// ```
pub trait Unit: fmt::Debug + Send + Sync {
    /// The unit's name in configs, metrics and reports (kebab-case; not one of the five).
    fn name(&self) -> &str;

    /// Message bits from C-Net outputs, elementwise.
    ///
    /// # Shapes
    /// - `x`: `[rows, bits]`; output: the same shape.
    fn forward(&self, x: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2>;

    /// The noise the unit takes in `mode`, drawn for it by the library and passed to
    /// [`Unit::forward_with_noise`] (elementwise, the shape of `x`): n ~ N(0, σ_G²) for
    /// [`NoiseKind::Gaussian`], L ~ Logistic(0, 1) for [`NoiseKind::Logistic`], g ~ Gumbel(0, 1)
    /// for [`NoiseKind::Gumbel`], nothing for [`NoiseKind::None`]. `None` (the default): the
    /// unit draws what it needs itself in [`Unit::forward`], and trains in single runs only.
    ///
    /// Whether it is `Some` must not depend on `mode` or `params` (a population checks it once).
    fn noise_kind(&self, mode: Mode, params: &UnitParams) -> Option<NoiseKind> {
        let _ = (mode, params);
        None
    }

    /// Message bits from C-Net outputs and the noise [`Unit::noise_kind`] asked for (`None`
    /// for [`NoiseKind::None`]); the noise gets no gradient. Called in place of
    /// [`Unit::forward`] where [`Unit::noise_kind`] is `Some`. The default ignores the noise
    /// and calls [`Unit::forward`] (a unit without noise).
    ///
    /// # Shapes
    /// - `x`, `noise`: `[rows, bits]`; output: the same shape.
    fn forward_with_noise(
        &self,
        x: Tensor<2>,
        noise: Option<Tensor<2>>,
        mode: Mode,
        params: &UnitParams,
    ) -> Tensor<2> {
        let _ = noise;
        self.forward(x, mode, params)
    }

    /// Whether the unit has a categorical form ([`Unit::forward_categorical`]).
    fn categorical(&self) -> bool {
        false
    }

    /// One-hot (or relaxed) symbols from logits over the last dimension (K categories).
    /// Only called where [`Unit::categorical`] is true.
    ///
    /// # Shapes
    /// - `logits`: `[rows, K]`; output: the same shape.
    fn forward_categorical(&self, logits: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2> {
        let _ = (logits, mode, params);
        unreachable!("unit `{}` has no categorical form", self.name())
    }

    /// [`Unit::noise_kind`] for the categorical form: the noise it takes per category (the
    /// shape of the logits), passed to [`Unit::forward_categorical_with_noise`]; `None` (the
    /// default): it draws its own in [`Unit::forward_categorical`].
    fn categorical_noise_kind(&self, mode: Mode, params: &UnitParams) -> Option<NoiseKind> {
        let _ = (mode, params);
        None
    }

    /// [`Unit::forward_categorical`] with the noise [`Unit::categorical_noise_kind`] asked for
    /// (`None` for [`NoiseKind::None`]). The default ignores it and calls
    /// [`Unit::forward_categorical`].
    ///
    /// # Shapes
    /// - `logits`, `noise`: `[rows, K]`; output: the same shape.
    fn forward_categorical_with_noise(
        &self,
        logits: Tensor<2>,
        noise: Option<Tensor<2>>,
        mode: Mode,
        params: &UnitParams,
    ) -> Tensor<2> {
        let _ = noise;
        self.forward_categorical(logits, mode, params)
    }
}

/// Noise of `kind` for a tensor shaped like `like`, drawn from the device RNG as the library
/// draws it for a unit that takes noise (seed it with `device.seed(..)`; on the CPU backends a
/// 64-bit seed from the device RNG, then the fast generator): n ~ N(0, σ_G²) with σ_G =
/// `params.noise_std`, L ~ Logistic(0, 1), g ~ Gumbel(0, 1); `None` for [`NoiseKind::None`].
/// With σ_G = 0 the Gaussian noise is zeros (nothing drawn).
pub fn sample_noise<const D: usize>(
    kind: NoiseKind,
    like: &Tensor<D>,
    params: &UnitParams,
) -> Option<Tensor<D>> {
    let like = like.clone().detach();
    match kind {
        NoiseKind::None => None,
        NoiseKind::Gaussian => Some(noise::gaussian_noise(like, params.noise_std as f32)),
        NoiseKind::Logistic => Some(noise::logistic_noise(like)),
        NoiseKind::Gumbel => Some(noise::gumbel_noise(like)),
    }
}

/// One of the five units written as a user's own [`Unit`] with [`mod@reference`]'s plain tensor ops: what a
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
}

impl Unit for ReferenceUnit {
    fn name(&self) -> &str {
        &self.name
    }

    fn noise_kind(&self, mode: Mode, params: &UnitParams) -> Option<NoiseKind> {
        Some(self.method.noise_kind_in(mode, params.gs_eval_noise))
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
        reference::forward_with_noise(self.method, params, x, noise, mode)
    }

    fn forward(&self, x: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2> {
        let noise = self.noise_kind(mode, params);
        let noise = noise.and_then(|kind| sample_noise(kind, &x, params));
        self.forward_with_noise(x, noise, mode, params)
    }

    fn categorical(&self) -> bool {
        true
    }

    fn categorical_noise_kind(&self, mode: Mode, params: &UnitParams) -> Option<NoiseKind> {
        Some(
            self.method
                .categorical_noise_kind_in(mode, params.gs_eval_noise),
        )
    }

    fn forward_categorical_with_noise(
        &self,
        logits: Tensor<2>,
        noise: Option<Tensor<2>>,
        mode: Mode,
        params: &UnitParams,
    ) -> Tensor<2> {
        let noise = noise.unwrap_or_else(|| logits.zeros_like());
        reference::forward_categorical_with_noise(self.method, params, logits, noise, mode)
    }

    fn forward_categorical(&self, logits: Tensor<2>, mode: Mode, params: &UnitParams) -> Tensor<2> {
        let noise = self.categorical_noise_kind(mode, params);
        let noise = noise.and_then(|kind| sample_noise(kind, &logits, params));
        self.forward_categorical_with_noise(logits, noise, mode, params)
    }
}
