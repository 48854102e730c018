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

#[cfg(all(test, feature = "flex"))]
mod tests {
    use burn::backend::Backend;
    use burn::backend::flex::Flex;
    use burn::tensor::{Shape, TensorData};

    use super::super::cpu::CpuBuffers;
    use super::super::kernels;

    fn tensor<B: Backend>(v: &[f32], k: usize) -> burn::backend::tensor::FloatTensor<B> {
        let data = TensorData::new(v.to_vec(), Shape::new([v.len() / k, k]));
        B::float_from_data(data, &Default::default())
    }

    /// The default bodies (what a backend without its own kernels runs) agree with the CPU kernels.
    #[test]
    fn categorical_default_bodies_match_the_cpu_kernels() {
        let x = [
            0.0f32, 0.0, 0.0, -1.0, 2.5, 2.5, 3.0, -7.0, 0.5, 1e4, -1e4, 0.0,
        ];
        let g = [
            0.5f32, -1.0, 2.0, 0.0, 1.0, -0.25, 0.3, 0.2, 0.1, -0.5, 0.0, 4.0,
        ];
        let hard = super::one_hot_argmax::<Flex>(tensor::<Flex>(&x, 3));
        assert_eq!(
            Flex::f32s(&hard).to_vec(),
            kernels::one_hot_argmax_into(&x, None, 3)
        );
        let s = super::softmax::<Flex>(tensor::<Flex>(&x, 3), 0.5);
        let expected = kernels::softmax_into(&x, &[0.0; 12], 0.5, 3);
        for (a, b) in Flex::f32s(&s).iter().zip(&expected) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        let back = super::softmax_backward::<Flex>(s, tensor::<Flex>(&g, 3), 0.5);
        let expected = kernels::softmax_backward_into(&expected, &g, 0.5, 3);
        for (a, b) in Flex::f32s(&back).iter().zip(&expected) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }
}
