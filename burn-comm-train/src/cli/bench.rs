//! `burn-comm bench`: the training step's speed per experiment, backend, batch and population.

use crate::TrainError;

use super::common::*;

/// `bench --population`: every (backend, experiment, E, P) cell, single run vs population.
pub(super) fn bench_populations(plan: &BenchPlan<'_>) -> Result<(), TrainError> {
    if let Some(&p) = plan.population.iter().find(|&&p| p == 0) {
        return Err(TrainError::Value {
            field: "--population".into(),
            expected: "at least 1".into(),
            value: p.to_string(),
        });
    }
    say!(
        "training iterations, a single run vs a population of P seeds (train --seeds): ms per \
         iteration and member-iterations/s"
    );
    say!(
        "{:<24} {:<8} {:>5} {:>4} {:>10} {:>10} {:>12} {:>12} {:>9} {:>12}",
        "experiment",
        "backend",
        "E",
        "P",
        "single ms",
        "pop. ms",
        "single m-it/s",
        "pop. m-it/s",
        "speed-up",
        "pop. GFLOP/s"
    );
    for name in plan.devices {
        let dev = device(name)?;
        for exp in plan.experiments {
            for &e in plan.episodes {
                for &p in plan.population {
                    let r = crate::tools::bench::bench_population(
                        (exp, &plan.setup),
                        name,
                        &dev,
                        e,
                        p,
                        plan.warmup,
                        plan.iterations,
                    )?;
                    say!(
                        "{:<24} {:<8} {:>5} {:>4} {:>10.3} {:>10.3} {:>12.0} {:>12.0} {:>8.2}× {:>12.2}",
                        r.experiment,
                        r.backend,
                        r.episodes,
                        r.members,
                        r.ms_single,
                        r.ms_population,
                        r.single_member_iterations_per_s(),
                        r.population_member_iterations_per_s(),
                        r.speed_up(),
                        r.gflops_population()
                    );
                }
            }
        }
    }
    Ok(())
}

/// What `burn-comm bench` measures.
pub(super) struct BenchPlan<'a> {
    pub(super) experiments: &'a [String],
    /// The environments and presets the experiments are taken from.
    pub(super) setup: crate::members::Setup,
    pub(super) episodes: &'a [usize],
    pub(super) devices: &'a [String],
    pub(super) iterations: usize,
    pub(super) warmup: usize,
    pub(super) units: usize,
    pub(super) vocab: Option<usize>,
    pub(super) training: bool,
    pub(super) population: &'a [usize],
}

pub(super) fn bench(plan: BenchPlan<'_>) -> Result<(), TrainError> {
    check_plan(&plan)?;
    for name in plan.devices {
        let dev = device(name)?;
        if let Some(id) = adapter(&dev) {
            say!("{name}: {id}");
        }
    }
    if plan.units > 0 {
        bench_units(&plan)?;
    }
    if !plan.training {
        return Ok(());
    }
    if !plan.population.is_empty() {
        return bench_populations(&plan);
    }
    bench_training(&plan)
}

/// The plan's values, checked before anything runs.
fn check_plan(plan: &BenchPlan<'_>) -> Result<(), TrainError> {
    if plan.iterations == 0 {
        return Err(TrainError::Value {
            field: "--iterations".into(),
            expected: "at least 1".into(),
            value: "0".into(),
        });
    }
    if let Some(&e) = plan.episodes.iter().find(|&&e| e == 0) {
        return Err(TrainError::Value {
            field: "--episodes".into(),
            expected: "at least 1".into(),
            value: e.to_string(),
        });
    }
    if let Some(k) = plan.vocab.filter(|&k| k < 2 || plan.units < k) {
        return Err(TrainError::Value {
            field: "--vocab".into(),
            expected: "at least 2, with --units at least K".into(),
            value: k.to_string(),
        });
    }
    Ok(())
}

/// `--units N`: every unit's forward + backward, extension vs composite reference.
fn bench_units(plan: &BenchPlan<'_>) -> Result<(), TrainError> {
    let units = plan.units;
    let shape = match plan.vocab {
        Some(k) => format!("[{}, {k}] categorical logits", units / k),
        None => format!("[{units}, 1]"),
    };
    say!(
        "\nunits: forward + backward on {shape}, median ms (extension vs composite \
         reference at fixed noise; and the extension drawing its own noise)"
    );
    say!(
        "{:<8} {:<7} {:>12} {:>12} {:>9} {:>14}",
        "backend",
        "unit",
        "extension",
        "reference",
        "speed-up",
        "with sampling"
    );
    for name in plan.devices {
        let dev = device(name)?;
        let reps = (100_000_000 / units).clamp(5, 200);
        for u in crate::tools::bench::bench_units(&dev, units, plan.vocab, reps) {
            say!(
                "{:<8} {:<7} {:>12.3} {:>12.3} {:>8.1}× {:>14.3}",
                name,
                u.method.to_string(),
                u.ms_extension,
                u.ms_reference,
                u.ms_reference / u.ms_extension,
                u.ms_sampling
            );
        }
    }
    say!();
    Ok(())
}

/// The training step of every experiment × backend × E: ms per iteration and throughput.
fn bench_training(plan: &BenchPlan<'_>) -> Result<(), TrainError> {
    say!(
        "{:<32} {:<8} {:>6} {:>10} {:>12} {:>12} {:>12} {:>10} {:>8}",
        "experiment",
        "backend",
        "E",
        "ms/iter",
        "fwd-only ms",
        "episodes/s",
        "env-steps/s",
        "MFLOP/it",
        "GFLOP/s"
    );
    for name in plan.devices {
        let dev = device(name)?;
        for exp in plan.experiments {
            for &e in plan.episodes {
                let r = crate::tools::bench::bench_training(
                    (exp, &plan.setup),
                    name,
                    &dev,
                    e,
                    plan.warmup,
                    plan.iterations,
                )?;
                let fwd = if r.ms_forward.is_nan() {
                    "—".to_string()
                } else {
                    format!("{:.3}", r.ms_forward)
                };
                say!(
                    "{:<32} {:<8} {:>6} {:>10.3} {:>12} {:>12.0} {:>12.0} {:>10.1} {:>8.2}",
                    r.experiment,
                    r.backend,
                    r.episodes,
                    r.ms_per_iteration,
                    fwd,
                    r.episodes_per_s,
                    r.env_steps_per_s,
                    r.flops_per_iteration / 1e6,
                    r.gflops()
                );
            }
        }
    }
    Ok(())
}

/// The adapter behind a GPU device (its name and driver), where the backend reports one.
pub(super) fn adapter(device: &burn::tensor::Device) -> Option<String> {
    #[cfg(feature = "wgpu")]
    if !burn_comm::device::is_cpu(device) {
        return device.identity().map(|id| format!("{id:?}"));
    }
    let _ = device;
    None
}
