//! Single-pass kernels on the NdArray backend's buffers.
//!
//! NdArray is deprecated upstream (removed in Burn 0.23) but fully supported here.
#![allow(deprecated)] // naming `NdArray` warns since Burn 0.22; it is the backend we implement.

use std::borrow::Cow;

use burn::backend::TensorMetadata;
use burn::backend::ndarray::{NdArray, NdArrayTensor};
use burn::backend::ops::FloatTensorOps;
use burn::tensor::{Distribution, FloatDType, Shape, TensorData};

use super::kernels::{self, Real, by_dtype, widen};
use super::{DiscretizeBackend, composite, noise};

/// Element types whose NdArray storage the kernels read directly.
trait NdElem: Real + burn::tensor::Element {
    /// The elements in logical order: borrowed when the array is in standard layout.
    fn elems(t: &NdArrayTensor) -> Cow<'_, [Self]>;
}

macro_rules! impl_nd_elem {
    ($t:ty, $variant:ident) => {
        impl NdElem for $t {
            fn elems(t: &NdArrayTensor) -> Cow<'_, [Self]> {
                match t {
                    NdArrayTensor::$variant(storage) => {
                        let view = storage.view();
                        match view.to_slice() {
                            Some(s) => Cow::Borrowed(s),
                            None => Cow::Owned(view.iter().copied().collect()),
                        }
                    }
                    other => panic!(
                        "expected {} tensor, got {:?}",
                        stringify!($t),
                        other.dtype()
                    ),
                }
            }
        }
    };
}
impl_nd_elem!(f32, F32);
impl_nd_elem!(f64, F64);

fn from_vec<T: burn::tensor::Element>(v: Vec<T>, like: &NdArrayTensor) -> NdArrayTensor {
    NdArrayTensor::from_data(TensorData::new(v, like.shape()))
}

impl DiscretizeBackend for NdArray {
    fn gaussian_noise(like: NdArrayTensor, std: f32) -> NdArrayTensor {
        if std == 0.0 {
            return composite::gaussian_noise::<NdArray>(like, std);
        }
        let draws = || noise::gaussian(like.shape().num_elements(), std, device_seed(&like));
        by_dtype!(like, T => from_vec(widen::<T>(draws()), &like),
            _ => composite::gaussian_noise::<NdArray>(like, std))
    }

    fn logistic_noise(like: NdArrayTensor) -> NdArrayTensor {
        let draws = || noise::logistic(like.shape().num_elements(), device_seed(&like));
        by_dtype!(like, T => from_vec(widen::<T>(draws()), &like),
            _ => composite::logistic_noise::<NdArray>(like))
    }

    fn heaviside(x: NdArrayTensor) -> NdArrayTensor {
        by_dtype!(x, T => from_vec(kernels::heaviside_into(&T::elems(&x)), &x),
            _ => composite::heaviside::<NdArray>(x))
    }

    fn heaviside_shifted(x: NdArrayTensor, noise: NdArrayTensor) -> NdArrayTensor {
        by_dtype!(x, T => from_vec(kernels::heaviside_shifted_into(&T::elems(&x), &T::elems(&noise)), &x),
            _ => composite::heaviside_shifted::<NdArray>(x, noise))
    }

    fn relaxed(x: NdArrayTensor, noise: NdArrayTensor, temperature: f32) -> NdArrayTensor {
        by_dtype!(x, T => from_vec(kernels::relaxed_into(&T::elems(&x), &T::elems(&noise), temperature), &x),
            _ => composite::relaxed::<NdArray>(x, noise, temperature))
    }

    fn relaxed_backward(
        output: NdArrayTensor,
        grad: NdArrayTensor,
        temperature: f32,
    ) -> NdArrayTensor {
        by_dtype!(output, T => from_vec(
                kernels::relaxed_backward_into(&T::elems(&output), &T::elems(&grad), temperature), &output),
            _ => composite::relaxed_backward::<NdArray>(output, grad, temperature))
    }

    fn straight_through_forward(
        x: NdArrayTensor,
        noise: NdArrayTensor,
        temperature: f32,
    ) -> (NdArrayTensor, NdArrayTensor) {
        by_dtype!(x, T => {
                let (out, d) = kernels::straight_through_into(&T::elems(&x), &T::elems(&noise), temperature);
                (from_vec(out, &x), from_vec(d, &x))
            },
            _ => composite::straight_through_forward::<NdArray>(x, noise, temperature))
    }
}

/// A 64-bit seed drawn from the NdArray device RNG (so that `device.seed(..)` governs the noise).
fn device_seed(like: &NdArrayTensor) -> u64 {
    let seed_u = NdArray::float_random(
        Shape::new([4]),
        Distribution::Default,
        &like.device(),
        FloatDType::F32,
    );
    noise::seed_from_uniforms(&f32::elems(&seed_u))
}
