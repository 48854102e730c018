//! Single-pass kernels on the Flex backend's buffers.

use burn::backend::TensorMetadata;
use burn::backend::flex::{Flex, FlexTensor};
use burn::tensor::TensorData;

use super::kernels::{self, Real, by_dtype};
use super::{DiscretizeBackend, LOGISTIC_EPS, composite};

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
    fn logistic_from_uniform(u: FlexTensor) -> FlexTensor {
        let u = contiguous(u);
        by_dtype!(u, T => from_vec(kernels::logistic_into::<T>(slice(&u), LOGISTIC_EPS), &u),
            _ => composite::logistic_from_uniform::<Flex>(u))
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
