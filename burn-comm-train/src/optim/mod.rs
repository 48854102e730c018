//! Adam and RMSprop for a population: one optimizer over modules whose every parameter has a
//! leading population dimension (`burn_comm::population`), with each member's own learning rate
//! and its own gradient-norm clipping.
//!
//! Burn's optimizers take one learning rate for the whole module and clip a parameter's
//! gradient by the norm of the whole tensor — across all members. Here, for every parameter
//! tensor θ of shape `[P, …]` and its gradient g, member p's slice is updated exactly as
//! `burn::optim::Adam` or `burn::optim::RmsProp` (with `GradientClippingConfig::Norm(c)` where
//! given) updates a single run's tensor:
//!
//! - clipping (optional, per member and per tensor, as Burn's): g_p ← g_p · min(1, c / (‖g_p‖₂ + ε_min)),
//!   ε_min the smallest positive f32;
//! - Adam ([`PopulationAdamConfig`]): moments m ← β₁ m + (1 − β₁) g, v ← β₂ v + (1 − β₂) g²
//!   (from m = v = 0), t ← t + 1; step θ_p ← θ_p − α_p · m · (√(1 − β₂ᵗ) / (1 − β₁ᵗ)) /
//!   (√v + ε √(1 − β₂ᵗ));
//! - RMSprop ([`PopulationRmsPropConfig`], Burn's: not centered, no weight decay): s ← ρ s +
//!   (1 − ρ) g² (from s = 0), d = g / (√s + ε), momentum buffer b ← μ b + d (from b = d; b = d
//!   where μ = 0); step θ_p ← θ_p − α_p · b;
//!
//! with α_p member p's learning rate. When every member steps, Adam's update runs as one pass
//! over each buffer (`burn_comm::backend::adam_step`: the same f32 operations, bit for bit the
//! tensor ops); clipping, RMSprop and a step that some members skip run as tensor ops —
//! the operations in Burn's order, so that a population of
//! one, or an ordinary module stepped with one learning rate, is bit for bit Burn's optimizer
//! (tested), and so is each member of a larger population without clipping (the update is
//! elementwise). With clipping, the norm is a reduction over the member's
//! slice, which may sum in another order than over a whole tensor: equal within f32 rounding.

mod file;

pub(crate) use file::{MemberMoments, load_member_optim, save_member_optim, set_population_optim};

use std::collections::HashMap;

use burn::config::Config;
use burn::module::{Module, ModuleMapper, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use burn_comm::backend::adam_step;

/// Configuration of a [`PopulationOptimizer`] stepping as Adam: Burn's `AdamConfig` defaults.
#[derive(Config, Debug)]
pub struct PopulationAdamConfig {
    /// β₁, the first moment's decay.
    #[config(default = 0.9)]
    pub beta_1: f32,
    /// β₂, the second moment's decay.
    #[config(default = 0.999)]
    pub beta_2: f32,
    /// ε, added to √v (scaled by the bias correction, as Burn does).
    #[config(default = 1e-5)]
    pub epsilon: f32,
    /// c: each member's gradient of each parameter tensor is clipped to this L2 norm (`None`:
    /// no clipping).
    pub grad_clip_norm: Option<f32>,
}

impl PopulationAdamConfig {
    /// The optimizer, with no state yet.
    pub fn init(&self) -> PopulationOptimizer {
        PopulationOptimizer::new(
            Rule::Adam {
                beta_1: self.beta_1,
                beta_2: self.beta_2,
                epsilon: self.epsilon,
            },
            self.grad_clip_norm,
        )
    }
}

/// Configuration of a [`PopulationOptimizer`] stepping as RMSprop: Burn's `RmsPropConfig`
/// defaults (not centered, no weight decay: the forms burn-comm's runs use).
#[derive(Config, Debug)]
pub struct PopulationRmsPropConfig {
    /// ρ, the squared gradients' smoothing (Burn's `alpha`).
    #[config(default = 0.99)]
    pub alpha: f32,
    /// μ, the momentum of the step (0: none).
    #[config(default = 0.9)]
    pub momentum: f32,
    /// ε, added to √s.
    #[config(default = 1e-5)]
    pub epsilon: f32,
    /// c: each member's gradient of each parameter tensor is clipped to this L2 norm (`None`:
    /// no clipping).
    pub grad_clip_norm: Option<f32>,
}

impl PopulationRmsPropConfig {
    /// The optimizer, with no state yet.
    pub fn init(&self) -> PopulationOptimizer {
        PopulationOptimizer::new(
            Rule::RmsProp {
                alpha: self.alpha,
                momentum: self.momentum,
                epsilon: self.epsilon,
            },
            self.grad_clip_norm,
        )
    }
}

/// The update rule of a [`PopulationOptimizer`] (see the module's documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// Adam: β₁, β₂, ε.
    Adam {
        /// β₁.
        beta_1: f32,
        /// β₂.
        beta_2: f32,
        /// ε.
        epsilon: f32,
    },
    /// RMSprop: ρ, μ, ε.
    RmsProp {
        /// ρ.
        alpha: f32,
        /// μ.
        momentum: f32,
        /// ε.
        epsilon: f32,
    },
}

/// One parameter's state, flattened to `[P, n]`, and each member's steps taken: Adam's moments
/// m (`moment_1`) and v (`moment_2`); RMSprop's momentum buffer b (`moment_1`) and squared
/// average s (`moment_2`).
#[derive(Clone, Debug)]
struct Moments {
    time: Vec<i32>,
    moment_1: Tensor<2>,
    moment_2: Tensor<2>,
}

/// Adam or RMSprop over a population; see the module's documentation for the formulas.
#[derive(Clone, Debug)]
pub struct PopulationOptimizer {
    rule: Rule,
    grad_clip_norm: Option<f32>,
    states: HashMap<ParamId, Moments>,
    /// The members stepping in the current step.
    stepping: Vec<bool>,
    /// The current step's learning rates, on the host and as a `[P, 1]` tensor on the
    /// parameters' device (made at the first parameter).
    lr: (Vec<f32>, Option<Tensor<2>>),
    /// Adam's `[P, 3]` constants of the current step for the step counts they were made for:
    /// every parameter of a module has the same counts but for one that skipped a step.
    adam_columns: Option<(Vec<i32>, Tensor<2>)>,
}

impl PopulationOptimizer {
    fn new(rule: Rule, grad_clip_norm: Option<f32>) -> Self {
        Self {
            rule,
            grad_clip_norm,
            states: HashMap::new(),
            stepping: Vec::new(),
            lr: (Vec::new(), None),
            adam_columns: None,
        }
    }

    /// The update rule.
    pub fn rule(&self) -> Rule {
        self.rule
    }

    /// One step of every parameter of `module` that has a gradient in `grads`, member p at
    /// learning rate `learning_rates[p]`. With one learning rate, any module is one member: an
    /// ordinary (single-run) module steps exactly as with Burn's optimizer.
    ///
    /// # Panics
    /// If `learning_rates` is empty, or there are several and a parameter's leading dimension is
    /// not their number.
    pub fn step<M: Module>(
        &mut self,
        learning_rates: &[f64],
        module: M,
        grads: GradientsParams,
    ) -> M {
        let all: Vec<Option<f64>> = learning_rates.iter().copied().map(Some).collect();
        self.step_members(&all, module, grads)
    }

    /// [`PopulationOptimizer::step`] where only some members step: member p at
    /// `learning_rates[p]` where it is `Some`, and where it is `None` the member is left exactly
    /// as it is — its parameters, its state and its step count t (as a single run that skips
    /// its optimizer step: COMA-DIAL's actor at α = 0).
    ///
    /// # Panics
    /// As [`PopulationOptimizer::step`].
    pub fn step_members<M: Module>(
        &mut self,
        learning_rates: &[Option<f64>],
        module: M,
        grads: GradientsParams,
    ) -> M {
        assert!(
            !learning_rates.is_empty(),
            "PopulationOptimizer::step needs one learning rate per member"
        );
        if learning_rates.iter().all(Option::is_none) {
            return module;
        }
        // This step's constants, made once for all its parameters.
        self.stepping = learning_rates.iter().map(Option::is_some).collect();
        let host = learning_rates.iter().map(|a| a.unwrap_or(0.0) as f32);
        self.lr = (host.collect(), None);
        self.adam_columns = None;
        let mut stepper = Stepper { optim: self, grads };
        module.map(&mut stepper)
    }

    /// The most steps any member has taken so far (0 before the first).
    pub fn time(&self) -> usize {
        self.states
            .values()
            .flat_map(|s| s.time.iter().map(|&t| t as usize))
            .max()
            .unwrap_or(0)
    }

    /// Parameter `id`'s state: each member's steps taken t_p and the two state tensors
    /// flattened to `[P, n]` (Adam: m, v; RMSprop: b, s — member p's row is its single run's
    /// state tensor, row-major; a member that has not stepped yet has t_p = 0 and zeros); None
    /// before any member's first step.
    pub fn moments(&self, id: ParamId) -> Option<(Vec<usize>, Tensor<2>, Tensor<2>)> {
        let s = self.states.get(&id)?;
        let time = s.time.iter().map(|&t| t as usize).collect();
        Some((time, s.moment_1.clone(), s.moment_2.clone()))
    }

    /// Sets parameter `id`'s state (as [`PopulationOptimizer::moments`] gives it: `[P, n]`
    /// tensors on the device of the parameters' inner, non-autodiff tensors), e.g. from a
    /// checkpoint.
    pub fn set_moments(
        &mut self,
        id: ParamId,
        time: &[usize],
        moment_1: Tensor<2>,
        moment_2: Tensor<2>,
    ) {
        let time = time
            .iter()
            .map(|&t| i32::try_from(t).expect("fewer than 2³¹ steps"))
            .collect();
        self.keep(id, time, (moment_1, moment_2));
    }

    /// Keeps parameter `id`'s steps taken and moments.
    fn keep(&mut self, id: ParamId, time: Vec<i32>, (moment_1, moment_2): (Tensor<2>, Tensor<2>)) {
        let moments = Moments {
            time,
            moment_1,
            moment_2,
        };
        self.states.insert(id, moments);
    }

    /// One parameter's step; `lr` is `[P, 1]`, the members' learning rates (`lr_host` on the
    /// host).
    fn update<const D: usize>(
        &mut self,
        id: ParamId,
        tensor: Tensor<D>,
        grad: Tensor<D>,
    ) -> Tensor<D> {
        let dims = tensor.dims();
        let lr = self.step_lr(&tensor.device());
        // One learning rate: the whole tensor is one member's (an ordinary module, or a
        // population of one); otherwise the leading dimension is the population's.
        let n_members = lr.dims()[0];
        assert!(
            n_members == 1 || dims[0] == n_members,
            "a parameter of leading dimension {}, {n_members} learning rates",
            dims[0]
        );
        let n = dims.iter().product::<usize>() / n_members;
        let grad = self.clipped(grad.reshape([n_members, n]));
        // Which members step (all, or those with a learning rate: the others are kept).
        let stepping: Vec<bool> = self.stepping.clone();
        let all = stepping.iter().all(|&b| b);
        let old = self.states.remove(&id);
        let (mut time, m_old, v_old) = match old {
            Some(s) => (s.time, Some(s.moment_1), Some(s.moment_2)),
            None => (vec![0; n_members], None, None),
        };
        for (t, &step) in time.iter_mut().zip(&stepping) {
            if step {
                *t += 1;
            }
        }
        let device = grad.device();
        let flat: Tensor<2> = tensor.reshape([n_members, n]);
        if let (true, Rule::Adam { beta_1, beta_2, .. }) = (all, self.rule) {
            // Every member steps: one pass over the buffers (burn_comm::backend::adam_step),
            // the same f32 operations as the tensor ops below.
            let columns = self.step_columns(&time, &device);
            let moments = m_old.zip(v_old);
            let (updated, moment_1, moment_2) =
                adam_step(flat, grad, moments, columns, (beta_1, beta_2));
            self.keep(id, time, (moment_1, moment_2));
            return updated.reshape(dims);
        }
        let (moment_1, moment_2, direction) =
            self.direction(grad, m_old.clone(), v_old.clone(), &time);
        let delta = direction.mul(lr.clone());
        let stepped = flat.clone() - delta;
        let (moment_1, moment_2, updated) = if all {
            (moment_1, moment_2, stepped)
        } else {
            let old = (m_old, v_old, flat);
            hold_still(&stepping, (moment_1, moment_2, stepped), old)
        };
        self.keep(id, time, (moment_1, moment_2));
        updated.reshape(dims)
    }

    /// Adam's `[P, 3]` constants of steps `time` on `device`, made once per step.
    fn step_columns(&mut self, time: &[i32], device: &Device) -> Tensor<2> {
        if let Some((made_for, columns)) = &self.adam_columns
            && made_for.as_slice() == time
        {
            return columns.clone();
        }
        let columns = self.adam_columns(time, device);
        self.adam_columns = Some((time.to_vec(), columns.clone()));
        columns
    }

    /// The current step's `[P, 1]` learning rates on `device` (made once per step).
    fn step_lr(&mut self, device: &Device) -> Tensor<2> {
        let (host, tensor) = &mut self.lr;
        let lr = tensor.get_or_insert_with(|| {
            Tensor::from_data(TensorData::new(host.clone(), [host.len(), 1]), device)
        });
        lr.clone()
    }

    /// Adam's per-member constants of this step, `[P, 3]`: the bias-corrected factor, ε̂ and
    /// the learning rate (see [`adam_corrections`]).
    fn adam_columns(&self, time: &[i32], device: &Device) -> Tensor<2> {
        let Rule::Adam {
            beta_1,
            beta_2,
            epsilon,
        } = self.rule
        else {
            unreachable!("Adam's constants of an Adam step")
        };
        let values = time
            .iter()
            .zip(&self.lr.0)
            .flat_map(|(&t, &a)| {
                let (factor, eps) = adam_corrections((beta_1, beta_2, epsilon), t.max(1));
                [factor, eps, a]
            })
            .collect();
        Tensor::from_data(TensorData::new(values, [time.len(), 3]), device)
    }

    /// Burn's clip_by_norm per member of `[P, n]` gradients: × threshold / (‖g‖ +
    /// min_positive), at most 1.
    ///
    /// # Shapes
    /// - `grad`: `[P, n]`; output: the same shape.
    fn clipped(&self, grad: Tensor<2>) -> Tensor<2> {
        let Some(threshold) = self.grad_clip_norm else {
            return grad;
        };
        let norm = grad.clone().square().sum_dim(1).sqrt();
        let coef = norm
            .ones_like()
            .mul_scalar(threshold)
            .div(norm.add_scalar(f32::MIN_POSITIVE))
            .clamp_max(1.0);
        grad.mul(coef)
    }

    /// The rule's new moments and step direction (before the learning rate).
    ///
    /// # Shapes
    /// - `grad`, the moments and the direction: `[P, n]`; `time`: P step counts.
    fn direction(
        &self,
        grad: Tensor<2>,
        m_old: Option<Tensor<2>>,
        v_old: Option<Tensor<2>>,
        time: &[i32],
    ) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
        match self.rule {
            Rule::Adam {
                beta_1,
                beta_2,
                epsilon,
            } => adam((beta_1, beta_2, epsilon), grad, m_old, v_old, time),
            Rule::RmsProp {
                alpha,
                momentum,
                epsilon,
            } => rmsprop((alpha, momentum, epsilon), grad, m_old, v_old),
        }
    }
}

/// Adam's new moments and its step direction (before the learning rate) for `[P, n]` gradients.
fn adam(
    (beta_1, beta_2, epsilon): (f32, f32, f32),
    grad: Tensor<2>,
    m_old: Option<Tensor<2>>,
    v_old: Option<Tensor<2>>,
    time: &[i32],
) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let n_members = grad.dims()[0];
    let (moment_1, moment_2) = match (m_old, v_old) {
        (Some(m), Some(v)) => (
            m.mul_scalar(beta_1)
                .add(grad.clone().mul_scalar(1.0 - beta_1)),
            v.mul_scalar(beta_2)
                .add(grad.square().mul_scalar(1.0 - beta_2)),
        ),
        _ => (
            grad.clone().mul_scalar(1.0 - beta_1),
            grad.square().mul_scalar(1.0 - beta_2),
        ),
    };
    // Burn's bias corrections of step t, in its f32 arithmetic: one scalar when every member
    // is at the same step (always, but for COMA-DIAL actors that skipped steps), else a [P, 1]
    // column of the same f32 values.
    let corrections = |t: i32| adam_corrections((beta_1, beta_2, epsilon), t);
    let device = moment_1.device();
    let direction = if time.iter().all(|&t| t == time[0]) {
        let (factor, eps) = corrections(time[0]);
        moment_1
            .clone()
            .mul_scalar(factor)
            .div(moment_2.clone().sqrt().add_scalar(eps))
    } else {
        let (factors, eps): (Vec<f32>, Vec<f32>) =
            time.iter().map(|&t| corrections(t.max(1))).unzip();
        let column = |v: Vec<f32>| -> Tensor<2> {
            Tensor::from_data(TensorData::new(v, [n_members, 1]), &device)
        };
        moment_1
            .clone()
            .mul(column(factors))
            .div(moment_2.clone().sqrt().add(column(eps)))
    };
    (moment_1, moment_2, direction)
}

/// Burn's bias corrections of Adam's step t, in its f32 arithmetic: the factor
/// √(1 − β₂ᵗ) / (1 − β₁ᵗ) of the first moment and ε √(1 − β₂ᵗ).
fn adam_corrections((beta_1, beta_2, epsilon): (f32, f32, f32), t: i32) -> (f32, f32) {
    let bias_correction2_sqrt = (1.0 - beta_2.powi(t)).sqrt();
    let combined_factor = bias_correction2_sqrt / (1.0 - beta_1.powi(t));
    (combined_factor, epsilon * bias_correction2_sqrt)
}

/// RMSprop's new momentum buffer and squared average and its step direction (before the
/// learning rate), in Burn's operations: `SquareAvgState`, `CenteredState` (not centered: the
/// average is s), `RmsPropMomentum`.
fn rmsprop(
    (alpha, momentum, epsilon): (f32, f32, f32),
    grad: Tensor<2>,
    b_old: Option<Tensor<2>>,
    s_old: Option<Tensor<2>>,
) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let square_avg = match s_old {
        Some(s) => s
            .mul_scalar(alpha)
            .add(grad.clone().square().mul_scalar(1.0 - alpha)),
        None => grad.clone().square().mul_scalar(1.0 - alpha),
    };
    let scaled = grad.div(square_avg.clone().sqrt().add_scalar(epsilon));
    let buf = match b_old {
        Some(b) if momentum > 0.0 => b.mul_scalar(momentum).add(scaled),
        _ => scaled,
    };
    (buf.clone(), square_avg, buf)
}

struct Stepper<'a> {
    optim: &'a mut PopulationOptimizer,
    grads: GradientsParams,
}

impl ModuleMapper for Stepper<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (id, tensor, mapper) = param.consume();
        let Some(grad) = self.grads.remove::<D>(id) else {
            return Param::from_mapped_value(id, tensor, mapper);
        };
        let require_grad = tensor.is_require_grad();
        let updated = self.optim.update(id, tensor.inner(), grad);
        let mut updated = Tensor::from_inner(updated);
        if require_grad {
            updated = updated.require_grad();
        }
        Param::from_mapped_value(id, updated, mapper)
    }
}

/// The new moments and parameters `new` where a member steps (`stepping`), its old ones `old`
/// where it does not (moments of zeros before its first step): x · 1 + y · 0 is x exactly for
/// finite values.
///
/// # Shapes
/// - every tensor `[P, n]`
fn hold_still(
    stepping: &[bool],
    (moment_1, moment_2, stepped): (Tensor<2>, Tensor<2>, Tensor<2>),
    (m_old, v_old, flat): (Option<Tensor<2>>, Option<Tensor<2>>, Tensor<2>),
) -> (Tensor<2>, Tensor<2>, Tensor<2>) {
    let mask: Vec<f32> = stepping.iter().map(|&b| f32::from(u8::from(b))).collect();
    let device = flat.device();
    let keep = Tensor::<2>::from_data(TensorData::new(mask, [stepping.len(), 1]), &device);
    let skip = keep.clone().neg().add_scalar(1.0);
    let blend = |new: Tensor<2>, old: Tensor<2>| new * keep.clone() + old * skip.clone();
    let zeros = || moment_1.zeros_like();
    (
        blend(moment_1.clone(), m_old.unwrap_or_else(zeros)),
        blend(moment_2.clone(), v_old.unwrap_or_else(zeros)),
        blend(stepped, flat),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::optim::grad_clipping::GradientClippingConfig;
    use burn::optim::{AdamConfig, ModuleOptimizer, RmsPropConfig};
    use burn::tensor::{Device, Distribution};

    /// One parameter tensor, for a single run.
    #[derive(Module, Debug)]
    struct Single {
        w: Param<Tensor<2>>,
    }

    /// The same, for a population: `[P, rows, cols]`.
    #[derive(Module, Debug)]
    struct Population {
        w: Param<Tensor<3>>,
    }

    fn device() -> Device {
        burn_comm::device::default_cpu_device().autodiff()
    }

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap()
    }

    /// ∂ Σ(w ⊙ c) / ∂w = c exactly: both optimizers see the very same gradients.
    fn single_step(optim: &mut ModuleOptimizer, lr: f64, m: Single, c: &Tensor<2>) -> Single {
        let loss = (m.w.val() * c.clone()).sum();
        let grads = GradientsParams::from_grads(loss.backward(), &m);
        optim.step(lr, m, grads)
    }

    fn population_step(
        optim: &mut PopulationOptimizer,
        lrs: &[f64],
        m: Population,
        c: &Tensor<3>,
    ) -> Population {
        let loss = (m.w.val() * c.clone()).sum();
        let grads = GradientsParams::from_grads(loss.backward(), &m);
        optim.step(lrs, m, grads)
    }

    /// Gradients of several scales, so that clipping engages on some steps and not others.
    fn gradients(d: &Device, steps: usize, shape: [usize; 2]) -> Vec<Tensor<2>> {
        d.seed(11);
        (0..steps)
            .map(|s| {
                Tensor::random(shape, Distribution::Normal(0.0, 1.0), d)
                    .mul_scalar(0.3 * (1 + s % 4) as f32)
            })
            .collect()
    }

    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Kind {
        Adam,
        RmsProp,
    }

    /// Burn's optimizer of `kind` (its defaults), clipping at `clip`.
    fn burns(kind: Kind, clip: Option<f32>) -> ModuleOptimizer {
        let clip = clip.map(GradientClippingConfig::Norm);
        match kind {
            Kind::Adam => AdamConfig::new().with_grad_clipping(clip).init(),
            Kind::RmsProp => RmsPropConfig::new().with_grad_clipping(clip).init(),
        }
    }

    /// Ours, of the same rule.
    fn ours(kind: Kind, clip: Option<f32>) -> PopulationOptimizer {
        match kind {
            Kind::Adam => PopulationAdamConfig::new().with_grad_clip_norm(clip).init(),
            Kind::RmsProp => PopulationRmsPropConfig::new()
                .with_grad_clip_norm(clip)
                .init(),
        }
    }

    fn run_both(kind: Kind, clip: Option<f32>, lrs: &[f64]) -> (Vec<Vec<f32>>, Vec<f32>) {
        let d = device();
        let shape = [4, 7];
        let p = lrs.len();
        d.seed(5);
        let starts: Vec<Tensor<2>> = (0..p)
            .map(|_| Tensor::random(shape, Distribution::Normal(0.0, 1.0), &d))
            .collect();
        let per_member: Vec<Vec<Tensor<2>>> = (0..p)
            .map(|k| {
                gradients(&d, 6, shape)
                    .into_iter()
                    .map(|g| g.mul_scalar(1.0 + k as f32))
                    .collect()
            })
            .collect();
        // P single runs with Burn's optimizer.
        let singles = (0..p)
            .map(|k| {
                let mut optim = burns(kind, clip);
                let mut m = Single {
                    w: Param::from_tensor(starts[k].clone()),
                };
                for c in &per_member[k] {
                    m = single_step(&mut optim, lrs[k], m, c);
                }
                values(m.w.val())
            })
            .collect();
        // One population.
        let mut optim = ours(kind, clip);
        let mut m = Population {
            w: Param::from_tensor(Tensor::stack(starts, 0)),
        };
        for s in 0..6 {
            let c = Tensor::stack(per_member.iter().map(|g| g[s].clone()).collect(), 0);
            m = population_step(&mut optim, lrs, m, &c);
        }
        assert_eq!(optim.time(), 6);
        (singles, values(m.w.val()))
    }

    #[test]
    fn a_member_that_skips_steps_is_a_single_run_that_skips_them_bit_for_bit() {
        // Member 1 skips steps 0 and 3, member 2 steps 2 to 4 (COMA-DIAL's actor at α = 0).
        let skips =
            |k: usize, s: usize| (k == 1 && (s == 0 || s == 3)) || (k == 2 && (2..5).contains(&s));
        let d = device();
        let (shape, p, lr) = ([3, 5], 3, 2e-3);
        d.seed(9);
        let starts: Vec<Tensor<2>> = (0..p)
            .map(|_| Tensor::random(shape, Distribution::Normal(0.0, 1.0), &d))
            .collect();
        let grads = gradients(&d, 7, shape);
        let singles: Vec<Vec<f32>> = (0..p)
            .map(|k| {
                let mut optim = AdamConfig::new().init();
                let mut m = Single {
                    w: Param::from_tensor(starts[k].clone()),
                };
                for (s, c) in grads.iter().enumerate() {
                    if !skips(k, s) {
                        m = single_step(&mut optim, lr, m, &c.clone().mul_scalar(1.0 + k as f32));
                    }
                }
                values(m.w.val())
            })
            .collect();
        let mut optim = PopulationAdamConfig::new().init();
        let mut m = Population {
            w: Param::from_tensor(Tensor::stack(starts, 0)),
        };
        for (s, g) in grads.iter().enumerate() {
            let c = Tensor::stack(
                (0..p)
                    .map(|k| g.clone().mul_scalar(1.0 + k as f32))
                    .collect(),
                0,
            );
            let lrs: Vec<Option<f64>> = (0..p).map(|k| (!skips(k, s)).then_some(lr)).collect();
            let loss = (m.w.val() * c).sum();
            let grads = GradientsParams::from_grads(loss.backward(), &m);
            m = optim.step_members(&lrs, m, grads);
        }
        let population = values(m.w.val());
        let n = shape[0] * shape[1];
        for (k, single) in singles.iter().enumerate() {
            assert_eq!(&population[k * n..(k + 1) * n], &single[..], "member {k}");
        }
        let (times, _, _) = optim.moments(m.w.id).unwrap();
        assert_eq!(times, vec![7, 5, 4]);
    }

    #[test]
    fn a_population_of_one_is_burns_adam_or_rmsprop_bit_for_bit() {
        for kind in [Kind::Adam, Kind::RmsProp] {
            let (singles, population) = run_both(kind, None, &[1e-3]);
            assert_eq!(singles[0], population, "{kind:?}");
        }
    }

    #[test]
    fn each_member_steps_as_its_own_optimizer_at_its_own_learning_rate() {
        let lrs = [1e-3, 3e-3, 5e-4];
        for kind in [Kind::Adam, Kind::RmsProp] {
            let (singles, population) = run_both(kind, None, &lrs);
            for (k, single) in singles.iter().enumerate() {
                let member = &population[k * 28..(k + 1) * 28];
                assert_eq!(single[..], member[..], "{kind:?} member {k}");
            }
        }
        // The two rules step differently: the check above can tell them apart.
        let (adam, _) = run_both(Kind::Adam, None, &lrs);
        let (_, rmsprop) = run_both(Kind::RmsProp, None, &lrs);
        assert_ne!(adam[0][..], rmsprop[..28]);
    }

    #[test]
    fn clipping_is_per_member_and_matches_burns_within_rounding() {
        // c = 2 engages on the larger gradients (norms ≈ 1.6–6.4 × the member's scale).
        let lrs = [1e-2, 1e-2, 2e-2];
        for kind in [Kind::Adam, Kind::RmsProp] {
            let (singles, population) = run_both(kind, Some(2.0), &lrs);
            let (unclipped, _) = run_both(kind, None, &lrs);
            for (k, single) in singles.iter().enumerate() {
                let member = &population[k * 28..(k + 1) * 28];
                for (a, b) in member.iter().zip(single) {
                    assert!(
                        (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
                        "{kind:?} member {k}: {a} vs {b}"
                    );
                }
                assert_ne!(
                    single, &unclipped[k],
                    "{kind:?}: clipping engaged for member {k}"
                );
            }
        }
    }

    #[test]
    fn an_ordinary_network_steps_as_with_burns_adam_or_rmsprop_bit_for_bit() {
        use burn_comm::agents::MlpConfig;
        for kind in [Kind::Adam, Kind::RmsProp] {
            let d = device();
            d.seed(2);
            let net = MlpConfig::new(6, vec![32, 16], 3).init(&d);
            let x: Tensor<2> = Tensor::random([20, 6], Distribution::Normal(0.0, 1.0), &d);
            let y: Tensor<2> = Tensor::random([20, 3], Distribution::Normal(0.0, 1.0), &d);
            let start = values(net.forward(x.clone()));
            let (mut a, mut b) = (net.clone(), net);
            let (mut burn_optim, mut our_optim) = (burns(kind, None), ours(kind, None));
            for _ in 0..5 {
                let loss = (a.forward(x.clone()) - y.clone()).square().mean();
                let grads = GradientsParams::from_grads(loss.backward(), &a);
                a = burn_optim.step(1e-2, a, grads);
                let loss = (b.forward(x.clone()) - y.clone()).square().mean();
                let grads = GradientsParams::from_grads(loss.backward(), &b);
                b = our_optim.step(&[1e-2], b, grads);
            }
            let after = values(a.forward(x.clone()));
            assert_eq!(after, values(b.forward(x)), "{kind:?}");
            assert_ne!(after, start, "{kind:?}: the steps moved the network");
        }
    }

    #[test]
    fn a_parameter_without_a_gradient_is_left_alone() {
        let d = device();
        let mut optim = PopulationAdamConfig::new().init();
        let m = Population {
            w: Param::from_tensor(Tensor::ones([2, 3, 3], &d)),
        };
        let before = values(m.w.val());
        let unrelated = Tensor::<1>::ones([1], &d).require_grad();
        let grads = GradientsParams::from_grads(unrelated.sum().backward(), &m);
        let m = optim.step(&[1e-3, 1e-3], m, grads);
        assert_eq!(values(m.w.val()), before);
        assert_eq!(optim.time(), 0);
    }
}
