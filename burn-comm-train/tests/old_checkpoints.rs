//! Checkpoints written by the earlier single-run trainers (which stepped Burn's own
//! `ModuleOptimizer` and kept no member axis) resume through today's trainers: a DIAL and a
//! COMA-DIAL run directory, each stopped after its checkpoint by `train --stop-after` with the
//! `burn-comm` binary of commit bc612d7, then resumed here to the end, against the metrics of
//! the same run trained without a stop by that binary (`tests/fixtures/old-checkpoints/`,
//! written by `tests/fixtures/old-checkpoints/make.sh`).
//!
//! The fixtures were written on another machine than the test may run on, so the rows compare
//! as the results test compares a cell trained elsewhere: every number within 1e-5 relative
//! (absolute below 1), the rows before the checkpoint exactly (they are the file's own).

mod common;
use common::tempdir;

use std::path::Path;

use burn_comm_train::run::Run;

const FIXTURES: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/old-checkpoints"
);

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// Rows of a metrics file as column name → field, the wall time left out.
fn rows(path: &Path) -> Vec<Vec<(String, String)>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .filter(|(h, _)| **h != "wall_time_s")
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

fn close(a: &str, b: &str) -> bool {
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => (x - y).abs() <= 1e-5 * x.abs().max(y.abs()).max(1.0),
        _ => a == b,
    }
}

fn resumes_to_the_uninterrupted_rows(name: &str, checkpoint: usize, iterations: usize) {
    let dir = tempdir(&format!("old-checkpoint-{name}"));
    copy_dir(&Path::new(FIXTURES).join(name), &dir);
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut run = Run::resume(&dir, &device).unwrap();
    assert_eq!(run.trainer().iteration(), checkpoint);
    let summary = run.train(None, |_| {}).unwrap().expect("to the end");
    assert_eq!(summary.completed_iterations, Some(iterations));
    let got = rows(&dir.join("metrics.csv"));
    let want = rows(&Path::new(FIXTURES).join(format!("{name}-uninterrupted.csv")));
    assert_eq!(got.len(), want.len(), "{name}: rows");
    for (g, w) in got.iter().zip(&want) {
        for ((column, a), (_, b)) in g.iter().zip(w) {
            assert!(
                close(a, b),
                "{name}: {column} is {a}, uninterrupted {b} (row {g:?})"
            );
        }
    }
    // A resumed run evaluates again, as `burn-comm eval` does.
    let mut run = Run::open(&dir, &device).unwrap();
    assert!(run.trainer().evaluate().team_mean.is_finite());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_dial_checkpoint_of_the_single_run_trainer_resumes_to_its_uninterrupted_rows() {
    let _turn = burn_comm::device::rng_lock();
    resumes_to_the_uninterrupted_rows("dial", 20, 40);
}

#[test]
fn a_coma_dial_checkpoint_of_the_single_run_trainer_resumes_to_its_uninterrupted_rows() {
    let _turn = burn_comm::device::rng_lock();
    resumes_to_the_uninterrupted_rows("coma-dial", 20, 40);
}
