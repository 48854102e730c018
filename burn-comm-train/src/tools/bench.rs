//! The training-step benchmark: iterations/s and episodes/s of DIAL or COMA-DIAL on a preset,
//! per backend and batch size, and the units' forward + backward (behind `burn-comm bench`).

use std::time::Instant;

use burn::tensor::Device;

use crate::algorithms::build;
use crate::dial::Dial;
use crate::error::TrainError;
use crate::experiment::config::{Algorithm, RunConfig, Source};
use crate::members::Setup;
use crate::trainer::PopulationTrainer;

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
    /// The networks' matrix-product FLOPs per iteration, forward and backward, counted as they
    /// ran ([`burn_comm::flops`]).
    pub flops_per_iteration: f64,
}

impl BenchResult {
    /// The matrix products' GFLOP/s over the whole iteration (everything else included in the
    /// time).
    pub fn gflops(&self) -> f64 {
        self.flops_per_iteration / (self.ms_per_iteration * 1e6)
    }
}

/// The configuration of `setup`'s preset `experiment` (one of its registry's: the paper's, or
/// yours).
fn preset_of(setup: &Setup, experiment: &str) -> Result<RunConfig, TrainError> {
    let preset = setup.registry.find_preset(experiment)?;
    RunConfig::read(&preset.toml, Source::Preset(preset.name.clone()), &[])
}

/// Times `iterations` training iterations (after `warmup`) of `setup`'s preset `experiment`
/// with E = `episodes`.
pub fn bench_training(
    (experiment, setup): (&str, &Setup),
    backend: &str,
    device: &Device,
    episodes: usize,
    warmup: usize,
    iterations: usize,
) -> Result<BenchResult, TrainError> {
    burn_comm::bench::settle_allocator();
    let mut config = preset_of(setup, experiment)?;
    config.set_episodes_per_iteration(episodes);
    let mut trainer = build(vec![config.clone()], device, setup)?;
    for _ in 0..warmup {
        trainer.train_iteration();
    }
    burn_comm::flops::reset_matmul_flops();
    let start = Instant::now();
    for _ in 0..iterations {
        trainer.train_iteration();
    }
    let total = start.elapsed().as_secs_f64();
    let flops = burn_comm::flops::matmul_flops() as f64 / iterations as f64;
    let forward = if matches!(config.algorithm, Algorithm::Dial(_)) {
        let mut dial = Dial::build(vec![config], device, setup)?;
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
        flops_per_iteration: flops,
    })
}

/// One unit's forward + backward on `elements` values, timed on one backend.
#[derive(Clone, Debug, PartialEq)]
pub struct UnitBench {
    /// The unit.
    pub method: burn_comm::Method,
    /// The backend extension (fused kernels on wgpu, single-pass kernels on the CPU), ms.
    pub ms_extension: f64,
    /// The composite reference in plain tensor ops, ms.
    pub ms_reference: f64,
    /// The extension with the unit drawing its own noise (as PyTorch's ops do), ms.
    pub ms_sampling: f64,
}

/// Median forward + backward time of every unit at fixed noise on `[elements, 1]` inputs (or,
/// with `vocab = Some(K)`, the categorical units on `[elements / K, K]` logits), the extension
/// against the composite reference ([`burn_comm::bench::forward_backward`],
/// [`burn_comm::bench::forward_backward_categorical`]), and the extension drawing its noise.
pub fn bench_units(
    device: &Device,
    elements: usize,
    vocab: Option<usize>,
    reps: usize,
) -> Vec<UnitBench> {
    use burn::tensor::{Distribution, Tensor};
    use burn_comm::bench::{
        forward_backward, forward_backward_categorical, forward_backward_categorical_sampling,
        forward_backward_sampling, median_seconds, settle_allocator,
    };
    // Without it the first units pay the allocator's cold start (see `settle_allocator`).
    settle_allocator();
    use burn_comm::{DiscretizerConfig, Method, Mode};
    let device = device.clone().autodiff();
    device.seed(0);
    let k = vocab.unwrap_or(1).max(1);
    Method::ALL
        .into_iter()
        .map(|method| {
            let unit = DiscretizerConfig::new(method).init();
            let x: Tensor<2> =
                Tensor::random([elements / k, k], Distribution::Normal(0.0, 2.0), &device);
            let noise = match vocab {
                Some(_) => unit.sample_categorical_noise(&x, Mode::Train),
                None => unit.sample_noise(&x, Mode::Train),
            };
            let noise = noise.unwrap_or_else(|| x.zeros_like());
            let time = |reference| {
                median_seconds(reps, || {
                    std::hint::black_box(match vocab {
                        Some(_) => forward_backward_categorical(&unit, &x, &noise, reference),
                        None => forward_backward(&unit, &x, &noise, reference),
                    });
                }) * 1e3
            };
            let sampling = median_seconds(reps, || {
                std::hint::black_box(match vocab {
                    Some(_) => forward_backward_categorical_sampling(&unit, &x),
                    None => forward_backward_sampling(&unit, &x),
                });
            }) * 1e3;
            UnitBench {
                method,
                ms_extension: time(false),
                ms_reference: time(true),
                ms_sampling: sampling,
            }
        })
        .collect()
}

/// One population cell: P members trained as one computation against a single run of the
/// same configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct PopulationBench {
    /// The preset.
    pub experiment: String,
    /// The backend's name.
    pub backend: String,
    /// E, per member.
    pub episodes: usize,
    /// P.
    pub members: usize,
    /// Mean ms per training iteration of one single run.
    pub ms_single: f64,
    /// Mean ms per training iteration of the population (all P members).
    pub ms_population: f64,
    /// The population's matrix-product FLOPs per iteration (all members), counted as they ran
    /// ([`burn_comm::flops`]): P times the single run's.
    pub flops_population: f64,
}

impl PopulationBench {
    /// Member-iterations per second trained one run at a time.
    pub fn single_member_iterations_per_s(&self) -> f64 {
        1e3 / self.ms_single
    }

    /// Member-iterations per second in the population.
    pub fn population_member_iterations_per_s(&self) -> f64 {
        self.members as f64 * 1e3 / self.ms_population
    }

    /// The population's member-throughput over the single run's.
    pub fn speed_up(&self) -> f64 {
        self.population_member_iterations_per_s() / self.single_member_iterations_per_s()
    }

    /// The population's matrix-product GFLOP/s over its whole iteration.
    pub fn gflops_population(&self) -> f64 {
        self.flops_population / (self.ms_population * 1e6)
    }
}

/// Times `iterations` training iterations (after `warmup`) of a single run of `setup`'s preset
/// `experiment` at E = `episodes`, then of a population of `members` seeds (0..P) of it.
pub fn bench_population(
    (experiment, setup): (&str, &Setup),
    backend: &str,
    device: &Device,
    episodes: usize,
    members: usize,
    warmup: usize,
    iterations: usize,
) -> Result<PopulationBench, TrainError> {
    burn_comm::bench::settle_allocator();
    let mut config = preset_of(setup, experiment)?;
    config.set_episodes_per_iteration(episodes);
    let configs: Vec<RunConfig> = (0..members as u64)
        .map(|s| {
            let mut c = config.clone();
            c.seed = s;
            c
        })
        .collect();
    let mut population = build(configs, device, setup)?;
    let mut single = build(vec![config], device, setup)?;
    let time = |step: &mut dyn FnMut()| {
        for _ in 0..warmup {
            step();
        }
        let start = Instant::now();
        for _ in 0..iterations {
            step();
        }
        start.elapsed().as_secs_f64() * 1e3 / iterations as f64
    };
    let ms_single = time(&mut || {
        single.train_iteration();
    });
    burn_comm::flops::reset_matmul_flops();
    let ms_population = time(&mut || {
        population.train_iteration();
    });
    let flops_population =
        burn_comm::flops::matmul_flops() as f64 / (warmup + iterations).max(1) as f64;
    Ok(PopulationBench {
        experiment: experiment.to_string(),
        backend: backend.to_string(),
        episodes,
        members,
        ms_single,
        ms_population,
        flops_population,
    })
}
