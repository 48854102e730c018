//! A task that is not one of the paper's (`corridor.rs`: a guide who sees the goal, a walker who
//! must stop on it), trained through the public API with DIAL and with COMA-DIAL, each as a
//! single run and as a population of three seeds, into run directories that the CLI of a
//! registry knowing the corridor evaluates, resumes and plots as any run.
//!
//! ```text
//! cargo run --release --example own_environment [-- OUT_DIR]
//! cargo run --release --example corridor_cli -- eval OUT_DIR/dial-p3/seed-1
//! ```

mod corridor;

use std::path::PathBuf;

use burn_comm_train::coma_dial::ComaDialConfig;
use burn_comm_train::dial::DialConfig;
use burn_comm_train::training::Training;
use corridor::Corridor;

/// Training iterations of every run.
const ITERATIONS: usize = 1500;

fn main() -> Result<(), burn_comm_train::TrainError> {
    // As the CLI does: memory an iteration frees stays for the next (glibc; a no-op elsewhere).
    burn_comm_train::allocator::keep_freed_memory();
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or("runs/own-environment".into()),
    );
    let device = burn_comm::device::default_cpu_device().autodiff();
    let task = Corridor::new(5, 3);
    let no_communication = task.no_communication_level();
    let dial = Training::new(task.clone()).dial(DialConfig::default());
    let coma = Training::new(task).coma_dial(ComaDialConfig::default());
    for (name, training) in [("dial", dial), ("coma-dial", coma)] {
        for seeds in [vec![0], vec![0, 1, 2]] {
            let dir = out.join(format!("{name}-p{}", seeds.len()));
            let training = training.clone().seeds(seeds).iterations(ITERATIONS);
            let mut run = training.create(&dir, true, &device)?;
            let summaries = run.train(None, |_, _| {})?.expect("trained to the end");
            for s in summaries {
                println!(
                    "{name:<9} P = {}, seed {}: final-10% return {:.3} ± {:.3} \
                     (no communication: {no_communication:.3}, the optimum 1)",
                    run.dirs().len(),
                    s.seed,
                    s.final_return_mean,
                    s.final_return_std
                );
            }
        }
    }
    // The run directories are any run's: here `burn-comm eval` of a binary that knows the task.
    let member = out.join("dial-p3/seed-1");
    burn_comm_train::cli::run_with(
        &corridor::registry(),
        ["burn-comm", "eval"]
            .map(String::from)
            .into_iter()
            .chain([member.display().to_string()]),
    )
}
