//! The wgpu tier: training on the CubeCL wgpu backend, end to end.
//!
//! Runs under `--features wgpu` on whatever adapter wgpu finds — a GPU, or Mesa's lavapipe
//! software Vulkan in CI (`CUBECL_WGPU_DEFAULT_DEVICE=Cpu` pins it). Every test name starts with
//! `wgpu_`, so `cargo test … -- wgpu` selects the tier.
//!
//! The learning test, the longest, runs in a process of its own (`in_own_process!`), beside the
//! others, which take turns on the process's one RNG per backend (`rng_lock`).
#![cfg(feature = "wgpu")]

#[macro_use]
#[path = "common/own_process.rs"]
mod own_process;

mod common;
#[path = "host_reads.rs"]
#[allow(dead_code)]
mod host_reads;

use burn::tensor::Device;
use burn_comm::Method;
use burn_comm::device::BackendKind;
use burn_comm::device::rng_lock;
use burn_comm_train::RunConfig;
use burn_comm_train::algorithms::{build, build_one};
use burn_comm_train::dial::Dial;
use burn_comm_train::trainer::PopulationTrainer;

fn wgpu() -> Device {
    BackendKind::Wgpu.device().unwrap().autodiff()
}

#[test]
fn wgpu_dial_with_ste_tracks_a_flex_run_from_the_same_networks() {
    ste_tracks_a_flex_run("complex-matrix", 40);
}

#[test]
fn wgpu_dial_with_categorical_ste_tracks_a_flex_run_from_the_same_networks() {
    // One symbol of 256 per message: the CubeCL row kernels against the CPU ones in training.
    ste_tracks_a_flex_run("complex-matrix-symbols", 20);
}

/// STE draws no noise and the matrix game has no channel; exploration and episodes come from
/// host streams of (seed, iteration). Started from the same networks (the wgpu run's initial
/// checkpoint, loaded on flex), the two runs differ only by floating-point rounding.
fn ste_tracks_a_flex_run(preset: &str, iterations: usize) {
    let _turn = rng_lock();
    let mut config = RunConfig::preset(preset).unwrap();
    config.method = Method::Ste;
    config.seed = 3;
    let dir = common::tempdir("wgpu-start");
    let mut gpu = build_one(config.clone(), &wgpu()).unwrap();
    gpu.save(0, &dir).unwrap();
    let mut cpu = build_one(config, &Device::flex().autodiff()).unwrap();
    // Burn reads a checkpoint lazily, at the tensors' first use: the files stay until the end.
    cpu.load(&[&dir], 0).unwrap();
    let (mut on_gpu, mut on_cpu) = (Vec::new(), Vec::new());
    for it in 0..iterations {
        let (g, c) = (gpu.train_iteration()[0].loss, cpu.train_iteration()[0].loss);
        on_gpu.push(g);
        on_cpu.push(c);
        assert!(
            (c - g).abs() <= 1e-3 * c.abs().max(1e-2),
            "{preset}, iteration {it}: loss {g} on wgpu, {c} on flex\nflex {on_cpu:?}\nwgpu {on_gpu:?}"
        );
    }
    let (g, c) = (gpu.evaluate().remove(0), cpu.evaluate().remove(0));
    assert!(
        (g.team_mean - c.team_mean).abs() < 1e-6,
        "{preset}, greedy evaluation after {iterations} iterations: {} on wgpu, {} on flex",
        g.team_mean,
        c.team_mean
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn wgpu_dial_with_st_dru_learns_the_simple_matrix_game() {
    in_own_process!({
        // The CPU suite's threshold and budget (2.9 within 2 000 iterations; flex, seed 0: 1 200).
        // The networks are drawn by the wgpu device RNG, so the run is not the flex run's.
        let mut config = RunConfig::preset("simple-matrix").unwrap();
        config.method = Method::StDru;
        config.seed = 0;
        let mut dial = Dial::new(config, &wgpu()).unwrap();
        let mut evals = Vec::new();
        for it in 0..=2000 {
            if it % 100 == 0 {
                let r = dial.evaluate()[0].team_mean;
                evals.push(r);
                if r >= 2.9 {
                    return;
                }
            }
            if it < 2000 {
                dial.train_iteration();
            }
        }
        panic!("never reached 2.9 in 2000 iterations on wgpu: {evals:?}");
    });
}

#[test]
fn wgpu_iterations_read_from_the_device_only_per_step_and_for_statistics() {
    let _turn = rng_lock();
    let device = wgpu();
    for (experiment, train, eval) in host_reads::EXPECTED {
        assert_eq!(
            host_reads::reads_of(experiment, &device),
            (train, eval),
            "{experiment} on wgpu: (training, evaluation) host reads"
        );
    }
}

#[test]
fn wgpu_coma_dial_trains_on_speaker_listener() {
    let _turn = rng_lock();
    let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
    config.set_episodes_per_iteration(8);
    let mut trainer = build_one(config, &wgpu()).unwrap();
    for _ in 0..5 {
        let s = trainer.train_iteration()[0];
        assert!(s.loss.is_finite() && s.critic_loss.is_some_and(f32::is_finite));
    }
    assert!(trainer.evaluate()[0].team_mean.is_finite());
}

#[test]
fn wgpu_populations_of_dial_and_coma_dial_train() {
    // Functional: the members' noise and flips come from host streams (the CPU backends'),
    // uploaded, as a single run's do; a member's networks are drawn by the wgpu device RNG.
    let _turn = rng_lock();
    for preset in ["speaker-listener-dial", "speaker-listener-coma"] {
        let configs: Vec<RunConfig> = (0..2)
            .map(|s| {
                let mut c = RunConfig::preset(preset).unwrap();
                c.seed = s;
                c.eval_episodes = 4;
                c.set_episodes_per_iteration(4);
                c
            })
            .collect();
        let mut population = build(configs, &wgpu(), &Default::default()).unwrap();
        assert_eq!(population.evaluate().len(), 2);
        for _ in 0..3 {
            let stats = population.train_iteration();
            assert!(
                stats.iter().all(|s| s.loss.is_finite()),
                "{preset}: {stats:?}"
            );
        }
        assert!(
            population
                .evaluate()
                .iter()
                .all(|r| r.team_mean.is_finite())
        );
    }
}

#[test]
fn wgpu_the_cli_trains_writes_metrics_and_resumes() {
    let out = common::tempdir("wgpu-cli");
    let run = out.join("run");
    let run_s = run.to_str().unwrap();
    let args = [
        "train",
        "--experiment",
        "error-correction",
        "--method",
        "st-gs",
        "--device",
        "wgpu",
        "--iterations",
        "40",
        "--set",
        "eval_every=20",
        "--set",
        "checkpoint_every=20",
        "--quiet",
        "--out",
        run_s,
    ];
    let o = common::burn_comm(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    // Header + evaluations at 0, 20 and 40.
    assert_eq!(metrics.lines().count(), 4, "{metrics}");
    let o = common::burn_comm(&["eval", run_s, "--episodes", "10"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&out).ok();
}
