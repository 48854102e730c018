//! The units as fused CubeCL kernels on the CubeCL backend (wgpu, behind the `wgpu` feature).
//!
//! The default bodies compose up to seven primitive kernels per unit (add, divide, sigmoid,
//! compare, cast, …), each a full pass over memory. Here each unit's forward and each surrogate
//! backward is one kernel that reads its inputs once and writes its outputs once:
//!
//! | op                          | kernel                                                   |
//! |-----------------------------|----------------------------------------------------------|
//! | `heaviside`                 | out = H(x)                                               |
//! | `heaviside_shifted`         | out = H(x + n)                                           |
//! | `relaxed`                   | out = σ((x + n)/τ)                                       |
//! | `relaxed_backward`          | grad_x = grad · s(1 − s)/τ                               |
//! | `straight_through_forward`  | out = H(x + n) and d = σ'((x + n)/τ)/τ, two outputs      |
//! | `logistic_noise`            | the device's uniform draws u → ln u − ln(1 − u), clamped |
//!
//! The straight-through backward `grad · d` is a single multiply already, and Gaussian noise is
//! one draw of the device PRNG. σ and σ' are computed from e = exp(−|z|), which never
//! overflows (the CPU kernels use the same formulas; see `kernels.rs`). Element types without a
//! CubeCL float kind fall back to the composite bodies.

use burn::backend::Cube;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, DType, TensorMetadata};
use burn::tensor::Distribution;
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::empty_device_contiguous_dtype;
use burn_cubecl::tensor::CubeTensor;
use cubecl::calculate_cube_count_elemwise;
use cubecl::ir::{AddressType, ElemType, FloatKind};
use cubecl::prelude::*;
use cubecl::std::tensor::layout::linear::{LinearView, LinearViewMut};

use super::{DiscretizeBackend, LOGISTIC_EPS, composite};

// ---- kernels ----

/// H(z) with H(0) = 0 (and H(NaN) = 0: the comparison is false).
#[cube]
fn step<F: Float, N: Size>(z: Vector<F, N>) -> Vector<F, N> {
    let zero = Vector::new(F::new(0.0));
    select_many(z.greater_than(&zero), Vector::new(F::new(1.0)), zero)
}

/// σ(z) from e = exp(−|z|): 1/(1 + e) for z ≥ 0, e/(1 + e) otherwise.
#[cube]
fn sigmoid_from<F: Float, N: Size>(z: Vector<F, N>, e: Vector<F, N>) -> Vector<F, N> {
    let inv = Vector::new(F::new(1.0)) / (Vector::new(F::new(1.0)) + e);
    select_many(z.greater_equal(&Vector::new(F::new(0.0))), inv, e * inv)
}

/// exp(−|z|).
#[cube]
fn neg_abs_exp<F: Float, N: Size>(z: Vector<F, N>) -> Vector<F, N> {
    Vector::exp(Vector::new(F::new(0.0)) - Vector::abs(z))
}

#[cube(launch_unchecked, address_type = "dynamic")]
fn heaviside_kernel<F: Float, N: Size>(
    x: LinearView<'_, Vector<F, N>>,
    mut out: LinearViewMut<'_, Vector<F, N>>,
    #[define(F)] _dtype: ElemType,
) {
    if !out.is_in_bounds(ABSOLUTE_POS) {
        terminate!();
    }
    out.write(ABSOLUTE_POS, step::<F, N>(x.read(ABSOLUTE_POS)));
}

#[cube(launch_unchecked, address_type = "dynamic")]
fn heaviside_shifted_kernel<F: Float, N: Size>(
    x: LinearView<'_, Vector<F, N>>,
    noise: LinearView<'_, Vector<F, N>>,
    mut out: LinearViewMut<'_, Vector<F, N>>,
    #[define(F)] _dtype: ElemType,
) {
    if !out.is_in_bounds(ABSOLUTE_POS) {
        terminate!();
    }
    let z = x.read(ABSOLUTE_POS) + noise.read(ABSOLUTE_POS);
    out.write(ABSOLUTE_POS, step::<F, N>(z));
}

#[cube(launch_unchecked, address_type = "dynamic")]
fn relaxed_kernel<F: Float, N: Size>(
    x: LinearView<'_, Vector<F, N>>,
    noise: LinearView<'_, Vector<F, N>>,
    mut out: LinearViewMut<'_, Vector<F, N>>,
    inv_temperature: InputScalar,
    #[define(F)] _dtype: ElemType,
) {
    if !out.is_in_bounds(ABSOLUTE_POS) {
        terminate!();
    }
    let inv_t = Vector::new(inv_temperature.get::<F>());
    let z = (x.read(ABSOLUTE_POS) + noise.read(ABSOLUTE_POS)) * inv_t;
    out.write(
        ABSOLUTE_POS,
        sigmoid_from::<F, N>(z, neg_abs_exp::<F, N>(z)),
    );
}

#[cube(launch_unchecked, address_type = "dynamic")]
fn relaxed_backward_kernel<F: Float, N: Size>(
    output: LinearView<'_, Vector<F, N>>,
    grad: LinearView<'_, Vector<F, N>>,
    mut grad_x: LinearViewMut<'_, Vector<F, N>>,
    inv_temperature: InputScalar,
    #[define(F)] _dtype: ElemType,
) {
    if !grad_x.is_in_bounds(ABSOLUTE_POS) {
        terminate!();
    }
    let inv_t = Vector::new(inv_temperature.get::<F>());
    let s = output.read(ABSOLUTE_POS);
    // s(1 − s), the formula of Burn's `sigmoid_backward` and of the CPU kernel.
    let d = s * (Vector::new(F::new(1.0)) - s);
    grad_x.write(ABSOLUTE_POS, grad.read(ABSOLUTE_POS) * d * inv_t);
}

#[cube(launch_unchecked, address_type = "dynamic")]
fn straight_through_kernel<F: Float, N: Size>(
    x: LinearView<'_, Vector<F, N>>,
    noise: LinearView<'_, Vector<F, N>>,
    mut out: LinearViewMut<'_, Vector<F, N>>,
    mut derivative: LinearViewMut<'_, Vector<F, N>>,
    inv_temperature: InputScalar,
    #[define(F)] _dtype: ElemType,
) {
    if !out.is_in_bounds(ABSOLUTE_POS) {
        terminate!();
    }
    let inv_t = Vector::new(inv_temperature.get::<F>());
    let z = x.read(ABSOLUTE_POS) + noise.read(ABSOLUTE_POS);
    out.write(ABSOLUTE_POS, step::<F, N>(z));
    // σ'(z/τ)/τ = e/(1 + e)²/τ with e = exp(−|z/τ|), exact where σ rounds to 1.
    let e = neg_abs_exp::<F, N>(z * inv_t);
    let inv = Vector::new(F::new(1.0)) / (Vector::new(F::new(1.0)) + e);
    derivative.write(ABSOLUTE_POS, e * inv * inv * inv_t);
}

#[cube(launch_unchecked, address_type = "dynamic")]
fn logistic_kernel<F: Float, N: Size>(
    uniform: LinearView<'_, Vector<F, N>>,
    mut out: LinearViewMut<'_, Vector<F, N>>,
    eps: InputScalar,
    #[define(F)] _dtype: ElemType,
) {
    if !out.is_in_bounds(ABSOLUTE_POS) {
        terminate!();
    }
    let eps = eps.get::<F>();
    let u = clamp(
        uniform.read(ABSOLUTE_POS),
        Vector::new(eps),
        Vector::new(F::new(1.0) - eps),
    );
    out.write(
        ABSOLUTE_POS,
        Vector::ln(u) - Vector::ln(Vector::new(F::new(1.0)) - u),
    );
}

// ---- launching ----

/// The CubeCL float kind of a Burn dtype, where the kernels support it.
fn float_kind(dtype: DType) -> Option<ElemType> {
    let kind = match dtype {
        DType::F32 => FloatKind::F32,
        DType::F16 => FloatKind::F16,
        DType::BF16 => FloatKind::BF16,
        DType::F64 => FloatKind::F64,
        _ => return None,
    };
    Some(ElemType::Float(kind))
}

/// Uniform draws in [0, 1) from the device PRNG, of the shape, dtype and device of `like`.
fn uniform_like<B: Backend>(like: &FloatTensor<B>) -> FloatTensor<B> {
    B::float_random(
        like.shape(),
        Distribution::Default,
        &like.device(),
        like.dtype().into(),
    )
}

/// How an elementwise kernel over `n` contiguous elements is launched.
struct Elementwise {
    elem: ElemType,
    vector_size: VectorSize,
    cube_dim: CubeDim,
    cube_count: CubeCount,
    address: AddressType,
}

impl Elementwise {
    /// The launch of an elementwise kernel over the contiguous `tensor` and outputs like it.
    fn over(tensor: &CubeTensor, elem: ElemType) -> Self {
        let client = &tensor.client;
        let shape = tensor.meta.shape();
        let vector_size = cubecl::tensor_vector_size_parallel(
            client.io_optimized_vector_sizes(tensor.dtype.size()),
            shape,
            tensor.meta.strides(),
            shape.num_dims() - 1,
        );
        let working_units = shape.num_elements() / vector_size as usize;
        let cube_dim = CubeDim::new(client, working_units);
        let cube_count = calculate_cube_count_elemwise(client, working_units, cube_dim);
        Self {
            elem,
            vector_size,
            cube_dim,
            cube_count,
            address: tensor.required_address_type(),
        }
    }
}

/// A fresh contiguous tensor of the shape, dtype and device of `like`.
fn empty_like(like: &CubeTensor) -> CubeTensor {
    empty_device_contiguous_dtype(
        like.client.clone(),
        like.device.clone(),
        like.meta.shape().clone(),
        like.dtype,
    )
}

/// The element type of the kernels for `x` and `noise`, or `None` where the dtype has no
/// kernel or there is nothing to compute (the composite body then runs).
fn kernel_elem(x: &CubeTensor, noise: &CubeTensor) -> Option<ElemType> {
    float_kind(x.dtype).filter(|_| x.dtype == noise.dtype && x.meta.num_elements() > 0)
}

/// `x` and `noise` made contiguous (a no-op for the usual freshly computed tensors), with the
/// launch of a kernel over them.
fn contiguous_pair(
    x: CubeTensor,
    noise: CubeTensor,
    elem: ElemType,
) -> (CubeTensor, CubeTensor, Elementwise) {
    assert_eq!(
        x.meta.shape(),
        noise.meta.shape(),
        "a unit's input and noise must have the same shape"
    );
    let (x, noise) = (into_contiguous(x), into_contiguous(noise));
    let launch = Elementwise::over(&x, elem);
    (x, noise, launch)
}

fn inv_temperature(temperature: f32, elem: ElemType) -> InputScalar {
    InputScalar::new(1.0 / temperature, elem)
}

/// Launches one of the kernels above with the launch `$l`, on `$client`, with its arguments.
macro_rules! launch {
    ($kernel:ident, $l:expr, $client:expr, $($arg:expr),* $(,)?) => {
        // SAFETY: every view covers a contiguous tensor of the output's length, and each kernel
        // returns early past the output's bounds.
        unsafe {
            $kernel::launch_unchecked(
                $client,
                $l.cube_count,
                $l.cube_dim,
                $l.address,
                $l.vector_size,
                $($arg,)*
                $l.elem,
            )
        }
    };
}

impl DiscretizeBackend for Cube {
    fn heaviside(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let Some(elem) = float_kind(x.dtype).filter(|_| x.meta.num_elements() > 0) else {
            return composite::heaviside::<Self>(x);
        };
        let x = into_contiguous(x);
        let l = Elementwise::over(&x, elem);
        let out = empty_like(&x);
        launch!(
            heaviside_kernel,
            l,
            &x.client.clone(),
            x.into_linear_view(),
            out.clone().into_linear_view(),
        );
        out
    }

    fn heaviside_shifted(x: FloatTensor<Self>, noise: FloatTensor<Self>) -> FloatTensor<Self> {
        let Some(elem) = kernel_elem(&x, &noise) else {
            return composite::heaviside_shifted::<Self>(x, noise);
        };
        let (x, noise, l) = contiguous_pair(x, noise, elem);
        let out = empty_like(&x);
        launch!(
            heaviside_shifted_kernel,
            l,
            &x.client.clone(),
            x.into_linear_view(),
            noise.into_linear_view(),
            out.clone().into_linear_view(),
        );
        out
    }

    fn logistic_noise(like: FloatTensor<Self>) -> FloatTensor<Self> {
        let Some(elem) = float_kind(like.dtype).filter(|_| like.meta.num_elements() > 0) else {
            return composite::logistic_noise::<Self>(like);
        };
        let uniform = uniform_like::<Self>(&like);
        let l = Elementwise::over(&uniform, elem);
        let out = empty_like(&uniform);
        launch!(
            logistic_kernel,
            l,
            &uniform.client.clone(),
            uniform.into_linear_view(),
            out.clone().into_linear_view(),
            InputScalar::new(LOGISTIC_EPS, elem),
        );
        out
    }

    fn relaxed(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let Some(elem) = kernel_elem(&x, &noise) else {
            return composite::relaxed::<Self>(x, noise, temperature);
        };
        let (x, noise, l) = contiguous_pair(x, noise, elem);
        let out = empty_like(&x);
        launch!(
            relaxed_kernel,
            l,
            &x.client.clone(),
            x.into_linear_view(),
            noise.into_linear_view(),
            out.clone().into_linear_view(),
            inv_temperature(temperature, l.elem),
        );
        out
    }

    fn relaxed_backward(
        output: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let Some(elem) = kernel_elem(&output, &grad) else {
            return composite::relaxed_backward::<Self>(output, grad, temperature);
        };
        let (output, grad, l) = contiguous_pair(output, grad, elem);
        let grad_x = empty_like(&output);
        launch!(
            relaxed_backward_kernel,
            l,
            &output.client.clone(),
            output.into_linear_view(),
            grad.into_linear_view(),
            grad_x.clone().into_linear_view(),
            inv_temperature(temperature, l.elem),
        );
        grad_x
    }

    fn straight_through_forward(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let Some(elem) = kernel_elem(&x, &noise) else {
            return composite::straight_through_forward::<Self>(x, noise, temperature);
        };
        let (x, noise, l) = contiguous_pair(x, noise, elem);
        let (out, derivative) = (empty_like(&x), empty_like(&x));
        launch!(
            straight_through_kernel,
            l,
            &x.client.clone(),
            x.into_linear_view(),
            noise.into_linear_view(),
            out.clone().into_linear_view(),
            derivative.clone().into_linear_view(),
            inv_temperature(temperature, l.elem),
        );
        (out, derivative)
    }
}
