//! The units on the NdArray backend's buffers.
//!
//! NdArray is deprecated upstream (removed in Burn 0.23) but fully supported here.
#![allow(deprecated)] // naming `NdArray` warns since Burn 0.22; it is the backend we implement.

use std::borrow::Cow;

use burn::backend::TensorMetadata;
use burn::backend::ndarray::{NdArray, NdArrayTensor};
use burn::tensor::{Element, TensorData};

use super::cpu::{CpuBuffers, impl_discretize_on_cpu};

/// The elements of an NdArray float buffer in logical order: borrowed in standard layout.
macro_rules! elems {
    ($t:expr, $variant:ident) => {
        match $t {
            NdArrayTensor::$variant(storage) => {
                let view = storage.view();
                match view.to_slice() {
                    Some(s) => Cow::Borrowed(s),
                    None => Cow::Owned(view.iter().copied().collect()),
                }
            }
            other => panic!(
                "expected {} tensor, got {:?}",
                stringify!($variant),
                other.dtype()
            ),
        }
    };
}

impl CpuBuffers for NdArray {
    fn f32s(t: &NdArrayTensor) -> Cow<'_, [f32]> {
        elems!(t, F32)
    }

    fn f64s(t: &NdArrayTensor) -> Cow<'_, [f64]> {
        elems!(t, F64)
    }

    fn from_vec<T: Element>(v: Vec<T>, like: &NdArrayTensor) -> NdArrayTensor {
        NdArrayTensor::from_data(TensorData::new(v, like.shape()))
    }
}

impl_discretize_on_cpu!(NdArray);
