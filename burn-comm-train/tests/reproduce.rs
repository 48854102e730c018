//! `burn-comm reproduce` and `burn-comm report`: the grid skips finished runs and resumes
//! interrupted ones, `--emit-jobs` lines run as written, and the report renders the table and
//! valid images from run directories.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{burn_comm, tempdir};

use burn_comm_train::RunConfig;
use burn_comm_train::tools::report::write_report;

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

#[test]
fn the_grid_skips_finished_runs_resumes_interrupted_ones_and_emits_runnable_jobs() {
    let out = tempdir("repro-grid");
    let cell = out.join("runs/simple-matrix/ste");
    let s = |p: &Path| p.display().to_string();
    // seed 0 finished, seed 1 interrupted after its checkpoint at 200 (quick budget: 500).
    let fast = ["--set", "eval_episodes=10", "--quiet"];
    let mut a = vec![
        "train",
        "--method",
        "ste",
        "--seed",
        "0",
        "--iterations",
        "500",
    ];
    let seed0 = s(&cell.join("seed-0"));
    a.extend(["--out", &seed0]);
    a.extend(fast);
    ok(&burn_comm(&a));
    let mut b = vec![
        "train",
        "--method",
        "ste",
        "--seed",
        "1",
        "--iterations",
        "500",
    ];
    let seed1 = s(&cell.join("seed-1"));
    b.extend([
        "--out",
        &seed1,
        "--set",
        "checkpoint_every=200",
        "--stop-after",
        "250",
    ]);
    b.extend(fast);
    ok(&burn_comm(&b));
    assert!(!cell.join("seed-1/summary.json").exists());
    let finished = std::fs::read(cell.join("seed-0/metrics.csv")).unwrap();

    let grid = [
        "reproduce",
        "--experiments",
        "simple-matrix",
        "--methods",
        "ste",
        "--budget",
        "quick",
        "--out",
    ];
    let jobs = s(&out.join("jobs.txt"));
    let mut emit: Vec<String> = grid.iter().map(|x| x.to_string()).collect();
    emit.extend([
        s(&out),
        "--seeds".into(),
        "3".into(),
        "--emit-jobs".into(),
        jobs.clone(),
    ]);
    let emit: Vec<&str> = emit.iter().map(String::as_str).collect();
    let said = ok(&burn_comm(&emit));
    assert!(said.contains("2 of 3 runs unfinished"), "{said}");
    let lines = std::fs::read_to_string(&jobs).unwrap();
    let lines: Vec<&str> = lines.lines().collect();
    assert!(
        lines[0].contains("--resume") && lines[0].contains("seed-1"),
        "{lines:?}"
    );
    assert!(lines[1].contains("--seed 2") && lines[1].contains("--iterations 500"));
    // The fresh run's line, as written, in a shell.
    let o = Command::new("sh").arg("-c").arg(lines[1]).output().unwrap();
    ok(&o);
    assert!(cell.join("seed-2/summary.json").is_file());

    let mut run: Vec<String> = grid.iter().map(|x| x.to_string()).collect();
    run.extend([
        s(&out),
        "--seeds".into(),
        "3".into(),
        "--jobs".into(),
        "2".into(),
    ]);
    let run: Vec<&str> = run.iter().map(String::as_str).collect();
    let said = ok(&burn_comm(&run));
    assert!(said.contains("skipped simple-matrix ste seed 0"), "{said}");
    assert!(said.contains("skipped simple-matrix ste seed 2"), "{said}");
    assert!(said.contains("done    simple-matrix ste seed 1"), "{said}");
    assert_eq!(
        std::fs::read(cell.join("seed-0/metrics.csv")).unwrap(),
        finished
    );
    let resumed = std::fs::read_to_string(cell.join("seed-1/metrics.csv")).unwrap();
    assert_eq!(
        resumed.lines().count(),
        1 + 6,
        "evaluations at 0, 100, …, 500"
    );
    std::fs::remove_dir_all(out).unwrap();
}

/// A run directory with `config.toml` and a `metrics.csv` of the given team returns.
fn fixture(root: &Path, experiment: &str, method: &str, seed: u64, returns: &[(usize, f64)]) {
    let mut c = RunConfig::preset(experiment).unwrap();
    c.method = method.parse().unwrap();
    c.seed = seed;
    c.iterations = 100;
    let dir = root.join(format!("{experiment}-{method}-{seed}"));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("config.toml"), c.to_toml()).unwrap();
    let mut m = String::from(
        "iteration,env_steps,wall_time_s,eval_return_mean,eval_return_std,eval_return_agent_sum,\
         eval_comm_amplitude,train_loss,train_return,train_comm_amplitude,train_critic_loss,actor_lr\n",
    );
    for (it, r) in returns {
        m.push_str(&format!("{it},0,0,{r},0,{},1,0,0,1.5,,\n", 3.0 * r));
    }
    std::fs::write(dir.join("metrics.csv"), m).unwrap();
}

/// (width, height) of a PNG file, after checking its signature.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG",
        path.display()
    );
    assert_eq!(&b[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn the_report_renders_the_table_and_valid_figures_from_run_directories() {
    let root = tempdir("repro-report");
    // Final 10 % of 100 iterations: the evaluations at 90 and 100.
    fixture(
        &root,
        "simple-matrix",
        "st-dru",
        0,
        &[(0, 1.0), (50, 2.0), (90, 2.9), (100, 3.0)],
    );
    fixture(
        &root,
        "simple-matrix",
        "st-dru",
        1,
        &[(0, 1.2), (50, 2.2), (90, 3.0), (100, 3.1)],
    );
    fixture(
        &root,
        "simple-matrix",
        "ste",
        0,
        &[(0, 1.0), (50, 1.5), (90, 2.0), (100, 2.0)],
    );
    let out = root.join("report");
    let files = write_report(&root, &out).unwrap();
    let table = std::fs::read_to_string(out.join("TABLE.md")).unwrap();
    // ST-DRU: mean of 2.9, 3.0, 3.0, 3.1 = 3.0, population std √0.005 ≈ 0.071; paper 2.944 ± 0.112.
    assert!(table.contains("| Simple Matrix (DIAL) |"), "{table}");
    assert!(
        table.contains("3.000 ± 0.071 (n = 2) / 2.944 ± 0.112"),
        "{table}"
    );
    // STE: 2.0 is outside the paper's 2.999 ± 0.005.
    assert!(
        table.contains("2.000 ± 0.000 † (n = 1) / 2.999 ± 0.005"),
        "{table}"
    );
    assert!(
        table.contains("— / 9.904 ± 0.051"),
        "cells without runs show the paper's value"
    );
    assert_eq!(
        png_size(&out.join("figures/simple-matrix-return.png")),
        (900, 560)
    );
    let svg = std::fs::read_to_string(out.join("figures/simple-matrix-return.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("width=\"900\"") && svg.contains("height=\"560\"")
    );
    assert!(files.contains(&out.join("REPORT.md")));
    assert_eq!(
        png_size(&out.join("response/response_st-dru.png")),
        (1100, 420)
    );
    assert_eq!(
        png_size(&out.join("response/response_histograms.png")),
        (1100, 2000)
    );
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(report.contains("figures/simple-matrix-return.png"));
    std::fs::remove_dir_all(root).unwrap();
}
