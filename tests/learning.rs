//! The paper's experiments are learned: DIAL learns the matrix experiments with every
//! discretization method, with the same hyperparameters for all (the presets: Adam 1e-3,
//! E = 64, ε = 0.05, σ_G = 2, τ = 1, C-Net 64, A-Net 128×128), under the paper's protocol (100
//! greedy episodes every 100 iterations); COMA-DIAL beats the no-communication level on speaker
//! listener.
//!
//! Each test runs in a process of its own (`in_own_process!`): Burn's CPU RNG is one
//! generator per process, so seeded runs in one process take turns on `rng_lock`; in their own
//! processes they run side by side, one per test thread.

#[macro_use]
#[path = "../burn-comm-train/tests/common/own_process.rs"]
mod own_process;
#[path = "../burn-comm-train/tests/common/slope_ste.rs"]
mod slope_ste;
use slope_ste::SlopeSte;

use std::sync::Arc;

use burn_comm::{Method, Unit};
use burn_comm_train::RunConfig;
use burn_comm_train::dial::Dial;
use burn_comm_train::trainer::PopulationTrainer;

/// The first evaluated iteration (every 100) whose team return reaches `threshold`.
fn iterations_to(
    experiment: &str,
    method: Method,
    seed: u64,
    budget: usize,
    threshold: f32,
) -> Option<usize> {
    iterations_to_with(experiment, &[], method, seed, budget, threshold, None)
}

/// [`iterations_to`] with `--set` overrides and a user's own unit.
fn iterations_to_with(
    experiment: &str,
    sets: &[&str],
    method: Method,
    seed: u64,
    budget: usize,
    threshold: f32,
    unit: Option<Arc<dyn Unit>>,
) -> Option<usize> {
    let text = RunConfig::preset(experiment).unwrap().to_toml();
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let mut config = RunConfig::from_toml(&text, &sets, experiment).unwrap();
    config.method = method;
    config.seed = seed;
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut dial = match unit {
        Some(unit) => Dial::with_unit(config, unit, &device).unwrap(),
        None => Dial::new(config, &device).unwrap(),
    };
    for it in 0..=budget {
        if it % 100 == 0 && dial.evaluate()[0].team_mean >= threshold {
            return Some(it);
        }
        if it < budget {
            dial.train_iteration();
        }
    }
    None
}

#[test]
fn every_method_learns_the_simple_matrix_game() {
    in_own_process!({
        // Measured (seed 0): 2.9 of 3 first reached at 600 (STE) to 1 200 (ST-DRU) iterations;
        // the budget is 2 000.
        for method in Method::ALL {
            let hit = iterations_to("simple-matrix", method, 0, 2000, 2.9);
            assert!(
                hit.is_some(),
                "{method}: eval return never reached 2.9 in 2000 iterations"
            );
        }
    });
}

#[test]
fn every_method_learns_the_simple_matrix_game_with_one_symbol_of_four() {
    in_own_process!({
        // Categorical messages: one symbol from a vocabulary of K = 4 (a one-hot) instead of 2
        // bits, everything else the preset. Measured (seed 0): 2.9 of 3 first reached at 700 (DRU)
        // to 1 600 (STE, ST-DRU) iterations; the budget is 2 000.
        let sets = ["env.bits=0", "env.vocab_size=4"];
        for method in Method::ALL {
            let hit = iterations_to_with("simple-matrix", &sets, method, 0, 2000, 2.9, None);
            eprintln!("{method}: 2.9 first reached at {hit:?}");
            assert!(
                hit.is_some(),
                "{method}: eval return never reached 2.9 in 2000 iterations with symbols"
            );
        }
    });
}

#[test]
fn dial_learns_the_simple_matrix_game_with_a_users_own_unit() {
    in_own_process!({
        // Measured (seed 0): 2.9 of 3 first reached at 700 iterations; the budget is 2 000.
        let unit: Arc<dyn Unit> = Arc::new(SlopeSte);
        let hit = iterations_to_with("simple-matrix", &[], Method::Ste, 0, 2000, 2.9, Some(unit));
        eprintln!("slope-ste: 2.9 first reached at {hit:?}");
        assert!(
            hit.is_some(),
            "slope-ste never reached 2.9 in 2000 iterations"
        );
    });
}

#[test]
fn st_dru_learns_error_correction_through_the_bit_flip_channel() {
    in_own_process!({
        // Measured: 9.5 of 10 first reached at 800 iterations (seed 1: 900); the budget is 3 000.
        let hit = iterations_to("error-correction", Method::StDru, 0, 3000, 9.5);
        assert!(hit.is_some(), "ST-DRU never reached 9.5 in 3000 iterations");
    });
}

#[test]
fn coma_dial_beats_the_no_communication_level_on_speaker_listener() {
    in_own_process!({
        // No communication (go to the landmarks' centroid) gives −15.3 on mpe2 1.1.1. Measured
        // (release grid, preset speaker-listener-coma, seed 1): the mean of 5 consecutive
        // evaluations (10 episodes each, every 50 iterations) first reaches −13 at 650 iterations
        // for ST-DRU (every method: 650–1 700); the budget is 1 200.
        use burn_comm_train::coma_dial::ComaDial;
        let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
        config.method = Method::StDru;
        config.seed = 1;
        let device = burn_comm::device::default_cpu_device().autodiff();
        let mut coma = ComaDial::new(config, &device).unwrap();
        let mut evals = Vec::new();
        let mut best = f32::NEG_INFINITY;
        for it in 0..=1200 {
            if it % 50 == 0 {
                evals.push(coma.evaluate()[0].team_mean);
                if evals.len() >= 5 {
                    let last5 = evals[evals.len() - 5..].iter().sum::<f32>() / 5.0;
                    best = best.max(last5);
                    if last5 >= -13.0 {
                        return;
                    }
                }
            }
            if it < 1200 {
                coma.train_iteration();
            }
        }
        panic!("the 5-evaluation mean never reached −13 in 1200 iterations (best {best})");
    });
}
