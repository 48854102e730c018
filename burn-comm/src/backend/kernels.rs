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
pub(crate) trait Real: Copy + PartialOrd + Send + Sync + 'static {
    const ZERO: Self;
    const ONE: Self;
    fn from_f32(v: f32) -> Self;
    fn add(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    fn neg_abs_exp(self) -> Self;
    fn logit_clamped(self, eps: f32) -> Self;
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
            #[inline(always)]
            fn neg_abs_exp(self) -> Self {
                (-self.abs()).exp()
            }
            #[inline(always)]
            fn logit_clamped(self, eps: f32) -> Self {
                let eps = eps as $t;
                let u = self.clamp(eps, 1.0 - eps);
                u.ln() - (1.0 - u).ln()
            }
        }
    };
}
impl_real!(f32);
impl_real!(f64);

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

/// `out[i] = ln u − ln(1 − u)` with `u = clamp(u[i], ε, 1 − ε)`.
pub(crate) fn logistic_into<T: Real>(u: &[T], eps: f32) -> Vec<T> {
    u.iter().map(|&u| u.logit_clamped(eps)).collect()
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
            // s − s² instead of s(1 − s): one multiply fewer, same rounding class.
            let d = s.add(s.mul(s).mul(T::from_f32(-1.0)));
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
    let mut out = Vec::with_capacity(x.len());
    let mut deriv = Vec::with_capacity(x.len());
    for (&v, &n) in x.iter().zip(noise) {
        let z = v.add(n);
        out.push(heaviside(z));
        deriv.push(sigmoid_derivative_from(z.mul(inv_t).neg_abs_exp()).mul(inv_t));
    }
    (out, deriv)
}

#[cfg(test)]
mod tests {
    use super::*;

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
