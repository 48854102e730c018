//! Run directories: a seed fixes `metrics.csv` on each CPU backend, and a run resumed from a
//! checkpoint writes the same rows as one that was never interrupted, and records the CPUs
//! that trained it through the crash.
//!
//! Each test runs in a process of its own (`in_own_process!`), so that they go side by
//! side instead of taking turns on the process's one CPU RNG (`rng_lock`).

#[macro_use]
#[path = "common/own_process.rs"]
mod own_process;

mod common;
use common::tempdir;

use std::path::Path;

use burn::tensor::Device;
use burn_comm::device::BackendKind;
use burn_comm_train::RunConfig;
use burn_comm_train::run::Run;

fn config(experiment: &str, seed: u64, iterations: usize) -> RunConfig {
    let mut c = RunConfig::preset(experiment).unwrap();
    c.seed = seed;
    c.iterations = iterations;
    c.eval_every = 10;
    c.eval_episodes = 8;
    c.checkpoint_every = 20;
    c.set_episodes_per_iteration(8);
    c
}

/// `metrics.csv` without the wall-time column (the only one that may differ).
fn metrics(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(2);
            f.join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn train(c: RunConfig, dir: &Path, device: &Device) -> String {
    let mut run = Run::create(c, dir, true, device).unwrap();
    run.train(None, |_, _| {}).unwrap().unwrap();
    metrics(dir)
}

fn devices() -> Vec<(BackendKind, Device)> {
    BackendKind::compiled()
        .into_iter()
        .filter(|b| *b != BackendKind::Wgpu)
        .map(|b| (b, b.device().unwrap().autodiff()))
        .collect()
}

#[test]
fn the_same_seed_gives_identical_metrics_on_each_cpu_backend() {
    in_own_process!({
        let tmp = tempdir("seeds");
        for (kind, device) in devices() {
            for experiment in [
                "error-correction",
                "speaker-listener-dial",
                "speaker-listener-coma",
            ] {
                let a = train(config(experiment, 3, 30), &tmp.join("a"), &device);
                let b = train(config(experiment, 3, 30), &tmp.join("b"), &device);
                let c = train(config(experiment, 4, 30), &tmp.join("c"), &device);
                assert_eq!(
                    a.lines().count(),
                    1 + 4,
                    "{kind} {experiment}: header + 4 evaluations"
                );
                assert_eq!(
                    a, b,
                    "{kind} {experiment}: same seed, bitwise-equal metrics"
                );
                assert_ne!(a, c, "{kind} {experiment}: another seed, other metrics");
            }
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

#[test]
fn a_resumed_run_writes_the_rows_of_an_uninterrupted_one() {
    in_own_process!({
        let tmp = tempdir("resume");
        let device = burn_comm::device::default_cpu_device().autodiff();
        for experiment in [
            "simple-matrix",
            "speaker-listener-dial",
            "speaker-listener-coma",
        ] {
            let whole = train(config(experiment, 5, 50), &tmp.join("whole"), &device);
            let dir = tmp.join("crashed");
            let mut run = Run::create(config(experiment, 5, 50), &dir, true, &device).unwrap();
            // Crash at iteration 30: rows up to 30 are written, the last checkpoint is at 20.
            assert!(run.train(Some(30), |_, _| {}).unwrap().is_none());
            drop(run);
            assert_eq!(metrics(&dir).lines().count(), 1 + 4);
            let mut resumed = Run::resume(&dir, &device).unwrap();
            assert_eq!(resumed.iteration(), 20);
            assert_eq!(
                metrics(&dir).lines().count(),
                1 + 3,
                "rows after the checkpoint dropped"
            );
            resumed.train(None, |_, _| {}).unwrap().unwrap();
            assert_eq!(
                metrics(&dir),
                whole,
                "{experiment}: resumed = uninterrupted"
            );
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

/// The JSON file at `path`.
#[cfg(feature = "flex")]
fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The `summary.json` of run `dir` and the `state.json` of its newest checkpoint.
#[cfg(feature = "flex")]
fn records(dir: &Path) -> (serde_json::Value, serde_json::Value) {
    let latest = std::fs::read_to_string(dir.join("checkpoints/latest")).unwrap();
    let state = dir
        .join("checkpoints")
        .join(latest.trim())
        .join("state.json");
    (read_json(&dir.join("summary.json")), read_json(&state))
}

/// Rewrites the JSON file at `path` through `edit`.
#[cfg(feature = "flex")]
fn edit_json(path: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let mut value = read_json(path);
    edit(&mut value);
    std::fs::write(path, value.to_string()).unwrap();
}

/// (On flex: the cache geometry is gemm's, which flex's matrix products use.)
#[cfg(feature = "flex")]
#[test]
fn a_run_crashed_on_one_cpu_and_resumed_on_another_records_both() {
    in_own_process!({
        let tmp = tempdir("resume-cpu");
        let device = burn_comm::device::default_cpu_device().autodiff();
        let simd = burn_comm::device::cpu_simd_level();
        let caches = burn_comm::device::cpu_caches().expect("flex reads gemm's caches");
        let machine = burn_comm::device::machine();
        let crash = |dir: &Path| {
            let mut run = Run::create(config("simple-matrix", 5, 50), dir, true, &device).unwrap();
            assert!(run.train(Some(30), |_, _| {}).unwrap().is_none());
        };
        let checkpoint_state = |dir: &Path| dir.join("checkpoints/iter-00000020/state.json");

        // Its checkpoint at 20 says what trained it; a crash leaves no summary.json.
        let dir = tmp.join("moved");
        crash(&dir);
        assert!(!dir.join("summary.json").exists());
        edit_json(&checkpoint_state(&dir), |state| {
            assert_eq!(state["trained_on"]["cpu_simd"], simd);
            assert_eq!(state["trained_on"]["cpu_caches"], caches.as_str());
            assert_eq!(state["trained_on"]["machine"], machine.as_str());
            // As if the first 20 iterations had run on another machine.
            state["trained_on"] = serde_json::json!({
                "cpu_simd": "elsewhere", "cpu_caches": "L1d 1 KiB", "machine": "a cluster node"
            });
        });
        let mut resumed = Run::resume(&dir, &device).unwrap();
        resumed.train(None, |_, _| {}).unwrap().unwrap();
        let (summary, last) = records(&dir);
        assert_eq!(summary["cpu_simd"], format!("elsewhere+{simd}"));
        assert_eq!(summary["cpu_caches"], format!("L1d 1 KiB+{caches}"));
        assert_eq!(summary["machine"], format!("a cluster node+{machine}"));
        assert_eq!(
            last["trained_on"],
            serde_json::json!({
                "cpu_simd": format!("elsewhere+{simd}"),
                "cpu_caches": format!("L1d 1 KiB+{caches}"),
                "machine": format!("a cluster node+{machine}"),
            }),
            "the final checkpoint carries it on"
        );

        // Resumed on the machine it crashed on: named once.
        let dir = tmp.join("stayed");
        crash(&dir);
        let mut resumed = Run::resume(&dir, &device).unwrap();
        resumed.train(None, |_, _| {}).unwrap().unwrap();
        let (summary, _) = records(&dir);
        assert_eq!(summary["cpu_simd"], simd);
        assert_eq!(summary["cpu_caches"], caches.as_str());
        assert_eq!(summary["machine"], machine.as_str());

        // A checkpoint written before the record: its iterations' machines are not known.
        let dir = tmp.join("older");
        crash(&dir);
        let written_before_the_record = |state: &mut serde_json::Value| {
            state.as_object_mut().unwrap().remove("trained_on");
        };
        edit_json(&checkpoint_state(&dir), written_before_the_record);
        let mut resumed = Run::resume(&dir, &device).unwrap();
        resumed.train(None, |_, _| {}).unwrap().unwrap();
        let (summary, _) = records(&dir);
        assert!(summary.get("cpu_simd").is_none(), "{summary}");
        assert!(summary.get("cpu_caches").is_none(), "{summary}");
        assert!(summary.get("machine").is_none(), "{summary}");

        // A finished run of that age, opened again: its summary.json names the machine that
        // trained it, the caches it did not record stay unknown.
        let dir = tmp.join("finished-older");
        let mut run = Run::create(config("simple-matrix", 5, 20), &dir, true, &device).unwrap();
        run.train(None, |_, _| {}).unwrap().unwrap();
        edit_json(&checkpoint_state(&dir), written_before_the_record);
        edit_json(&dir.join("summary.json"), |summary| {
            summary["cpu_simd"] = "elsewhere".into();
            summary.as_object_mut().unwrap().remove("cpu_caches");
        });
        let mut resumed = Run::resume(&dir, &device).unwrap();
        resumed.train(None, |_, _| {}).unwrap().unwrap();
        let (summary, _) = records(&dir);
        assert_eq!(summary["cpu_simd"], format!("elsewhere+{simd}"));
        assert!(summary.get("cpu_caches").is_none(), "{summary}");
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

#[test]
fn a_scheduled_noise_follows_its_schedule_through_a_resume() {
    in_own_process!({
        let tmp = tempdir("schedule");
        let device = burn_comm::device::default_cpu_device().autodiff();
        let scheduled = |seed| {
            let mut c = config("error-correction", seed, 50);
            c.unit.noise_std = toml::from_str::<toml::Table>(
                "s = { kind = \"linear\", start = 3.0, end = 1.0, iterations = 40 }",
            )
            .unwrap()["s"]
                .clone()
                .try_into()
                .unwrap();
            c.method = "st-dru".parse().unwrap();
            c
        };
        let whole = train(scheduled(6), &tmp.join("whole"), &device);
        let mut constant = config("error-correction", 6, 50);
        constant.method = "st-dru".parse().unwrap();
        let constant = train(constant, &tmp.join("constant"), &device);
        assert_ne!(whole, constant, "the schedule changes the run");
        // The logged σ_G: 3 at 0, 2.5 at 10, …, 1 from 40 on.
        let text = std::fs::read_to_string(tmp.join("whole/metrics.csv")).unwrap();
        let m = burn_comm_train::experiment::metrics::Metrics::parse(&text).unwrap();
        assert_eq!(
            m.values("unit_noise_std").unwrap(),
            [3.0, 2.5, 2.0, 1.5, 1.0, 1.0]
        );
        assert_eq!(m.values("unit_temperature").unwrap(), [1.0; 6]);
        let dir = tmp.join("crashed");
        let mut run = Run::create(scheduled(6), &dir, true, &device).unwrap();
        assert!(run.train(Some(30), |_, _| {}).unwrap().is_none());
        drop(run);
        let mut resumed = Run::resume(&dir, &device).unwrap();
        resumed.train(None, |_, _| {}).unwrap().unwrap();
        assert_eq!(
            metrics(&dir),
            whole,
            "resumed = uninterrupted, schedule included"
        );
        std::fs::remove_dir_all(tmp).unwrap();
    });
}

#[test]
fn coma_dial_rows_carry_the_diagnostics_and_dial_rows_leave_them_empty() {
    in_own_process!({
        use burn_comm_train::experiment::metrics::Metrics;
        let tmp = tempdir("diagnostics");
        let device = burn_comm::device::default_cpu_device().autodiff();
        for experiment in ["speaker-listener-coma", "simple-reference-coma"] {
            let dir = tmp.join(experiment);
            train(config(experiment, 2, 20), &dir, &device);
            let m = Metrics::read(&dir.join("metrics.csv")).unwrap();
            let col = |name: &str| m.values(name).unwrap();
            let (critic, early, late) = (
                col("train_critic_loss"),
                col("train_critic_loss_early"),
                col("train_critic_loss_late"),
            );
            for row in 1..m.rows.len() {
                // The whole loss is the step-weighted mean of its two halves.
                let (lo, hi) = (early[row].min(late[row]), early[row].max(late[row]));
                assert!(
                    lo > 0.0
                        && lo <= critic[row] * (1.0 + 1e-5)
                        && critic[row] <= hi * (1.0 + 1e-5),
                    "{experiment}, row {row}: {} not between {} and {}",
                    critic[row],
                    early[row],
                    late[row]
                );
            }
            let spread = col("train_q_spread");
            assert!(spread[0].is_nan(), "no training before the first row");
            for (row, s) in spread.iter().enumerate().skip(1) {
                // max − min over the actions: ≥ 0, and > 0 for a critic that is not constant.
                assert!(
                    s.is_finite() && *s > 0.0,
                    "{experiment}, row {row}: spread {s}"
                );
            }
            let entropy = col("eval_policy_entropy");
            let greedy = m.column("eval_greedy_actions").unwrap();
            for (row, fields) in m.rows.iter().enumerate() {
                assert!(
                    entropy[row] > 0.0 && entropy[row] <= 5f64.ln() + 1e-6,
                    "{experiment}: entropy {} of a policy over 5 actions",
                    entropy[row]
                );
                for role in fields[greedy].split('|') {
                    let fractions: Vec<f64> = role.split(';').map(|v| v.parse().unwrap()).collect();
                    assert_eq!(fractions.len(), 5, "{experiment}: {role}");
                    let total: f64 = fractions.iter().sum();
                    assert!((total - 1.0).abs() < 1e-5, "{experiment}: {role}");
                }
            }
        }
        let dir = tmp.join("dial");
        train(config("speaker-listener-dial", 2, 10), &dir, &device);
        let m = Metrics::read(&dir.join("metrics.csv")).unwrap();
        for name in [
            "train_critic_loss_early",
            "train_q_spread",
            "eval_policy_entropy",
            "eval_greedy_actions",
        ] {
            let c = m.column(name).unwrap();
            assert!(m.rows.iter().all(|r| r[c].is_empty()), "DIAL: {name} empty");
        }
        std::fs::remove_dir_all(tmp).unwrap();
    });
}
