//! burn-comm-train: DIAL and COMA-DIAL trainers for burn-comm, open to your own environment
//! and networks, the `burn-comm` CLI, experiment presets, metrics and checkpoints.
//!
//! The algorithms, each one readable file with its iteration top to bottom, each training
//! P ≥ 1 seeds as one computation (a single run is P = 1):
//! - [`dial`]: DIAL with deep Q-learning;
//! - [`coma_dial`]: COMA-DIAL, a counterfactual critic with DIAL communication;
//!
//! what they share:
//! - `core`: building the members, starting an iteration, the training and evaluation plays,
//!   saving and loading the members' networks; `play`: one play of a batch and its replay over
//!   all steps;
//! - [`comm`]: the message path C-Net → unit → bit-flip channel → A-Net, same round or next
//!   step, every member's at once; [`input`]: a role's rows as the networks read them;
//! - [`networks`]: the networks a trainer trains, the paper's or yours ([`networks::NetFactory`]);
//! - [`roles`]: which agents share networks, and what each role's networks read;
//! - [`optim`]: Adam and RMSprop with a learning rate and clipping per member, in Burn's
//!   checkpoint format;
//! - `members`: every member's random streams and the reductions over its own rows; [`Setup`];
//! - [`seeding`]: the random streams of (seed, purpose, iteration);
//! - [`target`]: the target networks' soft update;
//! - [`stats`]: what an iteration and an evaluation measured; [`host`]: counted device reads;
//! - [`checkpoint`]: crash-safe module, optimizer and state files;
//! - [`trainer`]: the contract the run loop drives ([`trainer::PopulationTrainer`]);
//!
//! around them:
//! - [`experiment`]: what a run is made of: the run configuration (TOML presets, `--set`), the
//!   environments by name ([`experiment::registry::Registry`]), the schedules, the metrics file;
//! - [`algorithms`]: the trainer a configuration's table names;
//! - [`run`]: the run loop of a trainer's members, each member's run directory (checkpoints,
//!   resume, summary, protocol);
//! - [`training`]: your own task in a few lines;
//! - [`tools`]: the paper's grid of runs and its report, the units' response histograms, the
//!   training-step benchmark;
//! - [`cli`]: the command line, of the paper's environments or of your registry;
//! - `rl` (feature `burn-rl`): the environments as burn-rl environments;
//! - [`allocator`]: the C allocator's settings for a training process (the CLI sets them).
//!
//! The dependencies point one way: `cli` → `tools`, `training`, `run` → `algorithms` → the
//! algorithms → `core` → `play` → `comm` → `networks` → `input` → `roles`, beside them the
//! other shared pieces, and `experiment` at the bottom; `trainer` and `run` name neither
//! algorithm.

pub mod algorithms;
pub mod allocator;
pub mod checkpoint;
pub mod cli;
pub mod coma_dial;
pub mod comm;
pub(crate) mod core;
pub mod dial;
pub mod error;
pub mod experiment;
pub mod host;
pub mod input;
pub(crate) mod members;
pub mod networks;
pub mod optim;
pub(crate) mod play;
#[cfg(feature = "burn-rl")]
pub mod rl;
pub mod roles;
pub mod run;
pub(crate) mod run_dir;
pub mod seeding;
pub mod stats;
pub mod target;
pub mod tools;
pub mod trainer;
pub mod training;

pub use error::TrainError;
pub use experiment::config::RunConfig;
pub use members::Setup;

/// The commit this crate was built from (`-dirty` where the checkout had uncommitted changes),
/// as every run's `summary.json` records it; None outside a git checkout.
pub fn built_from_commit() -> Option<&'static str> {
    option_env!("BURN_COMM_GIT_COMMIT")
}

#[cfg(test)]
pub(crate) mod test_support {
    use burn::module::{Module, ModuleVisitor, Param};
    use burn::tensor::Tensor;

    /// Every float parameter of `module`, flattened in visiting order.
    pub(crate) fn flat_params<M: Module>(module: &M) -> Vec<f32> {
        struct All(Vec<f32>);
        impl ModuleVisitor for All {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let v = param.val().into_data().try_into_vec_as::<f32>().unwrap();
                self.0.extend(v);
            }
        }
        let mut all = All(Vec::new());
        module.visit(&mut all);
        all.0
    }

    /// Every float parameter's gradient in `grads` (zeros where it has none), in `module`'s
    /// visiting order.
    pub(crate) fn flat_grads<M: Module>(
        module: &M,
        grads: &burn::optim::GradientsParams,
    ) -> Vec<Vec<f32>> {
        struct All<'a>(&'a burn::optim::GradientsParams, Vec<Vec<f32>>);
        impl ModuleVisitor for All<'_> {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                let g = match self.0.get::<D>(param.id) {
                    Some(g) => g.into_data().try_into_vec_as::<f32>().unwrap(),
                    None => vec![0.0; param.val().shape().num_elements()],
                };
                self.1.push(g);
            }
        }
        let mut all = All(grads, Vec::new());
        module.visit(&mut all);
        all.1
    }

    /// Asserts that every parameter's gradient in `a` equals its gradient in `b` within
    /// `rel` relative to the gradient's norm: ‖a − b‖₂ ≤ rel · ‖b‖₂ (a norm of 0 asks for
    /// equality to within 1e-12).
    pub(crate) fn assert_gradients_close(a: &[Vec<f32>], b: &[Vec<f32>], rel: f64, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: parameters");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            let norm = |v: &mut dyn Iterator<Item = f64>| v.map(|d| d * d).sum::<f64>().sqrt();
            let diff = norm(&mut x.iter().zip(y).map(|(x, y)| (*x - *y) as f64));
            let scale = norm(&mut y.iter().map(|&y| y as f64));
            assert!(
                diff <= rel * scale || diff <= 1e-12,
                "{what}: parameter {i}: ‖Δ∇‖ = {diff:e}, ‖∇‖ = {scale:e}"
            );
        }
    }

    /// Every float parameter's gradient of Σ `loss` (see [`flat_grads`]).
    pub(crate) fn gradients_of<M: Module>(loss: Tensor<1>, module: &M) -> Vec<Vec<f32>> {
        let grads = burn::optim::GradientsParams::from_grads(loss.sum().backward(), module);
        flat_grads(module, &grads)
    }

    /// The largest |a − b| of two equally long slices.
    pub(crate) fn largest_difference(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    /// `n` members of `base`, seeds 0..n, each with the error-correction preset's channel where
    /// every bit flips with p = 0.1 (both trainers' tests of the pass over all steps).
    pub(crate) fn seeds_with_a_channel(base: &crate::RunConfig, n: u64) -> Vec<crate::RunConfig> {
        let mut channel = crate::RunConfig::preset("error-correction")
            .unwrap()
            .channel;
        if let Some(c) = channel.as_mut() {
            (c.error_prob, c.per_bit) = (0.1, true);
        }
        (0..n)
            .map(|seed| crate::RunConfig {
                seed,
                channel: channel.clone(),
                ..base.clone()
            })
            .collect()
    }

    /// A small task with every optional part of the environment contract, for the trainers'
    /// tests: a speaker (agent 0) sees a target bit and sends 1 bit; two listeners (agents 1,
    /// 2) each earn 1 per step for naming the target (action 0 or 1) and may also pass
    /// (action 2, unavailable at t = 0); the episode terminates early once both name it at
    /// one step (else after 4 steps). Listener 1 hears the speaker at even steps only, listener
    /// 2 at odd ones. The global state is (target, t / 4), and every agent is its own role.
    #[derive(Clone, Debug)]
    pub(crate) struct Relay {
        spec: burn_comm_envs::EnvSpec,
        target: usize,
        t: usize,
        done: bool,
    }

    impl Relay {
        pub(crate) fn new() -> Self {
            use burn_comm_envs::{CommSpec, Delivery, EnvSpec, Link};
            let link = |receiver| Link {
                sender: 0,
                receiver,
            };
            Self {
                spec: EnvSpec {
                    name: "relay".into(),
                    agents: vec!["speaker".into(), "left".into(), "right".into()],
                    obs_sizes: vec![2, 2, 2],
                    action_counts: vec![1, 3, 3],
                    episode_length: 4,
                    comm: CommSpec {
                        bits: vec![1, 0, 0],
                        links: vec![link(1), link(2)],
                        delivery: Delivery::NextStep,
                        inbox: Default::default(),
                    },
                },
                target: 0,
                t: 0,
                done: false,
            }
        }

        /// The relay task with a third link, speaker → left once more, and each listener
        /// summing its links into one slot ([`burn_comm_envs::Inbox::Summed`]): at even t > 0
        /// both of left's links carry, so it reads twice the speaker's message.
        pub(crate) fn summed() -> Self {
            let mut relay = Self::new();
            relay.spec.comm.links.push(burn_comm_envs::Link {
                sender: 0,
                receiver: 1,
            });
            relay.spec.comm.inbox = burn_comm_envs::Inbox::Summed;
            relay
        }

        /// The relay task with a speaker that acts too (two actions, neither changing
        /// anything), as agents whose state runs through the episode need: only an A-Net has
        /// a state to send from.
        pub(crate) fn acting_speaker() -> Self {
            let mut relay = Self::new();
            relay.spec.agents[0] = "acting speaker".into();
            relay.spec.action_counts[0] = 2;
            relay
        }

        /// A run of the relay task with the speaker-listener preset's `[dial]` (or
        /// `[coma_dial]`) table at E = 8.
        pub(crate) fn config(preset: &str) -> crate::RunConfig {
            let mut config = crate::RunConfig::preset(preset).unwrap();
            config.experiment = "relay".into();
            config.env = crate::experiment::config::EnvConfig::Custom(
                crate::experiment::config::CustomEnv::new("relay", 1),
            );
            config.set_episodes_per_iteration(8);
            config.eval_episodes = 6;
            config
        }

        /// [`Relay::config`] exploring at random (ε = 1).
        pub(crate) fn exploring(preset: &str) -> crate::RunConfig {
            let mut config = Self::config(preset);
            match &mut config.algorithm {
                crate::experiment::config::Algorithm::Dial(d) => d.epsilon = 1.0,
                crate::experiment::config::Algorithm::ComaDial(c) => c.epsilon = 1.0,
            }
            config
        }

        /// Three members of [`Relay::config`] with GS's noise and a per-bit channel, `edit`
        /// applied (the passes over all steps against the step-by-step graph).
        pub(crate) fn noisy_members(
            preset: &str,
            edit: impl FnOnce(&mut crate::RunConfig),
        ) -> Vec<crate::RunConfig> {
            let mut base = Self::config(preset);
            base.method = burn_comm::Method::Gs;
            edit(&mut base);
            seeds_with_a_channel(&base, 3)
        }

        /// The paper's environments and this one.
        pub(crate) fn setup() -> crate::Setup {
            Self::setup_of(Relay::new)
        }

        /// The paper's environments and the relay task of `make`.
        pub(crate) fn setup_of(make: fn() -> Relay) -> crate::Setup {
            let registry =
                crate::experiment::registry::Registry::paper().env("relay", move |_| Ok(make()));
            crate::Setup {
                registry,
                unit: None,
            }
        }
    }

    impl burn_comm_envs::Environment for Relay {
        fn spec(&self) -> &burn_comm_envs::EnvSpec {
            &self.spec
        }
        fn reset(&mut self, rng: &mut burn_comm_envs::EnvRng) {
            (self.t, self.done) = (0, false);
            self.target = rng.below(2);
        }
        fn step(&mut self, actions: &[usize], _: &mut burn_comm_envs::EnvRng, rewards: &mut [f64]) {
            assert!(
                self.t > 0 || (actions[1] != 2 && actions[2] != 2),
                "pass at t = 0"
            );
            let right = actions[1..].iter().filter(|&&a| a == self.target).count();
            rewards.fill(right as f64);
            self.done = right == 2;
            self.t += 1;
        }
        fn observe(&self, agent: usize, out: &mut [f64]) {
            match agent {
                0 => out.copy_from_slice(&[1.0 - self.target as f64, self.target as f64]),
                _ => out.copy_from_slice(&[self.t as f64 / 4.0, 1.0]),
            }
        }
        fn t(&self) -> usize {
            self.t
        }
        fn terminated(&self) -> bool {
            self.done
        }
        fn available_actions(&self, agent: usize, mask: &mut [bool]) {
            mask.fill(true);
            if agent > 0 && self.t == 0 {
                mask[2] = false;
            }
        }
        fn hears(&self, link: usize) -> bool {
            match link {
                2 => self.t.is_multiple_of(2) && self.t > 0,
                _ => self.t % 2 == link,
            }
        }
        fn state_size(&self) -> usize {
            2
        }
        fn state(&self, out: &mut [f64]) {
            out.copy_from_slice(&[self.target as f64, self.t as f64 / 4.0]);
        }
        fn role_groups(&self) -> Option<Vec<usize>> {
            Some(vec![0, 1, 2])
        }
    }

    /// Asserts that member 0 of a population of 3 on the relay task (whose episodes end at
    /// other steps in other members) trains as the run of its seed alone over 20 iterations:
    /// returns exact, the means over its rows within 1e-6.
    pub(crate) fn member_trains_as_its_single_run(
        preset: &str,
        build: impl Fn(Vec<crate::RunConfig>) -> Box<dyn crate::trainer::PopulationTrainer>,
    ) {
        // One episode per member, so that a member's batch ends before another's.
        let mut base = Relay::config(preset);
        base.set_episodes_per_iteration(1);
        let configs: Vec<crate::RunConfig> = (0..3)
            .map(|seed| crate::RunConfig {
                seed,
                ..base.clone()
            })
            .collect();
        let mut single = build(vec![configs[0].clone()]);
        let mut population = build(configs);
        let close = |a: f32, b: f32| (a - b).abs() <= 1e-6 * b.abs().max(1.0);
        let close_opt = |a: Option<f32>, b: Option<f32>| match (a, b) {
            (Some(a), Some(b)) => close(a, b),
            (a, b) => a == b,
        };
        for it in 0..20 {
            let (a, b) = (single.train_iteration()[0], population.train_iteration()[0]);
            assert_eq!(a.team_return, b.team_return, "iteration {it}");
            assert!(
                close(a.loss, b.loss) && close(a.comm_amplitude, b.comm_amplitude),
                "{it}"
            );
            assert!(
                close_opt(a.critic_loss, b.critic_loss),
                "{it}: {a:?} vs {b:?}"
            );
        }
        let (a, b) = (single.evaluate().remove(0), population.evaluate().remove(0));
        assert_eq!(a.team_mean, b.team_mean);
    }

    /// The default CPU device, with autodiff.
    pub(crate) fn device() -> burn::tensor::Device {
        burn_comm::device::default_cpu_device().autodiff()
    }

    /// On each CPU backend, the trainer `build` makes there, checked to build its graph by the
    /// pass over all `steps` steps (`pass`: its learning pass of that many).
    pub(crate) fn over_steps_on_each_cpu<T>(
        build: impl Fn(&burn::tensor::Device) -> T,
        pass: impl Fn(&T, usize) -> crate::comm::LearningPass,
        steps: usize,
    ) -> Vec<(burn_comm::device::BackendKind, T)> {
        let trainers: Vec<_> = cpu_devices()
            .into_iter()
            .map(|(k, d)| (k, build(&d)))
            .collect();
        for (kind, t) in &trainers {
            assert_eq!(
                pass(t, steps),
                crate::comm::LearningPass::OverSteps,
                "{kind:?}"
            );
        }
        trainers
    }

    /// The CPU backends compiled in, with autodiff.
    pub(crate) fn cpu_devices() -> Vec<(burn_comm::device::BackendKind, burn::tensor::Device)> {
        burn_comm::device::BackendKind::compiled()
            .into_iter()
            .filter(|b| *b != burn_comm::device::BackendKind::Wgpu)
            .map(|b| (b, b.device().unwrap().autodiff()))
            .collect()
    }
}
