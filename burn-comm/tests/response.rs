//! The units' response distributions (the paper's Figures DRU_response … ST-GS_response):
//! 10 000 seeded draws per input value, compared with their closed forms within 4 standard errors.

mod common;

use burn::tensor::{DType, Device, Tensor, TensorData};
use burn_comm::{DiscretizerConfig, Method, Mode};
use common::*;

const GRID: [f64; 9] = [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0];
const DRAWS: usize = 10_000;
const NOISE_STD: f64 = 2.0;
const TEMPERATURE: f64 = 1.0;

/// Outputs of `method` in `mode` for DRAWS copies of each grid value: one row per value.
fn responses(device: &Device, method: Method, mode: Mode) -> Vec<Vec<f32>> {
    let _rng = rng_lock();
    device.seed(2024);
    let data: Vec<f32> = GRID.iter().flat_map(|&x| [x as f32; DRAWS]).collect();
    let x = Tensor::<2>::from_data(
        TensorData::new(data, [GRID.len(), DRAWS]),
        (device, DType::F32),
    );
    let unit = DiscretizerConfig::new(method)
        .with_noise_std(NOISE_STD)
        .with_temperature(TEMPERATURE)
        .init();
    values(unit.forward(x, mode))
        .chunks(DRAWS)
        .map(<[f32]>::to_vec)
        .collect()
}

fn mean_and_se(row: &[f32]) -> (f64, f64) {
    let n = row.len() as f64;
    let mean = row.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Asserts that the sample means lie within 4 standard errors of `expected(x)`. For Bernoulli
/// outputs the standard error is that of the expected p, √(p(1−p)/N).
fn assert_means(rows: &[Vec<f32>], expected: impl Fn(f64) -> f64, bernoulli: bool, what: &str) {
    for (row, &x) in rows.iter().zip(&GRID) {
        let (mean, sample_se) = mean_and_se(row);
        let e = expected(x);
        let se = if bernoulli {
            (e * (1.0 - e) / DRAWS as f64).sqrt()
        } else {
            sample_se
        };
        assert!(
            (mean - e).abs() <= 4.0 * se + 1e-12,
            "{what} at x = {x}: mean {mean}, expected {e} ± 4·{se}"
        );
    }
}

fn assert_binary(rows: &[Vec<f32>], what: &str) {
    assert!(
        rows.iter().flatten().all(|&v| v == 0.0 || v == 1.0),
        "{what}: outputs must be bits"
    );
}

fn assert_open_unit_interval(rows: &[Vec<f32>], what: &str) {
    assert!(
        rows.iter().flatten().all(|&v| v > 0.0 && v < 1.0),
        "{what}: outputs must lie in (0, 1)"
    );
}

/// ∫ f(t) p(t) dt by Simpson's rule on [−lim, lim].
fn integrate(f: impl Fn(f64) -> f64, pdf: impl Fn(f64) -> f64, lim: f64) -> f64 {
    let n = 8000;
    let h = 2.0 * lim / n as f64;
    (0..=n)
        .map(|i| {
            let t = -lim + i as f64 * h;
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            w * f(t) * pdf(t)
        })
        .sum::<f64>()
        * h
        / 3.0
}

fn normal_pdf(t: f64) -> f64 {
    (-0.5 * t * t).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

fn logistic_pdf(l: f64) -> f64 {
    let e = (-l.abs()).exp();
    e / (1.0 + e).powi(2)
}

fn heaviside(x: f64) -> f64 {
    if x > 0.0 { 1.0 } else { 0.0 }
}

fn st_dru_fires_with_probability_phi_of_x_over_noise_std(device: Device) {
    let rows = responses(&device, Method::StDru, Mode::Train);
    assert_binary(&rows, "ST-DRU train");
    // P(H(x + n) = 1) = P(n > −x) = Φ(x/σ_G).
    assert_means(&rows, |x| normal_cdf(x / NOISE_STD), true, "ST-DRU train");
}

fn dru_mean_is_the_expected_sigmoid_of_the_noisy_input(device: Device) {
    let rows = responses(&device, Method::Dru, Mode::Train);
    assert_open_unit_interval(&rows, "DRU train");
    // E[σ(x + n)] = ∫ σ(x + σ_G t) φ(t) dt.
    let expected = |x: f64| integrate(|t| sigmoid(x + NOISE_STD * t), normal_pdf, 12.0);
    assert_means(&rows, expected, false, "DRU train");
}

fn st_gs_and_gs_eval_fire_with_probability_sigmoid_of_x(device: Device) {
    // Gumbel-max: P(H(x + L) = 1) = P(L > −x) = σ(x), exactly.
    let st_gs = responses(&device, Method::StGs, Mode::Train);
    assert_binary(&st_gs, "ST-GS train");
    assert_means(&st_gs, sigmoid, true, "ST-GS train");
    for method in [Method::Gs, Method::StGs] {
        let eval = responses(&device, method, Mode::Eval);
        assert_binary(&eval, "GS eval");
        assert_means(&eval, sigmoid, true, "GS eval");
    }
}

fn gs_mean_is_the_expected_relaxed_sample(device: Device) {
    let rows = responses(&device, Method::Gs, Mode::Train);
    assert_open_unit_interval(&rows, "GS train");
    // E[σ((x + L)/τ)] = ∫ σ((x + l)/τ) f(l) dl with the logistic density f.
    let expected = |x: f64| integrate(|l| sigmoid((x + l) / TEMPERATURE), logistic_pdf, 40.0);
    assert_means(&rows, expected, false, "GS train");
}

fn deterministic_units_give_exactly_heaviside(device: Device) {
    let mut cases = vec![(Method::Ste, Mode::Train)];
    cases.extend([Method::Ste, Method::Dru, Method::StDru].map(|m| (m, Mode::Eval)));
    for (method, mode) in cases {
        for (row, &x) in responses(&device, method, mode).iter().zip(&GRID) {
            assert!(
                row.iter().all(|&v| v as f64 == heaviside(x)),
                "{method} {mode:?} at {x}"
            );
        }
    }
}

on_each_backend!(
    st_dru_fires_with_probability_phi_of_x_over_noise_std,
    dru_mean_is_the_expected_sigmoid_of_the_noisy_input,
    st_gs_and_gs_eval_fire_with_probability_sigmoid_of_x,
    gs_mean_is_the_expected_relaxed_sample,
    deterministic_units_give_exactly_heaviside,
);

#[test]
fn normal_cdf_helper_is_accurate() {
    // Φ(1) = 0.841344746068543, Φ(−2.5) = 0.006209665325776, Φ(3.5) = 0.999767370920964.
    assert!((normal_cdf(1.0) - 0.841_344_746_068_543).abs() < 1e-12);
    assert!((normal_cdf(-2.5) - 0.006_209_665_325_776).abs() < 1e-12);
    assert!((normal_cdf(3.5) - 0.999_767_370_920_964).abs() < 1e-10);
}
