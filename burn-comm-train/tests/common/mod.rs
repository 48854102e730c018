//! Helpers shared by the integration tests: the `burn-comm` binary, temporary directories and a
//! user's unit. Each test binary uses a part of them.
#![allow(dead_code)]

mod slope_ste;
#[allow(unused_imports)] // not every test binary trains a user's unit
pub use slope_ste::SlopeSte;

use std::path::PathBuf;
use std::process::{Command, Output};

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
