//! Env-steps per second of the batched environments (one env-step = one episode advanced one
//! step), random actions drawn outside the timed region, resets included at episode ends.
//!
//! ```text
//! cargo bench -p burn-comm-envs --bench envs
//! ```

use std::hint::black_box;
use std::time::Instant;

use burn_comm_envs::mpe::{MpeEnv, SpeakerListener};
use burn_comm_envs::{EnvRng, Environment, VecEnv, matrix::MatrixConfig};

fn bench<E: Environment>(name: &str, env: E, episodes: usize) {
    let mut batch = VecEnv::new(env, episodes).expect("at least one episode");
    let spec = batch.spec().clone();
    let n = spec.n_agents();
    let mut rng = EnvRng::new(1);
    // A pool of random action vectors, reused cyclically (no RNG inside the timed loop).
    let pool: Vec<Vec<usize>> = (0..16)
        .map(|_| {
            (0..episodes * n)
                .map(|i| rng.below(spec.action_counts[i % n]))
                .collect()
        })
        .collect();
    batch.reset(Some(0));
    let target_steps = (2_000_000 / episodes).clamp(200, 200_000);
    let start = Instant::now();
    let mut t = 0;
    for s in 0..target_steps {
        black_box(batch.step(&pool[s % pool.len()]).rewards[0]);
        t += 1;
        if t == spec.episode_length {
            batch.reset(None);
            t = 0;
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let env_steps = (target_steps * episodes) as f64;
    println!(
        "| {name} | {episodes} | {:.3e} | {:.1} ns |",
        env_steps / secs,
        secs / env_steps * 1e9
    );
}

fn main() {
    println!("| environment | E | env-steps/s | per env-step |");
    println!("|---|---|---|---|");
    for e in [1, 32, 1024] {
        bench(
            "matrix (complex: N = 5, M = 256)",
            MatrixConfig::complex().build().unwrap(),
            e,
        );
    }
    for e in [1, 32, 1024] {
        bench(
            "speaker listener",
            MpeEnv::new(SpeakerListener::default()),
            e,
        );
    }
}
