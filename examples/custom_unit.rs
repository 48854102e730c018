//! A sixth discretization unit, defined here and trained by DIAL without editing burn-comm:
//! straight-through with a sigmoid-slope surrogate, forward H(x), backward σ'(x/τ)/τ. Its
//! seeds 0–2 train as one population (each member the run of its seed alone:
//! `Run::create_with_unit` trains one).
//!
//! ```text
//! cargo run --release --example custom_unit [-- RUN_DIR]
//! burn-comm report --runs RUN_DIR --out RUN_DIR/report   # shows the unit as SLOPE-STE
//! ```

use std::path::PathBuf;
use std::sync::Arc;

use burn::tensor::{Tensor, activation::sigmoid};
use burn_comm::{Mode, NoiseKind, Unit, UnitParams, reference};
use burn_comm_train::{RunConfig, Setup, run::Run};

#[derive(Debug)]
struct SlopeSte;

impl Unit for SlopeSte {
    fn name(&self) -> &str {
        "slope-ste"
    }

    // It takes no noise (a noisy unit names its kind here and reads it in forward_with_noise):
    // so a population can train it, each member's draws from its own stream.
    fn noise_kind(&self, _: Mode, _: &UnitParams) -> Option<NoiseKind> {
        Some(NoiseKind::None)
    }

    fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
        let hard = reference::heaviside(x.clone());
        match mode {
            Mode::Eval => hard,
            // hard forward, the gradient of σ(x/τ) backward (τ from the config, with its schedule)
            Mode::Train => {
                let soft = sigmoid(x / p.temperature);
                hard + (soft.clone() - soft.detach())
            }
        }
    }
}

fn main() -> Result<(), burn_comm_train::TrainError> {
    // As the CLI does: memory an iteration frees stays for the next (glibc; a no-op elsewhere).
    burn_comm_train::allocator::keep_freed_memory();
    let root = PathBuf::from(std::env::args().nth(1).unwrap_or("runs/custom-unit".into()));
    let mut config = RunConfig::preset("simple-matrix")?; // N = 3, M = 4, 2 bits
    config.iterations = 2000;
    let seeds = [0, 1, 2];
    let configs: Vec<RunConfig> = seeds
        .map(|seed| RunConfig {
            seed,
            ..config.clone()
        })
        .into();
    let dirs: Vec<PathBuf> = seeds.map(|s| root.join(format!("seed-{s}"))).into();
    let device = burn_comm::device::default_cpu_device().autodiff();
    let unit: Arc<dyn Unit> = Arc::new(SlopeSte);
    let mut run =
        Run::create_members(configs, &dirs, true, &device, &Setup::with_unit(Some(unit)))?;
    for (s, summary) in seeds
        .iter()
        .zip(run.train(None, |_, _| {})?.expect("to the end"))
    {
        println!(
            "{} on simple-matrix, seed {s}: final return {:.3} ± {:.3} (optimum 3)",
            summary.method, summary.final_return_mean, summary.final_return_std
        );
    }
    println!("run directories in {}", root.display());
    Ok(())
}
