//! Your own task, trained in a few lines. [`Training`] takes an environment (a value of yours,
//! cloned for every episode, or a registered constructor with its `[env]` table), the
//! algorithm's table, the unit and the seeds, and starts a [`Run`] whose run directories
//! `eval`, `train --resume`, `plot`, `report` and `diagnose` read as any run (from a binary
//! whose [`Registry`] knows the environment: [`crate::cli::main_with`]).
//!
//! ```no_run
//! use burn_comm::Method;
//! use burn_comm_train::coma_dial::ComaDialConfig;
//! use burn_comm_train::training::Training;
//! # #[derive(Clone)] struct MyTask(burn_comm_envs::EnvSpec);
//! # impl burn_comm_envs::Environment for MyTask {
//! #   fn spec(&self) -> &burn_comm_envs::EnvSpec { &self.0 }
//! #   fn reset(&mut self, _: &mut burn_comm_envs::EnvRng) {}
//! #   fn step(&mut self, _: &[usize], _: &mut burn_comm_envs::EnvRng, _: &mut [f64]) {}
//! #   fn observe(&self, _: usize, _: &mut [f64]) {}
//! #   fn t(&self) -> usize { 0 }
//! # }
//! # let my_task = MyTask(burn_comm_envs::EnvSpec::new("my-task", 4));
//! let device = burn_comm::device::default_cpu_device().autodiff();
//! let summaries = Training::new(my_task)          // any impl Environment
//!     .coma_dial(ComaDialConfig::default())       // or .dial(DialConfig::default())
//!     .method(Method::StDru)
//!     .seeds(0..3)                                // one population of three
//!     .iterations(2000)
//!     .create("runs/my-task", true, &device)?     // runs/my-task/seed-0 … seed-2
//!     .train(None, |_, _| {})?;
//! # Ok::<(), burn_comm_train::TrainError>(())
//! ```

use std::path::{Path, PathBuf};
use std::sync::Arc;

use burn::tensor::Device;
use burn_comm::{Method, Unit};
use burn_comm_envs::Environment;

use crate::error::TrainError;
use crate::experiment::config::{
    Algorithm, ComaDialConfig, CustomEnv, DialConfig, EnvConfig, RunConfig, UnitConfig,
};
use crate::experiment::registry::Registry;
use crate::members::Setup;
use crate::networks::{AgentNets, NetFactory, OwnNets, PaperNets};
use crate::run::{Run, config_of, member_dirs};
use crate::trainer::PopulationTrainer;

/// A run of your own task, its configuration built step by step, trained with the networks
/// `N` (the paper's; yours through [`Training::networks`]); see the module's example.
#[derive(Clone)]
pub struct Training<N: AgentNets = PaperNets> {
    setup: Setup,
    config: RunConfig,
    seeds: Vec<u64>,
    nets: N,
}

impl Training {
    /// `env` as the task (every episode a clone of it; `[env] kind` its spec's name, its
    /// messages the spec's bits), trained with DIAL's default table ([`DialConfig::default`]),
    /// ST-DRU with σ_G = 2, τ = 1, seed 0, 2 000 iterations, 100 greedy evaluation episodes
    /// every 50 and a checkpoint every 500.
    ///
    /// # Panics
    /// If the spec's name is one of the paper's kinds (`matrix`, …).
    pub fn new<E: Environment + 'static>(env: E) -> Self {
        let kind = env.spec().name.clone();
        let bits = env.spec().comm.bits.iter().copied().max().unwrap_or(0);
        // A lock makes any environment (Send) shareable by the registry's constructors.
        let env = std::sync::Mutex::new(env);
        let registry = Registry::paper().env(&kind, move |_| {
            Ok(env.lock().unwrap_or_else(|e| e.into_inner()).clone())
        });
        Self::registered(registry, CustomEnv::new(&kind, bits))
    }

    /// The environment `env` names in `registry` (its `[env]` table handed to the registered
    /// constructor), with the defaults of [`Training::new`].
    pub fn registered(registry: Registry, env: CustomEnv) -> Self {
        let config = RunConfig {
            experiment: env.kind.clone(),
            method: Method::StDru,
            seed: 0,
            iterations: 2000,
            eval_every: 50,
            eval_episodes: 100,
            checkpoint_every: 500,
            label: None,
            networks: None,
            env: EnvConfig::Custom(env),
            unit: UnitConfig {
                noise_std: 2.0.into(),
                temperature: 1.0.into(),
                gs_eval_noise: true,
                custom: None,
            },
            channel: None,
            algorithm: Algorithm::Dial(DialConfig::default()),
        };
        Self::from_config(registry, config)
    }

    /// A whole configuration (a preset's, say) with `registry`'s environments.
    pub fn from_config(registry: Registry, config: RunConfig) -> Self {
        Self {
            seeds: vec![config.seed],
            setup: Setup {
                registry,
                unit: None,
            },
            config,
            nets: PaperNets,
        }
    }
}

impl<N: AgentNets> Training<N> {
    /// Your networks in place of the paper's: `factory` makes each role's C-Net and A-Net for
    /// one member ([`NetFactory`]); `config.toml` records its name (`networks`).
    pub fn networks<F: NetFactory>(self, factory: F) -> Training<OwnNets<F>> {
        Training {
            setup: self.setup,
            config: self.config,
            seeds: self.seeds,
            nets: OwnNets(factory),
        }
    }

    /// The experiment's name (default: the environment's kind), as `report` groups runs.
    pub fn name(mut self, experiment: &str) -> Self {
        self.config.experiment = experiment.to_string();
        self
    }

    /// DIAL with `table`'s hyperparameters.
    pub fn dial(mut self, table: DialConfig) -> Self {
        self.config.algorithm = Algorithm::Dial(table);
        self
    }

    /// COMA-DIAL with `table`'s hyperparameters.
    pub fn coma_dial(mut self, table: ComaDialConfig) -> Self {
        self.config.algorithm = Algorithm::ComaDial(table);
        self
    }

    /// The discretization unit (one of the five).
    pub fn method(mut self, method: Method) -> Self {
        self.config.method = method;
        self
    }

    /// A unit of your own in place of the method (recorded as `unit.custom`).
    pub fn unit(mut self, unit: Arc<dyn Unit>) -> Self {
        self.setup.unit = Some(unit);
        self
    }

    /// The seeds, trained as one population (each member the run of its seed alone).
    pub fn seeds(mut self, seeds: impl IntoIterator<Item = u64>) -> Self {
        self.seeds = seeds.into_iter().collect();
        self
    }

    /// Training iterations.
    pub fn iterations(mut self, iterations: usize) -> Self {
        self.config.iterations = iterations;
        self
    }

    /// An evaluation of `episodes` greedy episodes every `every` iterations (and before the
    /// first), a checkpoint every `checkpoint_every` (a multiple of `every`; 0: only at the
    /// end).
    pub fn evaluations(mut self, every: usize, episodes: usize, checkpoint_every: usize) -> Self {
        self.config.eval_every = every;
        self.config.eval_episodes = episodes;
        self.config.checkpoint_every = checkpoint_every;
        self
    }

    /// Any other key of the configuration, e.g. `|c| c.unit.noise_std = 1.0.into()`.
    pub fn configure(mut self, edit: impl FnOnce(&mut RunConfig)) -> Self {
        edit(&mut self.config);
        self
    }

    /// The environments this training can name (for [`crate::cli::run_with`] on its run
    /// directories).
    pub fn registry(&self) -> &Registry {
        &self.setup.registry
    }

    /// Every member's configuration (seed by seed), validated.
    pub fn configs(&self) -> Result<Vec<RunConfig>, TrainError> {
        if self.seeds.is_empty() {
            return Err(TrainError::Value {
                field: "seeds".into(),
                expected: "at least one seed".into(),
                value: "none".into(),
            });
        }
        self.seeds
            .iter()
            .map(|&seed| {
                let config = RunConfig {
                    seed,
                    ..self.config.clone()
                };
                config.validate()?;
                Ok(config)
            })
            .collect()
    }

    /// The trainer of every member, on an autodiff `device` (to drive yourself; [`Run`] drives
    /// it into run directories).
    pub fn trainer(&self, device: &Device) -> Result<Box<dyn PopulationTrainer>, TrainError> {
        let nets = self.nets.clone();
        crate::algorithms::build_with_nets(self.configs()?, device, &self.setup, nets)
    }

    /// A new run of every member in `dir/seed-S` (what `train --seeds` writes), refusing
    /// non-empty directories unless `force`, before anything is written.
    pub fn create(
        &self,
        dir: impl AsRef<Path>,
        force: bool,
        device: &Device,
    ) -> Result<Run, TrainError> {
        let dirs: Vec<PathBuf> = (self.configs()?.iter())
            .map(|c| dir.as_ref().join(format!("seed-{}", c.seed)))
            .collect();
        Run::start(self.trainer(device)?, &dirs, force, device)
    }

    /// Every member below `dir` (`dir/seed-S`) at its newest checkpoint, to train on (with
    /// this training's environments, unit and networks).
    pub fn resume(&self, dir: impl AsRef<Path>, device: &Device) -> Result<Run, TrainError> {
        let dirs = member_dirs(dir.as_ref())?;
        let configs = (dirs.iter())
            .map(|d| config_of(d, None))
            .collect::<Result<Vec<_>, _>>()?;
        let nets = self.nets.clone();
        let trainer = crate::algorithms::build_with_nets(configs, device, &self.setup, nets)?;
        Run::resume_trainer(trainer, &dirs, device)
    }
}
