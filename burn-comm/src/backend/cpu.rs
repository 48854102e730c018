//! The units on the CPU backends (Flex, NdArray): the kernels of `kernels.rs` and `noise.rs`
//! run on the backends' raw buffers. A backend only says how to view its buffers and wrap a
//! `Vec` ([`CpuBuffers`]); [`impl_discretize_on_cpu!`] implements the extension on it.

use std::borrow::Cow;

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, TensorMetadata};
use burn::tensor::{Distribution, Element, FloatDType, Shape};

use super::kernels::{self, Real, by_dtype, widen};
use super::{composite, noise};

/// A CPU backend whose float buffers the kernels read directly.
pub(crate) trait CpuBuffers: Backend {
    /// The f32 elements of `t` in logical order (borrowed where the layout allows).
    fn f32s(t: &FloatTensor<Self>) -> Cow<'_, [f32]>;
    /// The f64 elements of `t` in logical order.
    fn f64s(t: &FloatTensor<Self>) -> Cow<'_, [f64]>;
    /// A tensor of the shape of `like` holding `v`.
    fn from_vec<T: Element>(v: Vec<T>, like: &FloatTensor<Self>) -> FloatTensor<Self>;
}

/// The kernels' element types, viewed in a backend's buffers.
pub(crate) trait CpuElem: Real + Element {
    fn view<B: CpuBuffers>(t: &FloatTensor<B>) -> Cow<'_, [Self]>;
}

impl CpuElem for f32 {
    fn view<B: CpuBuffers>(t: &FloatTensor<B>) -> Cow<'_, [Self]> {
        B::f32s(t)
    }
}

impl CpuElem for f64 {
    fn view<B: CpuBuffers>(t: &FloatTensor<B>) -> Cow<'_, [Self]> {
        B::f64s(t)
    }
}

/// A 64-bit seed drawn from the backend's device RNG (so that `device.seed(..)` governs the noise).
fn device_seed<B: CpuBuffers>(like: &FloatTensor<B>) -> u64 {
    let u = B::float_random(
        Shape::new([4]),
        Distribution::Default,
        &like.device(),
        FloatDType::F32,
    );
    noise::fast::seed_from_uniforms(&B::f32s(&u))
}

pub(crate) fn gaussian_noise<B: CpuBuffers>(like: FloatTensor<B>, std: f32) -> FloatTensor<B> {
    if std == 0.0 {
        return noise::composite_gaussian::<B>(like, std);
    }
    let draws = || noise::fast::gaussian(like.shape().num_elements(), std, device_seed::<B>(&like));
    by_dtype!(like, T => B::from_vec(widen::<T>(draws()), &like),
        _ => noise::composite_gaussian::<B>(like, std))
}

pub(crate) fn logistic_noise<B: CpuBuffers>(like: FloatTensor<B>) -> FloatTensor<B> {
    let draws = || noise::fast::logistic(like.shape().num_elements(), device_seed::<B>(&like));
    by_dtype!(like, T => B::from_vec(widen::<T>(draws()), &like),
        _ => noise::composite_logistic::<B>(like))
}

pub(crate) fn heaviside<B: CpuBuffers>(x: FloatTensor<B>) -> FloatTensor<B> {
    by_dtype!(x, T => B::from_vec(kernels::heaviside_into(&T::view::<B>(&x)), &x),
        _ => composite::heaviside::<B>(x))
}

pub(crate) fn heaviside_shifted<B: CpuBuffers>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
) -> FloatTensor<B> {
    by_dtype!(x, T => B::from_vec(
            kernels::heaviside_shifted_into(&T::view::<B>(&x), &T::view::<B>(&noise)), &x),
        _ => composite::heaviside_shifted::<B>(x, noise))
}

pub(crate) fn relaxed<B: CpuBuffers>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
    temperature: f32,
) -> FloatTensor<B> {
    by_dtype!(x, T => B::from_vec(
            kernels::relaxed_into(&T::view::<B>(&x), &T::view::<B>(&noise), temperature), &x),
        _ => composite::relaxed::<B>(x, noise, temperature))
}

pub(crate) fn relaxed_backward<B: CpuBuffers>(
    output: FloatTensor<B>,
    grad: FloatTensor<B>,
    temperature: f32,
) -> FloatTensor<B> {
    by_dtype!(output, T => B::from_vec(
            kernels::relaxed_backward_into(&T::view::<B>(&output), &T::view::<B>(&grad), temperature),
            &output),
        _ => composite::relaxed_backward::<B>(output, grad, temperature))
}

pub(crate) fn straight_through_forward<B: CpuBuffers>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
    temperature: f32,
) -> (FloatTensor<B>, FloatTensor<B>) {
    by_dtype!(x, T => {
            let (out, d) = kernels::straight_through_into(
                &T::view::<B>(&x), &T::view::<B>(&noise), temperature);
            (B::from_vec(out, &x), B::from_vec(d, &x))
        },
        _ => composite::straight_through_forward::<B>(x, noise, temperature))
}

pub(crate) fn gumbel_noise<B: CpuBuffers>(like: FloatTensor<B>) -> FloatTensor<B> {
    let draws = || noise::fast::gumbel(like.shape().num_elements(), device_seed::<B>(&like));
    by_dtype!(like, T => B::from_vec(widen::<T>(draws()), &like),
        _ => noise::composite_gumbel::<B>(like))
}

/// The size of the last dimension: the K categories of a categorical op.
fn vocab<B: CpuBuffers>(x: &FloatTensor<B>) -> usize {
    let shape = x.shape();
    shape[shape.num_dims() - 1]
}

pub(crate) fn one_hot_argmax<B: CpuBuffers>(x: FloatTensor<B>) -> FloatTensor<B> {
    by_dtype!(x, T => B::from_vec(
            kernels::one_hot_argmax_into(&T::view::<B>(&x), None, vocab::<B>(&x)), &x),
        _ => composite::one_hot_argmax::<B>(x))
}

pub(crate) fn one_hot_argmax_shifted<B: CpuBuffers>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
) -> FloatTensor<B> {
    by_dtype!(x, T => B::from_vec(kernels::one_hot_argmax_into(
            &T::view::<B>(&x), Some(&*T::view::<B>(&noise)), vocab::<B>(&x)), &x),
        _ => composite::one_hot_argmax::<B>(B::float_add(x, noise)))
}

pub(crate) fn categorical_relaxed<B: CpuBuffers>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
    temperature: f32,
) -> FloatTensor<B> {
    by_dtype!(x, T => B::from_vec(kernels::softmax_into(
            &T::view::<B>(&x), &T::view::<B>(&noise), temperature, vocab::<B>(&x)), &x),
        _ => composite::softmax::<B>(B::float_add(x, noise), temperature))
}

pub(crate) fn categorical_relaxed_backward<B: CpuBuffers>(
    output: FloatTensor<B>,
    grad: FloatTensor<B>,
    temperature: f32,
) -> FloatTensor<B> {
    by_dtype!(output, T => B::from_vec(kernels::softmax_backward_into(
            &T::view::<B>(&output), &T::view::<B>(&grad), temperature, vocab::<B>(&output)),
            &output),
        _ => composite::softmax_backward::<B>(output, grad, temperature))
}

pub(crate) fn categorical_straight_through_forward<B: CpuBuffers>(
    x: FloatTensor<B>,
    noise: FloatTensor<B>,
    temperature: f32,
) -> (FloatTensor<B>, FloatTensor<B>) {
    by_dtype!(x, T => {
        let (out, s) = kernels::categorical_straight_through_into(
            &T::view::<B>(&x), &T::view::<B>(&noise), temperature, vocab::<B>(&x));
        (B::from_vec(out, &x), B::from_vec(s, &x))
    },
    _ => {
        let z = B::float_add(x, noise);
        (composite::one_hot_argmax::<B>(z.clone()), composite::softmax::<B>(z, temperature))
    })
}

/// Implements [`DiscretizeBackend`](super::DiscretizeBackend) on a [`CpuBuffers`] backend with
/// the single-pass kernels (`ste` and `straight_through` keep their default bodies, which call
/// these ops; the custom backward lives on `Autodiff<B>`).
macro_rules! impl_discretize_on_cpu {
    ($backend:ty) => {
        impl $crate::backend::DiscretizeBackend for $backend {
            fn gaussian_noise(
                like: ::burn::backend::tensor::FloatTensor<Self>,
                std: f32,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::gaussian_noise::<Self>(like, std)
            }
            fn logistic_noise(
                like: ::burn::backend::tensor::FloatTensor<Self>,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::logistic_noise::<Self>(like)
            }
            fn heaviside(
                x: ::burn::backend::tensor::FloatTensor<Self>,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::heaviside::<Self>(x)
            }
            fn heaviside_shifted(
                x: ::burn::backend::tensor::FloatTensor<Self>,
                noise: ::burn::backend::tensor::FloatTensor<Self>,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::heaviside_shifted::<Self>(x, noise)
            }
            fn relaxed(
                x: ::burn::backend::tensor::FloatTensor<Self>,
                noise: ::burn::backend::tensor::FloatTensor<Self>,
                temperature: f32,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::relaxed::<Self>(x, noise, temperature)
            }
            fn relaxed_backward(
                output: ::burn::backend::tensor::FloatTensor<Self>,
                grad: ::burn::backend::tensor::FloatTensor<Self>,
                temperature: f32,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::relaxed_backward::<Self>(output, grad, temperature)
            }
            fn straight_through_forward(
                x: ::burn::backend::tensor::FloatTensor<Self>,
                noise: ::burn::backend::tensor::FloatTensor<Self>,
                temperature: f32,
            ) -> (
                ::burn::backend::tensor::FloatTensor<Self>,
                ::burn::backend::tensor::FloatTensor<Self>,
            ) {
                $crate::backend::cpu::straight_through_forward::<Self>(x, noise, temperature)
            }
            fn gumbel_noise(
                like: ::burn::backend::tensor::FloatTensor<Self>,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::gumbel_noise::<Self>(like)
            }
            fn one_hot_argmax(
                x: ::burn::backend::tensor::FloatTensor<Self>,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::one_hot_argmax::<Self>(x)
            }
            fn one_hot_argmax_shifted(
                x: ::burn::backend::tensor::FloatTensor<Self>,
                noise: ::burn::backend::tensor::FloatTensor<Self>,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::one_hot_argmax_shifted::<Self>(x, noise)
            }
            fn categorical_relaxed(
                x: ::burn::backend::tensor::FloatTensor<Self>,
                noise: ::burn::backend::tensor::FloatTensor<Self>,
                temperature: f32,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::categorical_relaxed::<Self>(x, noise, temperature)
            }
            fn categorical_relaxed_backward(
                output: ::burn::backend::tensor::FloatTensor<Self>,
                grad: ::burn::backend::tensor::FloatTensor<Self>,
                temperature: f32,
            ) -> ::burn::backend::tensor::FloatTensor<Self> {
                $crate::backend::cpu::categorical_relaxed_backward::<Self>(
                    output,
                    grad,
                    temperature,
                )
            }
            fn categorical_straight_through_forward(
                x: ::burn::backend::tensor::FloatTensor<Self>,
                noise: ::burn::backend::tensor::FloatTensor<Self>,
                temperature: f32,
            ) -> (
                ::burn::backend::tensor::FloatTensor<Self>,
                ::burn::backend::tensor::FloatTensor<Self>,
            ) {
                $crate::backend::cpu::categorical_straight_through_forward::<Self>(
                    x,
                    noise,
                    temperature,
                )
            }
        }
    };
}
pub(crate) use impl_discretize_on_cpu;

#[cfg(test)]
mod tests {
    use super::*;

    /// The kernels read the backend's buffer in place and their output `Vec` becomes the
    /// tensor's buffer: a unit costs its one pass over memory and no copies around it.
    fn buffers_are_neither_copied_in_nor_out<B: CpuBuffers>() {
        let v: Vec<f32> = (0..1000).map(|i| i as f32).collect();
        let ptr = v.as_ptr();
        let like = B::float_zeros(Shape::new([10, 100]), &Default::default(), FloatDType::F32);
        let t = B::from_vec(v, &like);
        match B::f32s(&t) {
            Cow::Borrowed(s) => assert_eq!(s.as_ptr(), ptr, "from_vec copied the output"),
            Cow::Owned(_) => panic!("a contiguous buffer was copied to be read"),
        }
    }

    #[cfg(feature = "flex")]
    #[test]
    fn flex_buffers_are_neither_copied_in_nor_out() {
        buffers_are_neither_copied_in_nor_out::<burn::backend::flex::Flex>();
    }

    #[cfg(feature = "ndarray")]
    #[test]
    #[allow(deprecated)] // NdArray is deprecated upstream but a supported backend here.
    fn ndarray_buffers_are_neither_copied_in_nor_out() {
        buffers_are_neither_copied_in_nor_out::<burn::backend::ndarray::NdArray>();
    }

    /// A float tensor of `v`'s values in rows of `k`.
    #[cfg(feature = "flex")]
    fn tensor<B: burn::backend::Backend>(
        v: &[f32],
        k: usize,
    ) -> burn::backend::tensor::FloatTensor<B> {
        let data = burn::tensor::TensorData::new(v.to_vec(), Shape::new([v.len() / k, k]));
        B::float_from_data(data, &Default::default())
    }

    #[cfg(feature = "flex")]
    /// The default bodies (what a backend without its own kernels runs) agree with the CPU kernels.
    #[test]
    fn categorical_default_bodies_match_the_cpu_kernels() {
        use burn::backend::flex::Flex;
        let x = [
            0.0f32, 0.0, 0.0, -1.0, 2.5, 2.5, 3.0, -7.0, 0.5, 1e4, -1e4, 0.0,
        ];
        let g = [
            0.5f32, -1.0, 2.0, 0.0, 1.0, -0.25, 0.3, 0.2, 0.1, -0.5, 0.0, 4.0,
        ];
        let hard = composite::one_hot_argmax::<Flex>(tensor::<Flex>(&x, 3));
        assert_eq!(
            Flex::f32s(&hard).to_vec(),
            super::super::kernels::one_hot_argmax_into(&x, None, 3)
        );
        let s = composite::softmax::<Flex>(tensor::<Flex>(&x, 3), 0.5);
        let expected = super::super::kernels::softmax_into(&x, &[0.0; 12], 0.5, 3);
        for (a, b) in Flex::f32s(&s).iter().zip(&expected) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        let back = composite::softmax_backward::<Flex>(s, tensor::<Flex>(&g, 3), 0.5);
        let expected = super::super::kernels::softmax_backward_into(&expected, &g, 0.5, 3);
        for (a, b) in Flex::f32s(&back).iter().zip(&expected) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }
}
