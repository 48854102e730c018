//! Device → host reads per training iteration, counted (`host::host_reads`).
//!
//! The environments are plain Rust on the host, so every step the agents' action values (DIAL)
//! or policies (COMA-DIAL) come back once per acting role; the statistics of an iteration come
//! back together in one more read; COMA-DIAL also reads its target critic's values for the TD
//! targets (computed on the host, TD(λ)). Nothing else waits for the device. On a GPU each read
//! is a synchronization point, so these counts are the iteration's stalls.

use burn::tensor::Device;
use burn_comm_train::RunConfig;
use burn_comm_train::algorithms::build_one;
use burn_comm_train::host::host_reads;

/// Host reads of one training iteration and of one evaluation, after one iteration of warm-up.
pub fn reads_of(experiment: &str, device: &Device) -> (u64, u64) {
    let mut config = RunConfig::preset(experiment).unwrap();
    config.set_episodes_per_iteration(8);
    config.eval_episodes = 4;
    let mut trainer = build_one(config, device).unwrap();
    trainer.train_iteration();
    let before = host_reads();
    trainer.train_iteration();
    let train = host_reads() - before;
    let before = host_reads();
    trainer.evaluate();
    (train, host_reads() - before)
}

/// (experiment, reads per training iteration, reads per evaluation).
pub const EXPECTED: [(&str, u64, u64); 3] = [
    // T = 1, one acting role (both agents share the networks): 1 action read + 1 statistics.
    ("simple-matrix", 2, 2),
    // T = 25, the listener acts: 25 action reads + 1 statistics; evaluation 25 + amplitude.
    ("speaker-listener-dial", 26, 26),
    // T = 25 policy reads + 1 target-critic read + 1 statistics (critic loss for the actor's
    // learning rate, actor loss, amplitude).
    ("speaker-listener-coma", 27, 26),
];

#[test]
fn an_iteration_reads_from_the_device_once_per_step_and_once_for_its_statistics() {
    let device = burn_comm::device::default_cpu_device().autodiff();
    for (experiment, train, eval) in EXPECTED {
        assert_eq!(
            reads_of(experiment, &device),
            (train, eval),
            "{experiment}: (training, evaluation) host reads"
        );
    }
}
