//! Helpers shared by burn-comm's integration tests.
#![allow(dead_code)]

use burn::tensor::{DType, Device, Tensor, TensorData};

/// Generates one `#[test]` per compiled-in backend for each named function `fn(Device)`:
/// `flex::name`, `ndarray::name`, `composite::name` (Flex with the units forced onto the
/// composite path) and `wgpu::name` (only under `--features wgpu`).
#[macro_export]
macro_rules! on_each_backend {
    ($($test:ident),* $(,)?) => {
        #[cfg(feature = "flex")]
        mod flex {
            $( #[test] fn $test() { super::$test(burn::tensor::Device::flex()) } )*
        }
        #[cfg(feature = "ndarray")]
        #[allow(deprecated)] // NdArray is deprecated upstream but a supported backend here.
        mod ndarray {
            $( #[test] fn $test() { super::$test(burn::tensor::Device::ndarray()) } )*
        }
        // The composite path (plain tensor ops, as on a backend without the extension), forced
        // on Flex.
        #[cfg(feature = "flex")]
        mod composite {
            $( #[test] fn $test() {
                let previous = burn_comm::backend::force_composite(true);
                super::$test(burn::tensor::Device::flex());
                burn_comm::backend::force_composite(previous);
            } )*
        }
        #[cfg(feature = "wgpu")]
        mod wgpu {
            $( #[test] fn $test() {
                super::$test(burn::tensor::Device::wgpu(burn::tensor::DeviceKind::DefaultDevice))
            } )*
        }
    };
}

pub use burn_comm::device::rng_lock;

/// The elements of `t` as f32, in row-major order.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().unwrap()
}

/// The elements of `t` as f64.
pub fn values64<const D: usize>(t: Tensor<D>) -> Vec<f64> {
    t.into_data().try_into_vec_as::<f64>().unwrap()
}

/// A 1-D f32 tensor.
pub fn vector(v: &[f32], device: &Device) -> Tensor<1> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), (device, DType::F32))
}

/// A 1-D f64 tensor.
pub fn vector64(v: &[f64], device: &Device) -> Tensor<1> {
    Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), (device, DType::F64))
}

/// Asserts |a − e| ≤ tol elementwise, naming the first offending index.
pub fn assert_close(actual: &[f32], expected: &[f32], tol: f32) {
    assert_eq!(actual.len(), expected.len(), "lengths differ");
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        assert!(
            (a - e).abs() <= tol,
            "index {i}: got {a}, expected {e} (tol {tol})\n{actual:?}"
        );
    }
}

/// Standard normal CDF Φ, via erf (Abramowitz–Stegun 7.1.26 is too coarse; use a series).
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * (1.0 + erf(z / std::f64::consts::SQRT_2))
}

/// erf by its Taylor series (|x| ≤ 3) or continued fraction tail; accurate to ~1e-12.
pub fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    if x < 3.0 {
        let mut sum = x;
        let mut term = x;
        let mut n = 0.0;
        loop {
            n += 1.0;
            term *= -x * x / n;
            let add = term / (2.0 * n + 1.0);
            sum += add;
            if add.abs() < 1e-16 {
                break;
            }
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else {
        // erfc(x) ≈ exp(−x²)/(x√π) · continued fraction (Lentz), ample at x ≥ 3.
        let mut f = 0.0;
        for k in (1..60).rev() {
            f = (k as f64 / 2.0) / (x + f);
        }
        1.0 - (-x * x).exp() / (std::f64::consts::PI.sqrt() * (x + f))
    }
}

/// σ(z) in f64.
pub fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}
