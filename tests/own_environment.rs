//! A user's environment through the CLI of a registry that knows it (the corridor of
//! `examples/own_environment`): every command works on it as on the paper's; a kind no one
//! registered, a table its constructor refuses, a key it does not read, an environment that
//! breaks its contract and a run directory of an unregistered environment are each refused
//! with a message naming the problem, exit code 2, nothing written or touched.

#[path = "../examples/own_environment/corridor.rs"]
#[allow(dead_code)]
mod corridor;

use std::path::{Path, PathBuf};

use burn_comm_envs::{EnvRng, EnvSpec, Environment};
use burn_comm_train::TrainError;
use burn_comm_train::cli::run_with;
use burn_comm_train::experiment::registry::Registry;

/// A fresh, empty directory under the system's temp dir, unique to this process.
fn tempdir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("burn-comm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `burn-comm ARGS` with the corridor's registry.
fn corridor_cli(args: &[&str]) -> Result<(), TrainError> {
    let args = ["burn-comm"].iter().chain(args).map(|s| s.to_string());
    run_with(&corridor::registry(), args)
}

/// A short corridor run's flags.
const FAST: [&str; 9] = [
    "--iterations",
    "20",
    "--set",
    "eval_every=10",
    "--set",
    "checkpoint_every=10",
    "--set",
    "dial.episodes_per_iteration=8",
    "--quiet",
];

fn train(out: &Path, more: &[&str]) -> Result<(), TrainError> {
    let out = out.display().to_string();
    let mut args = vec!["train", "--experiment", "corridor-dial", "--out", &out];
    args.extend(FAST);
    args.extend(more);
    corridor_cli(&args)
}

#[test]
fn the_corridor_trains_evaluates_and_resumes_through_its_registrys_cli() {
    let tmp = tempdir("corridor-cli");
    corridor_cli(&["list"]).unwrap();
    let seeds = tmp.join("seeds");
    train(&seeds, &["--seeds", "0-1", "--stop-after", "10"]).unwrap();
    let config = std::fs::read_to_string(seeds.join("seed-1/config.toml")).unwrap();
    assert!(config.contains("kind = \"corridor\""), "{config}");
    corridor_cli(&["train", "--resume", &seeds.display().to_string(), "--quiet"]).unwrap();
    for seed in [0, 1] {
        let dir = seeds.join(format!("seed-{seed}"));
        assert!(dir.join("summary.json").is_file(), "seed {seed} finished");
        corridor_cli(&["eval", &dir.display().to_string(), "--episodes", "5"]).unwrap();
    }
    // The resumed member's returns are those of an uninterrupted run of its seed alone.
    let single = tmp.join("single");
    train(&single, &["--seed", "1"]).unwrap();
    let returns = |dir: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        text.lines()
            .map(|l| l.split(',').nth(3).unwrap().to_string())
            .collect()
    };
    assert_eq!(
        returns(&single).len(),
        1 + 3,
        "header, iterations 0, 10, 20"
    );
    assert_eq!(returns(&single), returns(&seeds.join("seed-1")));
    // reproduce plans the registry's preset (here its job lines).
    let jobs = tmp.join("jobs.txt");
    let grid = tmp.join("grid").display().to_string();
    let jobs_arg = jobs.display().to_string();
    corridor_cli(&[
        "reproduce",
        "--experiments",
        "corridor-dial",
        "--methods",
        "ste,st-dru",
        "--seeds",
        "2",
        "--budget",
        "quick",
        "--out",
        &grid,
        "--emit-jobs",
        &jobs_arg,
        "--allow-dirty",
    ])
    .unwrap();
    let lines = std::fs::read_to_string(&jobs).unwrap();
    assert_eq!(lines.lines().count(), 4, "{lines}");
    assert!(lines.contains("runs/corridor-dial/ste/seed-1"), "{lines}");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn an_unknown_kind_names_the_closest_registered_ones_and_writes_nothing() {
    let tmp = tempdir("corridor-kind");
    let out = tmp.join("run");
    let e = train(&out, &["--set", "env.kind=\"corridr\""]).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    let message = e.to_string();
    assert!(
        message.starts_with("env.kind: unknown environment `corridr` (did you mean `corridor`?)")
            && message.contains("registered: matrix, speaker-listener"),
        "{message}"
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_table_the_constructor_refuses_is_named_with_its_key_and_writes_nothing() {
    let tmp = tempdir("corridor-table");
    let out = tmp.join("run");
    let e = train(&out, &["--set", "env.cells=1"]).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert_eq!(
        e.to_string(),
        "environment `corridor`: env.cells must be at least 2, got 1 (from --set)"
    );
    let e = train(&out, &["--set", "env.cells=\"five\""]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "environment `corridor`: env.cells must be a whole number ≥ 0, got \"five\" (from --set)"
    );
    // A key the constructor does not read, in a file of one's own.
    let preset = corridor::registry()
        .find_preset("corridor-dial")
        .unwrap()
        .toml
        .clone();
    let file = tmp.join("mine.toml");
    let mine = preset.replace("cells = 5", "cells = 5\ncolour = 3");
    std::fs::write(&file, &mine).unwrap();
    let line = mine.lines().position(|l| l.starts_with("colour")).unwrap() + 1;
    let file = file.display().to_string();
    let out_arg = out.display().to_string();
    let e = corridor_cli(&["train", "--config", &file, "--out", &out_arg]).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "environment `corridor`: env.colour: unknown key for environment `corridor` (its \
             constructor reads: cells) (from {file}:{line}:10)"
        )
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_run_of_an_environment_this_binary_does_not_register_is_refused_untouched() {
    let tmp = tempdir("corridor-unregistered");
    let out = tmp.join("run");
    train(&out, &["--stop-after", "10"]).unwrap();
    let before = std::fs::read(out.join("metrics.csv")).unwrap();
    let dir = out.display().to_string();
    for args in [["eval", dir.as_str()], ["train", "--resume"]] {
        let mut args: Vec<&str> = args.to_vec();
        if args[0] == "train" {
            args.push(&dir);
        }
        let argv = ["burn-comm"].into_iter().chain(args).map(String::from);
        let e = burn_comm_train::cli::run(argv).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        assert!(
            e.to_string()
                .starts_with("env.kind: unknown environment `corridor`"),
            "{e}"
        );
    }
    assert_eq!(std::fs::read(out.join("metrics.csv")).unwrap(), before);
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The corridor with a link to an agent that does not exist.
#[derive(Clone)]
struct Broken(corridor::Corridor, EnvSpec);

impl Environment for Broken {
    fn spec(&self) -> &EnvSpec {
        &self.1
    }
    fn reset(&mut self, rng: &mut EnvRng) {
        self.0.reset(rng)
    }
    fn step(&mut self, actions: &[usize], rng: &mut EnvRng, rewards: &mut [f64]) {
        self.0.step(actions, rng, rewards)
    }
    fn observe(&self, agent: usize, out: &mut [f64]) {
        self.0.observe(agent, out)
    }
    fn t(&self) -> usize {
        self.0.t()
    }
}

#[test]
fn an_environment_that_breaks_its_contract_is_refused_naming_the_check() {
    let tmp = tempdir("corridor-broken");
    let registry = Registry::paper().env("corridor", |t| {
        let c = corridor::Corridor::from_table(t)?;
        let spec = c.spec().clone().with_link(0, 2, 3);
        Ok(Broken(c, spec))
    });
    let preset = corridor::registry()
        .find_preset("corridor-dial")
        .unwrap()
        .toml
        .clone();
    let file = tmp.join("broken.toml");
    std::fs::write(&file, preset).unwrap();
    let out = tmp.join("run");
    let args = [
        "burn-comm",
        "train",
        "--config",
        &file.display().to_string(),
        "--out",
    ]
    .map(String::from)
    .into_iter()
    .chain([out.display().to_string()]);
    let e = run_with(&registry, args).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert_eq!(
        e.to_string(),
        "environment `corridor` breaks the environment contract (burn_comm_envs::check_env): \
         spec: invalid link 0 → 2 (2 agents)"
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}
