//! # burn-comm
//!
//! Discrete communication units for learning to communicate with backpropagation in Burn —
//! DRU, STE, Gumbel-Softmax (GS), ST-DRU and ST-GS, as compared by Vanneste et al., *An In-Depth
//! Analysis of Discretization Methods for Communication Learning using Backpropagation with
//! Multi-Agent Reinforcement Learning* — plus the bit-flip error channel of its
//! error-correction experiment.
//!
//! The units run as a Burn backend extension ([`backend::DiscretizeBackend`]) with one custom
//! autodiff node each, single-pass kernels on the Flex and NdArray CPU backends, and fused
//! CubeCL kernels on wgpu. [`mod@reference`] holds the same units in plain tensor ops.
//!
//! For emergent-communication games beyond one message: [`sequence`] (a recurrent sender of up
//! to `max_len` symbols through any unit, a recurrent receiver, an end symbol's semantics),
//! [`reinforce`] (the score-function estimator, the non-differentiable alternative) and
//! [`language`] (topographic similarity, PosDis and BosDis of the protocol formed).
//!
//! ```
//! use burn::tensor::{Device, Tensor};
//! use burn_comm::{DiscretizerConfig, Method, Mode};
//!
//! let device = burn_comm::device::default_cpu_device().autodiff();
//! let unit = DiscretizerConfig::new(Method::StDru).with_noise_std(2.0).init();
//! let logits = Tensor::<2>::from_floats([[3.0, -1.0], [0.5, -4.0]], &device).require_grad();
//! // ST-DRU with the noise fixed at 0: forward H(x), backward σ'(x).
//! let noise = logits.zeros_like();
//! let bits = unit.forward_with_noise(logits.clone(), noise, Mode::Train);
//! assert_eq!(bits.to_data().try_to_vec::<f32>().unwrap(), vec![1.0, 0.0, 1.0, 0.0]);
//! let grads = bits.sum().backward();
//! let g = logits.grad(&grads).unwrap().into_data().try_to_vec::<f32>().unwrap();
//! // σ'(3) = σ(3)(1 − σ(3)) ≈ 0.045177
//! assert!((g[0] - 0.045_177).abs() < 1e-5);
//! // Evaluation: H(x), no noise for ST-DRU.
//! let eval = unit.forward(logits.detach(), Mode::Eval);
//! assert_eq!(eval.into_data().try_to_vec::<f32>().unwrap(), vec![1.0, 0.0, 1.0, 0.0]);
//! ```

pub mod agents;
pub mod backend;
pub mod bench;
mod channel;
pub mod device;
mod discretizer;
mod error;
pub mod flops;
pub mod language;
#[cfg(feature = "train")]
pub mod learner;
mod method;
mod metrics;
mod mode;
pub mod population;
pub mod reference;
pub mod reinforce;
pub mod sequence;
pub mod unit;

pub use agents::{ANet, ANetConfig, CNet, CNetConfig};
pub use channel::{BitFlipChannel, BitFlipChannelConfig};
pub use discretizer::{Discretizer, DiscretizerConfig};
pub use error::ConfigError;
pub use method::{Method, NoiseKind};
pub use metrics::comm_amplitude;
pub use mode::Mode;
pub use unit::{Unit, UnitParams};
