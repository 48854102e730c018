//! The five units against the paper's formulas, on every compiled-in backend.

mod common;

use burn::tensor::{DType, Device, Distribution, Tensor, TensorCreationOptions};
use burn_comm::{Discretizer, DiscretizerConfig, Method, Mode, reference};
use common::*;

fn unit(method: Method) -> Discretizer {
    DiscretizerConfig::new(method).with_temperature(0.5).init()
}

/// Output and input gradient of `unit` at fixed noise, with upstream gradient `weights`
/// (loss = Σ wᵢ·outᵢ, so ∂loss/∂outᵢ = wᵢ).
fn output_and_grad(
    unit: &Discretizer,
    device: &Device,
    x: &[f32],
    noise: &[f32],
    weights: &[f32],
    mode: Mode,
) -> (Vec<f32>, Vec<f32>) {
    let device = device.clone().autodiff();
    let xt = vector(x, &device).require_grad();
    let out = unit.forward_with_noise(xt.clone(), vector(noise, &device), mode);
    // `+ 0·x` keeps x in the graph when the unit's output is a constant (evaluation).
    let loss = (out.clone() * vector(weights, &device)).sum() + (xt.clone() * 0.0).sum();
    let grads = loss.backward();
    (values(out), values(xt.grad(&grads).unwrap()))
}

const X: [f32; 3] = [-1.0, 0.0, 2.0];
const W: [f32; 3] = [1.0, 2.0, 3.0];
const GAUSSIAN: [f32; 3] = [0.5, -0.25, -1.0];
const LOGISTIC: [f32; 3] = [1.5, -0.5, -2.5];

fn ste_forward_is_heaviside_and_backward_is_identity(device: Device) {
    let (out, grad) = output_and_grad(&unit(Method::Ste), &device, &X, &[0.0; 3], &W, Mode::Train);
    // H(x) with H(0) = 0.
    assert_eq!(out, [0.0, 0.0, 1.0]);
    // d/dx of the identity: the upstream gradient passes unchanged.
    assert_eq!(grad, W);
}

fn dru_backward_is_its_own_derivative(device: Device) {
    let (out, grad) = output_and_grad(&unit(Method::Dru), &device, &X, &GAUSSIAN, &W, Mode::Train);
    // z = x + n = [−0.5, −0.25, 1]; σ(z) = [0.3775407, 0.4378235, 0.7310586].
    assert_close(&out, &[0.377_540_67, 0.437_823_5, 0.731_058_6], 1e-6);
    // w·σ(z)(1 − σ(z)) = [1·0.2350037, 2·0.2461341, 3·0.1966119].
    assert_close(&grad, &[0.235_003_71, 0.492_268_17, 0.589_835_8], 1e-6);
}

fn gs_backward_is_its_own_derivative(device: Device) {
    let (out, grad) = output_and_grad(&unit(Method::Gs), &device, &X, &LOGISTIC, &W, Mode::Train);
    // τ = 0.5: z = (x + L)/τ = [1, −1, −1]; σ(z) = [0.7310586, 0.2689414, 0.2689414].
    assert_close(&out, &[0.731_058_6, 0.268_941_4, 0.268_941_4], 1e-6);
    // w·σ'(z)/τ = w·0.1966119/0.5 = [0.3932239, 0.7864477, 1.1796716].
    assert_close(&grad, &[0.393_223_87, 0.786_447_7, 1.179_671_6], 1e-6);
}

fn st_dru_forward_is_noisy_heaviside_and_backward_is_dru_derivative(device: Device) {
    let (out, grad) = output_and_grad(
        &unit(Method::StDru),
        &device,
        &X,
        &GAUSSIAN,
        &W,
        Mode::Train,
    );
    // H(x + n) = H([−0.5, −0.25, 1]).
    assert_eq!(out, [0.0, 0.0, 1.0]);
    // Same surrogate as DRU: w·σ'(x + n).
    assert_close(&grad, &[0.235_003_71, 0.492_268_17, 0.589_835_8], 1e-6);
}

fn st_gs_forward_is_gumbel_max_and_backward_is_gs_derivative(device: Device) {
    let (out, grad) = output_and_grad(&unit(Method::StGs), &device, &X, &LOGISTIC, &W, Mode::Train);
    // one_hot(argmax)[0] = H(x + L) = H([0.5, −0.5, −0.5]).
    assert_eq!(out, [1.0, 0.0, 0.0]);
    // Same surrogate as GS at τ = 0.5: w·σ'((x + L)/τ)/τ.
    assert_close(&grad, &[0.393_223_87, 0.786_447_7, 1.179_671_6], 1e-6);
}

fn gs_equals_the_papers_two_class_softmax(device: Device) {
    // softmax((log σ(x) + g₁)/τ, (log(1 − σ(x)) + g₂)/τ)[0] with explicit Gumbel draws g₁, g₂
    // equals σ((x + g₁ − g₂)/τ), which is what the unit computes from L = g₁ − g₂.
    let device = device.autodiff();
    let x = vector(&[-3.0, -0.7, 0.0, 0.4, 2.5], &device);
    let g1 = vector(&[0.3, -0.9, 1.7, 0.05, -0.4], &device);
    let g2 = vector(&[1.1, 0.2, -0.6, 2.2, 0.8], &device);
    let tau = 0.5;
    let log_pi0 = burn::tensor::activation::log_sigmoid(x.clone());
    let log_pi1 = burn::tensor::activation::log_sigmoid(-x.clone());
    let a = (log_pi0 + g1.clone()) / tau;
    let b = (log_pi1 + g2.clone()) / tau;
    let two_class = a.clone().exp() / (a.exp() + b.exp());
    let unit = unit(Method::Gs);
    let ours = unit.forward_with_noise(x.clone(), g1.clone() - g2.clone(), Mode::Train);
    assert_close(&values(ours), &values(two_class), 1e-6);
    // Gumbel-max: one_hot(argmax[gᵢ + log πᵢ])[0] = H(x + g₁ − g₂).
    let st = unit.forward_with_noise(x.clone(), g1.clone() - g2.clone(), Mode::Eval);
    let lp0 = burn::tensor::activation::log_sigmoid(x.clone()) + g1;
    let lp1 = burn::tensor::activation::log_sigmoid(-x) + g2;
    assert_eq!(values(st), values(lp0.greater(lp1).float()));
}

fn eval_outputs_are_bits_without_gradient(device: Device) {
    let x = [-2.0, -0.0, 0.0, 0.3, 5.0];
    let noise = [3.0, 0.5, -0.5, -1.0, -6.0];
    let w = [1.0; 5];
    for method in Method::ALL {
        let (out, grad) = output_and_grad(&unit(method), &device, &x, &noise, &w, Mode::Eval);
        let expected = match method {
            // GS and ST-GS keep their noise in evaluation by default: H(x + L).
            Method::Gs | Method::StGs => [1.0, 1.0, 0.0, 0.0, 0.0],
            _ => [0.0, 0.0, 0.0, 1.0, 1.0],
        };
        assert_eq!(out, expected, "{method}");
        assert_eq!(
            grad, [0.0; 5],
            "{method}: evaluation output must carry no gradient"
        );
    }
    let deterministic = DiscretizerConfig::new(Method::StGs)
        .with_gs_eval_noise(false)
        .init();
    let (out, _) = output_and_grad(&deterministic, &device, &x, &noise, &w, Mode::Eval);
    assert_eq!(out, [0.0, 0.0, 0.0, 1.0, 1.0]);
}

fn extension_matches_reference_forward_and_gradients(device: Device) {
    let _rng = rng_lock();
    let ad = device.clone().autodiff();
    ad.seed(7);
    // [16, 8] runs vectorized on wgpu, [5, 3] element by element; a transposed input is a
    // strided view (made contiguous by the wgpu kernels, copied by the CPU ones).
    let cases = [([16, 8], false), ([5, 3], false), ([16, 8], true)];
    for (method, (shape, transposed)) in Method::ALL.into_iter().flat_map(|m| cases.map(|c| (m, c)))
    {
        let x: Tensor<2> = Tensor::random(shape, Distribution::Normal(0.0, 3.0), &ad);
        let w: Tensor<2> = Tensor::random(shape, Distribution::Normal(0.0, 1.0), &ad);
        let (x, w) = if transposed {
            (x.transpose(), w.transpose())
        } else {
            (x, w)
        };
        for mode in [Mode::Train, Mode::Eval] {
            let unit = unit(method);
            let noise = unit
                .sample_noise(&x, mode)
                .unwrap_or_else(|| x.zeros_like());
            let run = |f: &dyn Fn(Tensor<2>) -> Tensor<2>| {
                let xt = x.clone().detach().require_grad();
                let out = f(xt.clone());
                let loss = (out.clone() * w.clone()).sum() + (xt.clone() * 0.0).sum();
                let g = loss.backward();
                (values(out), values(xt.grad(&g).unwrap()))
            };
            let (out_ext, grad_ext) = run(&|xt| unit.forward_with_noise(xt, noise.clone(), mode));
            let (out_ref, grad_ref) = run(&|xt| {
                reference::forward_with_noise(
                    unit.method(),
                    &unit.params(),
                    xt,
                    noise.clone(),
                    mode,
                )
            });
            if mode == Mode::Eval || method.is_binary_in_training() {
                // Bits: identical.
                assert_eq!(out_ext, out_ref, "{method} {mode:?}: forward");
            } else {
                // σ values: the single-pass kernel and each backend's own `sigmoid` differ by
                // an ulp (Flex and NdArray differ from each other as well).
                assert_close(&out_ext, &out_ref, 1e-6);
            }
            assert_close(&grad_ext, &grad_ref, 1e-6);
        }
    }
}

fn the_noise_receives_no_gradient(device: Device) {
    let device = device.autodiff();
    for method in [Method::Dru, Method::Gs, Method::StDru, Method::StGs] {
        let x = vector(&[0.5, -1.0], &device).require_grad();
        let noise = vector(&[0.1, 0.2], &device).require_grad();
        let out = unit(method).forward_with_noise(x.clone(), noise.clone(), Mode::Train);
        let grads = (out.sum() + noise.clone().sum() * 0.0).backward();
        assert_eq!(values(noise.grad(&grads).unwrap()), [0.0, 0.0], "{method}");
        assert!(
            values(x.grad(&grads).unwrap()).iter().all(|g| *g > 0.0),
            "{method}"
        );
    }
}

fn gradients_from_several_receivers_accumulate(device: Device) {
    // One message read by two receivers: ∂(w₁·m + w₂·m)/∂x = (w₁ + w₂)·σ'(x + n).
    let device = device.autodiff();
    let x = vector(&X, &device).require_grad();
    let m =
        unit(Method::StDru).forward_with_noise(x.clone(), vector(&GAUSSIAN, &device), Mode::Train);
    let w1 = vector(&[1.0, 0.5, -1.0], &device);
    let w2 = vector(&[0.0, 1.5, 4.0], &device);
    let grads = ((m.clone() * w1).sum() + (m * w2).sum()).backward();
    // w₁ + w₂ = [1, 2, 3] = W: the same numbers as the ST-DRU test.
    assert_close(
        &values(x.grad(&grads).unwrap()),
        &[0.235_003_71, 0.492_268_17, 0.589_835_8],
        1e-6,
    );
}

fn custom_backward_works_with_gradient_checkpointing(device: Device) {
    let device = device.autodiff().gradient_checkpointing();
    for (method, noise, expected) in [
        (
            Method::StDru,
            GAUSSIAN,
            [0.235_003_71, 0.492_268_17, 0.589_835_8],
        ),
        (
            Method::Dru,
            GAUSSIAN,
            [0.235_003_71, 0.492_268_17, 0.589_835_8],
        ),
        (
            Method::Gs,
            LOGISTIC,
            [0.393_223_87, 0.786_447_7, 1.179_671_6],
        ),
        (Method::Ste, [0.0; 3], W),
    ] {
        let x = vector(&X, &device).require_grad();
        let out = unit(method).forward_with_noise(x.clone(), vector(&noise, &device), Mode::Train);
        // A second op after the unit, so the checkpointer has a graph to walk.
        let grads = (out.mul_scalar(1.0) * vector(&W, &device)).sum().backward();
        assert_close(&values(x.grad(&grads).unwrap()), &expected, 1e-6);
    }
}

/// Central differences in f64 of the smooth units (DRU, GS) at fixed noise.
fn finite_differences_match_the_smooth_units_in_f64(device: Device) {
    let device = device.autodiff();
    let x0 = [-1.3, -0.2, 0.0, 0.7, 2.1];
    let noise = [0.4, -0.9, 0.3, 1.2, -0.5];
    let w = [0.7, -1.1, 2.0, 0.3, 1.5];
    for method in [Method::Dru, Method::Gs] {
        let unit = DiscretizerConfig::new(method).with_temperature(0.7).init();
        let f = |x: &[f64]| -> f64 {
            let out = unit.forward_with_noise(
                vector64(x, &device),
                vector64(&noise, &device),
                Mode::Train,
            );
            values64(out).iter().zip(w).map(|(o, w)| o * w).sum()
        };
        let xt = vector64(&x0, &device).require_grad();
        let out = unit.forward_with_noise(xt.clone(), vector64(&noise, &device), Mode::Train);
        assert_eq!(out.dtype(), DType::F64);
        let grads = (out * vector64(&w, &device)).sum().backward();
        let analytic = values64(xt.grad(&grads).unwrap());
        let eps = 1e-6;
        for i in 0..x0.len() {
            let (mut up, mut down) = (x0, x0);
            up[i] += eps;
            down[i] -= eps;
            let numeric = (f(&up) - f(&down)) / (2.0 * eps);
            let err = (numeric - analytic[i]).abs();
            assert!(
                err <= 1e-5 + 1e-3 * numeric.abs(),
                "{method} x[{i}]: {numeric} vs {}",
                analytic[i]
            );
        }
    }
}

fn no_nan_or_inf_for_extreme_inputs(device: Device) {
    let _rng = rng_lock();
    let device = device.autodiff();
    device.seed(3);
    let x0 = [-1e4, -90.0, -1.0, 0.0, 1.0, 90.0, 1e4];
    for method in Method::ALL {
        for (noise_std, temperature) in [(0.0, 1.0), (2.0, 1e-3), (2.0, 1.0)] {
            let unit = DiscretizerConfig::new(method)
                .with_noise_std(noise_std)
                .with_temperature(temperature)
                .init();
            for mode in [Mode::Train, Mode::Eval] {
                let x = vector(&x0, &device).require_grad();
                let out = unit.forward(x.clone(), mode);
                let grads = (out.clone().sum() + (x.clone() * 0.0).sum()).backward();
                let (o, g) = (values(out), values(x.grad(&grads).unwrap()));
                assert!(
                    o.iter().chain(&g).all(|v| v.is_finite()),
                    "{method} σ_G={noise_std} τ={temperature} {mode:?}: {o:?} {g:?}"
                );
            }
        }
    }
}

fn forward_samples_noise_from_the_seeded_device_rng(device: Device) {
    let _rng = rng_lock();
    let draw = |seed| {
        device.seed(seed);
        let x = Tensor::<2>::zeros([4, 8], TensorCreationOptions::new(device.clone()));
        values(unit(Method::StDru).forward(x, Mode::Train))
    };
    assert_eq!(draw(11), draw(11));
    assert_ne!(draw(11), draw(12));
}

on_each_backend!(
    ste_forward_is_heaviside_and_backward_is_identity,
    dru_backward_is_its_own_derivative,
    gs_backward_is_its_own_derivative,
    st_dru_forward_is_noisy_heaviside_and_backward_is_dru_derivative,
    st_gs_forward_is_gumbel_max_and_backward_is_gs_derivative,
    gs_equals_the_papers_two_class_softmax,
    eval_outputs_are_bits_without_gradient,
    extension_matches_reference_forward_and_gradients,
    the_noise_receives_no_gradient,
    gradients_from_several_receivers_accumulate,
    custom_backward_works_with_gradient_checkpointing,
    finite_differences_match_the_smooth_units_in_f64,
    no_nan_or_inf_for_extreme_inputs,
    forward_samples_noise_from_the_seeded_device_rng,
);

#[cfg(feature = "flex")]
#[test]
fn the_path_is_chosen_from_the_device_kind_and_can_be_forced() {
    use burn_comm::backend::{UnitPath, force_composite, unit_path};
    let _rng = rng_lock();
    let device = Device::flex();
    assert_eq!(unit_path(&device), UnitPath::Fused);
    assert_eq!(unit_path(&device.clone().autodiff()), UnitPath::Fused);
    let unit = DiscretizerConfig::new(Method::Dru).init();
    let x = Tensor::<1>::zeros([20_000], &device);
    let draw = || {
        device.seed(11);
        values(unit.sample_noise(&x, Mode::Train).unwrap())
    };
    let fused = draw();
    let previous = force_composite(true);
    assert_eq!(unit_path(&device), UnitPath::Composite);
    let composite = draw();
    force_composite(previous);
    assert_eq!(
        unit_path(&device),
        UnitPath::Fused,
        "the setting is restored"
    );
    // Two generators of N(0, σ_G² = 4): other draws, the same distribution.
    assert_ne!(
        fused, composite,
        "the composite path draws with Tensor::random"
    );
    for v in [&fused, &composite] {
        let var = v.iter().map(|n| (n * n) as f64).sum::<f64>() / v.len() as f64;
        assert!((var - 4.0).abs() < 0.15, "variance {var}");
    }
}
