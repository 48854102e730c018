//! The `burn-comm` command line with the switch riddle beside the paper's environments
//! (`riddle.rs`, written against the environment contract alone): `[env] kind =
//! "switch-riddle"`, `n_agents = N` (default 3), `bits = 1`. Every command works on it as on the
//! paper's:
//!
//! ```text
//! cargo run --release --example switch_riddle -- train --config my-riddle.toml --seeds 0-2
//! cargo run --release --example switch_riddle -- eval runs/my-riddle/seed-0
//! cargo run --release --example switch_riddle -- train --experiment switch-riddle-3 --seeds 0-9
//! ```

#[allow(dead_code)] // the episode accessors the tests and the oracle use
mod riddle;

fn main() -> std::process::ExitCode {
    burn_comm_train::cli::main_with(riddle::registry())
}
