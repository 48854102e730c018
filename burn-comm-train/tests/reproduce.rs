//! `burn-comm reproduce`, `report`, `plot` and the provenance of runs: the grid skips finished
//! runs of the same configuration, resumes interrupted ones and refuses runs of another;
//! `--emit-jobs` lines run as written; sweeps; the report groups any run directories into
//! cells and lists what it skipped; `plot` draws any runs; resume never appends rows of
//! another shape; off a terminal, training logs one line per evaluation.
//!
//! Every grid here passes `--allow-dirty`: the binary under test is built from whatever the
//! checkout holds, changes included (the refusal itself: `cli::reproduce`'s unit test).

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
        "--allow-dirty",
        "--experiments",
        "simple-matrix",
        "--methods",
        "ste",
        "--budget",
        "quick",
        "--set",
        "eval_episodes=10",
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
    assert!(
        said.contains("2 of 3 runs unfinished: 2 commands"),
        "{said}"
    );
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
    // A finished grid's job file has no line: an array of `wc -l` tasks runs nothing.
    let said = ok(&burn_comm(&emit));
    assert!(
        said.contains("0 of 3 runs unfinished: 0 commands"),
        "{said}"
    );
    assert_eq!(std::fs::read_to_string(&jobs).unwrap(), "");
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
    let files = write_report(&root, &out, 25).unwrap();
    let table = std::fs::read_to_string(out.join("TABLE.md")).unwrap();
    // ST-DRU: mean of 2.9, 3.0, 3.0, 3.1 = 3.0, population std √0.005 ≈ 0.071; the seeds'
    // means 2.95 and 3.05, whose resampled means span [2.95, 3.05]: inside the paper's
    // 2.944 ± 0.112.
    assert!(table.contains("| Simple Matrix (DIAL) |"), "{table}");
    assert!(
        table.contains("3.000 ± 0.071 [2.950, 3.050] (n = 2) / 2.944 ± 0.112"),
        "{table}"
    );
    // STE: one seed at 2.0, wholly below the paper's 2.999 ± 0.005.
    assert!(
        table.contains("2.000 ± 0.000 [2.000, 2.000] †↓ (n = 1) / 2.999 ± 0.005"),
        "{table}"
    );
    // Read as pooled, ST-DRU's band scales by its std over seeds 0.071 / pooled 0.071 (≈ 1,
    // still inside) and STE's by 0 / 0 (one seed: the bare mean 2.999, still below).
    assert!(
        table.contains(
            "Of 2 cells: 1 inside the paper's band, 0 above, 1 below (its ± read as a spread \
             over runs, as in the table); with its ± read as pooled over evaluations, the band \
             rescaled: 1 inside, 0 above, 1 below."
        ),
        "{table}"
    );
    // The claims read the same runs. "STE faster at the beginning": the early window is a
    // fifth of the 100 iterations, or the first evaluation (50) where that is later; STE's
    // early mean 1.5 against ST-DRU's 2.0 on seed 0, the seed both have.
    let faster = table
        .lines()
        .find(|l| l.starts_with("| “the STE method is faster at the beginning"))
        .expect("the claim's row");
    assert!(
        faster.contains("in the mean return of iterations 1–50 (the early window)")
            && faster.contains(
                "STE: early mean 1.500 [1.500, 1.500]; closest: STE − ST-DRU -0.500 [-0.500, \
                 -0.500] | **does not hold** |"
            ),
        "{faster}"
    );
    assert!(
        !table.contains("| “the agents using the GS perform"),
        "a claim without runs (no GS here) is counted, not listed"
    );
    assert!(table.contains("have no runs here (not listed)."), "{table}");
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
    assert!(files.written.contains(&out.join("REPORT.md")));
    assert!(files.skipped.is_empty());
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

fn fails(o: &Output) -> String {
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Every file below `dir` with its bytes.
fn snapshot(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.path().is_dir() {
                stack.push(e.path());
            } else {
                out.push((e.path(), std::fs::read(e.path()).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_run_records_its_provenance_and_logs_each_evaluation_off_a_terminal() {
    let out = tempdir("provenance");
    let run = out.join("run");
    let args = [
        "train",
        "--method",
        "ste",
        "--seed",
        "4",
        "--iterations",
        "200",
        "--label",
        "mine",
        "--set",
        "eval_episodes=10",
        "--out",
        run.to_str().unwrap(),
    ];
    let o = burn_comm(&args);
    ok(&o);
    // Not a terminal here: one line per evaluation on stderr.
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("simple-matrix ste seed 4: iteration 100/200: eval return"),
        "{err}"
    );
    assert!(err.contains("iteration 200/200"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    let config = RunConfig::load(&run.join("config.toml"), &[]).unwrap();
    assert_eq!(s["planned_iterations"], 200);
    assert_eq!(s["completed_iterations"], 200);
    assert_eq!(
        s["budget"], "custom",
        "200 is neither the preset's 5000 nor the quick 500"
    );
    assert_eq!(s["label"], "mine");
    assert_eq!(s["burn_comm_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(s["config_hash"], config.hash().as_str());
    // Trained on the default CPU backend: the SIMD level its kernels dispatched on and the
    // cache geometry its matrix products blocked by.
    assert_eq!(s["cpu_simd"], burn_comm::device::cpu_simd_level());
    assert_eq!(
        s["cpu_caches"].as_str(),
        burn_comm::device::cpu_caches().as_deref()
    );
    assert_eq!(s["machine"], burn_comm::device::machine().as_str());
    assert_eq!(
        s["metrics_schema"],
        burn_comm_train::experiment::metrics::METRICS_SCHEMA
    );
    // Built from a checkout (the tests are): a full commit id, maybe marked dirty.
    let commit = s["git_commit"].as_str().expect("a commit is recorded");
    let id = commit.trim_end_matches("-dirty");
    assert!(
        id.len() == 40 && id.chars().all(|c| c.is_ascii_hexdigit()),
        "{commit}"
    );
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn a_finished_grid_is_skipped_and_another_budget_is_refused_naming_the_difference() {
    let out = tempdir("repro-budget");
    let grid = |budget: &str| -> Vec<String> {
        [
            "reproduce",
            "--allow-dirty",
            "--experiments",
            "simple-matrix",
            "--methods",
            "ste",
            "--seeds",
            "1",
            "--budget",
            budget,
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |a: &[String]| burn_comm(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let said = ok(&run(&grid("quick")));
    assert!(said.contains("done    simple-matrix ste seed 0"), "{said}");
    let said = ok(&run(&grid("quick")));
    assert!(
        said.contains("1 of 1 runs already finished in") && said.contains("nothing to run"),
        "{said}"
    );
    let before = snapshot(&out);
    let err = fails(&run(&grid("full")));
    assert!(err.contains("iterations: 500 vs 5000"), "{err}");
    assert!(err.contains("--force"), "{err}");
    assert_eq!(snapshot(&out), before, "a refused plan touches nothing");
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn a_sweep_runs_every_combination_and_the_report_shows_each_cell_with_its_label() {
    let out = tempdir("repro-sweep");
    let o = burn_comm(&[
        "reproduce",
        "--allow-dirty",
        "--experiments",
        "simple-matrix",
        "--methods",
        "ste,st-dru",
        "--seeds",
        "2",
        "--budget",
        "quick",
        "--jobs",
        "2",
        "--sweep",
        "unit.noise_std=1,3",
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o);
    let mut dirs = Vec::new();
    for m in ["ste", "st-dru"] {
        for v in ["1", "3"] {
            for seed in 0..2 {
                let d = out.join(format!(
                    "runs/simple-matrix/{m}/unit.noise_std={v}/seed-{seed}"
                ));
                assert!(d.join("summary.json").is_file(), "{}", d.display());
                let c = RunConfig::load(&d.join("config.toml"), &[]).unwrap();
                assert_eq!(c.unit.noise_std, v.parse::<f64>().unwrap());
                dirs.push(d);
            }
        }
    }
    assert_eq!(dirs.len(), 8);
    // A bad value is refused before anything runs.
    let before = snapshot(&out);
    let err = fails(&burn_comm(&[
        "reproduce",
        "--allow-dirty",
        "--experiments",
        "simple-matrix",
        "--methods",
        "ste",
        "--seeds",
        "1",
        "--sweep",
        "unit.noise_std=1,-2",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(err.contains("noise_std"), "{err}");
    assert_eq!(snapshot(&out), before);
    let files = write_report(&out, &out, 25).unwrap();
    assert!(files.skipped.is_empty(), "{:?}", files.skipped);
    let table = std::fs::read_to_string(out.join("TABLE.md")).unwrap();
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.contains("| unit.noise_std="))
        .collect();
    assert_eq!(rows.len(), 4, "{table}");
    assert!(
        rows.iter()
            .all(|r| r.contains("| 2 |") && r.contains("| quick |")),
        "{rows:?}"
    );
    assert!(
        !table.contains("## Table 5"),
        "labelled cells are not the paper's: {table}"
    );
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn the_report_shows_a_custom_config_and_names_what_it_skipped() {
    let root = tempdir("report-custom");
    let config = root.join("my-game.toml");
    let text = RunConfig::preset("simple-matrix")
        .unwrap()
        .to_toml()
        .replace("experiment = \"simple-matrix\"", "experiment = \"my-game\"");
    std::fs::write(&config, text).unwrap();
    let run = root.join("runs/mine");
    ok(&burn_comm(&[
        "train",
        "--config",
        config.to_str().unwrap(),
        "--iterations",
        "100",
        "--set",
        "eval_episodes=10",
        "--out",
        run.to_str().unwrap(),
        "--quiet",
    ]));
    let broken = root.join("runs/broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("config.toml"), "this is not toml = = =").unwrap();
    let files = write_report(&root, &root.join("report"), 5).unwrap();
    assert_eq!(files.skipped.len(), 1);
    assert_eq!(files.skipped[0].dir, broken);
    let table = std::fs::read_to_string(root.join("report/TABLE.md")).unwrap();
    assert!(table.contains("| my-game | st-dru | — | 1 |"), "{table}");
    assert!(
        table.contains("runs/broken"),
        "the skipped list names it: {table}"
    );
    let report = std::fs::read_to_string(root.join("report/REPORT.md")).unwrap();
    assert!(report.contains("figures/my-game-return.png") && report.contains("(5 resamples)"));
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn plot_draws_one_run_or_compares_several() {
    let root = tempdir("plot");
    fixture(
        &root,
        "simple-matrix",
        "st-dru",
        0,
        &[(0, 1.0), (50, 2.0), (100, 3.0)],
    );
    fixture(
        &root,
        "simple-matrix",
        "ste",
        0,
        &[(0, 1.0), (50, 1.5), (100, 2.0)],
    );
    let a = root.join("simple-matrix-st-dru-0");
    let b = root.join("simple-matrix-ste-0");
    let one = root.join("one.png");
    ok(&burn_comm(&[
        "plot",
        a.to_str().unwrap(),
        "--out",
        one.to_str().unwrap(),
    ]));
    assert_eq!(png_size(&one), (900, 560));
    let two = root.join("two.png");
    ok(&burn_comm(&[
        "plot",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        two.to_str().unwrap(),
        "--metric",
        "train_comm_amplitude",
    ]));
    assert_eq!(png_size(&two), (900, 560));
    assert_ne!(std::fs::read(&one).unwrap(), std::fs::read(&two).unwrap());
    let svg = root.join("two.svg");
    ok(&burn_comm(&[
        "plot",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        svg.to_str().unwrap(),
    ]));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("ST-DRU") && text.contains("STE"),
        "both legends"
    );
    let err = fails(&burn_comm(&[
        "plot",
        a.to_str().unwrap(),
        "--metric",
        "nope",
    ]));
    assert!(err.contains("no column `nope`"), "{err}");
    let err = fails(&burn_comm(&["plot", a.to_str().unwrap(), "--out", "x.jpg"]));
    assert!(err.contains("x.jpg"), "{err}");
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn resume_refuses_a_metrics_file_of_other_columns_and_migrates_an_older_one() {
    let out = tempdir("resume-header");
    let run = out.join("run");
    ok(&burn_comm(&[
        "train",
        "--method",
        "ste",
        "--iterations",
        "300",
        "--set",
        "eval_episodes=10",
        "--set",
        "checkpoint_every=100",
        "--stop-after",
        "150",
        "--out",
        run.to_str().unwrap(),
        "--quiet",
    ]));
    let metrics = run.join("metrics.csv");
    let text = std::fs::read_to_string(&metrics).unwrap();
    // Another column name: refused, nothing touched.
    std::fs::write(&metrics, text.replacen("train_loss", "training_loss", 1)).unwrap();
    let before = snapshot(&out);
    let err = fails(&burn_comm(&[
        "train",
        "--resume",
        run.to_str().unwrap(),
        "--quiet",
    ]));
    assert!(
        err.contains("missing: train_loss") && err.contains("unknown: training_loss"),
        "{err}"
    );
    assert_eq!(snapshot(&out), before);
    // The columns of schema 1 (no train_critic_loss, actor_lr): migrated, then resumed.
    let old: Vec<String> = text
        .lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.drain(10..12);
            f.join(",")
        })
        .collect();
    std::fs::write(&metrics, old.join("\n") + "\n").unwrap();
    ok(&burn_comm(&[
        "train",
        "--resume",
        run.to_str().unwrap(),
        "--quiet",
    ]));
    let resumed = std::fs::read_to_string(&metrics).unwrap();
    let header = resumed.lines().next().unwrap();
    assert!(header.contains("train_critic_loss,actor_lr"), "{header}");
    let columns = header.split(',').count();
    assert!(
        resumed.lines().all(|l| l.split(',').count() == columns),
        "{resumed}"
    );
    assert_eq!(
        resumed.lines().count(),
        1 + 4,
        "evaluations at 0, 100, 200, 300"
    );
    std::fs::remove_dir_all(out).unwrap();
}

#[test]
fn a_grid_trained_as_populations_writes_the_run_directories_of_one_by_one() {
    let out = tempdir("repro-population");
    let grid = |dir: &Path, population: &str| {
        let d = dir.display().to_string();
        ok(&burn_comm(&[
            "reproduce",
            "--allow-dirty",
            "--experiments",
            "simple-matrix,error-correction",
            "--methods",
            "st-dru",
            "--seeds",
            "3",
            "--budget",
            "quick",
            "--set",
            "iterations=60",
            "--set",
            "eval_every=20",
            "--set",
            "eval_episodes=8",
            "--set",
            "dial.episodes_per_iteration=8",
            "--population",
            population,
            "--jobs",
            "2",
            "--out",
            &d,
        ]));
    };
    let (pooled, single) = (out.join("pooled"), out.join("single"));
    grid(&pooled, "2");
    grid(&single, "1");
    let rows = |run: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
        text.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(2); // wall time
                f.join(",")
            })
            .collect()
    };
    for exp in ["simple-matrix", "error-correction"] {
        for seed in 0..3 {
            let run = format!("runs/{exp}/st-dru/seed-{seed}");
            assert_eq!(rows(&pooled.join(&run)), rows(&single.join(&run)), "{run}");
            assert!(pooled.join(&run).join("summary.json").is_file());
        }
    }
    std::fs::remove_dir_all(out).unwrap();
}
