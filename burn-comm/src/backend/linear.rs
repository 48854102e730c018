//! A population's linear layer y = x W + b as one op with its own backward: the backend
//! extension [`LinearBackend`], with kernels on Flex that write each product straight into a
//! buffer of its own, and Burn's primitives elsewhere ([`linear_composite`], which the tests
//! compare it with).
//!
//! For member p, with g = ∂L/∂y:
//!
//! y_p = x_p W_p + b_p (b_p on every row),  ∂x_p = g_p W_pᵀ,  ∂W_p = x_pᵀ g_p,  ∂b_p = Σ_rows g_p
//!
//! (∂W_p is one product over all of the rows: every step's, in a pass over all steps).
//!
//! Flex's own product allocates its output zeroed and copies it into memory of the runtime's
//! alignment before gemm overwrites it; the forward then adds the bias in one more pass. The
//! kernels here fill a fresh buffer with the bias and let gemm add the product into it, and
//! write ∂x and ∂W into fresh buffers gemm writes without reading. They call the same gemm as
//! Flex's product, with the same operands and strides, one member after another on the calling
//! thread (as Flex runs its products when built without its threads, as here; with them, as
//! burn-train builds it, Flex would split large products across threads where these do not):
//! ∂x and ∂W are Flex's bit for bit, and so is y wherever the inner dimension fits in one of
//! gemm's blocks of it (kc: 512 with a 32 KiB 8-way L1d, 1024 with a 48 KiB 12-way one), since
//! Σ + b is then one rounding either way (tested; the trainers' layers have at most a few
//! hundred inputs). ∂b is Flex's own reduction, as Burn's autodiff takes it.
#![allow(deprecated)] // the `NdArray` selector names Burn's deprecated NdArray backend

use burn::backend::autodiff::{
    Autodiff,
    checkpoint::{base::Checkpointer, strategy::CheckpointStrategy},
    grads::Gradients,
    ops::{Backward, Ops, OpsKind},
};
use burn::backend::{Backend, Dispatch, backend_extension, tensor::FloatTensor};
use burn::tensor::Tensor;

/// Burn backend extension: the linear layer of P members, forward and backward.
#[backend_extension(
    Autodiff,
    Flex: cfg(feature = "flex"),
    NdArray: cfg(feature = "ndarray"),
    Cube: cfg(any(feature = "wgpu", feature = "cuda"))
)]
pub trait LinearBackend: Backend {
    /// y = x W + b.
    ///
    /// # Shapes
    /// - `x`: `[P, rows, in]`; `weight`: `[P, in, out]`; `bias`: `[P, 1, out]`; output:
    ///   `[P, rows, out]`
    fn population_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        Self::float_add(Self::float_matmul(x, weight), bias)
    }

    /// ∂x = g Wᵀ.
    ///
    /// # Shapes
    /// - `grad`: `[P, rows, out]`; `weight`: `[P, in, out]`; output: `[P, rows, in]`
    fn population_linear_grad_input(
        grad: FloatTensor<Self>,
        weight: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        Self::float_matmul(grad, Self::float_transpose(weight))
    }

    /// ∂W = xᵀ g.
    ///
    /// # Shapes
    /// - `x`: `[P, rows, in]`; `grad`: `[P, rows, out]`; output: `[P, in, out]`
    fn population_linear_grad_weight(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        Self::float_matmul(Self::float_transpose(x), grad)
    }
}

/// The layer's backward: ∂x, ∂W and ∂b from the saved x and W.
#[derive(Debug)]
struct LinearBackward;

impl<B: LinearBackend> Backward<B, 3> for LinearBackward {
    type State = (Option<FloatTensor<B>>, Option<FloatTensor<B>>);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let (x, weight) = ops.state;
        let grad = grads.consume::<B>(&ops.node);
        let [node_x, node_w, node_b] = ops.parents;
        if let (Some(node), Some(w)) = (node_x, weight) {
            grads.register::<B>(node.id, B::population_linear_grad_input(grad.clone(), w));
        }
        if let (Some(node), Some(x)) = (node_w, x) {
            grads.register::<B>(node.id, B::population_linear_grad_weight(x, grad.clone()));
        }
        if let Some(node) = node_b {
            grads.register::<B>(node.id, B::float_sum_dim(grad, 1));
        }
    }
}

impl<B: LinearBackend, C: CheckpointStrategy> LinearBackend for Autodiff<B, C> {
    fn population_linear(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        let (x_tracked, w_tracked) = (x.is_tracked(), weight.is_tracked());
        let (x, x_guard) = x.into_parts();
        let (weight, w_guard) = weight.into_parts();
        let (bias, b_guard) = bias.into_parts();
        match LinearBackward
            .prepare::<C>([x_guard, w_guard, b_guard])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                // ∂W needs x, ∂x needs W: each kept only where the other is tracked.
                let state = (
                    w_tracked.then(|| x.clone()),
                    x_tracked.then(|| weight.clone()),
                );
                prep.finish(state, B::population_linear(x, weight, bias))
            }
            OpsKind::UnTracked(prep) => prep.finish(B::population_linear(x, weight, bias)),
        }
    }
}

#[cfg(feature = "ndarray")]
impl LinearBackend for burn::backend::ndarray::NdArray {}
#[cfg(any(feature = "wgpu", feature = "cuda"))]
impl LinearBackend for burn::backend::Cube {}

/// The Flex kernels: gemm into fresh buffers (see the module's text).
#[cfg(feature = "flex")]
mod flex_kernels {
    use burn::backend::flex::{Flex, FlexTensor};
    use burn::backend::ops::FloatTensorOps;
    use burn::backend::{TensorMetadata, tensor::FloatTensor};
    use burn::tensor::{DType, TensorData};

    use super::LinearBackend;

    /// One operand of a batched product: its f32 storage and the element strides of its
    /// batch, rows and columns (a transpose swaps the last two).
    struct Operand<'a> {
        data: &'a [f32],
        start: usize,
        batch: isize,
        row: isize,
        col: isize,
    }

    impl<'a> Operand<'a> {
        /// `t` as `[P, r, c]` (`transpose`: as `[P, c, r]`); None for another dtype or rank.
        fn of(t: &'a FlexTensor, transpose: bool) -> Option<Self> {
            let layout = t.layout();
            if t.dtype() != DType::F32 || layout.shape().num_dims() != 3 {
                return None;
            }
            let s = layout.strides();
            let (row, col) = if transpose {
                (s[2], s[1])
            } else {
                (s[1], s[2])
            };
            // A batch of one has no stride to speak of (Flex reads it as 0).
            let batch = if layout.shape()[0] > 1 { s[0] } else { 0 };
            Some(Self {
                data: t.storage::<f32>(),
                start: layout.start_offset(),
                batch,
                row,
                col,
            })
        }

        fn at(&self, p: usize) -> *const f32 {
            let offset = self.start as isize + p as isize * self.batch;
            // SAFETY: within the tensor's storage, as its layout says.
            unsafe { self.data.as_ptr().offset(offset) }
        }
    }

    /// P products `[m, k] × [k, n]` into `out` (`P · m · n`, row-major), gemm adding into it
    /// (`read`) or writing it, member after member on this thread, as Flex's product runs them
    /// (Burn builds Flex without its threads here).
    ///
    /// # Safety
    /// `out` holds `P · m · n` elements, initialized where `read`; the operands are
    /// `[P, m, k]` and `[P, k, n]` within their storage.
    unsafe fn products(
        (p, m, k, n): (usize, usize, usize, usize),
        lhs: &Operand<'_>,
        rhs: &Operand<'_>,
        out: *mut f32,
        read: bool,
    ) {
        for b in 0..p {
            // SAFETY: as the caller promises, member b's `[m, n]` block of `out` and its
            // operands' blocks.
            unsafe {
                gemm::gemm(
                    m,
                    n,
                    k,
                    out.add(b * m * n),
                    1,
                    n as isize,
                    read,
                    lhs.at(b),
                    lhs.col,
                    lhs.row,
                    rhs.at(b),
                    rhs.col,
                    rhs.row,
                    if read { 1.0 } else { 0.0 },
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                )
            }
        }
    }

    /// A fresh `[P, m, n]` tensor that gemm writes without reading.
    fn written_by(
        dims: (usize, usize, usize, usize),
        lhs: &Operand<'_>,
        rhs: &Operand<'_>,
    ) -> FlexTensor {
        let (p, m, _, n) = dims;
        let len = p * m * n;
        let mut out: Vec<f32> = Vec::with_capacity(len);
        // SAFETY: gemm writes all `len` elements without reading them (alpha = 0, no read),
        // before the length covers them.
        unsafe {
            products(dims, lhs, rhs, out.as_mut_ptr(), false);
            out.set_len(len);
        }
        FlexTensor::from_data(TensorData::new(out, [p, m, n]))
    }

    impl LinearBackend for Flex {
        fn population_linear(
            x: FloatTensor<Self>,
            weight: FloatTensor<Self>,
            bias: FloatTensor<Self>,
        ) -> FloatTensor<Self> {
            let (lhs, rhs) = (Operand::of(&x, false), Operand::of(&weight, false));
            let f32_bias = bias.dtype() == DType::F32;
            let bias_rows = f32_bias.then(|| bias.as_slice::<f32>()).flatten();
            let (Some(lhs), Some(rhs), Some(b)) = (lhs, rhs, bias_rows) else {
                return Self::float_add(Self::float_matmul(x, weight), bias);
            };
            let ([p, m, k], n) = (x.shape().dims::<3>(), weight.shape().dims::<3>()[2]);
            if b.len() != p * n || weight.shape().dims::<3>()[0] != p {
                return Self::float_add(Self::float_matmul(x, weight), bias);
            }
            // Every row starts as its member's bias; gemm adds the product.
            let mut out: Vec<f32> = Vec::with_capacity(p * m * n);
            for member in b.chunks(n) {
                for _ in 0..m {
                    out.extend_from_slice(member);
                }
            }
            // SAFETY: `out` holds P · m · n initialized elements; the operands are checked
            // `[P, m, k]` and `[P, k, n]` f32 tensors.
            unsafe { products((p, m, k, n), &lhs, &rhs, out.as_mut_ptr(), true) };
            FlexTensor::from_data(TensorData::new(out, [p, m, n]))
        }

        fn population_linear_grad_input(
            grad: FloatTensor<Self>,
            weight: FloatTensor<Self>,
        ) -> FloatTensor<Self> {
            match (Operand::of(&grad, false), Operand::of(&weight, true)) {
                (Some(lhs), Some(rhs)) => {
                    let [p, m, n] = grad.shape().dims::<3>();
                    let k = weight.shape().dims::<3>()[1];
                    written_by((p, m, n, k), &lhs, &rhs)
                }
                _ => Self::float_matmul(grad, Self::float_transpose(weight)),
            }
        }

        fn population_linear_grad_weight(
            x: FloatTensor<Self>,
            grad: FloatTensor<Self>,
        ) -> FloatTensor<Self> {
            match (Operand::of(&x, true), Operand::of(&grad, false)) {
                (Some(lhs), Some(rhs)) => {
                    let [p, rows, k] = x.shape().dims::<3>();
                    let n = grad.shape().dims::<3>()[2];
                    written_by((p, k, rows, n), &lhs, &rhs)
                }
                _ => Self::float_matmul(Self::float_transpose(x), grad),
            }
        }
    }
}

/// y = x W + b for P members (see the module's equations) as one autodiff node: the Flex
/// kernels on Flex, [`linear_composite`] on any other device (and where
/// [`super::force_composite`] is on).
///
/// # Shapes
/// - `x`: `[P, rows, in]`; `weight`: `[P, in, out]`; `bias`: `[P, 1, out]`; output:
///   `[P, rows, out]`
pub fn linear(x: Tensor<3>, weight: Tensor<3>, bias: Tensor<3>) -> Tensor<3> {
    let device = x.device();
    if super::unit_path(&device) != super::UnitPath::Fused || !crate::device::is_cpu(&device) {
        return linear_composite(x, weight, bias);
    }
    Tensor::from_dispatch(Dispatch::population_linear(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
    ))
}

/// [`linear`] in plain tensor ops: a product, then the bias (two autodiff nodes).
///
/// # Shapes
/// - as [`linear`]
pub fn linear_composite(x: Tensor<3>, weight: Tensor<3>, bias: Tensor<3>) -> Tensor<3> {
    x.matmul(weight) + bias
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn bits(t: Tensor<3>) -> Vec<u32> {
        let v = t.into_data().try_into_vec_as::<f32>().unwrap();
        v.into_iter().map(f32::to_bits).collect()
    }

    /// `[P, r, c]` values in (−1, 1) from a xorshift stream.
    fn values(state: &mut u64, dims: [usize; 3], device: &Device) -> Tensor<3> {
        let v: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|_| {
                *state ^= *state >> 12;
                *state ^= *state << 25;
                *state ^= *state >> 27;
                let u = (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32;
                2.0 * u / (1u64 << 24) as f32 - 1.0
            })
            .collect();
        Tensor::from_data(TensorData::new(v, dims), device)
    }

    /// y and ∂x, ∂W, ∂b of Σ y ⊙ c through the fused op and the composite, bit for bit: P
    /// members, a contiguous x and a strided one (a narrowed view).
    fn fused_equals_composite_on(device: Device) {
        let device = device.autodiff();
        for (p, rows, inputs, outputs) in [(1, 7, 5, 3), (3, 800, 37, 128), (5, 64, 130, 5)] {
            let run = |fused: bool, strided: bool| {
                let before = crate::backend::force_composite(!fused);
                let mut state = 0x9e37_79b9_7f4a_7c15_u64;
                let wide = values(&mut state, [p, rows, inputs + 2], &device);
                let x = if strided {
                    wide.narrow(2, 1, inputs)
                } else {
                    values(&mut state, [p, rows, inputs], &device)
                }
                .require_grad();
                let w = values(&mut state, [p, inputs, outputs], &device).require_grad();
                let b = values(&mut state, [p, 1, outputs], &device).require_grad();
                let c = values(&mut state, [p, rows, outputs], &device);
                let y = linear(x.clone(), w.clone(), b.clone());
                let grads = (y.clone() * c).sum().backward();
                let grad = |t: &Tensor<3>| bits(t.grad(&grads).unwrap());
                let out = (bits(y), grad(&x), grad(&w), grad(&b));
                crate::backend::force_composite(before);
                out
            };
            for strided in [false, true] {
                let (a, b) = (run(true, strided), run(false, strided));
                let what = format!("P {p}, {rows} × {inputs} → {outputs}, strided {strided}");
                assert_eq!(a.0, b.0, "y: {what}");
                assert_eq!(a.1, b.1, "∂x: {what}");
                assert_eq!(a.2, b.2, "∂W: {what}");
                assert_eq!(a.3, b.3, "∂b: {what}");
            }
        }
    }

    #[cfg(feature = "flex")]
    #[test]
    fn the_flex_kernels_are_the_composite_layer_bit_for_bit() {
        fused_equals_composite_on(Device::flex());
    }

    // NdArray runs the extension's default bodies, Burn's primitives.
    #[cfg(feature = "ndarray")]
    #[test]
    #[allow(deprecated)] // Burn's NdArray backend, supported here
    fn the_ndarray_layer_is_the_composite_bit_for_bit() {
        fused_equals_composite_on(Device::ndarray());
    }

    #[test]
    fn a_layer_by_hand_matches_the_equations() {
        // x = [[1, 2]], W = [[1, 0, 2], [0, 1, 1]], b = [1, 1, 1]: y = [2, 3, 5]; with
        // L = Σ y: ∂x = [3, 2], ∂W = [[1, 1, 1], [2, 2, 2]], ∂b = [1, 1, 1].
        let device = crate::device::default_cpu_device().autodiff();
        let t = |v: Vec<f32>, dims: [usize; 3]| {
            Tensor::<3>::from_data(TensorData::new(v, dims), &device).require_grad()
        };
        let x = t(vec![1.0, 2.0], [1, 1, 2]);
        let w = t(vec![1.0, 0.0, 2.0, 0.0, 1.0, 1.0], [1, 2, 3]);
        let b = t(vec![1.0; 3], [1, 1, 3]);
        let y = linear(x.clone(), w.clone(), b.clone());
        let host = |t: Tensor<3>| t.into_data().try_into_vec_as::<f32>().unwrap();
        assert_eq!(host(y.clone()), [2.0, 3.0, 5.0]);
        let grads = y.sum().backward();
        assert_eq!(host(x.grad(&grads).unwrap()), [3.0, 2.0]);
        assert_eq!(
            host(w.grad(&grads).unwrap()),
            [1.0, 1.0, 1.0, 2.0, 2.0, 2.0]
        );
        assert_eq!(host(b.grad(&grads).unwrap()), [1.0, 1.0, 1.0]);
    }
}
