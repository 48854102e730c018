//! # burn-comm-envs
//!
//! The environments of Vanneste et al.'s comparison of discretization methods, in plain Rust
//! (no Burn dependency), batched and seeded:
//! - [`matrix`]: the matrix communication game (simple, complex) and the error-correction task;
//! - [`mpe`]: speaker listener, simple reference (bit-exact to `mpe2` 1.1.1) and the parallel
//!   speaker listener.
//!
//! Every environment implements [`Environment`] (f64 state, in-place stepping). Wrap it in
//! [`ParallelEnv`] for PettingZoo's parallel API (`reset(seed)`, `step(actions)` with
//! terminations and truncations apart), or in [`VecEnv`] to step E episodes at once into flat
//! `[episode, agent, feature]` f32 buffers without allocating per step. Messages are not part of
//! the environments — they are the trainer's tensors, so that gradients flow through them — but
//! each environment describes its communication topology ([`CommSpec`]). [`check_env`] checks the
//! contract; [`trace`] replays golden traces recorded from mpe2.
//!
//! ```
//! use burn_comm_envs::{Environment, VecEnv, matrix::MatrixConfig};
//! let game = MatrixConfig::simple().build().unwrap();
//! let mut batch = VecEnv::new(game, 64).unwrap();
//! let obs = batch.reset(Some(0));                 // [64, 3, 4] one-hot numbers
//! assert_eq!(obs.len(), 64 * 3 * 4);
//! let step = batch.step(&vec![0; 64 * 3]);        // everyone answers "same"
//! assert!(step.truncations.iter().all(|&t| t));   // one-step episodes
//! ```

mod batched;
mod checker;
mod env;
mod error;
pub mod matrix;
pub mod mpe;
mod rng;
mod spec;
pub mod trace;

pub use batched::{BatchEnv, BatchStep, VecEnv, episode_seed};
pub use checker::check_env;
pub use env::{Environment, ParallelEnv, StepResult};
pub use error::EnvError;
pub use rng::{EnvRng, splitmix64};
pub use spec::{CommSpec, Delivery, EnvSpec, Inbox, Link};
