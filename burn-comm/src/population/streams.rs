//! Each member's own random stream, so that a population draws exactly what its members' single
//! runs draw.
//!
//! A single run on a CPU backend draws everything random (unit noise, channel flips) from the
//! backend's one process-wide device RNG, seeded per iteration with `device.seed(s)`. Burn can
//! only seed that RNG, not fork it, so P members cannot each keep theirs on the device. A
//! [`MemberRng`] is a host-side replica: Flex and NdArray seed a `StdRng` with
//! `seed_from_u64(s)` and fill `Tensor::random(shape, Distribution::Default)` through
//! `TensorData::random`, which this does with the same generator, so member p's k-th draw
//! is bit for bit the k-th draw of its single run (tested against both backends; a test fails
//! if a Burn release changes the device RNG).
//!
//! [`member_noise`] is the unit's noise for a population: member p's slice is what
//! [`Discretizer::sample_noise`] draws for that slice on a CPU backend after
//! `device.seed(..)` with member p's seed — a 64-bit seed from four uniforms of the member's
//! stream, then the fast generator (`backend::noise`).

use core::convert::Infallible;

use burn::tensor::{Distribution, Shape, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng, TryRng};

use crate::backend::noise::fast as noise;
use crate::{Discretizer, Mode, NoiseKind};

/// The device's generator, counting the 32-bit words drawn from it (ChaCha's output is a
/// stream of words: a `u64` is the next two).
#[derive(Debug)]
struct Counted {
    rng: StdRng,
    words: usize,
}

impl TryRng for Counted {
    type Error = Infallible;

    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        self.words += 1;
        Ok(self.rng.next_u32())
    }

    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        self.words += 2;
        Ok(self.rng.next_u64())
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        self.words += dst.len().div_ceil(4);
        self.rng.fill_bytes(dst);
        Ok(())
    }
}

/// One member's replica of the CPU backends' device RNG.
#[derive(Debug)]
pub struct MemberRng {
    rng: Counted,
}

impl MemberRng {
    /// The stream `device.seed(seed)` starts on Flex and NdArray.
    pub fn seeded(seed: u64) -> Self {
        Self {
            rng: Counted {
                rng: StdRng::seed_from_u64(seed),
                words: 0,
            },
        }
    }

    /// What `Tensor::random(shape, Distribution::Default, ..)` (f32) draws next from the device
    /// RNG: uniforms in [0, 1), one 32-bit word each.
    pub fn uniform(&mut self, shape: impl Into<Shape>) -> TensorData {
        TensorData::random::<f32, _, _>(shape.into(), Distribution::Default, &mut self.rng)
    }

    /// The 32-bit words drawn since seeding: a single run's device RNG is at this point of the
    /// stream after the same draws, so `device.seed(seed)` followed by a `Tensor::random` of
    /// this many elements (`Distribution::Default`, f32) puts the device where this member is —
    /// e.g. to draw a network lazily initialized mid-stream exactly as its single run draws it.
    pub fn drawn(&self) -> usize {
        self.rng.words
    }

    /// Advances the stream past `n` draws of one 32-bit word each — a `Tensor::random` of `n`
    /// elements with `Distribution::Default` or `Distribution::Uniform` (f32), e.g. the
    /// initialization of `n` network parameters (Burn's Kaiming-uniform default).
    pub fn skip(&mut self, n: usize) {
        for _ in 0..n {
            self.rng.next_u32();
        }
    }

    /// Advances the stream past `n` draws of a `Tensor::random` of `n` elements with
    /// `Distribution::Normal(μ, σ)` (f32; any μ, σ: each value is μ + σ z of one standard
    /// normal z, whose ziggurat draw takes a variable number of words), e.g. the
    /// initialization of `n` parameters drawn normally (Burn's GRU: Xavier-normal).
    pub fn skip_normal(&mut self, n: usize) {
        let _ = TensorData::random::<f32, _, _>([n], Distribution::Normal(0.0, 1.0), &mut self.rng);
    }

    /// The 64-bit seed a CPU backend's fast noise generator draws next (four uniforms).
    fn noise_seed(&mut self) -> u64 {
        let u = self
            .uniform([4])
            .try_into_vec::<f32>()
            .expect("f32 uniforms");
        noise::seed_from_uniforms(&u)
    }
}

/// The unit's noise for the logits `x` of a population in `mode`, member p's slice (along the
/// leading dimension, `x.dims()[0]` = P = `rngs.len()`) drawn from `rngs[p]` exactly as
/// [`Discretizer::sample_noise`] draws it for that slice on Flex or NdArray (f32); `None` where
/// the unit draws no noise in `mode`.
///
/// # Shapes
/// - `x`: `[P, ..]`; output: the same shape
///
/// # Panics
/// If `x.dims()[0] != rngs.len()`.
pub fn member_noise<const D: usize>(
    unit: &Discretizer,
    x: &Tensor<D>,
    mode: Mode,
    rngs: &mut [MemberRng],
) -> Option<Tensor<D>> {
    noise_of(unit.noise_kind(mode), unit.noise_std() as f32, x, rngs)
}

/// [`member_noise`] for categorical messages: member p's slice of `logits` gets what
/// [`Discretizer::sample_categorical_noise`] draws for it on Flex or NdArray after
/// `device.seed(..)` with member p's seed (n ~ N(0, σ_G²) or g ~ Gumbel(0, 1) per category;
/// `None` for STE and where the mode draws none).
///
/// # Shapes
/// - `logits`: `[P, .., K]`; output: the same shape
///
/// # Panics
/// If `logits.dims()[0] != rngs.len()`.
pub fn member_categorical_noise<const D: usize>(
    unit: &Discretizer,
    logits: &Tensor<D>,
    mode: Mode,
    rngs: &mut [MemberRng],
) -> Option<Tensor<D>> {
    noise_of(
        unit.categorical_noise_kind(mode),
        unit.noise_std() as f32,
        logits,
        rngs,
    )
}

/// Noise of `kind` for `x`, member p's slice from `rngs[p]` as the CPU backends draw it.
fn noise_of<const D: usize>(
    kind: NoiseKind,
    std: f32,
    x: &Tensor<D>,
    rngs: &mut [MemberRng],
) -> Option<Tensor<D>> {
    let dims = x.dims();
    assert_eq!(
        dims[0],
        rngs.len(),
        "a population of {} members, {} streams",
        dims[0],
        rngs.len()
    );
    let n = dims[1..].iter().product::<usize>();
    let draw: Box<dyn Fn(u64) -> Vec<f32>> = match kind {
        NoiseKind::None => return None,
        // σ_G = 0 draws nothing from the device RNG: zeros, the stream untouched.
        NoiseKind::Gaussian if std == 0.0 => return Some(x.zeros_like()),
        NoiseKind::Gaussian => Box::new(move |seed| noise::gaussian(n, std, seed)),
        NoiseKind::Logistic => Box::new(move |seed| noise::logistic(n, seed)),
        NoiseKind::Gumbel => Box::new(move |seed| noise::gumbel(n, seed)),
    };
    let mut values = Vec::with_capacity(n * rngs.len());
    for rng in rngs.iter_mut() {
        values.extend(draw(rng.noise_seed()));
    }
    Some(Tensor::from_data(
        TensorData::new(values, dims.to_vec()),
        (&x.device(), x.dtype()),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DiscretizerConfig, Method};

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().try_into_vec_as::<f32>().unwrap()
    }

    // The comparisons with the device RNG are in `tests/population.rs`: the RNG is one per
    // process, and unit tests on other threads draw from it.

    #[test]
    fn zero_noise_draws_nothing() {
        let unit = DiscretizerConfig::new(Method::Dru)
            .with_noise_std(0.0)
            .init();
        let device = crate::device::default_cpu_device();
        let x = Tensor::<3>::ones([2, 4, 1], &device);
        let mut rngs = vec![MemberRng::seeded(1), MemberRng::seeded(2)];
        let noise = member_noise(&unit, &x, Mode::Train, &mut rngs).unwrap();
        assert_eq!(values(noise), vec![0.0; 8]);
        let mut fresh = MemberRng::seeded(1);
        assert_eq!(
            rngs[0].uniform([3]).try_into_vec::<f32>().unwrap(),
            fresh.uniform([3]).try_into_vec::<f32>().unwrap()
        );
    }

    #[test]
    fn members_draw_from_their_own_streams() {
        let unit = DiscretizerConfig::new(Method::StDru).init();
        let device = crate::device::default_cpu_device();
        let x = Tensor::<3>::zeros([3, 8, 2], &device);
        let mut rngs: Vec<_> = [4u64, 4, 5].iter().map(|&s| MemberRng::seeded(s)).collect();
        let v = values(member_noise(&unit, &x, Mode::Train, &mut rngs).unwrap());
        assert_eq!(v[..16], v[16..32], "the same seed, the same noise");
        assert_ne!(v[..16], v[32..], "another seed, other noise");
    }
}
