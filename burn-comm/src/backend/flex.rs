//! Single-pass kernels on the Flex backend's buffers.

use burn::backend::TensorMetadata;
use burn::backend::flex::{Flex, FlexTensor};
use burn::backend::ops::FloatTensorOps;
use burn::tensor::{Distribution, FloatDType, Shape, TensorData};

use super::kernels::{self, Real, by_dtype, widen};
use super::{DiscretizeBackend, composite, noise};

/// A contiguous view of `t` (copies only if `t` is a strided view).
fn contiguous(t: FlexTensor) -> FlexTensor {
    if t.is_contiguous() {
        t
    } else {
        t.to_contiguous()
    }
}

fn slice<T: Real + burn::tensor::Element + bytemuck::Pod>(t: &FlexTensor) -> &[T] {
    t.as_slice::<T>()
        .expect("contiguous tensor of the matched dtype")
}

fn from_vec<T: burn::tensor::Element>(v: Vec<T>, like: &FlexTensor) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(v, like.shape()))
}

impl DiscretizeBackend for Flex {
    fn gaussian_noise(like: FlexTensor, std: f32) -> FlexTensor {
        if std == 0.0 {
            return composite::gaussian_noise::<Flex>(like, std);
        }
        let draws = || noise::gaussian(like.shape().num_elements(), std, device_seed(&like));
        by_dtype!(like, T => from_vec(widen::<T>(draws()), &like),
            _ => composite::gaussian_noise::<Flex>(like, std))
    }

    fn logistic_noise(like: FlexTensor) -> FlexTensor {
        let draws = || noise::logistic(like.shape().num_elements(), device_seed(&like));
        by_dtype!(like, T => from_vec(widen::<T>(draws()), &like),
            _ => composite::logistic_noise::<Flex>(like))
    }

    fn heaviside(x: FlexTensor) -> FlexTensor {
        let x = contiguous(x);
        by_dtype!(x, T => from_vec(kernels::heaviside_into::<T>(slice(&x)), &x),
            _ => composite::heaviside::<Flex>(x))
    }

    fn heaviside_shifted(x: FlexTensor, noise: FlexTensor) -> FlexTensor {
        let (x, noise) = (contiguous(x), contiguous(noise));
        by_dtype!(x, T => from_vec(kernels::heaviside_shifted_into::<T>(slice(&x), slice(&noise)), &x),
            _ => composite::heaviside_shifted::<Flex>(x, noise))
    }

    fn relaxed(x: FlexTensor, noise: FlexTensor, temperature: f32) -> FlexTensor {
        let (x, noise) = (contiguous(x), contiguous(noise));
        by_dtype!(x, T => from_vec(kernels::relaxed_into::<T>(slice(&x), slice(&noise), temperature), &x),
            _ => composite::relaxed::<Flex>(x, noise, temperature))
    }

    fn relaxed_backward(output: FlexTensor, grad: FlexTensor, temperature: f32) -> FlexTensor {
        let (output, grad) = (contiguous(output), contiguous(grad));
        by_dtype!(output, T => from_vec(
                kernels::relaxed_backward_into::<T>(slice(&output), slice(&grad), temperature), &output),
            _ => composite::relaxed_backward::<Flex>(output, grad, temperature))
    }

    fn straight_through_forward(
        x: FlexTensor,
        noise: FlexTensor,
        temperature: f32,
    ) -> (FlexTensor, FlexTensor) {
        let (x, noise) = (contiguous(x), contiguous(noise));
        by_dtype!(x, T => {
                let (out, d) = kernels::straight_through_into::<T>(slice(&x), slice(&noise), temperature);
                (from_vec(out, &x), from_vec(d, &x))
            },
            _ => composite::straight_through_forward::<Flex>(x, noise, temperature))
    }
}

/// A 64-bit seed drawn from the Flex device RNG (so that `device.seed(..)` governs the noise).
fn device_seed(like: &FlexTensor) -> u64 {
    let seed_u = Flex::float_random(
        Shape::new([4]),
        Distribution::Default,
        &like.device(),
        FloatDType::F32,
    );
    noise::seed_from_uniforms(seed_u.as_slice::<f32>().expect("f32 uniforms"))
}
