//! Fast noise for the CPU backends: Gaussian N(0, σ²), Logistic(0, 1) and Gumbel(0, 1) draws.
//!
//! Burn's `Tensor::random` on the CPU backends draws every element through ChaCha and
//! `rand_distr` (≈ 15 ns per normal here), which costs more than a whole unit. Here a 64-bit
//! seed is drawn from the backend's own device RNG (so `device.seed(..)` still decides
//! everything), uniform bits come from wyrand (one multiply per 64 bits), and a branch-free pass
//! that the compiler vectorizes turns them into noise:
//! - Gaussian: Box–Muller, z = √(−2 ln u₁)·(cos 2πu₂, sin 2πu₂), with 24-bit uniforms
//!   u₁ ∈ (0, 1), which bounds |z| by 5.9 (the normal mass beyond is 4e−9);
//! - Logistic: L = ln(u/(1 − u)) with 23-bit u ∈ (0, 1) (1 − u is then exact), |L| ≤ 16.6;
//! - Gumbel: g = −ln(−ln u) with the same 23-bit u, −2.8 ≤ g ≤ 16.6.
//!
//! `ln`, `sin` and `cos` are Cephes' single-precision approximations (≈ 1–2 ulp).

/// wyrand (Wang Yi): a 64-bit generator that passes PractRand and BigCrush.
struct WyRand(u64);

impl WyRand {
    #[inline(always)]
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0xa076_1d64_78bd_642f);
        let t = (self.0 as u128).wrapping_mul((self.0 ^ 0xe703_7ed1_a0b4_28db) as u128);
        ((t >> 64) ^ t) as u64
    }
}

/// A 64-bit seed from four uniform draws in [0, 1) of the device RNG (24 bits each).
pub(crate) fn seed_from_uniforms(u: &[f32]) -> u64 {
    u.iter().fold(0u64, |acc, &v| {
        acc.rotate_left(24) ^ ((v * 16_777_216.0) as u64)
    })
}

/// `n` raw 32-bit words, stored in f32 slots (reinterpreted in place by the transforms).
fn raw_words(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = WyRand(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() + 2 <= n {
        let w = rng.next_u64();
        out.push(f32::from_bits(w as u32));
        out.push(f32::from_bits((w >> 32) as u32));
    }
    if out.len() < n {
        out.push(f32::from_bits(rng.next_u64() as u32));
    }
    out
}

/// u ∈ (0, 1) from the top 24 bits: (k + ½)·2⁻²⁴.
#[inline(always)]
fn open_unit_24(w: f32) -> f32 {
    (((w.to_bits() >> 8) as i32) as f32 + 0.5) * (1.0 / 16_777_216.0)
}

/// `n` draws of N(0, σ²), from `seed`.
pub(crate) fn gaussian(n: usize, std: f32, seed: u64) -> Vec<f32> {
    let mut buf = raw_words(n + (n & 1), seed);
    let half = buf.len() / 2;
    let (first, second) = buf.split_at_mut(half);
    for (a, b) in first.iter_mut().zip(second.iter_mut()) {
        let r = (-2.0 * ln(open_unit_24(*a))).sqrt() * std;
        let (s, c) = sincos_2pi((((b.to_bits() >> 8) as i32) as f32) * (1.0 / 16_777_216.0));
        *a = r * c;
        *b = r * s;
    }
    buf.truncate(n);
    buf
}

/// `n` draws of Logistic(0, 1), from `seed`.
pub(crate) fn logistic(n: usize, seed: u64) -> Vec<f32> {
    let mut buf = raw_words(n, seed);
    for v in buf.iter_mut() {
        let u = (((v.to_bits() >> 9) as i32) as f32 + 0.5) * (1.0 / 8_388_608.0);
        *v = ln(u / (1.0 - u));
    }
    buf
}

/// `n` draws of Gumbel(0, 1), from `seed`.
pub(crate) fn gumbel(n: usize, seed: u64) -> Vec<f32> {
    let mut buf = raw_words(n, seed);
    for v in buf.iter_mut() {
        let u = (((v.to_bits() >> 9) as i32) as f32 + 0.5) * (1.0 / 8_388_608.0);
        *v = -ln(-ln(u));
    }
    buf
}

/// ln x for positive normal f32 (Cephes `logf`), branch-free.
#[inline(always)]
#[allow(clippy::excessive_precision)] // Cephes' published coefficients, rounded to f32.
fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let e0 = ((bits >> 23) as i32) - 127;
    let m0 = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // mantissa in [1, 2)
    let big = m0 > std::f32::consts::SQRT_2;
    let m = if big { m0 * 0.5 } else { m0 };
    let e = (if big { e0 + 1 } else { e0 }) as f32;
    let f = m - 1.0;
    let z = f * f;
    let mut p = 7.037_683_629_2e-2;
    for c in [
        -1.151_461_031_0e-1,
        1.167_699_874_0e-1,
        -1.242_014_084_6e-1,
        1.424_932_278_7e-1,
        -1.666_805_766_5e-1,
        2.000_071_476_5e-1,
        -2.499_999_399_3e-1,
        3.333_333_117_4e-1,
    ] {
        p = p * f + c;
    }
    let y = p * f * z - 2.121_944_4e-4 * e - 0.5 * z;
    (f + y) + 0.693_359_4 * e
}

/// (sin 2πu, cos 2πu) for u ∈ [0, 1], branch-free: quadrant q = round(4u) (exact reduction
/// y = 2π(u − q/4) ∈ [−π/4, π/4]), Cephes' minimax polynomials, then a rotation by q·90°.
#[inline(always)]
#[allow(clippy::excessive_precision)] // Cephes' published coefficients, rounded to f32.
fn sincos_2pi(u: f32) -> (f32, f32) {
    const ROUND: f32 = 12_582_912.0;
    let t = u * 4.0 + ROUND;
    let q = t.to_bits().wrapping_sub(ROUND.to_bits()) & 3;
    let y = (u - (t - ROUND) * 0.25) * std::f32::consts::TAU;
    let z = y * y;
    let s = y + y * z * ((-1.951_529_589_1e-4 * z + 8.332_160_873_6e-3) * z - 1.666_665_461_1e-1);
    let c = 1.0 - 0.5 * z
        + z * z
            * ((2.443_315_711_809_948e-5 * z - 1.388_731_625_493_765e-3) * z
                + 4.166_664_568_298_827e-2);
    // Rotation by q·90°: q = 0 → (s, c), 1 → (c, −s), 2 → (−s, −c), 3 → (−c, s). Written
    // as one select and two sign-bit flips (a match on q would become a jump table).
    let swap = (q & 1) != 0;
    let (a, b) = (if swap { c } else { s }, if swap { s } else { c });
    let sin = f32::from_bits(a.to_bits() ^ ((q & 2) << 30));
    let cos = f32::from_bits(b.to_bits() ^ ((q.wrapping_add(1) & 2) << 30));
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_is_within_two_ulp_of_std() {
        let mut worst = 0.0f64;
        for i in 1..=100_000 {
            let x = i as f32 / 100_000.0;
            for x in [x, x * 1e-30, 1.0 - x * 0.999] {
                let (fast, exact) = (ln(x) as f64, (x as f64).ln());
                worst = worst.max((fast - exact).abs() / exact.abs().max(1e-30));
            }
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
    }

    #[test]
    fn sincos_is_within_3e7_of_std() {
        for i in 0..=100_000 {
            let u = i as f32 / 100_000.0;
            let (s, c) = sincos_2pi(u);
            let a = std::f64::consts::TAU * u as f64;
            assert!((s as f64 - a.sin()).abs() < 3e-7, "sin at u = {u}");
            assert!((c as f64 - a.cos()).abs() < 3e-7, "cos at u = {u}");
        }
    }

    fn moments(v: &[f32]) -> (f64, f64, f64) {
        let n = v.len() as f64;
        let m = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / n;
        let kurt = v.iter().map(|&x| (x as f64 - m).powi(4)).sum::<f64>() / n / var / var;
        (m, var, kurt)
    }

    #[test]
    fn gaussian_draws_have_normal_moments() {
        // n = 10⁶: se(mean) = σ/1000, se(var) ≈ σ²·√2/1000, se(kurtosis) ≈ √24/1000.
        let (m, var, kurt) = moments(&gaussian(1_000_000, 2.0, 42));
        assert!(m.abs() < 4.0 * 2e-3, "mean {m}");
        assert!((var - 4.0).abs() < 4.0 * 4.0 * 1.42e-3, "var {var}");
        assert!((kurt - 3.0).abs() < 4.0 * 4.9e-3, "kurtosis {kurt}");
    }

    #[test]
    fn logistic_draws_have_logistic_moments() {
        // Var = π²/3 ≈ 3.2899, excess kurtosis 1.2 (kurtosis 4.2).
        let (m, var, kurt) = moments(&logistic(1_000_000, 7));
        assert!(m.abs() < 4.0 * 1.82e-3, "mean {m}");
        assert!((var - 3.289_868).abs() < 0.03, "var {var}");
        assert!((kurt - 4.2).abs() < 0.1, "kurtosis {kurt}");
    }

    #[test]
    fn gumbel_draws_have_gumbel_moments() {
        // Mean γ ≈ 0.5772, variance π²/6 ≈ 1.6449, kurtosis 5.4.
        let (m, var, kurt) = moments(&gumbel(1_000_000, 11));
        assert!((m - 0.577_216).abs() < 4.0 * 1.29e-3, "mean {m}");
        assert!((var - 1.644_934).abs() < 0.02, "var {var}");
        assert!((kurt - 5.4).abs() < 0.2, "kurtosis {kurt}");
    }

    #[test]
    fn the_same_seed_gives_the_same_draws_and_odd_lengths_work() {
        assert_eq!(gaussian(7, 1.0, 3), gaussian(7, 1.0, 3));
        assert_ne!(gaussian(8, 1.0, 3), gaussian(8, 1.0, 4));
        assert_eq!(gaussian(7, 1.0, 3).len(), 7);
        assert!(
            logistic(5, 1)
                .iter()
                .chain(&gaussian(5, 1.0, 1))
                .all(|v| v.is_finite())
        );
    }
}
