//! A sixth discretization unit, defined here and trained by DIAL without editing burn-comm:
//! straight-through with a sigmoid-slope surrogate, forward H(x), backward σ'(x/τ)/τ.
//!
//! ```text
//! cargo run --release --example custom_unit [-- RUN_DIR]
//! burn-comm report --runs RUN_DIR --out RUN_DIR/report   # shows the unit as SLOPE-STE
//! ```

use std::sync::Arc;

use burn::tensor::{Tensor, activation::sigmoid};
use burn_comm::{Mode, Unit, UnitParams, reference};
use burn_comm_train::{RunConfig, experiment::run::Run};

#[derive(Debug)]
struct SlopeSte;

impl Unit for SlopeSte {
    fn name(&self) -> &str {
        "slope-ste"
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
    let dir = std::env::args().nth(1).unwrap_or("runs/custom-unit".into());
    let mut config = RunConfig::preset("simple-matrix")?; // N = 3, M = 4, 2 bits
    config.iterations = 2000;
    let device = burn_comm::device::default_cpu_device().autodiff();
    let unit: Arc<dyn Unit> = Arc::new(SlopeSte);
    let mut run = Run::create_with_unit(config, dir.as_ref(), true, &device, Some(unit))?;
    let summary = run.train(None, |_| {})?.expect("trained to the end");
    println!(
        "{} on simple-matrix: final return {:.3} ± {:.3} (optimum 3), in {dir}",
        summary.method, summary.final_return_mean, summary.final_return_std
    );
    Ok(())
}
