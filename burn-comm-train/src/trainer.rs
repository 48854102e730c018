//! The trainers' interface: DIAL ([`crate::dial::Dial`]) and COMA-DIAL
//! ([`crate::coma_dial::ComaDial`]) train P ≥ 1 members ([`PopulationTrainer`]); the run loop
//! ([`crate::run`]) drives one run directory through a [`Trainer`], and each member of a
//! trainer is one ([`MemberTrainer`]). [`crate::run::build_trainer`] picks the algorithm from
//! the configuration.
//!
//! The members share their trainer: the first member to ask for an iteration (or an
//! evaluation) runs it for all and each member then takes its own result. The run loop drives
//! the members in lock step ([`crate::population::PopulationRun`]); a member running ahead of
//! the others is a bug, and panics.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::stats::{EvalResult, IterationStats, Protocol};

/// One run a run directory can drive, checkpoint and resume.
pub trait Trainer {
    /// The configuration.
    fn config(&self) -> &RunConfig;
    /// Training iterations done.
    fn iteration(&self) -> usize;
    /// N, the agents of the environment.
    fn n_agents(&self) -> usize;
    /// Environment steps per training iteration (E · T).
    fn env_steps_per_iteration(&self) -> usize;
    /// One training iteration.
    fn train_iteration(&mut self) -> IterationStats;
    /// Fresh greedy episodes, units in evaluation mode.
    fn evaluate(&mut self) -> EvalResult;
    /// The learned protocol of a matrix game (None elsewhere).
    fn protocol(&mut self, _samples: usize) -> Option<Protocol> {
        None
    }
    /// Writes every learned state (networks, targets, optimizers) into `dir`.
    fn save(&self, dir: &Path) -> Result<(), TrainError>;
    /// Restores what `save` wrote, at `iteration`.
    fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError>;
}

/// P ≥ 1 runs of one configuration (seeds apart) trained as one computation, each member
/// within rounding the run of its seed alone; the run loop drives each member's run directory
/// through a [`MemberTrainer`].
pub trait PopulationTrainer {
    /// The members' configurations.
    fn configs(&self) -> &[RunConfig];
    /// Training iterations done (every member's).
    fn iteration(&self) -> usize;
    /// N, the agents of the environment.
    fn n_agents(&self) -> usize;
    /// Environment steps per training iteration of one member (E · T).
    fn env_steps_per_iteration(&self) -> usize;
    /// One training iteration of every member.
    fn train_iteration(&mut self) -> Vec<IterationStats>;
    /// Every member's evaluation.
    fn evaluate(&mut self) -> Vec<EvalResult>;
    /// Member `member`'s learned protocol of a matrix game (None elsewhere).
    fn protocol(&mut self, _member: usize, _samples: usize) -> Option<Protocol> {
        None
    }
    /// Writes member `member`'s learned state into `dir`.
    fn save(&self, member: usize, dir: &Path) -> Result<(), TrainError>;
    /// Restores every member from `dirs` (one per member, in order), at `iteration`.
    fn load(&mut self, dirs: &[&Path], iteration: usize) -> Result<(), TrainError>;
}

/// The population and what its members have not taken yet.
struct Shared {
    population: Box<dyn PopulationTrainer>,
    iterations: Vec<Option<IterationStats>>,
    evaluations: Vec<Option<EvalResult>>,
    /// Checkpoints named by the members so far, loaded once every member has named its own.
    loads: Vec<Option<(PathBuf, usize)>>,
}

/// Member `member` of a [`PopulationTrainer`], a [`Trainer`] of its own.
pub struct MemberTrainer {
    shared: Rc<RefCell<Shared>>,
    member: usize,
    config: RunConfig,
    iteration: usize,
}

impl MemberTrainer {
    /// One trainer per member of `population`, in order.
    pub fn split(population: Box<dyn PopulationTrainer>) -> Vec<MemberTrainer> {
        let configs = population.configs().to_vec();
        let iteration = population.iteration();
        let n = configs.len();
        let shared = Rc::new(RefCell::new(Shared {
            population,
            iterations: vec![None; n],
            evaluations: vec![None; n],
            loads: vec![None; n],
        }));
        configs
            .into_iter()
            .enumerate()
            .map(|(member, config)| MemberTrainer {
                shared: shared.clone(),
                member,
                config,
                iteration,
            })
            .collect()
    }
}

/// Takes member `p`'s entry of `pending`, refilling all entries with `run` when none is left.
fn take<T>(pending: &mut [Option<T>], p: usize, run: impl FnOnce() -> Vec<T>) -> T {
    if pending[p].is_none() {
        assert!(
            pending.iter().all(Option::is_none),
            "the members of a population out of step (member {p} ran ahead)"
        );
        for (slot, v) in pending.iter_mut().zip(run()) {
            *slot = Some(v);
        }
    }
    pending[p].take().expect("filled above")
}

impl Trainer for MemberTrainer {
    fn config(&self) -> &RunConfig {
        &self.config
    }

    fn iteration(&self) -> usize {
        self.iteration
    }

    fn n_agents(&self) -> usize {
        self.shared.borrow().population.n_agents()
    }

    fn env_steps_per_iteration(&self) -> usize {
        self.shared.borrow().population.env_steps_per_iteration()
    }

    fn train_iteration(&mut self) -> IterationStats {
        let mut shared = self.shared.borrow_mut();
        let Shared {
            population,
            iterations,
            ..
        } = &mut *shared;
        let stats = take(iterations, self.member, || population.train_iteration());
        self.iteration += 1;
        stats
    }

    fn evaluate(&mut self) -> EvalResult {
        let mut shared = self.shared.borrow_mut();
        let Shared {
            population,
            evaluations,
            ..
        } = &mut *shared;
        take(evaluations, self.member, || population.evaluate())
    }

    fn protocol(&mut self, samples: usize) -> Option<Protocol> {
        let mut shared = self.shared.borrow_mut();
        shared.population.protocol(self.member, samples)
    }

    fn save(&self, dir: &Path) -> Result<(), TrainError> {
        self.shared.borrow().population.save(self.member, dir)
    }

    /// Names this member's checkpoint; the last member to do so loads them all.
    fn load(&mut self, dir: &Path, iteration: usize) -> Result<(), TrainError> {
        let mut shared = self.shared.borrow_mut();
        shared.loads[self.member] = Some((dir.to_path_buf(), iteration));
        self.iteration = iteration;
        if shared.loads.iter().any(Option::is_none) {
            return Ok(());
        }
        let loads: Vec<(PathBuf, usize)> = shared.loads.iter_mut().flat_map(Option::take).collect();
        if let Some((dir, it)) = loads.iter().find(|(_, it)| *it != iteration) {
            return Err(TrainError::Checkpoint(
                dir.display().to_string(),
                format!(
                    "a population resumes its members from one iteration; this checkpoint is at \
                     {it}, another member's at {iteration}: resume the members one by one \
                     (train --resume DIR)"
                ),
            ));
        }
        let dirs: Vec<&Path> = loads.iter().map(|(d, _)| d.as_path()).collect();
        shared.population.load(&dirs, iteration)
    }
}

impl MemberTrainer {
    /// The one member of a population of one.
    pub fn single(population: Box<dyn PopulationTrainer>) -> MemberTrainer {
        assert_eq!(population.configs().len(), 1, "a population of one");
        Self::split(population).pop().expect("one member")
    }
}
