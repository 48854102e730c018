//! `results/` comes from the code at HEAD: re-running the first iterations of committed cells
//! gives their `metrics.csv` rows again, every column but the wall time, to the last printed
//! digit (Rust prints the shortest decimal that reads back as the same float, so equal text is
//! equal bits).
//!
//! The committed grid was trained on flex (the default CPU backend), single-threaded, one
//! process per run. Equal bits hold on one CPU type: flex picks its SIMD reduction kernels at
//! run time, and on a CPU with another instruction set (AVX-512 against AVX2) the last bits
//! differ from the first iterations (results/DIFFERENCES.md, the speaker-listener entry). The
//! cells below were trained on the CPU type CI runs on; some of speaker-listener-coma's runs
//! were not, and STE seed 1 is one that was. A change that alters results on purpose regenerates `results/` in the same
//! submission (`burn-comm reproduce`, then `burn-comm report`), and this test with it.
#![cfg(feature = "flex")]

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use burn::tensor::Device;
use burn_comm::device::rng_lock;
use burn_comm_train::RunConfig;
use burn_comm_train::experiment::run::Run;

/// (experiment, method, seed, iterations re-run): one cell per code path — a one-step matrix
/// game, the bit-flip channel, DIAL over 25 steps with a target network, COMA-DIAL with one
/// listener, and COMA-DIAL with two agents sharing networks and talking both ways.
const CELLS: [(&str, &str, u64, usize); 5] = [
    ("simple-matrix", "ste", 0, 300),
    ("error-correction", "st-dru", 1, 200),
    ("speaker-listener-dial", "dru", 2, 200),
    ("speaker-listener-coma", "ste", 1, 100),
    ("simple-reference-coma", "gs", 4, 100),
];

fn committed(experiment: &str, method: &str, seed: u64) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results/runs")
        .join(experiment)
        .join(method)
        .join(format!("seed-{seed}"))
}

/// Rows of a metrics file up to `iterations`, as column name → field.
fn rows(path: &Path, iterations: usize) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            let row: HashMap<String, String> = header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect();
            row
        })
        .filter(|r| r["iteration"].parse::<usize>().unwrap() <= iterations)
        .collect()
}

fn rerun_matches_the_committed_rows(experiment: &str, method: &str, seed: u64, iterations: usize) {
    let dir = committed(experiment, method, seed);
    let mut config = RunConfig::load(&dir.join("config.toml"), &[]).unwrap();
    assert_eq!(
        (config.experiment.as_str(), config.seed),
        (experiment, seed)
    );
    assert_eq!(config.method.to_string(), method);
    assert!(iterations.is_multiple_of(config.eval_every));
    config.iterations = iterations;
    config.checkpoint_every = 0;
    let out = std::env::temp_dir().join(format!(
        "burn-comm-results-{experiment}-{method}-{seed}-{}",
        std::process::id()
    ));
    let device = Device::flex().autodiff();
    let mut run = Run::create(config, &out, true, &device).unwrap();
    run.train(None, |_| {}).unwrap();
    let want = rows(&dir.join("metrics.csv"), iterations);
    let got = rows(&out.join("metrics.csv"), iterations);
    let _ = std::fs::remove_dir_all(&out);
    assert_eq!(
        got.len(),
        want.len(),
        "{experiment}/{method}/seed-{seed}: rows"
    );
    assert_eq!(
        want.len(),
        iterations / want[1]["iteration"].parse::<usize>().unwrap() + 1
    );
    for (w, g) in want.iter().zip(&got) {
        for (column, value) in w {
            if column == "wall_time_s" {
                continue;
            }
            assert_eq!(
                g.get(column),
                Some(value),
                "{experiment}/{method}/seed-{seed}, iteration {}: column {column}",
                w["iteration"]
            );
        }
    }
}

#[test]
fn the_committed_table_is_what_report_writes_from_the_committed_runs() {
    // The report draws the units' response histograms from the CPU device's RNG.
    let _turn = rng_lock();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("results");
    let out = std::env::temp_dir().join(format!("burn-comm-results-report-{}", std::process::id()));
    let files = burn_comm_train::tools::report::write_report(&root, &out, 25).unwrap();
    assert!(files.skipped.is_empty(), "{:?}", files.skipped);
    let table = |dir: &Path| std::fs::read_to_string(dir.join("TABLE.md")).unwrap();
    let (committed, written) = (table(&root), table(&out));
    let _ = std::fs::remove_dir_all(&out);
    assert!(
        committed == written,
        "results/TABLE.md is not what `burn-comm report results` writes at HEAD; regenerate it"
    );
}

#[test]
fn the_committed_results_come_from_this_code() {
    let _turn = rng_lock();
    for (experiment, method, seed, iterations) in CELLS {
        rerun_matches_the_committed_rows(experiment, method, seed, iterations);
    }
}
