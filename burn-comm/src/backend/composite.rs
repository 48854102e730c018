//! The units' default bodies, composed from Burn's primitive ops: what a backend without kernels
//! of its own runs (the extension's default bodies, and the fallbacks of the CPU and CubeCL
//! kernels for dtypes they do not cover). The noise draws are in `noise.rs`.

use burn::backend::{Backend, TensorMetadata, get_or_init_device_settings, tensor::FloatTensor};

pub(crate) fn heaviside<B: Backend>(z: FloatTensor<B>) -> FloatTensor<B> {
    let dtype = z.dtype();
    let bool_dtype = get_or_init_device_settings::<B>(&z.device()).bool_dtype;
    let mask = B::float_greater_elem(z, 0f32.into(), bool_dtype);
    B::bool_into_float(mask, dtype.into())
}

pub(crate) fn heaviside_shifted<B: Backend>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
) -> FloatTensor<B> {
    heaviside::<B>(B::float_add(x, noise))
}

pub(crate) fn relaxed_backward<B: Backend>(
    output: FloatTensor<B>,
    grad: FloatTensor<B>,
    temperature: f32,
) -> FloatTensor<B> {
    B::float_div_scalar(B::sigmoid_backward(output, grad), temperature.into())
}

pub(crate) fn relaxed<B: Backend>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
    temperature: f32,
) -> FloatTensor<B> {
    let z = B::float_div_scalar(B::float_add(x, noise), temperature.into());
    B::sigmoid(z)
}

pub(crate) fn straight_through_forward<B: Backend>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
    temperature: f32,
) -> (FloatTensor<B>, FloatTensor<B>) {
    let z = B::float_add(x, noise);
    let out = heaviside::<B>(z.clone());
    let s = B::sigmoid(B::float_div_scalar(z, temperature.into()));
    let one_minus_s = B::float_add_scalar(B::float_neg(s.clone()), 1f32.into());
    let d = B::float_mul(s, one_minus_s);
    (out, B::float_div_scalar(d, temperature.into()))
}

/// one_hot(argmax z) over the last dimension, ties to the lowest index on every backend: the
/// maxima m = (z ≥ max z), then the first of them, m ⊙ (cumsum(m) = 1) (a backend's own
/// argmax may break ties otherwise).
pub(crate) fn one_hot_argmax<B: Backend>(z: FloatTensor<B>) -> FloatTensor<B> {
    let (shape, device, dtype) = (z.shape(), z.device(), z.dtype());
    let last = shape.num_dims() - 1;
    let bool_dtype = get_or_init_device_settings::<B>(&device).bool_dtype;
    let max = B::float_expand(B::float_max_dim(z.clone(), last), shape);
    let maxima = B::bool_into_float(B::float_greater_equal(z, max, bool_dtype), dtype.into());
    let first = B::float_equal_elem(
        B::float_cumsum(maxima.clone(), last),
        1f32.into(),
        bool_dtype,
    );
    B::float_mul(maxima, B::bool_into_float(first, dtype.into()))
}

/// softmax(z/τ) over the last dimension, max-subtracted.
pub(crate) fn softmax<B: Backend>(z: FloatTensor<B>, temperature: f32) -> FloatTensor<B> {
    let last = z.shape().num_dims() - 1;
    let z = B::float_div_scalar(z, temperature.into());
    let max = B::float_max_dim(z.clone(), last);
    let e = B::float_exp(B::float_sub(z, max));
    let sum = B::float_sum_dim(e.clone(), last);
    B::float_div(e, sum)
}

pub(crate) fn softmax_backward<B: Backend>(
    s: FloatTensor<B>,
    grad: FloatTensor<B>,
    temperature: f32,
) -> FloatTensor<B> {
    let last = s.shape().num_dims() - 1;
    let dot = B::float_sum_dim(B::float_mul(s.clone(), grad.clone()), last);
    let centered = B::float_sub(grad, dot);
    B::float_div_scalar(B::float_mul(s, centered), temperature.into())
}
