//! A user's own networks (`NetFactory`): a deeper C-Net of tanh layers, trained by DIAL and by
//! COMA-DIAL, as a single run and as a member of a population of three, each member the run of
//! its seed alone; into run directories that record the networks' name, resume with the same
//! factory, and are refused (exit 2, untouched) by a binary that does not build them.

mod common;
use common::tempdir;

use burn::module::Module;
use burn::nn::LinearConfig;
use burn::tensor::{Device, Tensor, activation::tanh};
use burn_comm::agents::MlpConfig;
use burn_comm::population::{MemberNet, PopulationLinear, PopulationMlp};
use burn_comm_train::RunConfig;
use burn_comm_train::networks::{NetFactory, RoleShape};
use burn_comm_train::stats::IterationStats;
use burn_comm_train::training::Training;

/// A C-Net of three tanh layers (the paper's has one ReLU layer), every layer `[P, …]`.
#[derive(Module, Debug)]
struct DeepCNet {
    layers: Vec<PopulationLinear>,
}

impl MemberNet for DeepCNet {
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let last = self.layers.len() - 1;
        (self.layers.iter().enumerate()).fold(x, |h, (i, layer)| match i == last {
            true => layer.forward(h),
            false => tanh(layer.forward(h)),
        })
    }
}

/// The deep C-Net, and an A-Net of one hidden layer of 32.
#[derive(Clone)]
struct Deep;

impl NetFactory for Deep {
    type CNet = DeepCNet;
    type ANet = PopulationMlp;

    fn name(&self) -> &str {
        "deep-cnet"
    }

    fn cnet(&self, role: &RoleShape, device: &Device) -> DeepCNet {
        let sizes = [role.obs, 32, 32, 16, role.message];
        let layers = sizes
            .windows(2)
            .map(|w| PopulationLinear::from_members(&[LinearConfig::new(w[0], w[1]).init(device)]))
            .collect();
        DeepCNet { layers }
    }

    fn anet(&self, role: &RoleShape, device: &Device) -> PopulationMlp {
        let mlp = MlpConfig::new(role.obs + role.received, vec![32], role.actions).init(device);
        PopulationMlp::from_members(&[mlp])
    }
}

/// `preset` at E = 8 with 8 evaluation episodes every 10 of 20 iterations.
fn small(preset: &str) -> Training<burn_comm_train::networks::OwnNets<Deep>> {
    let registry = burn_comm_train::experiment::registry::Registry::paper();
    let mut config = RunConfig::preset(preset).unwrap();
    config.set_episodes_per_iteration(8);
    (config.iterations, config.eval_every) = (20, 10);
    (config.eval_episodes, config.checkpoint_every) = (8, 10);
    Training::from_config(registry, config).networks(Deep)
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-6 * b.abs().max(1.0)
}

/// Member 0 of three against the run of seed 0 alone, iteration by iteration.
fn member_trains_as_its_single_run(preset: &str) {
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut single = small(preset).trainer(&device).unwrap();
    let mut population = small(preset).seeds([0, 1, 2]).trainer(&device).unwrap();
    let (a, b): (Vec<IterationStats>, Vec<IterationStats>) = (0..12)
        .map(|_| (single.train_iteration()[0], population.train_iteration()[0]))
        .unzip();
    for (it, (a, b)) in a.iter().zip(&b).enumerate() {
        assert_eq!(a.team_return, b.team_return, "{preset}, iteration {it}");
        assert!(close(a.loss, b.loss), "{preset}, {it}: {a:?} vs {b:?}");
        assert!(close(a.comm_amplitude, b.comm_amplitude), "{preset}, {it}");
    }
    assert_ne!(a[0].loss, a[11].loss, "{preset}: it learns");
    let (a, b) = (single.evaluate().remove(0), population.evaluate().remove(0));
    assert_eq!(a.team_mean, b.team_mean, "{preset}");
}

#[test]
fn a_deeper_c_net_of_ones_own_trains_a_member_as_its_run_alone_with_dial() {
    let _turn = burn_comm::device::rng_lock();
    member_trains_as_its_single_run("speaker-listener-dial");
}

#[test]
fn a_deeper_c_net_of_ones_own_trains_a_member_as_its_run_alone_with_coma_dial() {
    let _turn = burn_comm::device::rng_lock();
    member_trains_as_its_single_run("speaker-listener-coma");
}

#[test]
fn a_run_of_ones_own_networks_records_them_resumes_with_them_and_is_refused_without() {
    let _turn = burn_comm::device::rng_lock();
    let device = burn_comm::device::default_cpu_device().autodiff();
    let tmp = tempdir("own-networks");
    let training = small("speaker-listener-dial").seeds([4]);
    let mut run = training.create(tmp.join("run"), true, &device).unwrap();
    assert!(
        run.train(Some(10), |_, _| {}).unwrap().is_none(),
        "stopped at 10"
    );
    let member = tmp.join("run/seed-4");
    let config = std::fs::read_to_string(member.join("config.toml")).unwrap();
    assert!(config.contains("networks = \"deep-cnet\""), "{config}");
    // The paper's networks cannot load it: refused, the metrics untouched.
    let before = std::fs::read(member.join("metrics.csv")).unwrap();
    let e = burn_comm_train::cli::run(["burn-comm", "eval", member.to_str().unwrap()]).unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(
        e.to_string().contains("networks of its own, `deep-cnet`"),
        "{e}"
    );
    assert_eq!(std::fs::read(member.join("metrics.csv")).unwrap(), before);
    // With the factory it resumes, to the rows of a run trained without a stop.
    let mut resumed = training.resume(tmp.join("run"), &device).unwrap();
    resumed.train(None, |_, _| {}).unwrap().unwrap();
    let whole = tmp.join("whole");
    training
        .create(&whole, true, &device)
        .unwrap()
        .train(None, |_, _| {})
        .unwrap();
    let returns = |dir: &std::path::Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        text.lines()
            .map(|l| l.split(',').nth(3).unwrap().to_string())
            .collect()
    };
    assert_eq!(returns(&member), returns(&whole.join("seed-4")));
    assert_eq!(returns(&member).len(), 1 + 3);
    let _ = std::fs::remove_dir_all(&tmp);
}
