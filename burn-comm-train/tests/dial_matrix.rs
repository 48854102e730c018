//! DIAL learns the simple matrix game with every discretization method, with the same
//! hyperparameters for all (the defaults: Adam 1e-3, E = 64, ε = 0.05, σ_G = 2, τ = 1,
//! C-Net 64, A-Net 128×128), and a seed fixes the run.

use std::sync::Mutex;

use burn_comm::{DiscretizerConfig, Method};
use burn_comm_envs::matrix::MatrixConfig;
use burn_comm_train::dial::{Dial, DialConfig};

/// Burn's CPU RNG is process-global: runs in this binary take turns.
static RNG: Mutex<()> = Mutex::new(());

fn run(method: Method, seed: u64, iterations: usize) -> (Option<usize>, Vec<f32>) {
    let device = burn_comm::device::default_cpu_device().autodiff();
    let config =
        DialConfig::new(MatrixConfig::simple(), DiscretizerConfig::new(method)).with_seed(seed);
    let mut dial = Dial::new(config, &device).unwrap();
    let (mut first_hit, mut losses) = (None, Vec::new());
    for it in 0..=iterations {
        // The paper's protocol: 100 evaluation episodes every 100 training iterations.
        if it % 100 == 0 && first_hit.is_none() && dial.evaluate() >= 2.9 {
            first_hit = Some(it);
        }
        if it < iterations {
            losses.push(dial.train_iteration().loss);
        }
    }
    (first_hit, losses)
}

#[test]
fn every_method_learns_the_simple_matrix_game() {
    // Measured with seeds 0 and 1: the eval return first reaches 2.9 (of 3) after 300–1 400
    // iterations for every method; the budget is 2 000.
    let _turn = RNG.lock().unwrap_or_else(|p| p.into_inner());
    for method in Method::ALL {
        let (hit, _) = run(method, 0, 2000);
        assert!(
            hit.is_some(),
            "{method}: eval return never reached 2.9 in 2000 iterations"
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_run_and_another_seed_another() {
    let _turn = RNG.lock().unwrap_or_else(|p| p.into_inner());
    let (_, a) = run(Method::StDru, 7, 30);
    let (_, b) = run(Method::StDru, 7, 30);
    let (_, c) = run(Method::StDru, 8, 30);
    assert_eq!(a, b, "bitwise-equal losses for the same seed");
    assert_ne!(a, c);
}
