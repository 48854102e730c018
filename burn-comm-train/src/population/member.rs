//! One member of a population seen as a single run's [`Trainer`], so that the run directory
//! code ([`crate::run::Run`]) writes each member's directory exactly as it writes a
//! single run's.
//!
//! The members share the population: the first member to ask for an iteration (or an
//! evaluation) runs it for all and each member then takes its own result. The run loop drives
//! the members in lock step ([`crate::population::PopulationRun`]); a member running ahead of
//! the others is a bug, and panics.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::stats::{EvalResult, IterationStats, Protocol};
use crate::trainer::{PopulationTrainer, Trainer};

/// The population and what its members have not taken yet.
struct Shared {
    population: Box<dyn PopulationTrainer>,
    iterations: Vec<Option<IterationStats>>,
    evaluations: Vec<Option<EvalResult>>,
    /// Checkpoints named by the members so far, loaded once every member has named its own.
    loads: Vec<Option<(PathBuf, usize)>>,
}

/// Member `member` of a population, a [`Trainer`] of its own.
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
