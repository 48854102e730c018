//! The categorical (K-symbol) units against their closed forms, on every compiled-in backend.

mod common;

use std::sync::Arc;

use burn::tensor::{Device, Distribution, Tensor, TensorData};
use burn_comm::{Discretizer, DiscretizerConfig, Method, Mode, Unit, UnitParams, reference};
use common::*;

fn unit(method: Method) -> Discretizer {
    DiscretizerConfig::new(method).with_temperature(0.5).init()
}

fn matrix(v: &[f32], k: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len() / k, k]), device)
}

/// Output and input gradient at fixed noise with loss = Σ w ⊙ out, rows of K = 3.
fn output_and_grad(
    unit: &Discretizer,
    device: &Device,
    x: &[f32],
    noise: &[f32],
    weights: &[f32],
    mode: Mode,
) -> (Vec<f32>, Vec<f32>) {
    let device = device.clone().autodiff();
    let xt = matrix(x, 3, &device).require_grad();
    let out = unit.forward_categorical_with_noise(xt.clone(), matrix(noise, 3, &device), mode);
    let loss = (out.clone() * matrix(weights, 3, &device)).sum() + (xt.clone() * 0.0).sum();
    let grads = loss.backward();
    (values(out), values(xt.grad(&grads).unwrap()))
}

/// softmax(z/τ) of one row and its Jacobian-vector product s ⊙ (w − s·w)/τ, in f64.
fn softmax_and_jvp(z: &[f64], w: &[f64], tau: f64) -> (Vec<f64>, Vec<f64>) {
    let m = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|v| ((v - m) / tau).exp()).collect();
    let sum: f64 = e.iter().sum();
    let s: Vec<f64> = e.iter().map(|v| v / sum).collect();
    let dot: f64 = s.iter().zip(w).map(|(a, b)| a * b).sum();
    let g = s.iter().zip(w).map(|(a, b)| a * (b - dot) / tau).collect();
    (s, g)
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

// Two rows of K = 3; the first row ties (argmax → index 0).
const X: [f32; 6] = [0.0, 0.0, 0.0, -1.0, 0.5, 2.0];
const W: [f32; 6] = [1.0, 2.0, 3.0, -1.0, 0.5, 4.0];
const GAUSSIAN: [f32; 6] = [0.5, -0.25, 1.0, 3.0, 0.0, -1.0];
const GUMBEL: [f32; 6] = [1.5, -0.5, 0.25, 0.0, 2.0, -0.5];

/// z = x + noise, row by row, as f64.
fn rows(x: &[f32], noise: &[f32]) -> Vec<Vec<f64>> {
    x.chunks(3)
        .zip(noise.chunks(3))
        .map(|(a, b)| a.iter().zip(b).map(|(p, q)| (*p + *q) as f64).collect())
        .collect()
}

/// The closed forms: (softmax(z/τ), its Jacobian · w, one_hot(argmax z)) over both rows.
fn closed_forms(x: &[f32], noise: &[f32], tau: f64) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (mut s, mut g, mut hard) = (vec![], vec![], vec![]);
    for (z, w) in rows(x, noise).iter().zip(W.chunks(3)) {
        let w: Vec<f64> = w.iter().map(|&v| v as f64).collect();
        let (si, gi) = softmax_and_jvp(z, &w, tau);
        s.extend(f32s(&si));
        g.extend(f32s(&gi));
        let k = (0..3).fold(0, |b, i| if z[i] > z[b] { i } else { b });
        hard.extend((0..3).map(|i| if i == k { 1.0 } else { 0.0 }));
    }
    (s, g, hard)
}

fn ste_is_one_hot_argmax_with_identity_backward_and_ties_to_the_lowest_index(device: Device) {
    let (out, grad) = output_and_grad(&unit(Method::Ste), &device, &X, &[0.0; 6], &W, Mode::Train);
    assert_eq!(out, [1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    assert_eq!(grad, W);
}

fn dru_and_gs_are_softmaxes_with_their_jacobians(device: Device) {
    for (method, noise, tau) in [(Method::Dru, GAUSSIAN, 1.0), (Method::Gs, GUMBEL, 0.5)] {
        let (out, grad) = output_and_grad(&unit(method), &device, &X, &noise, &W, Mode::Train);
        let (s, g, _) = closed_forms(&X, &noise, tau);
        assert_close(&out, &s, 1e-6);
        assert_close(&grad, &g, 1e-6);
    }
}

fn straight_through_units_are_one_hot_forward_with_softmax_jacobian_backward(device: Device) {
    for (method, noise, tau) in [(Method::StDru, GAUSSIAN, 1.0), (Method::StGs, GUMBEL, 0.5)] {
        let (out, grad) = output_and_grad(&unit(method), &device, &X, &noise, &W, Mode::Train);
        let (_, g, hard) = closed_forms(&X, &noise, tau);
        assert_eq!(out, hard, "{method}");
        assert_close(&grad, &g, 1e-6);
    }
}

fn eval_outputs_are_one_hot_without_gradient(device: Device) {
    for method in Method::ALL {
        let (out, grad) = output_and_grad(&unit(method), &device, &X, &GUMBEL, &W, Mode::Eval);
        let expected = match method {
            // GS and ST-GS keep their Gumbel noise in evaluation by default.
            Method::Gs | Method::StGs => closed_forms(&X, &GUMBEL, 1.0).2,
            _ => vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        };
        assert_eq!(out, expected, "{method}");
        assert_eq!(grad, [0.0; 6], "{method}");
    }
}

fn the_extension_matches_the_reference_on_random_inputs(device: Device) {
    let _rng = rng_lock();
    device.seed(7);
    let ad = device.clone().autodiff();
    // K = 5 and the preset's K = 256 (rows longer than a vector of the row kernels).
    for shape in [[16, 4, 5], [40, 2, 256]] {
        extension_matches_reference_at(shape, &ad);
    }
}

fn extension_matches_reference_at(shape: [usize; 3], ad: &Device) {
    let x = Tensor::<3>::random(shape, Distribution::Normal(0.0, 3.0), ad);
    let w = Tensor::<3>::random(shape, Distribution::Normal(0.0, 1.0), ad);
    for method in Method::ALL {
        let unit = unit(method);
        for mode in [Mode::Train, Mode::Eval] {
            let noise = match unit.sample_categorical_noise(&x, mode) {
                Some(n) => n,
                None => x.zeros_like(),
            };
            let run = |f: &dyn Fn(Tensor<3>) -> Tensor<3>| {
                let xt = x.clone().detach().require_grad();
                let out = f(xt.clone());
                let loss = (out.clone() * w.clone()).sum() + (xt.clone() * 0.0).sum();
                let grads = loss.backward();
                (values(out), values(xt.grad(&grads).unwrap()))
            };
            let ours = run(&|xt| unit.forward_categorical_with_noise(xt, noise.clone(), mode));
            let theirs = run(&|xt| {
                reference::forward_categorical_with_noise(
                    unit.method(),
                    &unit.params(),
                    xt,
                    noise.clone(),
                    mode,
                )
            });
            assert_close(&ours.0, &theirs.0, 1e-6);
            assert_close(&ours.1, &theirs.1, 1e-5);
        }
    }
}

fn binary_gs_is_categorical_gs_with_logits_x_and_zero(device: Device) {
    // softmax(([x, 0] + [g₁, g₂])/τ)[0] = σ((x + g₁ − g₂)/τ).
    let x = [-3.0f32, -0.7, 0.0, 0.4, 2.5];
    let g1 = [0.3f32, -0.9, 1.7, 0.05, -0.4];
    let g2 = [1.1f32, 0.2, -0.6, 2.2, 0.8];
    let pairs = |a: &[f32], b: &[f32]| -> Vec<f32> {
        a.iter().zip(b).flat_map(|(p, q)| [*p, *q]).collect()
    };
    let logits = matrix(&pairs(&x, &[0.0; 5]), 2, &device);
    let gumbel = matrix(&pairs(&g1, &g2), 2, &device);
    let unit = unit(Method::Gs);
    let cat = values(unit.forward_categorical_with_noise(logits, gumbel, Mode::Train));
    let l: Vec<f32> = g1.iter().zip(&g2).map(|(a, b)| a - b).collect();
    let bin = unit.forward_with_noise(vector(&x, &device), vector(&l, &device), Mode::Train);
    let first: Vec<f32> = cat.chunks(2).map(|r| r[0]).collect();
    assert_close(&first, &values(bin), 1e-6);
}

fn no_nan_for_huge_logits_and_tiny_temperatures(device: Device) {
    let ad = device.autodiff();
    let x = [1e4f32, -1e4, 0.0, -1e4, -1e4, 1e4];
    for method in Method::ALL {
        let unit = DiscretizerConfig::new(method).with_temperature(1e-3).init();
        let xt = matrix(&x, 3, &ad).require_grad();
        let out = unit.forward_categorical(xt.clone(), Mode::Train);
        let loss = (out.clone() * matrix(&W, 3, &ad)).sum() + (xt.clone() * 0.0).sum();
        let grad = values(xt.grad(&loss.backward()).unwrap());
        let out = values(out);
        assert!(
            out.iter().chain(&grad).all(|v| v.is_finite()),
            "{method}: {out:?} {grad:?}"
        );
    }
}

fn st_gs_picks_each_symbol_with_its_softmax_probability(device: Device) {
    // Gumbel-max: P(argmax(x + g) = k) = softmax(x)_k. 200 000 rows: se ≤ 0.0012.
    let _rng = rng_lock();
    device.seed(3);
    let logits = [1.0f32, 0.0, -0.5, 2.0];
    let n = 200_000;
    let x = Tensor::<2>::from_data(TensorData::new(logits.repeat(n), [n, 4]), &device);
    let out = values(unit(Method::StGs).forward_categorical(x, Mode::Train));
    // Counted on the host: on wgpu (lavapipe, Burn 0.22.1) `sum_dim` over more than 65 532
    // rows returns the sum of the first 65 532 only (an upstream defect; see the README).
    let mut freq = [0f64; 4];
    for row in out.chunks(4) {
        for (f, &v) in freq.iter_mut().zip(row) {
            *f += v as f64 / n as f64;
        }
    }
    let z: f64 = logits.iter().map(|&v| (v as f64).exp()).sum();
    for (k, &f) in freq.iter().enumerate() {
        let p = (logits[k] as f64).exp() / z;
        let se = (p * (1.0 - p) / n as f64).sqrt();
        assert!((f - p).abs() < 4.0 * se, "symbol {k}: {f} vs {p}");
    }
}

on_each_backend!(
    ste_is_one_hot_argmax_with_identity_backward_and_ties_to_the_lowest_index,
    dru_and_gs_are_softmaxes_with_their_jacobians,
    straight_through_units_are_one_hot_forward_with_softmax_jacobian_backward,
    eval_outputs_are_one_hot_without_gradient,
    the_extension_matches_the_reference_on_random_inputs,
    binary_gs_is_categorical_gs_with_logits_x_and_zero,
    no_nan_for_huge_logits_and_tiny_temperatures,
    st_gs_picks_each_symbol_with_its_softmax_probability,
);

#[test]
#[should_panic = "needs K ≥ 2 categories"]
fn a_single_category_is_refused() {
    let device = burn_comm::device::default_cpu_device();
    unit(Method::Gs).forward_categorical(Tensor::<2>::zeros([3, 1], &device), Mode::Train);
}

/// A user's unit: ST with a sigmoid-slope surrogate, forward H(x), backward σ'(x/τ)/τ.
#[derive(Debug)]
struct SlopeSte;

impl Unit for SlopeSte {
    fn name(&self) -> &str {
        "slope-ste"
    }
    fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
        let hard = reference::heaviside(x.clone());
        match mode {
            Mode::Eval => hard,
            Mode::Train => {
                let soft = burn::tensor::activation::sigmoid(x / p.temperature);
                hard + (soft.clone() - soft.detach())
            }
        }
    }
}

#[test]
fn a_users_unit_replaces_the_method_and_receives_the_parameters() {
    let device = burn_comm::device::default_cpu_device().autodiff();
    let disc = unit(Method::Dru).with_unit(Arc::new(SlopeSte));
    assert_eq!(disc.name(), "slope-ste");
    assert_eq!(disc.params().temperature, 0.5);
    // Any rank: [2, 3] → rows of 3.
    let x = Tensor::<1>::from_floats([-1.0, 0.0, 2.0, 0.5, -0.5, 3.0], &device)
        .reshape([2, 3])
        .require_grad();
    let out = disc.forward(x.clone(), Mode::Train);
    assert_eq!(values(out.clone()), [0.0, 0.0, 1.0, 1.0, 0.0, 1.0]);
    let grad = values(x.grad(&out.sum().backward()).unwrap());
    let expected: Vec<f32> = [-1.0, 0.0, 2.0, 0.5, -0.5, 3.0]
        .iter()
        .map(|&v: &f64| (sigmoid(v / 0.5) * (1.0 - sigmoid(v / 0.5)) / 0.5) as f32)
        .collect();
    assert_close(&grad, &expected, 1e-6);
}
