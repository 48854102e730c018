//! The `burn-comm` command line with one environment more: the corridor of
//! `own_environment/corridor.rs` beside the paper's, and its preset `corridor-dial`. Every
//! command works on it as on the paper's:
//!
//! ```text
//! cargo run --release --example corridor_cli -- list
//! cargo run --release --example corridor_cli -- train --experiment corridor-dial --seeds 0-2
//! cargo run --release --example corridor_cli -- train --experiment corridor-dial --set env.cells=7 --set env.bits=3
//! cargo run --release --example corridor_cli -- eval runs/corridor-dial-st-dru/seed-0
//! cargo run --release --example corridor_cli -- reproduce --experiments corridor-dial --seeds 3 --out corridor-grid
//! ```

#[path = "own_environment/corridor.rs"]
#[allow(dead_code)] // the training example's no-communication level
mod corridor;

fn main() -> std::process::ExitCode {
    burn_comm_train::cli::main_with(corridor::registry())
}
