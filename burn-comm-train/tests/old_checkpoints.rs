//! Checkpoints written by the earlier single-run trainers (which stepped Burn's own
//! `ModuleOptimizer` and kept no member axis) resume through today's trainers: a DIAL and a
//! COMA-DIAL run directory, each stopped after its checkpoint by `train --stop-after` with the
//! `burn-comm` binary of commit bc612d7, then resumed here to the end, against the metrics of
//! the same run trained without a stop by that binary (`tests/fixtures/old-checkpoints/`,
//! written by `tests/fixtures/old-checkpoints/make.sh`): COMA-DIAL row for row; DIAL, whose
//! target network now draws its noise after the online networks' instead of between them, up
//! to the checkpoint and in the loaded networks' evaluation there.
//!
//! The same for checkpoints of the trainers before environments were registered by name and
//! both trainers played through one play (commit cf07f4b, `tests/fixtures/checkpoints-cf07f4b`):
//! DIAL and COMA-DIAL resume row for row.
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

/// Resumes fixture `name` from its checkpoint at `checkpoint` to `iterations`. The rows
/// before the checkpoint stay the file's own and the loaded networks evaluate as the
/// uninterrupted run did at the checkpoint; with `same_draws` (today's trainer draws in the
/// earlier order) every later row matches the uninterrupted run's as well.
fn resumes_from_the_checkpoint(name: &str, checkpoint: usize, iterations: usize, same_draws: bool) {
    // `COMMIT/NAME`: the fixtures of that commit (`checkpoints-COMMIT`).
    let (fixtures, name) = match name.split_once('/') {
        Some((commit, name)) => (format!("{FIXTURES}/../checkpoints-{commit}"), name),
        None => (FIXTURES.to_string(), name),
    };
    let fixtures = Path::new(&fixtures);
    let tag = fixtures.file_name().unwrap().to_string_lossy().to_string();
    let dir = tempdir(&format!("{tag}-{name}"));
    copy_dir(&fixtures.join(name), &dir);
    let device = burn_comm::device::default_cpu_device().autodiff();
    let want = rows(&fixtures.join(format!("{name}-uninterrupted.csv")));
    let mut run = Run::resume(&dir, &device).unwrap();
    assert_eq!(run.iteration(), checkpoint);
    let at_checkpoint = run.evaluate().remove(0).team_mean as f64;
    let row = want
        .iter()
        .find(|r| r[0].1 == checkpoint.to_string())
        .expect("the checkpoint's row");
    let (_, wanted) = row.iter().find(|(c, _)| c == "eval_return_mean").unwrap();
    assert!(
        close(&at_checkpoint.to_string(), wanted),
        "{name}: the loaded networks evaluate to {at_checkpoint}, uninterrupted {wanted}"
    );
    let summary = run
        .train(None, |_, _| {})
        .unwrap()
        .expect("to the end")
        .remove(0);
    assert_eq!(summary.completed_iterations, Some(iterations));
    let got = rows(&dir.join("metrics.csv"));
    assert_eq!(got.len(), want.len(), "{name}: rows");
    for (g, w) in got.iter().zip(&want) {
        let later = g[0].1.parse::<usize>().unwrap() > checkpoint;
        for (column, a) in g {
            // A column newer than the fixture's schema: empty here (nothing of it measured).
            let Some((_, b)) = w.iter().find(|(c, _)| c == column) else {
                assert_eq!(a, "", "{name}: {column}, a column the fixture lacks");
                continue;
            };
            if later && !same_draws {
                let number = a.parse::<f64>().map(f64::is_finite);
                assert!(number.unwrap_or(true), "{name}: {column} is {a}");
                continue;
            }
            assert!(
                close(a, b),
                "{name}: {column} is {a}, uninterrupted {b} (row {g:?})"
            );
        }
    }
    // A resumed run evaluates again, as `burn-comm eval` does.
    let mut run = Run::open(&dir, &device).unwrap();
    assert!(run.evaluate().remove(0).team_mean.is_finite());
    std::fs::remove_dir_all(dir).unwrap();
}

/// DIAL's target network now runs once over all steps after the play, so it draws its noise
/// after the online networks' instead of step by step between them: the rows after the
/// checkpoint are another draw of the same training.
#[test]
fn a_dial_checkpoint_of_the_single_run_trainer_resumes_from_its_networks() {
    let _turn = burn_comm::device::rng_lock();
    resumes_from_the_checkpoint("dial", 20, 40, false);
}

#[test]
fn a_coma_dial_checkpoint_of_the_single_run_trainer_resumes_to_its_uninterrupted_rows() {
    let _turn = burn_comm::device::rng_lock();
    resumes_from_the_checkpoint("coma-dial", 20, 40, true);
}

#[test]
fn a_dial_checkpoint_of_the_trainers_before_the_registry_resumes_to_its_uninterrupted_rows() {
    let _turn = burn_comm::device::rng_lock();
    resumes_from_the_checkpoint("cf07f4b/dial", 20, 40, true);
}

#[test]
fn a_coma_dial_checkpoint_of_the_trainers_before_the_registry_resumes_to_its_rows() {
    let _turn = burn_comm::device::rng_lock();
    resumes_from_the_checkpoint("cf07f4b/coma-dial", 20, 40, true);
}
