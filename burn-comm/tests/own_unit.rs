//! A user's own unit that takes its noise ([`Unit::noise_kind`]): the library draws it what
//! the built-in unit of the same noise draws, from the same device RNG, and hands it over.

mod common;

use std::sync::Arc;

use burn::tensor::{Device, Distribution, Tensor};
use burn_comm::reference;
use burn_comm::unit::ReferenceUnit;
use burn_comm::{DiscretizerConfig, Method, Mode, NoiseKind, Unit, UnitParams};
use common::*;

/// σ_G = 1.5 and τ = 0.5, so that a unit reading the wrong one shows.
fn config(method: Method) -> DiscretizerConfig {
    DiscretizerConfig::new(method)
        .with_noise_std(1.5)
        .with_temperature(0.5)
}

/// Output and input gradient of `f` at `x` (loss Σ wᵢ outᵢ).
fn run<const D: usize>(
    f: &dyn Fn(Tensor<D>) -> Tensor<D>,
    x: &Tensor<D>,
    w: &Tensor<D>,
) -> (Vec<f32>, Vec<f32>) {
    let xt = x.clone().detach().require_grad();
    let out = f(xt.clone());
    // `+ 0·x` keeps x in the graph when the output is a constant (evaluation).
    let loss = (out.clone() * w.clone()).sum() + (xt.clone() * 0.0).sum();
    let grads = loss.backward();
    (values(out), values(xt.grad(&grads).unwrap()))
}

fn a_unit_that_takes_noise_trains_as_the_built_in_unit_from_the_same_seed(device: Device) {
    let _rng = rng_lock();
    let ad = device.clone().autodiff();
    device.seed(3);
    let x = Tensor::<3>::random([6, 4, 3], Distribution::Normal(0.0, 2.0), &ad);
    let w = Tensor::<3>::random([6, 4, 3], Distribution::Normal(0.0, 1.0), &ad);
    for method in Method::ALL {
        let builtin = config(method).init();
        // In place of another method: the unit's noise is drawn, not the configured method's.
        let other = match method {
            Method::Ste => Method::StGs,
            _ => Method::Ste,
        };
        let users = config(other)
            .init()
            .with_unit(Arc::new(ReferenceUnit::new(method)));
        assert!(users.takes_noise(false) && users.takes_noise(true));
        for mode in [Mode::Train, Mode::Eval] {
            let what = format!("{method} {mode:?}");
            assert_eq!(users.noise_kind(mode), builtin.noise_kind(mode), "{what}");
            let seeded = |f: &dyn Fn(Tensor<3>) -> Tensor<3>| {
                device.seed(11);
                let got = run(f, &x, &w);
                // What is left of the stream: the unit drew as much as the built-in one.
                (
                    got,
                    values(Tensor::<1>::random([2], Distribution::Default, &device)),
                )
            };
            let want = seeded(&|x| builtin.forward(x, mode));
            let got = seeded(&|x| users.forward(x, mode));
            assert_close(&got.0.0, &want.0.0, 1e-6);
            assert_close(&got.0.1, &want.0.1, 1e-5);
            assert_eq!(got.1, want.1, "{what}: the stream after the draw");
            // Symbols: K = 3 categories over the last dimension.
            let want = seeded(&|x| builtin.forward_categorical(x, mode));
            let got = seeded(&|x| users.forward_categorical(x, mode));
            assert_close(&got.0.0, &want.0.0, 1e-6);
            assert_close(&got.0.1, &want.0.1, 1e-5);
            assert_eq!(got.1, want.1, "{what}: symbols, the stream after the draw");
        }
    }
}

fn given_noise_reaches_the_users_unit(device: Device) {
    let ad = device.autodiff();
    let x = vector(&[-1.0, 0.2, 2.0], &ad).reshape([1, 3]);
    let noise = vector(&[1.5, -0.5, -2.5], &ad).reshape([1, 3]);
    let w = vector(&[1.0, 2.0, 3.0], &ad).reshape([1, 3]);
    for method in Method::ALL {
        let builtin = config(method).init();
        let users = builtin
            .clone()
            .with_unit(Arc::new(ReferenceUnit::new(method)));
        for mode in [Mode::Train, Mode::Eval] {
            let got = run(
                &|x| users.forward_with_noise(x, noise.clone(), mode),
                &x,
                &w,
            );
            let want = run(
                &|x| {
                    reference::forward_with_noise(
                        builtin.method(),
                        &builtin.params(),
                        x,
                        noise.clone(),
                        mode,
                    )
                },
                &x,
                &w,
            );
            assert_eq!(got, want, "{method} {mode:?}");
        }
    }
}

/// Straight-through with a sigmoid-slope surrogate, drawing nothing and saying nothing.
#[derive(Debug)]
struct SlopeSte;

impl Unit for SlopeSte {
    fn name(&self) -> &str {
        "slope-ste"
    }
    fn forward(&self, x: Tensor<2>, _: Mode, p: &UnitParams) -> Tensor<2> {
        let soft = burn::tensor::activation::sigmoid(x.clone() / p.temperature);
        reference::heaviside(x) + (soft.clone() - soft.detach())
    }
}

/// [`SlopeSte`] saying it takes no noise.
#[derive(Debug)]
struct QuietSlopeSte;

impl Unit for QuietSlopeSte {
    fn name(&self) -> &str {
        "quiet-slope-ste"
    }
    fn noise_kind(&self, _: Mode, _: &UnitParams) -> Option<NoiseKind> {
        Some(NoiseKind::None)
    }
    fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
        SlopeSte.forward(x, mode, p)
    }
}

fn a_unit_that_says_nothing_draws_its_own_and_one_without_noise_draws_none(device: Device) {
    let _rng = rng_lock();
    let ad = device.clone().autodiff();
    let x = vector(&[-1.0, 0.2, 2.0], &ad).reshape([1, 3]);
    let w = vector(&[1.0, 2.0, 3.0], &ad).reshape([1, 3]);
    // ST-DRU's config: the built-in method's noise must not reach either unit.
    let own = config(Method::StDru).init().with_unit(Arc::new(SlopeSte));
    let quiet = config(Method::StDru)
        .init()
        .with_unit(Arc::new(QuietSlopeSte));
    assert!(!own.takes_noise(false), "says nothing: draws its own");
    assert!(quiet.takes_noise(false) && !quiet.takes_noise(true));
    for unit in [&own, &quiet] {
        assert_eq!(unit.noise_kind(Mode::Train), NoiseKind::None);
        assert!(unit.sample_noise(&x, Mode::Train).is_none());
        device.seed(5);
        let got = run(&|x| unit.forward(x, Mode::Train), &x, &w);
        let after = values(Tensor::<1>::random([2], Distribution::Default, &device));
        device.seed(5);
        let untouched = values(Tensor::<1>::random([2], Distribution::Default, &device));
        assert_eq!(after, untouched, "{}: nothing drawn", unit.name());
        // H(x) forward; σ'(x/τ)/τ backward.
        assert_eq!(got.0, [0.0, 1.0, 1.0]);
        let slope = |x: f32, w: f32| {
            let s = 1.0 / (1.0 + (-x / 0.5).exp());
            w * s * (1.0 - s) / 0.5
        };
        let want: Vec<f32> = [(-1.0, 1.0), (0.2, 2.0), (2.0, 3.0)]
            .iter()
            .map(|&(x, w)| slope(x, w))
            .collect();
        assert_close(&got.1, &want, 1e-6);
    }
}

on_each_backend!(
    a_unit_that_takes_noise_trains_as_the_built_in_unit_from_the_same_seed,
    given_noise_reaches_the_users_unit,
    a_unit_that_says_nothing_draws_its_own_and_one_without_noise_draws_none,
);
