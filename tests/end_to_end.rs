//! The workspace end to end, through the public APIs of its three crates: an environment of
//! burn-comm-envs, agents and a unit of burn-comm wired by hand as a user would, and a trainer of
//! burn-comm-train driven through its run directory.
//!
//! Each test runs in a process of its own (`in_own_process!`), so that they go side by
//! side instead of taking turns on the process's one CPU RNG (`rng_lock`).

#[macro_use]
#[path = "../burn-comm-train/tests/common/own_process.rs"]
mod own_process;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Int, Tensor, TensorData};
use burn_comm::{ANet, ANetConfig, CNet, CNetConfig, DiscretizerConfig, Method, Mode, reference};
use burn_comm_envs::matrix::MatrixConfig;
use burn_comm_envs::{Environment, VecEnv};
use burn_comm_train::RunConfig;
use burn_comm_train::run::Run;

const EPISODES: usize = 64;

/// One network of each kind, shared by the three agents (the paper's parameter sharing).
#[derive(Module, Debug)]
struct Nets {
    cnet: CNet,
    anet: ANet,
}

/// One round of the simple matrix game wired by hand: every agent's C-Net → ST-DRU with the
/// noise `noise` (or its composite reference) → the other agents' A-Nets, in the links' order
/// of the environment's `CommSpec`; the loss is DIAL's one-step (r − Q(o, m, u))² with greedy
/// actions. Returns the loss and the number of correct answers.
fn one_round(
    env: &mut VecEnv<burn_comm_envs::matrix::MatrixGame>,
    episode_seed: u64,
    nets: &Nets,
    noise: Option<&Tensor<2>>,
    composite: bool,
    device: &Device,
) -> (Tensor<1>, f32) {
    let spec = env.spec().clone();
    let (n, m, bits) = (spec.n_agents(), spec.obs_sizes[0], spec.comm.bits[0]);
    let obs = env.reset(Some(episode_seed)).to_vec();
    let x = Tensor::<2>::from_data(TensorData::new(obs, [EPISODES * n, m]), device);
    let logits = nets.cnet.forward(x.clone());
    let unit = DiscretizerConfig::new(Method::StDru).init();
    let noise = noise.cloned().unwrap_or_else(|| logits.zeros_like());
    let messages = if composite {
        reference::st_dru(logits, noise)
    } else {
        unit.forward_with_noise(logits, noise, Mode::Train)
    };
    // Row e·n + a is agent a of episode e; each receiver reads its senders in link order.
    let messages = messages.reshape([EPISODES, n, bits]);
    let heard: Vec<i64> = (0..n)
        .flat_map(|r| spec.comm.senders_of(r))
        .map(|s| s as i64)
        .collect();
    let heard = Tensor::<1, Int>::from_data(TensorData::new(heard, [n * (n - 1)]), device);
    let received = messages
        .select(1, heard)
        .reshape([EPISODES * n, (n - 1) * bits]);
    let q = nets.anet.forward(x, received);
    let values = q
        .clone()
        .detach()
        .into_data()
        .try_into_vec_as::<f32>()
        .unwrap();
    let actions: Vec<usize> = values.chunks(2).map(|v| usize::from(v[1] > v[0])).collect();
    let step = env.step(&actions);
    let correct = step.rewards.iter().sum::<f32>() / n as f32;
    let rewards = Tensor::<2>::from_data(
        TensorData::new(step.rewards.to_vec(), [EPISODES * n, 1]),
        device,
    );
    let taken: Vec<i64> = actions.iter().map(|&a| a as i64).collect();
    let taken = Tensor::<2, Int>::from_data(TensorData::new(taken, [EPISODES * n, 1]), device);
    let loss = (q.gather(1, taken) - rewards).powi_scalar(2).mean();
    (loss, correct)
}

fn networks(device: &Device) -> Nets {
    let game = MatrixConfig::simple().build().unwrap();
    let spec = game.spec();
    let (m, bits, n) = (spec.obs_sizes[0], spec.comm.bits[0], spec.n_agents());
    Nets {
        cnet: CNetConfig::new(m, bits).init(device),
        anet: ANetConfig::new(m, (n - 1) * bits, 2).init(device),
    }
}

fn flat_grads(cnet: &CNet, grads: &GradientsParams) -> Vec<f32> {
    use burn::module::{ModuleVisitor, Param};
    struct Grads<'a>(&'a GradientsParams, Vec<f32>);
    impl ModuleVisitor for Grads<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            if let Some(g) = self.0.get::<D>(p.id) {
                self.1
                    .extend(g.into_data().try_into_vec_as::<f32>().unwrap());
            }
        }
    }
    let mut v = Grads(grads, Vec::new());
    cnet.visit(&mut v);
    v.1
}

#[test]
fn the_receivers_loss_reaches_the_senders_c_net_as_the_composite_unit_says() {
    in_own_process!({
        let device = burn_comm::device::default_cpu_device().autodiff();
        device.seed(7);
        let nets = networks(&device);
        let game = MatrixConfig::simple().build().unwrap();
        let noise = Tensor::<2>::random(
            [EPISODES * 3, 2],
            burn::tensor::Distribution::Normal(0.0, 2.0),
            burn::tensor::TensorCreationOptions::new(device.clone()),
        );
        let mut grads = Vec::new();
        for composite in [false, true] {
            let mut env = VecEnv::new(game.clone(), EPISODES).unwrap();
            let (loss, _) = one_round(&mut env, 11, &nets, Some(&noise), composite, &device);
            let g = GradientsParams::from_grads(loss.backward(), &nets.cnet);
            grads.push(flat_grads(&nets.cnet, &g));
        }
        assert_eq!(
            grads[0].len(),
            4 * 64 + 64 + 64 * 2 + 2,
            "every C-Net parameter has a gradient"
        );
        assert!(
            grads[0].iter().any(|g| g.abs() > 1e-6),
            "the gradient is not zero"
        );
        for (i, (a, b)) in grads[0].iter().zip(&grads[1]).enumerate() {
            assert!(
                (a - b).abs() <= 1e-6 + 1e-4 * b.abs(),
                "parameter {i}: {a} vs {b}"
            );
        }
    });
}

#[test]
fn hand_wired_dial_learns_the_simple_matrix_game() {
    in_own_process!({
        // The same round as above, with fresh noise each iteration (the unit samples it) and Adam
        // on both networks: the paper's simple game (maximum 3; without communication 1.5 at best,
        // since an agent's own number says nothing about whether the others got the same).
        // Measured: 2.85 over rounds 1 400–1 499.
        let device = burn_comm::device::default_cpu_device().autodiff();
        device.seed(3);
        let mut nets = networks(&device);
        let mut optim = AdamConfig::new().init();
        let game = MatrixConfig::simple().build().unwrap();
        let mut env = VecEnv::new(game, EPISODES).unwrap();
        let mut last = Vec::new();
        for it in 0..1500u64 {
            let logits_noise = Tensor::<2>::random(
                [EPISODES * 3, 2],
                burn::tensor::Distribution::Normal(0.0, 2.0),
                burn::tensor::TensorCreationOptions::new(device.clone()),
            );
            let (loss, correct) =
                one_round(&mut env, it, &nets, Some(&logits_noise), false, &device);
            if it >= 1400 {
                last.push(correct / EPISODES as f32);
            }
            let grads = GradientsParams::from_grads(loss.backward(), &nets);
            nets = optim.step(1e-3, nets, grads);
        }
        let mean = last.iter().sum::<f32>() / last.len() as f32;
        assert!(
            mean > 2.5,
            "mean team reward per episode over the last 100 rounds: {mean}"
        );
    });
}

#[test]
fn a_trainer_run_from_a_users_own_config_is_logged_checkpointed_and_re_evaluated_exactly() {
    in_own_process!({
        let text = burn_comm_train::experiment::config::PRESETS
            .iter()
            .find(|p| p.0 == "simple-matrix")
            .unwrap()
            .2
            .replace(
                "experiment = \"simple-matrix\"",
                "experiment = \"my-matrix\"",
            );
        let sets = [
            "iterations=200".to_string(),
            "method=\"ste\"".to_string(),
            "eval_episodes=50".to_string(),
        ];
        let config = RunConfig::from_toml(&text, &sets, "my-matrix.toml").unwrap();
        let dir = std::env::temp_dir().join(format!("burn-comm-e2e-{}", std::process::id()));
        let device = burn_comm::device::default_cpu_device().autodiff();
        let mut run = Run::create(config, &dir, true, &device).unwrap();
        let summary = run.train(None, |_, _| {}).unwrap().unwrap().remove(0);
        let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        let last: Vec<&str> = metrics.lines().last().unwrap().split(',').collect();
        assert_eq!(
            metrics.lines().count(),
            1 + 3,
            "header + iterations 0, 100, 200"
        );
        assert_eq!((last[0], summary.experiment.as_str()), ("200", "my-matrix"));
        // The summary's final 10 % is the row at iteration 200 alone.
        assert_eq!(summary.final_evaluations, 1);
        assert_eq!(summary.final_return_mean, last[3].parse::<f64>().unwrap());
        // Re-opened from its checkpoint, the run evaluates to the logged row: the evaluation's
        // streams depend on (seed, iteration) only.
        let mut reopened = Run::open(&dir, &device).unwrap();
        let eval = reopened.evaluate().remove(0);
        assert_eq!(eval.team_mean.to_string(), last[3]);
        assert_eq!(eval.comm_amplitude.to_string(), last[6]);
        let _ = std::fs::remove_dir_all(&dir);
    });
}
