//! burn-comm-train: DIAL and COMA-DIAL trainers for burn-comm, and the reproduction of the paper.
//!
//! So far: [`dial`], DIAL with deep Q-learning on the matrix games (simple, complex, error
//! correction). The CLI, presets, metrics files, checkpoints, the MPE experiments and COMA-DIAL
//! come next.

pub mod dial;
