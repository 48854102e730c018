//! An environment checker, in the spirit of PettingZoo's `parallel_api_test` and
//! `parallel_seed_test` and Gymnasium's `check_env`: run it on any [`Environment`] before
//! training on it (the trainers run it on every environment they are built on).

use crate::EnvSpec;
use crate::env::{Environment, ParallelEnv};
use crate::rng::EnvRng;

/// Episodes each rollout of the seed checks plays, each to its end.
const SEED_EPISODES: usize = 4;

/// Everything one step shows of an episode: observations, rewards, terminations,
/// truncations, available actions, links and the global state.
#[derive(Debug, PartialEq)]
struct Record {
    observations: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    available: Vec<Vec<bool>>,
    links: Vec<bool>,
    state: Vec<f64>,
}

/// What `env` shows now, after `step` (None after a reset).
fn record(p: &ParallelEnv<impl Environment>, step: Option<crate::StepResult>) -> Record {
    let spec = p.spec();
    let (observations, rewards, terminations, truncations) = match step {
        Some(r) => (r.observations, r.rewards, r.terminations, r.truncations),
        None => (observations(p.env()), vec![], vec![], vec![]),
    };
    Record {
        observations,
        rewards,
        terminations,
        truncations,
        available: (0..spec.n_agents())
            .map(|a| p.available_actions(a))
            .collect(),
        links: (0..spec.comm.links.len())
            .map(|l| p.env().hears(l))
            .collect(),
        state: p.state(),
    }
}

fn observations(env: &impl Environment) -> Vec<Vec<f64>> {
    let spec = env.spec();
    (0..spec.n_agents())
        .map(|a| {
            let mut o = vec![0.0; spec.obs_sizes[a]];
            env.observe(a, &mut o);
            o
        })
        .collect()
}

/// A uniformly random available action per agent.
fn random_actions(p: &ParallelEnv<impl Environment>, rng: &mut EnvRng) -> Vec<usize> {
    (0..p.spec().n_agents())
        .map(|a| {
            let available: Vec<usize> = (p.available_actions(a).iter().enumerate())
                .filter_map(|(u, &ok)| ok.then_some(u))
                .collect();
            available
                .get(rng.below(available.len().max(1)))
                .copied()
                .unwrap_or(0)
        })
        .collect()
}

/// `episodes` seeded episodes, each to its end, with seeded random available actions.
fn rollout<E: Environment>(env: &E, seed: u64, episodes: usize) -> Vec<Record> {
    let mut p = ParallelEnv::new(env.clone());
    let mut actions_rng = EnvRng::new(seed ^ 0x5eed);
    let mut out = Vec::new();
    for e in 0..episodes {
        p.reset(if e == 0 { Some(seed) } else { None });
        out.push(record(&p, None));
        while !(p.env().terminated() || p.env().truncated()) {
            let actions = random_actions(&p, &mut actions_rng);
            let r = p.step(&actions);
            out.push(record(&p, Some(r)));
        }
    }
    out
}

/// Checks the contract of an environment; returns every problem found, each starting with the
/// check that found it, or `Ok(())`.
///
/// - `spec`: one observation size, action count and bit count per agent, at least one
///   action, an episode length ≥ 1, links between existing agents from an agent that sends
///   bits (from an agent to itself only with next-step delivery), senders alike in bits where
///   a receiver sums its links ([`crate::Inbox::Summed`]); role groups ([`Environment::role_groups`]) numbered in order, their agents
///   alike (observation size, bits, actions, incoming links);
/// - `after reset` / `step t`: every observation entry and every entry of the global state
///   written and finite, rewards finite, at least one action available to every agent, one-hot
///   observations where the environment says so; the step count t one more per step;
///   truncation exactly at the episode length unless the episode terminated before, and never
///   a termination right after a reset (played with random available actions, to the end of
///   each episode and no step past it);
/// - `sizes`: the spec, the state size and the role groups the same during an episode as
///   before it;
/// - `seed`: the same seed gives identical rollouts over several whole episodes (every
///   observation, reward, termination, truncation, available action, link and state), and
///   different seeds give different ones.
pub fn check_env<E: Environment>(env: &E) -> Result<(), Vec<String>> {
    let mut problems = spec_problems(env);
    if !problems.is_empty() {
        return Err(problems);
    }
    let before = (env.spec().clone(), env.state_size(), env.role_groups());
    let mut p = ParallelEnv::new(env.clone());
    p.reset(Some(1));
    shown_problems(&p, "after reset", &mut problems);
    if p.env().terminated() {
        problems.push("after reset: the episode is terminated before its first step".into());
    }
    let mut rng = EnvRng::new(2);
    let length = env.spec().episode_length;
    for t in 1..=length {
        if p.env().terminated() || p.env().truncated() {
            break;
        }
        let r = p.step(&random_actions(&p, &mut rng));
        let when = format!("step {t}");
        shown_problems(&p, &when, &mut problems);
        if p.env().t() != t {
            problems.push(format!("{when}: t() is {} (expected {t})", p.env().t()));
        }
        if r.rewards.iter().any(|v| !v.is_finite()) {
            problems.push(format!("{when}: reward not finite: {:?}", r.rewards));
        }
        let expected = t == length;
        if r.truncations.iter().any(|&tr| tr != expected) {
            problems.push(format!(
                "{when}: truncations {:?} (expected all {expected})",
                r.truncations
            ));
        }
        if r.observations.len() != env.spec().n_agents() || r.rewards.len() != r.terminations.len()
        {
            problems.push(format!("{when}: per-agent arrays have the wrong length"));
        }
        let now = (
            p.spec().clone(),
            p.env().state_size(),
            p.env().role_groups(),
        );
        if now != before {
            problems.push(format!(
                "sizes: at {when} the spec, state size or role groups changed"
            ));
        }
    }
    let (a, b) = (
        rollout(env, 11, SEED_EPISODES),
        rollout(env, 11, SEED_EPISODES),
    );
    if a != b {
        let at = a
            .iter()
            .zip(&b)
            .position(|(x, y)| x != y)
            .unwrap_or(a.len());
        problems.push(format!(
            "seed: the same seed gave different rollouts (first at record {at} of \
             {SEED_EPISODES} episodes)"
        ));
    }
    if rollout(env, 12, SEED_EPISODES) == a {
        problems.push("seed: different seeds gave identical rollouts".into());
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems)
    }
}

/// What an episode shows now that breaks the contract: unwritten or non-finite observation
/// and state entries (read into NaN-filled buffers), no available action, an observation that
/// is not one-hot where the environment says they are.
fn shown_problems(p: &ParallelEnv<impl Environment>, when: &str, problems: &mut Vec<String>) {
    let (env, spec) = (p.env(), p.spec());
    for a in 0..spec.n_agents() {
        let mut o = vec![f64::NAN; spec.obs_sizes[a]];
        env.observe(a, &mut o);
        if let Some(i) = o.iter().position(|v| !v.is_finite()) {
            problems.push(format!(
                "{when}: agent {a} observation [{i}] is {} (unwritten or not finite)",
                o[i]
            ));
        } else if env.one_hot_observations()
            && (o.iter().filter(|&&v| v == 1.0).count() != 1
                || o.iter().any(|&v| v != 0.0 && v != 1.0))
        {
            problems.push(format!(
                "{when}: agent {a} observation {o:?} is not one-hot (one_hot_observations)"
            ));
        }
        if !p.available_actions(a).contains(&true) {
            problems.push(format!("{when}: agent {a} has no available action"));
        }
    }
    let mut s = vec![f64::NAN; env.state_size()];
    env.state(&mut s);
    if let Some(i) = s.iter().position(|v| !v.is_finite()) {
        problems.push(format!(
            "{when}: state [{i}] is {} (unwritten or not finite)",
            s[i]
        ));
    }
}

/// The spec's own consistency and the role groups': see [`check_env`].
fn spec_problems(env: &impl Environment) -> Vec<String> {
    let spec: &EnvSpec = env.spec();
    let mut problems = Vec::new();
    let n = spec.n_agents();
    let mut bad = |what: String| problems.push(format!("spec: {what}"));
    if n == 0 {
        bad("no agents".to_string());
    }
    for (what, len) in [
        ("obs_sizes", spec.obs_sizes.len()),
        ("action_counts", spec.action_counts.len()),
        ("comm.bits", spec.comm.bits.len()),
    ] {
        if len != n {
            bad(format!("{what} has {len} entries for {n} agents"));
        }
    }
    if spec.action_counts.contains(&0) {
        bad("an agent has no action".into());
    }
    if spec.episode_length == 0 {
        bad("episode_length is 0".into());
    }
    for l in &spec.comm.links {
        if l.sender >= n || l.receiver >= n {
            bad(format!(
                "invalid link {} → {} ({n} agents)",
                l.sender, l.receiver
            ));
        } else if l.sender == l.receiver && spec.comm.delivery == crate::Delivery::SameRound {
            bad(format!(
                "link {} → {}: an agent hears itself only at the next step (comm.delivery is \
                 SameRound)",
                l.sender, l.receiver
            ));
        } else if spec.comm.bits.get(l.sender) == Some(&0) {
            bad(format!(
                "link {} → {}: agent {} sends no bits (comm.bits)",
                l.sender, l.receiver, l.sender
            ));
        }
    }
    if spec.comm.inbox == crate::Inbox::Summed && problems.is_empty() {
        for receiver in 0..n {
            let widths: std::collections::BTreeSet<usize> = (spec.comm.senders_of(receiver))
                .iter()
                .map(|&s| spec.comm.bits[s])
                .collect();
            if widths.len() > 1 {
                problems.push(format!(
                    "spec: agent {receiver} sums its incoming links (comm.inbox is Summed) from \
                     senders of {widths:?} bits: they must send alike"
                ));
            }
        }
    }
    if let Some(groups) = env.role_groups()
        && problems.is_empty()
    {
        problems.extend(group_problems(spec, &groups));
    }
    problems
}

/// Role groups that break the contract: see [`check_env`].
fn group_problems(spec: &EnvSpec, groups: &[usize]) -> Vec<String> {
    let n = spec.n_agents();
    if groups.len() != n {
        return vec![format!(
            "spec: role_groups has {} entries for {n} agents",
            groups.len()
        )];
    }
    let mut problems = Vec::new();
    let mut next = 0;
    for (a, &g) in groups.iter().enumerate() {
        if g > next {
            problems.push(format!(
                "spec: role_groups {groups:?}: agent {a}'s group {g} before group {next} \
                 (groups are numbered 0, 1, … in the order of their first agent)"
            ));
            return problems;
        }
        next = next.max(g + 1);
    }
    let key = |a: usize| {
        (
            spec.obs_sizes[a],
            spec.comm.bits[a],
            spec.action_counts[a],
            spec.comm.senders_of(a).len(),
        )
    };
    for a in 0..n {
        let first = groups.iter().position(|&g| g == groups[a]).unwrap_or(a);
        if key(a) != key(first) {
            problems.push(format!(
                "spec: role_groups: agents {first} and {a} share group {} but differ in \
                 (observation size, bits, actions, incoming links): {:?} vs {:?}",
                groups[a],
                key(first),
                key(a)
            ));
        }
    }
    problems
}
