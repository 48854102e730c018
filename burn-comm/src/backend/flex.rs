//! The units on the Flex backend's buffers.

use std::borrow::Cow;

use burn::backend::TensorMetadata;
use burn::backend::flex::{Flex, FlexTensor};
use burn::tensor::{Element, TensorData};

use super::cpu::{CpuBuffers, impl_discretize_on_cpu};

/// The elements of `t`: borrowed when contiguous, copied from a strided view otherwise.
fn elems<T: Element + bytemuck::Pod>(t: &FlexTensor) -> Cow<'_, [T]> {
    match t.as_slice::<T>() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(
            t.to_contiguous()
                .as_slice::<T>()
                .expect("contiguous")
                .to_vec(),
        ),
    }
}

impl CpuBuffers for Flex {
    fn f32s(t: &FlexTensor) -> Cow<'_, [f32]> {
        elems(t)
    }

    fn f64s(t: &FlexTensor) -> Cow<'_, [f64]> {
        elems(t)
    }

    fn from_vec<T: Element>(v: Vec<T>, like: &FlexTensor) -> FlexTensor {
        FlexTensor::from_data(TensorData::new(v, like.shape()))
    }
}

impl_discretize_on_cpu!(Flex);
