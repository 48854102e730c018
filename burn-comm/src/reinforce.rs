//! REINFORCE for categorical messages: the score-function estimator, the non-differentiable
//! alternative every relaxation is compared against (Williams, 1992; EGG's
//! `SenderReceiverRnnReinforce`).
//!
//! A sender draws each symbol from π_θ = softmax(logits); the loss L of the game cannot be
//! differentiated through the symbol, so the sender learns from
//!
//! ```text
//! ∇θ E[L] = E[(L − b) ∇θ log π_θ(m)]
//! ```
//!
//! with a baseline b that does not depend on the draw (the running mean of the losses of the
//! batches before this one, or 0) to lower the estimate's variance. [`Reinforce::surrogate`]
//! is the loss whose gradient is that estimate, plus the receiver's own loss, a cost per
//! symbol of message length (learned the same way, against its own running mean), and entropy
//! bonuses for sender and receiver:
//!
//! ```text
//! surrogate = mean[(L − b) log π(m)] + mean[(λ |m| − b_len) log π_s(m)] + mean[L]
//!             − β_s mean[H(π_s)] − β_r mean[H(π_r)]
//! ```
//!
//! (L and |m| without gradient where they multiply a log-probability.)

use burn::config::Config;
use burn::tensor::activation::log_softmax;
use burn::tensor::{Int, Tensor};
use serde::{Deserialize, Serialize};

use crate::{Mode, NoiseKind, UnitParams};

/// The baseline subtracted from the loss.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// The running mean of the batch-mean losses of every batch before this one (0 before the
    /// first): EGG's `MeanBaseline`.
    #[default]
    Mean,
    /// None (b = 0).
    None,
}

/// REINFORCE's settings: the baseline, the entropy bonuses and the length cost.
#[derive(Config, Debug, PartialEq)]
pub struct ReinforceConfig {
    /// The baseline b of the loss and of the length cost.
    #[config(default = "Baseline::Mean")]
    pub baseline: Baseline,
    /// β_s, the weight of the sender's entropy bonus (≥ 0).
    #[config(default = 0.0)]
    pub sender_entropy_coeff: f64,
    /// β_r, the weight of the receiver's entropy bonus (≥ 0), for a receiver that samples too.
    #[config(default = 0.0)]
    pub receiver_entropy_coeff: f64,
    /// λ, the cost of each symbol of a message (≥ 0).
    #[config(default = 0.0)]
    pub length_cost: f64,
}

impl ReinforceConfig {
    /// The estimator, its baselines at 0.
    ///
    /// # Errors
    /// A negative or non-finite coefficient, named.
    pub fn init(&self) -> Result<Reinforce, ReinforceError> {
        for (name, value) in [
            ("sender_entropy_coeff", self.sender_entropy_coeff),
            ("receiver_entropy_coeff", self.receiver_entropy_coeff),
            ("length_cost", self.length_cost),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ReinforceError { name, value });
            }
        }
        Ok(Reinforce {
            config: self.clone(),
            loss_baseline: RunningMean::default(),
            length_baseline: RunningMean::default(),
        })
    }
}

/// A coefficient of [`ReinforceConfig`] out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} must be a finite number ≥ 0, got {value}")]
pub struct ReinforceError {
    /// The field.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

/// One symbol drawn per row.
///
/// # Shapes
/// - `symbols`: `[rows]`; `one_hot`: `[rows, K]`; `log_prob`, `entropy`: `[rows]`
#[derive(Clone, Debug)]
pub struct Draw {
    /// The symbols drawn.
    pub symbols: Tensor<1, Int>,
    /// Their one-hot vectors (no gradient: what the receiver reads).
    pub one_hot: Tensor<2>,
    /// log π(symbol), with its gradient to the logits.
    pub log_prob: Tensor<1>,
    /// H(π) of each row's distribution, with its gradient.
    pub entropy: Tensor<1>,
}

/// What a batch's surrogate loss is made of.
///
/// # Shapes
/// every field `[batch]`
#[derive(Clone, Debug)]
pub struct Terms {
    /// Each item's task loss L (the receiver's own gradient flows through it).
    pub loss: Tensor<1>,
    /// The sender's log π_s of each message (summed over its symbols up to its end).
    pub sender_log_prob: Tensor<1>,
    /// The sender's entropy of each message (summed over its symbols up to its end).
    pub sender_entropy: Tensor<1>,
    /// A sampling receiver's log π_r of its output and its entropy (None: a receiver trained
    /// by the loss's own gradient).
    pub receiver: Option<(Tensor<1>, Tensor<1>)>,
    /// Each message's length |m| in symbols (None: no length cost).
    pub lengths: Option<Tensor<1>>,
}

/// The estimator: its settings and its running baselines.
#[derive(Clone, Debug)]
pub struct Reinforce {
    config: ReinforceConfig,
    loss_baseline: RunningMean,
    length_baseline: RunningMean,
}

impl Reinforce {
    /// One symbol per row of `logits` (`[rows, K]`): drawn from softmax(logits) in training
    /// (the Gumbel-max trick, argmax(logits + g) with g ~ Gumbel(0, 1) from the device's RNG),
    /// the most probable one in evaluation (EGG's senders).
    pub fn sample(&self, logits: Tensor<2>, mode: Mode) -> Draw {
        let gumbel = (mode == Mode::Train).then(|| {
            // The Gumbel kind reads no parameter.
            let params = UnitParams {
                noise_std: 1.0,
                temperature: 1.0,
                gs_eval_noise: true,
            };
            crate::unit::sample_noise(NoiseKind::Gumbel, &logits, &params)
                .expect("the Gumbel kind draws")
        });
        self.sample_with_noise(logits, gumbel)
    }

    /// [`Reinforce::sample`] with the Gumbel noise given (`[rows, K]`; None: the argmax).
    pub fn sample_with_noise(&self, logits: Tensor<2>, gumbel: Option<Tensor<2>>) -> Draw {
        let [rows, _] = logits.dims();
        let log_pi = log_softmax(logits, 1);
        let scores = match gumbel {
            Some(g) => log_pi.clone().detach() + g,
            None => log_pi.clone().detach(),
        };
        let one_hot = crate::reference::one_hot_argmax(scores.clone());
        let index = scores.argmax(1);
        let log_prob = log_pi.clone().gather(1, index.clone()).reshape([rows]);
        let entropy = -(log_pi.clone().exp() * log_pi).sum_dim(1).reshape([rows]);
        Draw {
            symbols: index.reshape([rows]),
            one_hot,
            log_prob,
            entropy,
        }
    }

    /// The surrogate loss of a batch (`[1]`), whose gradient is REINFORCE's estimate of the
    /// sender's (and a sampling receiver's) gradient plus the loss's own; then each baseline
    /// takes in this batch's mean.
    pub fn surrogate(&mut self, terms: Terms) -> Tensor<1> {
        let config = &self.config;
        let Terms {
            loss,
            sender_log_prob,
            sender_entropy,
            receiver,
            lengths,
        } = terms;
        let mut log_prob = sender_log_prob.clone();
        let mut entropy = sender_entropy.mean() * config.sender_entropy_coeff;
        if let Some((receiver_log_prob, receiver_entropy)) = receiver {
            log_prob = log_prob + receiver_log_prob;
            entropy = entropy + receiver_entropy.mean() * config.receiver_entropy_coeff;
        }
        let loss_value = loss.clone().detach();
        let advantage = self
            .loss_baseline
            .subtract_from(loss_value.clone(), config.baseline);
        let mut surrogate = (advantage * log_prob).mean() + loss.mean() - entropy;
        if let Some(lengths) = lengths.filter(|_| config.length_cost > 0.0) {
            let cost = lengths.detach() * config.length_cost;
            let advantage = self
                .length_baseline
                .subtract_from(cost.clone(), config.baseline);
            surrogate = surrogate + (advantage * sender_log_prob).mean();
            self.length_baseline.add(cost.mean());
        }
        self.loss_baseline.add(loss_value.mean());
        surrogate
    }

    /// The loss baseline b now (the mean over the batches so far; 0 before the first).
    pub fn loss_baseline(&self) -> f64 {
        match (self.config.baseline, &self.loss_baseline.mean) {
            (Baseline::Mean, Some(mean)) => {
                let mean = mean.clone().into_data().try_into_vec_as::<f64>();
                mean.expect("a float tensor")[0]
            }
            _ => 0.0,
        }
    }
}

/// A running mean of batch means, m ← m + (x − m) / n, kept on the device (`[1]`, no
/// gradient): no read back to the host per batch.
#[derive(Clone, Debug, Default)]
struct RunningMean {
    mean: Option<Tensor<1>>,
    n: u64,
}

impl RunningMean {
    fn add(&mut self, x: Tensor<1>) {
        self.n += 1;
        let x = x.detach();
        self.mean = Some(match self.mean.take() {
            None => x,
            Some(mean) => mean.clone() + (x - mean) / self.n as f64,
        });
    }

    /// `x − b` with b this mean (the `[1]` broadcast over `x`), or `x` without a baseline.
    fn subtract_from(&self, x: Tensor<1>, baseline: Baseline) -> Tensor<1> {
        match (baseline, &self.mean) {
            (Baseline::Mean, Some(mean)) => x - mean.clone(),
            _ => x,
        }
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, TensorData};

    use super::*;

    /// π = softmax(θ) over K = 4 symbols and each symbol's loss, offset by 10 so that the
    /// estimate without a baseline has a large variance.
    const THETA: [f32; 4] = [0.3, -0.5, 1.1, 0.0];
    const LOSS: [f64; 4] = [11.0, 13.0, 8.0, 10.5];

    fn device() -> Device {
        crate::device::default_cpu_device().autodiff()
    }

    fn softmax(theta: &[f32]) -> Vec<f64> {
        let e: Vec<f64> = theta.iter().map(|&t| f64::from(t).exp()).collect();
        let z: f64 = e.iter().sum();
        e.iter().map(|x| x / z).collect()
    }

    /// ∇θ E[L] = Σ_k L_k π_k (e_k − π), exactly.
    fn exact_gradient() -> Vec<f64> {
        let pi = softmax(&THETA);
        (0..4)
            .map(|j| {
                (0..4)
                    .map(|k| LOSS[k] * pi[k] * (f64::from(u8::from(j == k)) - pi[j]))
                    .sum()
            })
            .collect()
    }

    fn host<const D: usize>(t: Tensor<D>) -> Vec<f64> {
        t.into_data().try_into_vec_as::<f64>().unwrap()
    }

    /// A batch of `n` draws from π with θ as one leaf: the gradient of the surrogate, the
    /// symbols drawn.
    fn batch(reinforce: &mut Reinforce, n: usize, device: &Device) -> (Vec<f64>, Vec<usize>) {
        let theta =
            Tensor::<1>::from_data(TensorData::new(THETA.to_vec(), [4]), device).require_grad();
        let logits = theta.clone().reshape([1, 4]).repeat_dim(0, n);
        let draw = reinforce.sample(logits, Mode::Train);
        let symbols: Vec<usize> = (draw.symbols.clone().into_data())
            .try_into_vec_as::<i64>()
            .unwrap()
            .into_iter()
            .map(|s| s as usize)
            .collect();
        let loss: Vec<f32> = symbols.iter().map(|&s| LOSS[s] as f32).collect();
        let terms = Terms {
            loss: Tensor::from_data(TensorData::new(loss, [n]), device),
            sender_log_prob: draw.log_prob,
            sender_entropy: draw.entropy,
            receiver: None,
            lengths: None,
        };
        let gradients = reinforce.surrogate(terms).backward();
        (host(theta.grad(&gradients).unwrap()), symbols)
    }

    #[test]
    fn the_surrogates_gradient_is_the_mean_of_each_draws_score_function_term() {
        let _rng = crate::device::rng_lock();
        let device = device();
        device.seed(3);
        let mut reinforce = ReinforceConfig::new()
            .with_baseline(Baseline::None)
            .init()
            .unwrap();
        let (gradient, symbols) = batch(&mut reinforce, 64, &device);
        // By hand: mean over draws of L(k) (e_k − π).
        let pi = softmax(&THETA);
        for (j, g) in gradient.iter().enumerate() {
            let want: f64 = (symbols.iter())
                .map(|&k| LOSS[k] * (f64::from(u8::from(j == k)) - pi[j]))
                .sum::<f64>()
                / 64.0;
            assert!((g - want).abs() <= 1e-5, "θ_{j}: {g} vs {want}");
        }
    }

    #[test]
    fn the_estimate_is_unbiased_and_the_mean_baseline_lowers_its_variance() {
        let _rng = crate::device::rng_lock();
        let device = device();
        let exact = exact_gradient();
        let (batches, n) = (400, 50);
        let mut variances = Vec::new();
        for baseline in [Baseline::None, Baseline::Mean] {
            device.seed(11);
            let mut reinforce = ReinforceConfig::new()
                .with_baseline(baseline)
                .init()
                .unwrap();
            let estimates: Vec<Vec<f64>> = (0..batches)
                .map(|_| batch(&mut reinforce, n, &device).0)
                .collect();
            let mut variance = 0.0;
            for (j, want) in exact.iter().enumerate() {
                let column: Vec<f64> = estimates.iter().map(|e| e[j]).collect();
                let mean = column.iter().sum::<f64>() / batches as f64;
                let var =
                    column.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (batches - 1) as f64;
                let se = (var / batches as f64).sqrt();
                assert!(
                    (mean - want).abs() <= 4.0 * se,
                    "{baseline:?} θ_{j}: {mean} vs the exact {want} (± {se})"
                );
                variance += var;
            }
            variances.push(variance);
        }
        let ratio = variances[1] / variances[0];
        println!("variance of the estimate, mean baseline / none: {ratio:.4}");
        assert!(ratio < 0.1, "{variances:?}");
    }

    #[test]
    fn draws_follow_the_softmax_and_evaluation_takes_the_most_probable_symbol() {
        let _rng = crate::device::rng_lock();
        let device = device();
        device.seed(5);
        let reinforce = ReinforceConfig::new().init().unwrap();
        let n = 20_000;
        let logits = Tensor::<1>::from_data(TensorData::new(THETA.to_vec(), [4]), &device)
            .reshape([1, 4])
            .repeat_dim(0, n);
        let draw = reinforce.sample(logits.clone(), Mode::Train);
        let symbols = draw.symbols.into_data().try_into_vec_as::<i64>().unwrap();
        let pi = softmax(&THETA);
        for (k, p) in pi.iter().enumerate() {
            let share = symbols.iter().filter(|&&s| s == k as i64).count() as f64 / n as f64;
            let se = (p * (1.0 - p) / n as f64).sqrt();
            assert!((share - p).abs() <= 4.0 * se, "symbol {k}: {share} vs {p}");
        }
        let one_hot = host(draw.one_hot);
        assert!(one_hot.chunks(4).all(|row| row.iter().sum::<f64>() == 1.0));
        let h: f64 = -pi.iter().map(|p| p * p.ln()).sum::<f64>();
        assert!((host(draw.entropy)[0] - h).abs() <= 1e-5);
        let greedy = reinforce.sample(logits, Mode::Eval);
        let symbols = greedy.symbols.into_data().try_into_vec_as::<i64>().unwrap();
        assert!(symbols.iter().all(|&s| s == 2), "argmax θ = symbol 2");
    }

    #[test]
    #[allow(clippy::neg_multiply)] // the formula's products as written
    fn the_surrogate_adds_the_length_cost_and_the_entropy_bonuses_against_their_baselines() {
        let device = device();
        let t = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [v.len()]), &device);
        let config = ReinforceConfig::new()
            .with_sender_entropy_coeff(0.1)
            .with_receiver_entropy_coeff(0.2)
            .with_length_cost(0.5);
        let mut reinforce = config.init().unwrap();
        let terms = || Terms {
            loss: t(&[1.0, 3.0]),
            sender_log_prob: t(&[-0.5, -1.0]),
            sender_entropy: t(&[0.7, 0.9]),
            receiver: Some((t(&[-0.25, -0.75]), t(&[0.4, 0.6]))),
            lengths: Some(t(&[2.0, 4.0])),
        };
        // b = b_len = 0 on the first batch: mean[L (lp_s + lp_r)] + mean[λ|m| lp_s] + mean[L]
        // − 0.1 mean[H_s] − 0.2 mean[H_r].
        let first = (1.0 * -0.75 + 3.0 * -1.75) / 2.0 + (1.0 * -0.5 + 2.0 * -1.0) / 2.0 + 2.0
            - 0.1 * 0.8
            - 0.2 * 0.5;
        let got = host(reinforce.surrogate(terms()))[0];
        assert!((got - first).abs() <= 1e-6, "{got} vs {first}");
        assert_eq!(reinforce.loss_baseline(), 2.0);
        // Then b = 2, b_len = mean λ|m| = 1.5.
        let second = ((1.0 - 2.0) * -0.75 + (3.0 - 2.0) * -1.75) / 2.0
            + ((1.0 - 1.5) * -0.5 + (2.0 - 1.5) * -1.0) / 2.0
            + 2.0
            - 0.1 * 0.8
            - 0.2 * 0.5;
        let got = host(reinforce.surrogate(terms()))[0];
        assert!((got - second).abs() <= 1e-6, "{got} vs {second}");
    }

    #[test]
    fn a_negative_coefficient_is_refused_by_name() {
        let e = ReinforceConfig::new()
            .with_length_cost(-1.0)
            .init()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "length_cost must be a finite number ≥ 0, got -1"
        );
    }
}
