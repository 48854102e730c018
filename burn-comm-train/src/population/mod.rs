//! Population training: P runs of one configuration, seeds apart, trained as one batched
//! computation (every parameter `[P, …]`, P · E episodes), each member exactly its single run
//! within rounding, and each member's run directory written as its single run's.
//!
//! - [`comm`]: the members' stacked networks ([`PopulationAgents`]) and the message path for P
//!   members (each member's unit noise and channel flips from its own stream);
//! - [`dial`]: DIAL ([`PopulationDial`]); [`coma_dial`]: COMA-DIAL ([`PopulationComaDial`]);
//! - [`member`]: a member as a single run's [`crate::trainer::Trainer`];
//! - [`run`]: the members' run directories trained in lock step ([`PopulationRun`]).
//!
//! The building blocks are in `burn_comm::population` (`PopulationMlp`, `MemberRng`) and
//! [`crate::population_optim`].

pub mod coma_dial;
pub mod comm;
pub mod dial;
pub mod member;
mod optim_file;
pub mod run;

pub use coma_dial::PopulationComaDial;
pub use comm::PopulationAgents;
pub use dial::PopulationDial;
pub use member::MemberTrainer;
pub use run::PopulationRun;
