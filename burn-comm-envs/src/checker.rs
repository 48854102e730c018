//! An environment checker, in the spirit of PettingZoo's `parallel_api_test` and Gymnasium's
//! `check_env`: run it on any [`Environment`] before training on it.

use crate::EnvSpec;
use crate::env::{Environment, ParallelEnv};
use crate::rng::EnvRng;

/// One recorded step: observations, rewards, truncations.
type Record = (Vec<Vec<f64>>, Vec<f64>, Vec<bool>);

/// Rolls out `episodes` seeded episodes with seeded random actions.
fn rollout<E: Environment>(env: &E, seed: u64, episodes: usize) -> Vec<Record> {
    let mut p = ParallelEnv::new(env.clone());
    let mut actions_rng = EnvRng::new(seed ^ 0x5eed);
    let counts = env.spec().action_counts.clone();
    let mut out = Vec::new();
    for e in 0..episodes {
        let obs = p.reset(if e == 0 { Some(seed) } else { None });
        out.push((obs, vec![], vec![]));
        for _ in 0..env.spec().episode_length {
            let actions: Vec<usize> = counts.iter().map(|&n| actions_rng.below(n)).collect();
            let r = p.step(&actions);
            out.push((r.observations, r.rewards, r.truncations));
        }
    }
    out
}

/// Checks the contract of an environment; returns every problem found, or `Ok(())`.
///
/// - the spec is consistent: one observation size, action count and bit count per agent,
///   links between existing agents, an episode length ≥ 1;
/// - every observation entry is written and finite, rewards are finite;
/// - the same seed gives identical rollouts, different seeds give different ones;
/// - truncation comes exactly at the episode length, for every agent, never before;
///   terminations are reported apart (and never set by these environments).
pub fn check_env<E: Environment>(env: &E) -> Result<(), Vec<String>> {
    let mut problems = spec_problems(env.spec());
    if !problems.is_empty() {
        return Err(problems);
    }
    let spec = env.spec();
    let n = spec.n_agents();

    // Every entry written and finite: observe into NaN-filled buffers.
    let mut p = ParallelEnv::new(env.clone());
    p.reset(Some(1));
    let check_obs = |env: &E, when: &str, problems: &mut Vec<String>| {
        for a in 0..n {
            let mut o = vec![f64::NAN; spec.obs_sizes[a]];
            env.observe(a, &mut o);
            if let Some(i) = o.iter().position(|v| !v.is_finite()) {
                problems.push(format!(
                    "{when}: agent {a} observation [{i}] is {} (unwritten or not finite)",
                    o[i]
                ));
            }
        }
    };
    check_obs(p.env(), "after reset", &mut problems);
    for t in 1..=spec.episode_length {
        let r = p.step(&vec![0; n]);
        check_obs(p.env(), &format!("step {t}"), &mut problems);
        if r.rewards.iter().any(|v| !v.is_finite()) {
            problems.push(format!("step {t}: reward not finite: {:?}", r.rewards));
        }
        let last = t == spec.episode_length;
        if r.truncations.iter().any(|&tr| tr != last) {
            problems.push(format!(
                "step {t}: truncations {:?} (expected all {last})",
                r.truncations
            ));
        }
        if r.terminations.iter().any(|&x| x) {
            problems.push(format!("step {t}: a termination was reported"));
        }
        if r.observations.len() != n || r.rewards.len() != n {
            problems.push(format!("step {t}: per-agent arrays have the wrong length"));
        }
    }

    let (a, b) = (rollout(env, 11, 3), rollout(env, 11, 3));
    if a != b {
        problems.push("the same seed gave different rollouts".into());
    }
    if rollout(env, 12, 3) == a {
        problems.push("different seeds gave identical rollouts".into());
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems)
    }
}

/// The spec's own consistency: one observation size, action count and bit count per agent,
/// links between existing agents, an episode length ≥ 1.
fn spec_problems(spec: &EnvSpec) -> Vec<String> {
    let mut problems = Vec::new();
    let n = spec.n_agents();
    if n == 0 {
        problems.push("no agents".to_string());
    }
    for (what, len) in [
        ("obs_sizes", spec.obs_sizes.len()),
        ("action_counts", spec.action_counts.len()),
        ("comm.bits", spec.comm.bits.len()),
    ] {
        if len != n {
            problems.push(format!("{what} has {len} entries for {n} agents"));
        }
    }
    if spec.action_counts.contains(&0) {
        problems.push("an agent has no action".into());
    }
    if spec.episode_length == 0 {
        problems.push("episode_length is 0".into());
    }
    for l in &spec.comm.links {
        if l.sender >= n || l.receiver >= n || l.sender == l.receiver {
            problems.push(format!("invalid link {} → {}", l.sender, l.receiver));
        }
    }
    problems
}
