//! Quick DIAL run on a matrix game, printing the evaluation curve:
//! `cargo run --release -p burn-comm-train --example dial_matrix -- simple st-dru 2000 0`
//! (game: simple | complex | error-correction; method; iterations; seed; optional `shared`:
//! one corrupted copy for all receivers instead of one per receiver).

use burn_comm::{BitFlipChannelConfig, DiscretizerConfig, Method};
use burn_comm_envs::matrix::MatrixConfig;
use burn_comm_train::dial::{Dial, DialConfig};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let game = args.first().map_or("simple", String::as_str);
    let method: Method = args
        .get(1)
        .map_or("st-dru", String::as_str)
        .parse()
        .unwrap_or_else(|e| {
            eprintln!("error: {e}");
            std::process::exit(2)
        });
    let iters: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let (env, channel) = match game {
        "simple" => (MatrixConfig::simple(), None),
        "complex" => (MatrixConfig::complex(), None),
        "error-correction" => {
            let shared = args.get(4).is_some_and(|a| a == "shared");
            let channel = BitFlipChannelConfig::new().with_per_receiver(!shared);
            (MatrixConfig::error_correction(), Some(channel))
        }
        other => {
            eprintln!("error: unknown game `{other}` (simple, complex, error-correction)");
            std::process::exit(2)
        }
    };
    let config = DialConfig::new(env, DiscretizerConfig::new(method))
        .with_channel(channel)
        .with_seed(seed);
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut dial = Dial::new(config, &device).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(2)
    });
    let t0 = std::time::Instant::now();
    for it in 0..=iters {
        if it % 100 == 0 {
            println!(
                "it {it:>6}  eval {:.3}  ({:.1} s)",
                dial.evaluate(),
                t0.elapsed().as_secs_f64()
            );
        }
        if it < iters {
            dial.train_iteration();
        }
    }
}
