//! The units as fused CubeCL kernels on the CubeCL backend (behind the `wgpu` and `cuda`
//! features).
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
//! | `gumbel_noise`              | the device's uniform draws u → −ln(−ln u), clamped       |
//!
//! The categorical units run row kernels, one unit per row of the last dimension (K symbols),
//! in place of the default bodies' max, subtract, exp, sum, divide, compare and cumsum passes:
//!
//! | op                                     | row kernel                                       |
//! |----------------------------------------|--------------------------------------------------|
//! | `one_hot_argmax` (STE, evaluation)     | one_hot(argmax x), ties to the lowest index      |
//! | `one_hot_argmax_shifted`               | one_hot(argmax(x + n))                           |
//! | `categorical_relaxed` (DRU, GS)        | softmax((x + n)/τ), max-subtracted               |
//! | `categorical_straight_through_forward` | one_hot(argmax z) and s = softmax(z), z = (x+n)/τ |
//! | `categorical_relaxed_backward`         | grad_x = s ⊙ (grad − Σ grad ⊙ s)/τ               |
//!
//! The straight-through backward `grad · d` is a single multiply already, and Gaussian noise is
//! one draw of the device PRNG. σ and σ' are computed from e = exp(−|z|), which never
//! overflows (the CPU kernels use the same formulas; see `kernels.rs`). Element types without a
//! CubeCL float kind fall back to the composite bodies.

use burn::backend::Cube;
use burn::backend::ops::FloatTensorOps;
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

use super::noise::LOGISTIC_EPS;
use super::{DiscretizeBackend, composite, noise};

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

#[cube(launch_unchecked, address_type = "dynamic")]
fn gumbel_kernel<F: Float, N: Size>(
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
    let zero = Vector::new(F::new(0.0));
    out.write(ABSOLUTE_POS, zero - Vector::ln(zero - Vector::ln(u)));
}

// Row kernels of the categorical units: one unit per row of `vocab` contiguous elements (the
// last dimension), which it reads once per pass. The argmax is the first maximum (ties to the
// lowest index, as on the CPU); the softmax subtracts the row's maximum, so e^(z − max) ≤ 1
// never overflows.

/// Row `base..base + vocab` of `out` = the one-hot of `best`.
#[cube]
fn write_one_hot<F: Float>(out: &mut Tensor<F>, base: usize, vocab: usize, best: usize) {
    for k in 0..vocab {
        out[base + k] = select(k == best, F::new(1.0), F::new(0.0));
    }
}

/// out[r] = one_hot(argmax x[r]).
#[cube(launch_unchecked, address_type = "dynamic")]
fn one_hot_kernel<F: Float>(
    x: &Tensor<F>,
    out: &mut Tensor<F>,
    vocab: usize,
    #[define(F)] _dtype: ElemType,
) {
    let base = ABSOLUTE_POS * vocab;
    if base >= out.len() {
        terminate!();
    }
    let mut best = 0usize;
    let mut max = x[base];
    for k in 1..vocab {
        let z = x[base + k];
        if z > max {
            max = z;
            best = k;
        }
    }
    write_one_hot::<F>(out, base, vocab, best);
}

/// out[r] = one_hot(argmax (x[r] + noise[r])).
#[cube(launch_unchecked, address_type = "dynamic")]
fn one_hot_shifted_kernel<F: Float>(
    x: &Tensor<F>,
    noise: &Tensor<F>,
    out: &mut Tensor<F>,
    vocab: usize,
    #[define(F)] _dtype: ElemType,
) {
    let base = ABSOLUTE_POS * vocab;
    if base >= out.len() {
        terminate!();
    }
    let mut best = 0usize;
    let mut max = x[base] + noise[base];
    for k in 1..vocab {
        let z = x[base + k] + noise[base + k];
        if z > max {
            max = z;
            best = k;
        }
    }
    write_one_hot::<F>(out, base, vocab, best);
}

/// soft[r] = softmax((x[r] + noise[r])/τ) and, with `hard`, one_hot[r] = one_hot(argmax of the
/// same z) — the straight-through forward and its saved softmax in one pass.
#[cube(launch_unchecked, address_type = "dynamic")]
fn softmax_kernel<F: Float>(
    x: &Tensor<F>,
    noise: &Tensor<F>,
    soft: &mut Tensor<F>,
    one_hot: &mut Tensor<F>,
    inv_temperature: InputScalar,
    vocab: usize,
    #[comptime] hard: bool,
    #[define(F)] _dtype: ElemType,
) {
    let base = ABSOLUTE_POS * vocab;
    if base >= soft.len() {
        terminate!();
    }
    let inv_t = inv_temperature.get::<F>();
    let mut best = 0usize;
    let mut max = (x[base] + noise[base]) * inv_t;
    soft[base] = max;
    for k in 1..vocab {
        let z = (x[base + k] + noise[base + k]) * inv_t;
        soft[base + k] = z;
        if z > max {
            max = z;
            best = k;
        }
    }
    let mut sum = F::new(0.0);
    for k in 0..vocab {
        let e = (soft[base + k] - max).exp();
        soft[base + k] = e;
        sum += e;
    }
    let inv_sum = F::new(1.0) / sum;
    for k in 0..vocab {
        soft[base + k] *= inv_sum;
    }
    if hard {
        write_one_hot::<F>(one_hot, base, vocab, best);
    }
}

/// grad_x[r] = s[r] ⊙ (grad[r] − Σ_k grad[r, k] s[r, k])/τ.
#[cube(launch_unchecked, address_type = "dynamic")]
fn softmax_backward_kernel<F: Float>(
    s: &Tensor<F>,
    grad: &Tensor<F>,
    grad_x: &mut Tensor<F>,
    inv_temperature: InputScalar,
    vocab: usize,
    #[define(F)] _dtype: ElemType,
) {
    let base = ABSOLUTE_POS * vocab;
    if base >= grad_x.len() {
        terminate!();
    }
    let inv_t = inv_temperature.get::<F>();
    let mut dot = F::new(0.0);
    for k in 0..vocab {
        dot += s[base + k] * grad[base + k];
    }
    for k in 0..vocab {
        grad_x[base + k] = s[base + k] * (grad[base + k] - dot) * inv_t;
    }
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

/// How a row kernel over the rows of the last dimension of a contiguous tensor is launched:
/// one unit per row.
struct Rows {
    elem: ElemType,
    vocab: usize,
    cube_dim: CubeDim,
    cube_count: CubeCount,
    address: AddressType,
}

impl Rows {
    /// The launch over the rows of `tensor` (contiguous, non-empty, of element type `elem`).
    fn over(tensor: &CubeTensor, elem: ElemType) -> Self {
        let client = &tensor.client;
        let shape = tensor.meta.shape();
        let vocab = shape[shape.num_dims() - 1];
        let rows = tensor.meta.num_elements() / vocab;
        let cube_dim = CubeDim::new(client, rows);
        let cube_count = calculate_cube_count_elemwise(client, rows, cube_dim);
        Self {
            elem,
            vocab,
            cube_dim,
            cube_count,
            address: tensor.required_address_type(),
        }
    }
}

/// Launches one of the row kernels with the launch `$l`, on `$client`, with its arguments.
macro_rules! launch_rows {
    ($kernel:ident, $l:expr, $client:expr, $($arg:expr),* $(,)?) => {
        // SAFETY: every tensor is contiguous with the rows of the output, and each kernel
        // returns early past the last row.
        unsafe {
            $kernel::launch_unchecked(
                $client,
                $l.cube_count,
                $l.cube_dim,
                $l.address,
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
            return noise::composite_logistic::<Self>(like);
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

    fn gumbel_noise(like: FloatTensor<Self>) -> FloatTensor<Self> {
        let Some(elem) = float_kind(like.dtype).filter(|_| like.meta.num_elements() > 0) else {
            return noise::composite_gumbel::<Self>(like);
        };
        let uniform = uniform_like::<Self>(&like);
        let l = Elementwise::over(&uniform, elem);
        let out = empty_like(&uniform);
        launch!(
            gumbel_kernel,
            l,
            &uniform.client.clone(),
            uniform.into_linear_view(),
            out.clone().into_linear_view(),
            InputScalar::new(LOGISTIC_EPS, elem),
        );
        out
    }

    fn one_hot_argmax(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let Some(elem) = float_kind(x.dtype).filter(|_| x.meta.num_elements() > 0) else {
            return composite::one_hot_argmax::<Self>(x);
        };
        let x = into_contiguous(x);
        let l = Rows::over(&x, elem);
        let out = empty_like(&x);
        launch_rows!(
            one_hot_kernel,
            l,
            &x.client.clone(),
            x.into_tensor_arg(),
            out.clone().into_tensor_arg(),
            l.vocab,
        );
        out
    }

    fn one_hot_argmax_shifted(x: FloatTensor<Self>, noise: FloatTensor<Self>) -> FloatTensor<Self> {
        let Some(elem) = kernel_elem(&x, &noise) else {
            return composite::one_hot_argmax::<Self>(Self::float_add(x, noise));
        };
        let (x, noise, _) = contiguous_pair(x, noise, elem);
        let l = Rows::over(&x, elem);
        let out = empty_like(&x);
        launch_rows!(
            one_hot_shifted_kernel,
            l,
            &x.client.clone(),
            x.into_tensor_arg(),
            noise.into_tensor_arg(),
            out.clone().into_tensor_arg(),
            l.vocab,
        );
        out
    }

    fn categorical_relaxed(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let Some(elem) = kernel_elem(&x, &noise) else {
            return composite::softmax::<Self>(Self::float_add(x, noise), temperature);
        };
        softmax_rows(x, noise, temperature, elem, false).0
    }

    fn categorical_relaxed_backward(
        output: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        temperature: f32,
    ) -> FloatTensor<Self> {
        let Some(elem) = kernel_elem(&output, &grad) else {
            return composite::softmax_backward::<Self>(output, grad, temperature);
        };
        let (output, grad, _) = contiguous_pair(output, grad, elem);
        let l = Rows::over(&output, elem);
        let grad_x = empty_like(&output);
        launch_rows!(
            softmax_backward_kernel,
            l,
            &output.client.clone(),
            output.into_tensor_arg(),
            grad.into_tensor_arg(),
            grad_x.clone().into_tensor_arg(),
            inv_temperature(temperature, l.elem),
            l.vocab,
        );
        grad_x
    }

    fn categorical_straight_through_forward(
        x: FloatTensor<Self>,
        noise: FloatTensor<Self>,
        temperature: f32,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let Some(elem) = kernel_elem(&x, &noise) else {
            let z = Self::float_add(x, noise);
            let hard = composite::one_hot_argmax::<Self>(z.clone());
            return (hard, composite::softmax::<Self>(z, temperature));
        };
        let (soft, hard) = softmax_rows(x, noise, temperature, elem, true);
        (hard, soft)
    }
}

/// softmax((x + noise)/τ) over rows and, with `hard`, the one-hot of its argmax (else a
/// one-element placeholder the kernel never touches), in one row kernel.
fn softmax_rows(
    x: CubeTensor,
    noise: CubeTensor,
    temperature: f32,
    elem: ElemType,
    hard: bool,
) -> (CubeTensor, CubeTensor) {
    let (x, noise, _) = contiguous_pair(x, noise, elem);
    let l = Rows::over(&x, elem);
    let soft = empty_like(&x);
    let one_hot = if hard {
        empty_like(&x)
    } else {
        empty_device_contiguous_dtype(x.client.clone(), x.device.clone(), [1].into(), x.dtype)
    };
    launch_rows!(
        softmax_kernel,
        l,
        &x.client.clone(),
        x.into_tensor_arg(),
        noise.into_tensor_arg(),
        soft.clone().into_tensor_arg(),
        one_hot.clone().into_tensor_arg(),
        inv_temperature(temperature, l.elem),
        l.vocab,
        hard,
    );
    (soft, one_hot)
}
