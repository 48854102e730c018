//! The sequence sender's training step for each estimator, for BENCHMARKS.md: a batch of 1 024
//! inputs of 20 features, a GRU sender (hidden 128, embeddings 16) of up to 4 symbols from 8
//! (symbol 0 ends a message), a GRU receiver (hidden 128) whose output after each symbol
//! reconstructs the input (squared error); the loss EGG's expectation over the stopping step for
//! the five units, and REINFORCE's surrogate on the loss read after the message's end (a mean
//! baseline, sender entropy 0.1) — then one Adam step on both. Rounds interleave the estimators;
//! each prints its median ms per step. The same step in PyTorch with EGG's wrappers:
//! `tools/egg_sequence_bench.py`.
//!
//! ```text
//! cargo run --release --example sequence_bench [-- ROUNDS [STEPS]]
//! ```

use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Tensor};
use burn_comm::reinforce::{Reinforce, ReinforceConfig, Terms};
use burn_comm::sequence::{
    SequenceReceiver, SequenceReceiverConfig, SequenceSender, SequenceSenderConfig, Symbolizer,
    expected_over_stopping, read_at_length, up_to_length,
};
use burn_comm::{Discretizer, DiscretizerConfig, Method, Mode};

const BATCH: usize = 1024;
const FEATURES: usize = 20;
const VOCAB: usize = 8;
const MAX_LEN: usize = 4;
const HIDDEN: usize = 128;
const EMBEDDING: usize = 16;

#[derive(Module, Debug)]
struct Game {
    sender: SequenceSender,
    receiver: SequenceReceiver,
}

/// A unit, or REINFORCE with its baselines.
enum Estimator {
    Unit(Discretizer),
    Reinforce(Box<Reinforce>),
}

fn game(device: &Device) -> Game {
    let sender = SequenceSenderConfig::new(FEATURES, VOCAB, MAX_LEN)
        .with_hidden_size(HIDDEN)
        .with_embedding_size(EMBEDDING)
        .init(device)
        .expect("a valid sender");
    let receiver = SequenceReceiverConfig::new(VOCAB, FEATURES)
        .with_hidden_size(HIDDEN)
        .with_embedding_size(EMBEDDING)
        .init(device)
        .expect("a valid receiver");
    Game { sender, receiver }
}

/// One training step's loss.
fn loss(game: &Game, x: &Tensor<2>, estimator: &mut Estimator) -> Tensor<1> {
    let symbolizer = match estimator {
        Estimator::Unit(unit) => Symbolizer::Unit(unit),
        Estimator::Reinforce(reinforce) => Symbolizer::Reinforce(reinforce),
    };
    let message = game.sender.forward(x.clone(), symbolizer, Mode::Train);
    let outputs = game.receiver.forward(message.one_hot.clone());
    let target = x.clone().reshape([BATCH, 1, FEATURES]);
    let per_step = (outputs - target)
        .powi_scalar(2)
        .mean_dim(2)
        .reshape([BATCH, MAX_LEN]);
    match estimator {
        Estimator::Unit(_) => {
            let end = message.one_hot.narrow(2, 0, 1).reshape([BATCH, MAX_LEN]);
            expected_over_stopping(per_step, end).mean()
        }
        Estimator::Reinforce(reinforce) => {
            let lengths = &message.lengths;
            let at_end = read_at_length(per_step.reshape([BATCH, MAX_LEN, 1]), lengths);
            let terms = Terms {
                loss: at_end.reshape([BATCH]),
                sender_log_prob: up_to_length(message.log_prob.expect("drawn"), lengths),
                sender_entropy: up_to_length(message.entropy.expect("drawn"), lengths),
                receiver: None,
                lengths: None,
            };
            reinforce.surrogate(terms)
        }
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let rounds: usize = args.next().map_or(5, |a| a.parse().expect("ROUNDS"));
    let steps: usize = args.next().map_or(20, |a| a.parse().expect("STEPS"));
    let device = burn_comm::device::default_cpu_device().autodiff();
    device.seed(0);
    let x = Tensor::<2>::random([BATCH, FEATURES], Distribution::Normal(0.0, 1.0), &device);
    let names = ["DRU", "STE", "GS", "ST-DRU", "ST-GS", "REINFORCE"];
    let mut runs: Vec<(Game, Estimator, _)> = (0..names.len())
        .map(|i| {
            let estimator = match Method::ALL.get(i) {
                Some(&method) => Estimator::Unit(DiscretizerConfig::new(method).init()),
                None => Estimator::Reinforce(Box::new(
                    (ReinforceConfig::new().with_sender_entropy_coeff(0.1).init())
                        .expect("valid coefficients"),
                )),
            };
            (game(&device), estimator, AdamConfig::new().init())
        })
        .collect();
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for round in 0..=rounds {
        for (i, (game, estimator, optim)) in runs.iter_mut().enumerate() {
            let start = Instant::now();
            for _ in 0..steps {
                let loss = loss(game, &x, estimator);
                let gradients = GradientsParams::from_grads(loss.backward(), &*game);
                *game = optim.step(1e-3, game.clone(), gradients);
            }
            // Round 0 warms up.
            if round > 0 {
                times[i].push(start.elapsed().as_secs_f64() * 1e3 / steps as f64);
            }
        }
    }
    println!("| estimator | burn-comm, ms per step (median of {rounds} rounds × {steps} steps) |");
    println!("|---|---|");
    for (name, mut t) in names.iter().zip(times) {
        t.sort_by(f64::total_cmp);
        println!("| {name} | {:.2} |", t[t.len() / 2]);
    }
}
