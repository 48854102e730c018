//! Single-pass CPU kernels of the units, on contiguous slices.
//!
//! Each kernel reads its inputs once and writes its outputs once; the CPU backends (Flex, NdArray)
//! call them on the raw buffers. `f32` and `f64` are supported through [`Real`].

/// Runs `$body` with `$T` bound to the element type of `$x` (f32 or f64), or evaluates
/// `$fallback` for element types without a kernel (f16, bf16).
macro_rules! by_dtype {
    ($x:expr, $T:ident => $body:expr, _ => $fallback:expr) => {
        match burn::backend::TensorMetadata::dtype(&$x) {
            burn::backend::DType::F32 => {
                type $T = f32;
                $body
            }
            burn::backend::DType::F64 => {
                type $T = f64;
                $body
            }
            _ => $fallback,
        }
    };
}
pub(crate) use by_dtype;

/// The float element types the CPU kernels run on.
pub(crate) trait Real: Copy + PartialOrd + Send + Sync + NegAbsExp + 'static {
    const ZERO: Self;
    const ONE: Self;
    fn from_f32(v: f32) -> Self;
    fn add(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
}

macro_rules! impl_real {
    ($t:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline(always)]
            fn from_f32(v: f32) -> Self {
                v as $t
            }
            #[inline(always)]
            fn add(self, o: Self) -> Self {
                self + o
            }
            #[inline(always)]
            fn mul(self, o: Self) -> Self {
                self * o
            }
            #[inline(always)]
            fn div(self, o: Self) -> Self {
                self / o
            }
        }
    };
}
impl_real!(f32);
impl_real!(f64);

impl NegAbsExp for f32 {
    #[inline(always)]
    fn neg_abs_exp(self) -> Self {
        exp_nonpositive_f32(-self.abs())
    }
}

impl NegAbsExp for f64 {
    #[inline(always)]
    fn neg_abs_exp(self) -> Self {
        (-self.abs()).exp()
    }
}

/// e^(−|z|), the only exponential the units need (it never overflows).
pub(crate) trait NegAbsExp {
    fn neg_abs_exp(self) -> Self;
}

/// e^x for x ≤ 0 in f32, branch-free so that loops over it vectorize: Cephes' `expf`
/// (range reduction by ln 2 split in two constants, a degree-6 polynomial, scaling by 2ⁿ
/// through the exponent bits), ≈ 1 ulp. Below ln(f32::MIN_POSITIVE) ≈ −87.34 it returns 0
/// (a select, not a branch) instead of a subnormal.
#[inline(always)]
fn exp_nonpositive_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // 1.5 · 2²³: adding it rounds x·log₂e to the nearest integer n, which then sits in the low
    // mantissa bits of t (no float→int conversion, which Rust saturates lane by lane).
    const ROUND: f32 = 12_582_912.0;
    const MIN: f32 = -87.336_54;
    let underflow = x < MIN;
    let x = if underflow { MIN } else { x };
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let r2 = r * r;
    let p = (((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2)
        * r
        + 1.666_666_5e-1)
        * r
        + 0.5)
        * r2
        + r
        + 1.0;
    // 2ⁿ: biased exponent n + 127 = (bits(t) − bits(ROUND)) + 127, for n ∈ [−126, 0].
    let exponent = t.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(127);
    let y = p * f32::from_bits(exponent << 23);
    if underflow { 0.0 } else { y }
}

/// H(z) with H(0) = 0 (and H(NaN) = 0).
#[inline(always)]
fn heaviside<T: Real>(z: T) -> T {
    if z > T::ZERO { T::ONE } else { T::ZERO }
}

/// σ(z) computed from e = exp(−|z|), which never overflows: σ(z) = 1/(1+e) for z ≥ 0, e/(1+e) else.
#[inline(always)]
fn sigmoid_from<T: Real>(z: T, e: T) -> T {
    let inv = T::ONE.div(T::ONE.add(e));
    if z >= T::ZERO { inv } else { e.mul(inv) }
}

/// σ'(z) = σ(z)(1 − σ(z)) = e/(1+e)², exact even where σ(z) rounds to 1.
#[inline(always)]
fn sigmoid_derivative_from<T: Real>(e: T) -> T {
    let inv = T::ONE.div(T::ONE.add(e));
    e.mul(inv).mul(inv)
}

/// f32 noise in the kernel's element type.
pub(crate) fn widen<T: Real>(v: Vec<f32>) -> Vec<T> {
    v.into_iter().map(T::from_f32).collect()
}

/// `out[i] = H(x[i])`.
pub(crate) fn heaviside_into<T: Real>(x: &[T]) -> Vec<T> {
    x.iter().map(|&v| heaviside(v)).collect()
}

/// `out[i] = H(x[i] + noise[i])`.
pub(crate) fn heaviside_shifted_into<T: Real>(x: &[T], noise: &[T]) -> Vec<T> {
    x.iter()
        .zip(noise)
        .map(|(&v, &n)| heaviside(v.add(n)))
        .collect()
}

/// `out[i] = σ((x[i] + noise[i]) / τ)`.
pub(crate) fn relaxed_into<T: Real>(x: &[T], noise: &[T], temperature: f32) -> Vec<T> {
    let inv_t = T::ONE.div(T::from_f32(temperature));
    x.iter()
        .zip(noise)
        .map(|(&v, &n)| {
            let z = v.add(n).mul(inv_t);
            sigmoid_from(z, z.neg_abs_exp())
        })
        .collect()
}

/// `grad_x[i] = grad[i] · s[i](1 − s[i]) / τ` from the saved output `s = σ((x + n)/τ)`.
pub(crate) fn relaxed_backward_into<T: Real>(s: &[T], grad: &[T], temperature: f32) -> Vec<T> {
    let inv_t = T::ONE.div(T::from_f32(temperature));
    s.iter()
        .zip(grad)
        .map(|(&s, &g)| {
            // s(1 − s), the formula of Burn's `sigmoid_backward`.
            let d = s.mul(T::ONE.add(s.mul(T::from_f32(-1.0))));
            g.mul(d).mul(inv_t)
        })
        .collect()
}

/// Straight-through sigmoid forward: `out[i] = H(x[i] + n[i])` and the saved surrogate
/// derivative `d[i] = σ'((x[i] + n[i])/τ) / τ`, in one pass.
pub(crate) fn straight_through_into<T: Real>(
    x: &[T],
    noise: &[T],
    temperature: f32,
) -> (Vec<T>, Vec<T>) {
    let inv_t = T::ONE.div(T::from_f32(temperature));
    let n = x.len().min(noise.len());
    let mut out = Vec::with_capacity(n);
    let mut deriv = Vec::with_capacity(n);
    // Written through the spare capacity: no zero-fill pass before the real one.
    for (((o, d), &v), &e) in out.spare_capacity_mut()[..n]
        .iter_mut()
        .zip(&mut deriv.spare_capacity_mut()[..n])
        .zip(x)
        .zip(noise)
    {
        let z = v.add(e);
        o.write(heaviside(z));
        d.write(sigmoid_derivative_from(z.mul(inv_t).neg_abs_exp()).mul(inv_t));
    }
    // SAFETY: the loop above initialized the first `n` elements of both vectors.
    unsafe {
        out.set_len(n);
        deriv.set_len(n);
    }
    (out, deriv)
}

/// Index of the largest element of `row`, ties to the lowest index (NaN never wins).
#[inline(always)]
#[allow(clippy::eq_op)] // `v == v` is false exactly for NaN
fn argmax_row<T: Real>(row: impl Iterator<Item = T>) -> usize {
    let mut best = 0;
    let mut max = None::<T>;
    for (i, v) in row.enumerate() {
        if max.is_none_or(|m| v > m) && v == v {
            (best, max) = (i, Some(v));
        }
    }
    best
}

/// Categorical one-hot: `out[r, k] = 1` where k = argmax_j (x[r, j] + noise[r, j]) (ties to
/// the lowest index), else 0, over rows of `vocab` elements. `noise = None` means no shift.
pub(crate) fn one_hot_argmax_into<T: Real>(x: &[T], noise: Option<&[T]>, vocab: usize) -> Vec<T> {
    let mut out = vec![T::ZERO; x.len()];
    for (r, row) in out.chunks_exact_mut(vocab).enumerate() {
        let xs = &x[r * vocab..(r + 1) * vocab];
        let k = match noise {
            Some(n) => argmax_row(xs.iter().zip(&n[r * vocab..]).map(|(&a, &b)| a.add(b))),
            None => argmax_row(xs.iter().copied()),
        };
        row[k] = T::ONE;
    }
    out
}

/// Row-wise softmax s = softmax((x + noise)/τ) written into `s`, max-subtracted so that it
/// never overflows; returns the argmax of each row (ties to the lowest index).
fn softmax_rows<T: Real>(
    x: &[T],
    noise: &[T],
    temperature: f32,
    vocab: usize,
    s: &mut [T],
) -> Vec<usize> {
    let inv_t = T::ONE.div(T::from_f32(temperature));
    let mut argmax = Vec::with_capacity(x.len() / vocab.max(1));
    for ((row, xs), ns) in s
        .chunks_exact_mut(vocab)
        .zip(x.chunks_exact(vocab))
        .zip(noise.chunks_exact(vocab))
    {
        for ((o, &a), &b) in row.iter_mut().zip(xs).zip(ns) {
            *o = a.add(b).mul(inv_t);
        }
        let k = argmax_row(row.iter().copied());
        let max = row[k];
        let mut sum = T::ZERO;
        for o in row.iter_mut() {
            // z − max ≤ 0: e^(−|z − max|) is e^(z − max).
            *o = o.add(max.mul(T::from_f32(-1.0))).neg_abs_exp();
            sum = sum.add(*o);
        }
        let inv_sum = T::ONE.div(sum);
        for o in row.iter_mut() {
            *o = o.mul(inv_sum);
        }
        argmax.push(k);
    }
    argmax
}

/// `s[r, :] = softmax((x[r, :] + noise[r, :]) / τ)` over rows of `vocab` elements.
pub(crate) fn softmax_into<T: Real>(
    x: &[T],
    noise: &[T],
    temperature: f32,
    vocab: usize,
) -> Vec<T> {
    let mut s = vec![T::ZERO; x.len()];
    softmax_rows(x, noise, temperature, vocab, &mut s);
    s
}

/// Straight-through softmax forward: the one-hot of argmax (x + noise) (argmax of
/// (x + noise)/τ is the same for τ > 0) and the saved s = softmax((x + noise)/τ), in one pass.
pub(crate) fn categorical_straight_through_into<T: Real>(
    x: &[T],
    noise: &[T],
    temperature: f32,
    vocab: usize,
) -> (Vec<T>, Vec<T>) {
    let mut s = vec![T::ZERO; x.len()];
    let argmax = softmax_rows(x, noise, temperature, vocab, &mut s);
    let mut out = vec![T::ZERO; x.len()];
    for (row, k) in argmax.into_iter().enumerate() {
        out[row * vocab + k] = T::ONE;
    }
    (out, s)
}

/// Softmax backward from the saved output s: `grad_x[r, i] = s_i (g_i − Σ_j g_j s_j) / τ`.
pub(crate) fn softmax_backward_into<T: Real>(
    s: &[T],
    grad: &[T],
    temperature: f32,
    vocab: usize,
) -> Vec<T> {
    let inv_t = T::ONE.div(T::from_f32(temperature));
    let mut out = vec![T::ZERO; s.len()];
    for ((o, ss), gs) in out
        .chunks_exact_mut(vocab)
        .zip(s.chunks_exact(vocab))
        .zip(grad.chunks_exact(vocab))
    {
        let dot = ss
            .iter()
            .zip(gs)
            .fold(T::ZERO, |acc, (&a, &b)| acc.add(a.mul(b)));
        let minus_dot = dot.mul(T::from_f32(-1.0));
        for ((o, &a), &b) in o.iter_mut().zip(ss).zip(gs) {
            *o = a.mul(b.add(minus_dot)).mul(inv_t);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hot_argmax_breaks_ties_to_the_lowest_index() {
        let x = [0.0f32, 0.0, 0.0, 1.0, 3.0, 3.0];
        assert_eq!(
            one_hot_argmax_into(&x, None, 3),
            [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        );
        let n = [0.0f32, 0.0, 1.0, 0.0, 0.0, 0.5];
        assert_eq!(
            one_hot_argmax_into(&x, Some(&n), 3),
            [0.0, 0.0, 1.0, 0.0, 0.0, 1.0]
        );
    }

    #[test]
    fn softmax_kernel_is_stable_for_huge_arguments_and_sums_to_one() {
        let s = softmax_into(&[1e4f32, -1e4, 0.0, 1.0, 2.0, 3.0], &[0.0; 6], 1e-3, 3);
        assert_eq!(&s[..3], [1.0, 0.0, 0.0]);
        assert!(s.iter().all(|v| v.is_finite()));
        let sum: f32 = s[3..].iter().sum();
        assert!((sum - 1.0).abs() < 1e-6, "{s:?}");
    }

    #[test]
    fn fast_exp_is_within_two_ulp_of_std_exp() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let x = -87.0 * i as f32 / 200_000.0;
            let (fast, exact) = (exp_nonpositive_f32(x) as f64, (x as f64).exp());
            worst = worst.max((fast - exact).abs() / exact);
        }
        // 2 ulp of f32 = 2 · 2⁻²³ ≈ 2.4e−7 relative.
        assert!(worst < 2.4e-7, "worst relative error {worst}");
        assert_eq!(exp_nonpositive_f32(0.0), 1.0);
        assert_eq!(exp_nonpositive_f32(-1e4), 0.0);
        assert_eq!(exp_nonpositive_f32(f32::NEG_INFINITY), 0.0);
    }

    #[test]
    fn heaviside_is_zero_at_zero_and_for_nan() {
        assert_eq!(
            heaviside_into(&[-1.0f32, 0.0, 1e-30, f32::NAN]),
            [0.0, 0.0, 1.0, 0.0]
        );
    }

    #[test]
    fn sigmoid_kernel_is_stable_for_huge_arguments() {
        let out = relaxed_into(&[-1e7f32, 1e7, 0.0], &[0.0; 3], 1.0);
        assert_eq!(out, [0.0, 1.0, 0.5]);
    }

    #[test]
    fn straight_through_derivative_is_exact_where_sigmoid_saturates() {
        // σ'(20) = e^-20/(1+e^-20)² ≈ 2.0611536e-9, while σ(20) rounds to 1 in f32.
        let (out, d) = straight_through_into(&[20.0f32], &[0.0], 1.0);
        assert_eq!(out, [1.0]);
        assert!((d[0] - 2.061_153_6e-9).abs() < 1e-15, "{}", d[0]);
    }
}
