//! The bit-flip error channel of the paper's error-correction experiment.

use burn::config::Config;
use burn::module::Module;
use burn::tensor::{
    Distribution, IndexingUpdateOp, Int, Shape, Tensor, TensorCreationOptions, TensorData,
};

use crate::ConfigError;

/// Configuration of a [`BitFlipChannel`].
#[derive(Config, Debug, PartialEq)]
pub struct BitFlipChannelConfig {
    /// p, the probability that a message is corrupted (paper: 0.5).
    #[config(default = 0.5)]
    pub error_prob: f64,
    /// k, the number of distinct bits flipped in a corrupted message (paper: 1).
    #[config(default = 1)]
    pub flips: usize,
    /// Whether each receiver gets its own independently corrupted copy (`true`) or all
    /// receivers see one corrupted copy (`false`).
    #[config(default = true)]
    pub per_receiver: bool,
    /// The flip model: `false` (the paper's) corrupts a message with probability p by flipping
    /// exactly k distinct bits; `true` flips every bit independently with probability p (k is
    /// then not used).
    #[config(default = false)]
    pub per_bit: bool,
}

impl BitFlipChannelConfig {
    /// Checks p ∈ [0, 1].
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(0.0..=1.0).contains(&self.error_prob) {
            return Err(ConfigError::ErrorProb(self.error_prob));
        }
        Ok(())
    }

    /// Checks p ∈ [0, 1] and k ≤ `bits`, the message size.
    pub fn validate_for_bits(&self, bits: usize) -> Result<(), ConfigError> {
        self.validate()?;
        if !self.per_bit && self.flips > bits {
            return Err(ConfigError::TooManyFlips {
                flips: self.flips,
                bits,
            });
        }
        Ok(())
    }

    /// Builds the channel, or returns the validation error.
    pub fn try_init(&self) -> Result<BitFlipChannel, ConfigError> {
        self.validate()?;
        Ok(BitFlipChannel {
            error_prob: self.error_prob,
            flips: self.flips,
            per_receiver: self.per_receiver,
            per_bit: self.per_bit,
        })
    }

    /// Builds the channel.
    ///
    /// # Panics
    /// If p ∉ [0, 1]; use [`BitFlipChannelConfig::try_init`] for user input.
    pub fn init(&self) -> BitFlipChannel {
        self.try_init()
            .unwrap_or_else(|err| panic!("invalid BitFlipChannelConfig: {err}"))
    }
}

/// A noisy channel: with probability p a message gets exactly k flips at distinct, uniformly
/// random bit positions (or, per bit, every bit flips with probability p).
///
/// Differentiable: m' = m + f ⊙ (1 − 2m), with f the 0/1 flip mask, so ∂m'/∂m = 1 − 2f: the
/// gradient passes unchanged on kept bits and negated on flipped ones. For continuous messages
/// (DRU / GS in training) a flip maps m to 1 − m.
#[derive(Module, Debug)]
pub struct BitFlipChannel {
    error_prob: f64,
    flips: usize,
    per_receiver: bool,
    per_bit: bool,
}

impl BitFlipChannel {
    /// p.
    pub fn error_prob(&self) -> f64 {
        self.error_prob
    }

    /// k.
    pub fn flips(&self) -> usize {
        self.flips
    }

    /// Whether receivers get independent copies.
    pub fn per_receiver(&self) -> bool {
        self.per_receiver
    }

    /// Whether every bit flips independently with probability p (instead of exactly k flips
    /// in a corrupted message).
    pub fn per_bit(&self) -> bool {
        self.per_bit
    }

    /// Draws a flip mask for messages of shape `[.., bits]` from the device RNG: each message
    /// (a row along the last dimension) is corrupted with probability p, and then has exactly k
    /// ones at distinct positions (ranks of i.i.d. uniform keys, so every k-subset is equally
    /// likely). Per bit: every element is 1 with probability p, independently.
    ///
    /// # Panics
    /// If k exceeds the number of bits (exactly-k model only).
    pub fn sample_flip_mask<const D: usize>(&self, like: &Tensor<D>) -> Tensor<D> {
        let options = TensorCreationOptions::new(like.device()).with_dtype(like.dtype());
        self.flip_mask_from(like.shape(), |shape| {
            Tensor::random(shape, Distribution::Default, options.clone())
        })
    }

    /// [`BitFlipChannel::sample_flip_mask`] for a population: the leading dimension holds P =
    /// `rngs.len()` equal blocks, member-major (`[P, ..]`, or a batch of P · E rows), and member
    /// p's block is drawn from `rngs[p]` exactly as the single run of that member draws its mask
    /// from the device RNG of a CPU backend (see [`crate::population::MemberRng`]).
    ///
    /// # Shapes
    /// - `like`, output: `[P · n, .., bits]`
    ///
    /// # Panics
    /// As [`BitFlipChannel::sample_flip_mask`], and if P does not divide the leading dimension.
    pub fn sample_member_flip_mask<const D: usize>(
        &self,
        like: &Tensor<D>,
        rngs: &mut [crate::population::MemberRng],
    ) -> Tensor<D> {
        let (lead, n_members) = (like.dims()[0], rngs.len());
        assert!(
            n_members > 0 && lead.is_multiple_of(n_members),
            "{n_members} member streams do not divide a leading dimension of {lead}"
        );
        let options = TensorCreationOptions::new(like.device()).with_dtype(like.dtype());
        self.flip_mask_from(like.shape(), |shape| {
            // Each member draws its slice's uniforms from its own stream, in its single run's
            // order (the streams are independent: the order across members does not matter).
            let per_member = shape.num_elements() / n_members;
            let mut values = Vec::with_capacity(shape.num_elements());
            for rng in rngs.iter_mut() {
                let u = rng.uniform([per_member]);
                values.extend(u.try_into_vec::<f32>().expect("f32 uniforms"));
            }
            Tensor::from_data(TensorData::new(values, shape), options.clone())
        })
    }

    /// The flip mask for messages of `shape`, from `uniform(shape)`: uniforms in [0, 1) drawn in
    /// the order the device RNG draws them.
    fn flip_mask_from<const D: usize>(
        &self,
        shape: Shape,
        mut uniform: impl FnMut(Shape) -> Tensor<D>,
    ) -> Tensor<D> {
        if self.per_bit {
            return uniform(shape).lower_elem(self.error_prob).float();
        }
        let bits = shape[D - 1];
        assert!(
            self.flips <= bits,
            "BitFlipChannel: flips (k) = {} exceeds the message size of {bits} bits",
            self.flips
        );
        let keys = uniform(shape.clone());
        // argsort of argsort = the rank of each key within its message: a permutation of 0..bits.
        let ranks = keys.argsort(D - 1).argsort(D - 1);
        let chosen = ranks.lower_elem(self.flips as i64).float();
        let mut row_shape = shape;
        row_shape[D - 1] = 1;
        let corrupted = uniform(row_shape).lower_elem(self.error_prob).float();
        chosen * corrupted
    }

    /// Applies a given flip mask f: m' = m + f ⊙ (1 − 2m).
    ///
    /// # Shapes
    /// - `message`, `flip_mask`, output: `[.., bits]`
    pub fn forward_with_mask<const D: usize>(
        &self,
        message: Tensor<D>,
        flip_mask: Tensor<D>,
    ) -> Tensor<D> {
        let sign = message.clone().mul_scalar(-2.0).add_scalar(1.0);
        message + flip_mask.detach() * sign
    }

    /// One corrupted copy of `message`.
    ///
    /// # Shapes
    /// - `message`, output: `[.., bits]`
    pub fn forward<const D: usize>(&self, message: Tensor<D>) -> Tensor<D> {
        let mask = self.sample_flip_mask(&message);
        self.forward_with_mask(message, mask)
    }

    /// What `n_receivers` receivers of `message` get: independent corrupted copies, or one
    /// corrupted copy shared by all, as configured.
    pub fn deliver<const D: usize>(
        &self,
        message: Tensor<D>,
        n_receivers: usize,
    ) -> Vec<Tensor<D>> {
        if self.per_receiver {
            (0..n_receivers)
                .map(|_| self.forward(message.clone()))
                .collect()
        } else {
            vec![self.forward(message); n_receivers]
        }
    }

    /// What every link's receiver reads, with the routing done here: `sent` holds each sender's
    /// message, `senders` names the sender of each of L links (a receiver reading three
    /// senders owns three consecutive links). Per receiver: the routed copies are corrupted
    /// independently, one flip mask over all L links; shared: each sender's message is
    /// corrupted once and every link of that sender reads the same copy.
    ///
    /// # Shapes
    /// - `sent`: `[batch, senders, bits]`; `senders`: `[L]`; output: `[batch, L, bits]`
    pub fn route(&self, sent: Tensor<3>, senders: Tensor<1, Int>) -> Tensor<3> {
        if self.per_receiver {
            self.forward(sent.select(1, senders))
        } else {
            self.forward(sent).select(1, senders)
        }
    }

    /// [`BitFlipChannel::route`] for a population: `sent` holds P = `rngs.len()` blocks of
    /// episodes, member-major, and member p's flips come from `rngs[p]` as its single run's
    /// come from the device RNG ([`BitFlipChannel::sample_member_flip_mask`]).
    ///
    /// # Shapes
    /// - `sent`: `[P · batch, senders, bits]`; `senders`: `[L]`; output: `[P · batch, L, bits]`
    pub fn route_members(
        &self,
        sent: Tensor<3>,
        senders: Tensor<1, Int>,
        rngs: &mut [crate::population::MemberRng],
    ) -> Tensor<3> {
        let corrupt = |message: Tensor<3>, rngs: &mut [crate::population::MemberRng]| {
            let mask = self.sample_member_flip_mask(&message, rngs);
            self.forward_with_mask(message, mask)
        };
        if self.per_receiver {
            corrupt(sent.select(1, senders), rngs)
        } else {
            corrupt(sent, rngs).select(1, senders)
        }
    }

    // ---- categorical messages: the same channel on symbols ----

    /// The categorical analogue of [`BitFlipChannel::forward`] on messages of L symbols from a
    /// vocabulary of K (one-hot, or relaxed, over the last dimension): with probability p a
    /// message is corrupted, and then k of its symbols (distinct, uniformly chosen) are each
    /// replaced by one of the K − 1 other symbols, uniformly (the current symbol is the
    /// argmax). m' = m ⊙ (1 − c) + c ⊙ one_hot(r), with c the 0/1 mask of replaced symbols: the
    /// gradient passes unchanged through kept symbols and is zero through replaced ones.
    ///
    /// # Shapes
    /// - `message`, output: `[rows, L, K]`
    ///
    /// # Panics
    /// If k exceeds L or K < 2.
    pub fn forward_symbols(&self, message: Tensor<3>) -> Tensor<3> {
        let options = TensorCreationOptions::new(message.device()).with_dtype(message.dtype());
        self.symbols_from(
            message,
            |like| self.sample_flip_mask(like),
            |shape| Tensor::random(shape, Distribution::Default, options.clone()),
        )
    }

    /// [`BitFlipChannel::forward_symbols`] for a population: `message` holds P = `rngs.len()`
    /// equal blocks of rows, member-major, and member p's replacements come from `rngs[p]` as
    /// its single run's come from the device RNG of a CPU backend.
    ///
    /// # Shapes
    /// - `message`, output: `[P · rows, L, K]`
    ///
    /// # Panics
    /// As [`BitFlipChannel::forward_symbols`], and if P does not divide the rows.
    pub fn forward_symbols_members(
        &self,
        message: Tensor<3>,
        rngs: &mut [crate::population::MemberRng],
    ) -> Tensor<3> {
        let options = TensorCreationOptions::new(message.device()).with_dtype(message.dtype());
        let rngs = std::cell::RefCell::new(rngs);
        self.symbols_from(
            message,
            |like| self.sample_member_flip_mask(like, &mut rngs.borrow_mut()),
            |shape| {
                let mut rngs = rngs.borrow_mut();
                let per_member = shape.num_elements() / rngs.len();
                let mut values = Vec::with_capacity(shape.num_elements());
                for rng in rngs.iter_mut() {
                    let u = rng.uniform([per_member]);
                    values.extend(u.try_into_vec::<f32>().expect("f32 uniforms"));
                }
                Tensor::from_data(TensorData::new(values, shape), options.clone())
            },
        )
    }

    /// The symbol channel with its draws from `flip_mask` (which symbols) and `uniform` (by
    /// which), in that order — the order a single run draws them from the device RNG.
    fn symbols_from(
        &self,
        message: Tensor<3>,
        flip_mask: impl FnOnce(&Tensor<2>) -> Tensor<2>,
        uniform: impl FnOnce(Shape) -> Tensor<3>,
    ) -> Tensor<3> {
        let [rows, length, vocab] = message.dims();
        assert!(
            vocab >= 2,
            "BitFlipChannel: symbols need K ≥ 2, got {vocab}"
        );
        let device = message.device();
        let options = TensorCreationOptions::new(device.clone()).with_dtype(message.dtype());
        // Which symbols are replaced: the bit-flip mask over the L symbols of each message.
        let like: Tensor<2> = Tensor::zeros([rows, length], options);
        let replaced = flip_mask(&like).reshape([rows, length, 1]);
        // By which: (current + 1 + ⌊u (K − 1)⌋) mod K, never the current one.
        let current = message.clone().detach().argmax(2);
        let u = uniform(Shape::new([rows, length, 1]));
        let offset = u
            .mul_scalar((vocab - 1) as f64)
            .floor()
            .clamp(0.0, (vocab - 2) as f64);
        let new = (current + offset.int())
            .add_scalar(1)
            .remainder_scalar(vocab as i64);
        let ones = Tensor::ones([rows, length, 1], (&device, message.dtype()));
        let replacement = message
            .zeros_like()
            .scatter(2, new, ones, IndexingUpdateOp::Assign);
        let kept = replaced.clone().neg().add_scalar(1.0);
        message * kept + replaced * replacement
    }

    /// [`BitFlipChannel::route`] for symbol messages: `sent` holds each sender's L symbols of
    /// K side by side (`[batch, senders, L·K]`); each routed copy (per receiver) or each
    /// sender's message (shared) goes through [`BitFlipChannel::forward_symbols`].
    ///
    /// # Shapes
    /// - `sent`: `[batch, senders, L·K]`; `senders`: `[links]`; output: `[batch, links, L·K]`
    pub fn route_symbols(
        &self,
        sent: Tensor<3>,
        senders: Tensor<1, Int>,
        vocab: usize,
    ) -> Tensor<3> {
        let corrupt = |m: Tensor<3>| {
            let [b, s, width] = m.dims();
            self.forward_symbols(m.reshape([b * s, width / vocab, vocab]))
                .reshape([b, s, width])
        };
        if self.per_receiver {
            corrupt(sent.select(1, senders))
        } else {
            corrupt(sent).select(1, senders)
        }
    }

    /// [`BitFlipChannel::route_symbols`] for a population: `sent` holds P = `rngs.len()` blocks
    /// of episodes, member-major, member p's corruption drawn from `rngs[p]`
    /// ([`BitFlipChannel::forward_symbols_members`]).
    ///
    /// # Shapes
    /// - `sent`: `[P · batch, senders, L·K]`; `senders`: `[links]`; output: `[P · batch, links,
    ///   L·K]`
    pub fn route_symbols_members(
        &self,
        sent: Tensor<3>,
        senders: Tensor<1, Int>,
        vocab: usize,
        rngs: &mut [crate::population::MemberRng],
    ) -> Tensor<3> {
        let corrupt = |m: Tensor<3>, rngs: &mut [crate::population::MemberRng]| {
            let [b, s, width] = m.dims();
            self.forward_symbols_members(m.reshape([b * s, width / vocab, vocab]), rngs)
                .reshape([b, s, width])
        };
        if self.per_receiver {
            corrupt(sent.select(1, senders), rngs)
        } else {
            corrupt(sent, rngs).select(1, senders)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_values_give_errors_that_name_the_value() {
        let c = BitFlipChannelConfig::new().with_error_prob(1.5);
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "error_prob (p) must be in [0, 1], got 1.5"
        );
        let c = BitFlipChannelConfig::new().with_error_prob(f64::NAN);
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "error_prob (p) must be in [0, 1], got NaN"
        );
        let c = BitFlipChannelConfig::new().with_flips(4);
        assert_eq!(
            c.validate_for_bits(3).unwrap_err().to_string(),
            "flips (k) = 4 exceeds the message size of 3 bits"
        );
        assert!(BitFlipChannelConfig::new().validate_for_bits(3).is_ok());
        // Per bit, k is not used and not checked.
        let c = BitFlipChannelConfig::new().with_flips(4).with_per_bit(true);
        assert!(c.validate_for_bits(3).is_ok());
    }

    #[test]
    fn replaced_symbols_change_kept_ones_do_not_and_the_rate_is_p() {
        let device = crate::device::default_cpu_device();
        let _rng = crate::device::rng_lock();
        device.seed(5);
        let channel = BitFlipChannelConfig::new().with_error_prob(0.3).init();
        // 20 000 messages of 2 symbols of K = 4, every symbol 2.
        let (rows, length, vocab) = (20_000, 2, 4);
        let mut v = vec![0f32; rows * length * vocab];
        for chunk in v.chunks_mut(vocab) {
            chunk[2] = 1.0;
        }
        let m = Tensor::<3>::from_data(
            burn::tensor::TensorData::new(v, [rows, length, vocab]),
            &device,
        );
        let out = channel.forward_symbols(m);
        let out = out.into_data().try_into_vec_as::<f32>().unwrap();
        let mut changed_messages = 0;
        let mut counts = [0usize; 4];
        for msg in out.chunks(length * vocab) {
            let symbols: Vec<usize> = msg
                .chunks(vocab)
                .map(|s| {
                    assert_eq!(s.iter().sum::<f32>(), 1.0, "one-hot: {s:?}");
                    s.iter().position(|&x| x == 1.0).unwrap()
                })
                .collect();
            let changed: Vec<usize> = symbols.iter().copied().filter(|&k| k != 2).collect();
            // k = 1: at most one symbol of a corrupted message is replaced, never by itself.
            assert!(changed.len() <= 1, "{symbols:?}");
            changed_messages += changed.len();
            for k in changed {
                counts[k] += 1;
            }
        }
        // P(corrupted) = 0.3: se = √(0.3 · 0.7 / 20 000) ≈ 0.0032.
        let rate = changed_messages as f64 / rows as f64;
        assert!((rate - 0.3).abs() < 4.0 * 0.0033, "rate {rate}");
        // The replacement is uniform over the 3 others.
        for k in [0, 1, 3] {
            let f = counts[k] as f64 / changed_messages as f64;
            assert!((f - 1.0 / 3.0).abs() < 0.03, "symbol {k}: {f}");
        }
        assert_eq!(counts[2], 0);
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = BitFlipChannelConfig::new();
        assert_eq!(
            (c.error_prob, c.flips, c.per_receiver, c.per_bit),
            (0.5, 1, true, false)
        );
    }
}
