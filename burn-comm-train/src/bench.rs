//! The training-step benchmark: iterations/s and episodes/s of DIAL on a preset, per backend
//! and batch size (behind `burn-comm bench`).

use std::time::Instant;

use burn::tensor::Device;

use crate::config::{Algorithm, RunConfig};
use crate::dial::Dial;
use crate::error::TrainError;
use crate::trainer::build;

/// One measured cell.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchResult {
    /// The preset.
    pub experiment: String,
    /// The backend's name.
    pub backend: String,
    /// E.
    pub episodes: usize,
    /// Mean milliseconds per training iteration.
    pub ms_per_iteration: f64,
    /// Playing the episodes and the loss on the networks without autodiff, in ms (measured
    /// apart; DIAL only, NaN otherwise): the rest of an iteration is the autodiff graph, the backward pass and the
    /// optimizer step.
    pub ms_forward: f64,
    /// Episodes per second.
    pub episodes_per_s: f64,
    /// Environment steps per second (E · T per iteration).
    pub env_steps_per_s: f64,
}

/// Times `iterations` training iterations (after `warmup`) of `experiment` with E = `episodes`.
pub fn bench_training(
    experiment: &str,
    backend: &str,
    device: &Device,
    episodes: usize,
    warmup: usize,
    iterations: usize,
) -> Result<BenchResult, TrainError> {
    let mut config = RunConfig::preset(experiment)?;
    config.set_episodes_per_iteration(episodes);
    let mut trainer = build(config.clone(), device)?;
    for _ in 0..warmup {
        trainer.train_iteration();
    }
    let start = Instant::now();
    for _ in 0..iterations {
        trainer.train_iteration();
    }
    let total = start.elapsed().as_secs_f64();
    let forward = if config.algorithm() == Algorithm::Dial {
        let mut dial = Dial::new(config, device)?;
        dial.train_iteration();
        let start = Instant::now();
        for _ in 0..iterations {
            dial.forward_only();
        }
        start.elapsed().as_secs_f64()
    } else {
        f64::NAN
    };
    let ms = total * 1e3 / iterations as f64;
    let env_steps = trainer.env_steps_per_iteration();
    Ok(BenchResult {
        experiment: experiment.to_string(),
        backend: backend.to_string(),
        episodes,
        ms_per_iteration: ms,
        ms_forward: forward * 1e3 / iterations as f64,
        episodes_per_s: episodes as f64 * 1e3 / ms,
        env_steps_per_s: env_steps as f64 * 1e3 / ms,
    })
}
