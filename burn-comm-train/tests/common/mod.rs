//! Helpers shared by the integration tests: the `burn-comm` binary and temporary directories.
//! Each test binary uses a part of them.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

use burn::tensor::Tensor;
use burn_comm::{Mode, Unit, UnitParams, reference};

/// Runs the `burn-comm` binary built for these tests.
pub fn burn_comm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_burn-comm"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// A fresh, empty directory under the system's temp dir, unique to this process.
pub fn tempdir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("burn-comm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A user's unit: straight-through with a sigmoid-slope surrogate, forward H(x), backward
/// σ'(x/τ)/τ. It draws no noise and does not say so (`Unit::noise_kind` is `None`).
#[derive(Debug)]
pub struct SlopeSte;

impl Unit for SlopeSte {
    fn name(&self) -> &str {
        "slope-ste"
    }
    fn forward(&self, x: Tensor<2>, mode: Mode, p: &UnitParams) -> Tensor<2> {
        let hard = reference::heaviside(x.clone());
        match mode {
            Mode::Eval => hard,
            Mode::Train => {
                let soft = burn::tensor::activation::sigmoid(x / p.temperature);
                hard + (soft.clone() - soft.detach())
            }
        }
    }
}
