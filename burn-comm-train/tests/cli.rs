//! The `burn-comm` binary: every experiment × method trains through it; every kind of bad
//! input gets one line naming the problem (clap's own errors: its usage lines), exit code 2, and
//! leaves existing files untouched; a failure while running exits 1; misspelt keys get
//! suggestions; completions; logs with `RUST_LOG`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod common;
use common::{burn_comm, tempdir};

use burn_comm::Method;
use burn_comm_train::RunConfig;
use burn_comm_train::experiment::config::PRESETS;

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap().flatten() {
            let p = entry.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

const FAST: [&str; 8] = [
    "--set",
    "eval_every=1",
    "--set",
    "eval_episodes=2",
    "--set",
    "checkpoint_every=1",
    "--iterations",
    "2",
];

/// `--set TABLE.episodes_per_iteration=4` for the preset's trainer.
fn small_batch(experiment: &str) -> String {
    let table = if experiment.ends_with("-coma") {
        "coma_dial"
    } else {
        "dial"
    };
    format!("{table}.episodes_per_iteration=4")
}

#[test]
fn every_experiment_and_method_trains_a_few_iterations() {
    let tmp = tempdir("cli-smoke");
    for (experiment, _, _) in PRESETS {
        for method in Method::ALL {
            let out = tmp.join(format!("{experiment}-{method}"));
            let m = method.to_string();
            let mut args = vec![
                "train",
                "--experiment",
                experiment,
                "--method",
                &m,
                "--out",
                out.to_str().unwrap(),
                "--quiet",
            ];
            args.extend(FAST);
            let batch = small_batch(experiment);
            args.extend(["--set", &batch]);
            let o = burn_comm(&args);
            assert!(
                o.status.success(),
                "{experiment} {method}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            for file in [
                "config.toml",
                "metrics.csv",
                "summary.json",
                "checkpoints/latest",
            ] {
                assert!(out.join(file).is_file(), "{experiment} {method}: {file}");
            }
            let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
            assert_eq!(
                metrics.lines().count(),
                1 + 3,
                "header + evaluations at 0, 1, 2"
            );
        }
    }
    // `eval` reads a finished run.
    let dir = tmp.join("simple-matrix-st-dru");
    let o = burn_comm(&["eval", dir.to_str().unwrap(), "--episodes", "5"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("at iteration 2: team return"));
    std::fs::remove_dir_all(tmp).unwrap();
}

#[test]
fn list_names_every_experiment_and_method() {
    let o = burn_comm(&["list"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for (experiment, _, _) in PRESETS {
        assert!(
            text.contains(experiment),
            "{experiment} missing from\n{text}"
        );
    }
    for m in Method::ALL {
        assert!(text.contains(&format!("  {m}\n")), "{m} missing");
    }
}

#[test]
fn list_into_a_closed_pipe_ends_quietly_instead_of_panicking() {
    // As in `burn-comm list | head -1`: the reader has gone before the binary writes.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_burn-comm"))
        .arg("list")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}: {stderr}", o.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn bad_input_exits_2_with_a_message_and_touches_nothing() {
    let tmp = tempdir("cli-bad");
    // A finished run to protect, and an empty directory.
    let run = tmp.join("run");
    let mut args = vec!["train", "--out", run.to_str().unwrap(), "--quiet"];
    args.extend(FAST);
    assert!(burn_comm(&args).status.success());
    let empty = tmp.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let empty_s = empty.to_str().unwrap();
    let before = snapshot(&tmp);
    let run_s = run.to_str().unwrap();
    let fresh = tmp.join("fresh");
    let fresh_s = fresh.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["train", "--experiment", "nope", "--out", fresh_s],
            "unknown experiment `nope`",
        ),
        (
            vec!["train", "--method", "xyz", "--out", fresh_s],
            "invalid value 'xyz' for '--method <METHOD>'",
        ),
        (
            vec!["train", "--set", "seed", "--out", fresh_s],
            "--set seed: expected KEY=VALUE",
        ),
        (
            vec!["train", "--set", "dial.lr=1", "--out", fresh_s],
            "unknown key `dial.lr`",
        ),
        (
            vec!["train", "--set", "dial.learnin_rate=1", "--out", fresh_s],
            "unknown key `dial.learnin_rate` (did you mean `dial.learning_rate`?)",
        ),
        (
            vec![
                "train",
                "--config",
                "/nonexistent/my.toml",
                "--out",
                fresh_s,
            ],
            "/nonexistent/my.toml: cannot read",
        ),
        (
            vec!["train", "--set", "env.n_agents=1", "--out", fresh_s],
            "n_agents (N) must be at least 2, got 1",
        ),
        (
            vec!["train", "--set", "env.n_values=1", "--out", fresh_s],
            "n_values (M) must be at least 2, got 1",
        ),
        (
            vec!["train", "--set", "env.bits=1", "--out", fresh_s],
            "bits = 1 cannot encode n_values = 4",
        ),
        (
            vec!["train", "--set", "dial.epsilon=-0.1", "--out", fresh_s],
            "dial.epsilon must be in [0, 1], got -0.1",
        ),
        (
            vec!["train", "--set", "dial.learning_rate=0", "--out", fresh_s],
            "dial.learning_rate must be a finite number > 0, got 0",
        ),
        (
            vec!["train", "--set", "dial.optimizer=sgd", "--out", fresh_s],
            "dial.optimizer = sgd (from --set): expected `adam` or `rmsprop`",
        ),
        (
            vec!["train", "--out", run_s],
            "already exists and is not empty; pass --resume",
        ),
        (vec!["train", "--resume", fresh_s], "not a run directory"),
        (
            vec!["train", "--resume", empty_s],
            "nor a --seeds directory (no seed-S/config.toml)",
        ),
        (
            vec!["train", "--seeds", "3-1", "--out", fresh_s],
            "--seeds must be seeds and ranges such as 0-4 or 0,3,7 (a range from high to low), got 3-1",
        ),
        (
            vec!["train", "--seeds", "0,1,1", "--out", fresh_s],
            "(a seed twice), got 0,1,1",
        ),
        (
            vec!["train", "--seeds", "0-x", "--out", fresh_s],
            "(not a seed), got 0-x",
        ),
        (vec!["eval", fresh_s], "not a run directory"),
        (
            vec!["train", "--device", "tpu", "--out", fresh_s],
            "invalid value 'tpu' for '--device <DEVICE>'",
        ),
        (
            vec!["reproduce", "--budget", "huge", "--out", fresh_s],
            "invalid value 'huge' for '--budget <BUDGET>'",
        ),
    ];
    for (args, expected) in &cases {
        let o = burn_comm(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(expected),
            "{args:?}: {err:?} lacks {expected:?}"
        );
        if err.contains("invalid value") {
            // clap's: the message, the possible values, its usage line and a pointer to --help.
            assert!(err.contains("possible values:"), "{args:?}: {err}");
        } else {
            assert_eq!(
                err.trim().lines().count(),
                1,
                "{args:?}: one line, got {err:?}"
            );
        }
        assert_eq!(snapshot(&tmp), before, "{args:?} changed files");
        assert!(!fresh.exists(), "{args:?} created --out");
    }
    // A missing and a corrupt checkpoint.
    let latest = run.join("checkpoints/latest");
    let name = std::fs::read_to_string(&latest).unwrap();
    let agents = run.join("checkpoints").join(name.trim()).join("agents.bpk");
    std::fs::write(&agents, b"not a burnpack file").unwrap();
    let before = snapshot(&tmp);
    let o = burn_comm(&["train", "--resume", run_s]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("agents.bpk: cannot load"), "{err}");
    assert_eq!(
        snapshot(&tmp),
        before,
        "a corrupt checkpoint changes nothing"
    );
    std::fs::remove_file(&latest).unwrap();
    let before = snapshot(&tmp);
    let o = burn_comm(&["eval", run_s]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no checkpoint"), "{err}");
    assert_eq!(snapshot(&tmp), before);
    std::fs::remove_dir_all(tmp).unwrap();
}

/// `FILE:LINE:COLUMN` of the value of the first line of `text` that starts with `key = `.
fn at(file: &Path, text: &str, key: &str) -> String {
    let (line, content) = text
        .lines()
        .enumerate()
        .find(|(_, l)| l.starts_with(&format!("{key} = ")))
        .unwrap();
    format!(
        "{}:{}:{}",
        file.display(),
        line + 1,
        content.find(" = ").unwrap() + 4
    )
}

#[test]
fn a_bad_value_names_its_key_its_origin_and_what_is_expected_and_writes_nothing() {
    let tmp = tempdir("cli-keys");
    let preset = RunConfig::preset("simple-matrix").unwrap().to_toml();
    let file = |name: &str, text: &str| {
        let path = tmp.join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let fast = preset.replace("learning_rate = 0.001", "learning_rate = \"fast\"");
    let fast_toml = file("fast.toml", &fast);
    let path = preset.replace(
        "noise_std = 2.0",
        "noise_std = { kind = \"linear\", start = 2.0 }",
    );
    let path_toml = file("path.toml", &path);
    let gamma = preset.replace("gamma = 0.9", "gamma = true");
    let gamma_toml = file("gamma.toml", &gamma);
    let syntax_toml = file("syntax.toml", &preset.replace("seed = 0", "seed = "));
    // A run directory's config.toml, broken after the run.
    let broken = tmp.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    let high = preset.replace("gamma = 0.9", "gamma = \"high\"");
    std::fs::write(broken.join("config.toml"), &high).unwrap();
    let broken_config = broken.join("config.toml");
    let before = snapshot(&tmp);
    let fresh = tmp.join("fresh");
    let fresh_s = fresh.to_str().unwrap();
    let schedule = "expected a number, or a table { kind = \"linear\" | \"exponential\", start, \
                    end, iterations }";
    let string = |p: &Path| p.to_str().unwrap().to_string();
    let cases: Vec<(Vec<String>, String)> =
        vec![
        // A schedule without `iterations`, of an unknown kind, with a negative `iterations`.
        (
            vec!["--set".into(), "unit.noise_std={kind=\"linear\",start=2.0,end=0.5}".into()],
            format!(
                "unit.noise_std = {{kind=\"linear\",start=2.0,end=0.5}} (from --set): \
                 {schedule}; `iterations` is missing"
            ),
        ),
        (
            vec![
                "--set".into(),
                "unit.noise_std={kind=\"wobble\",start=2.0,end=0.5,iterations=9}".into(),
            ],
            "`kind` must be \"linear\" or \"exponential\", got \"wobble\"".into(),
        ),
        (
            vec![
                "--set".into(),
                "unit.temperature={kind=\"linear\",start=2.0,end=0.5,iterations=-5}".into(),
            ],
            "unit.temperature = {kind=\"linear\",start=2.0,end=0.5,iterations=-5} (from --set): \
             expected a number, or a table"
                .into(),
        ),
        (
            vec!["--set".into(), "dial.learning_rate=abc".into()],
            "dial.learning_rate = abc (from --set): expected a number".into(),
        ),
        (
            vec!["--set".into(), "env.kind=\"matrixx\"".into()],
            "env.kind: unknown environment `matrixx` (did you mean `matrix`?); registered: \
             matrix, speaker-listener, simple-reference, parallel-speaker-listener (from --set)"
                .into(),
        ),
        // A file of one's own: its line and column.
        (
            vec!["--config".into(), string(&fast_toml)],
            format!(
                "dial.learning_rate = \"fast\" (from {}): expected a number",
                at(&fast_toml, &fast, "learning_rate")
            ),
        ),
        (
            vec!["--config".into(), string(&path_toml)],
            format!(
                "unit.noise_std = {{ kind = \"linear\", start = 2.0 }} (from {}): {schedule}; \
                 `end` is missing",
                at(&path_toml, &path, "noise_std")
            ),
        ),
        (
            vec!["--config".into(), string(&gamma_toml)],
            format!(
                "dial.gamma = true (from {}): expected a number",
                at(&gamma_toml, &gamma, "gamma")
            ),
        ),
        (
            vec!["--config".into(), string(&syntax_toml)],
            "TOML parse error at line 3, column 8".into(),
        ),
        // One per table.
        (
            vec!["--set".into(), "env.n_values=\"two\"".into()],
            "env.n_values = \"two\" (from --set): expected a whole number ≥ 0".into(),
        ),
        (
            vec!["--set".into(), "unit.gs_eval_noise=maybe".into()],
            "unit.gs_eval_noise = maybe (from --set): expected true or false".into(),
        ),
        (
            vec![
                "--experiment".into(),
                "error-correction".into(),
                "--set".into(),
                "channel.flips=-1".into(),
            ],
            "channel.flips = -1 (from --set): expected a whole number ≥ 0".into(),
        ),
        (
            vec![
                "--experiment".into(),
                "speaker-listener-coma".into(),
                "--set".into(),
                "coma_dial.critic_lr=x".into(),
            ],
            "coma_dial.critic_lr = x (from --set): expected a number".into(),
        ),
        (
            vec!["--set".into(), "dial.episodes_per_iteration=0".into()],
            "dial.episodes_per_iteration must be at least 1, got 0 (from --set)".into(),
        ),
        (
            vec!["--set".into(), "unit.noise_std=-1".into()],
            "unit.noise_std: noise_std (σ_G) must be a finite number ≥ 0, got -1 (from --set)"
                .into(),
        ),
    ];
    for (more, expected) in &cases {
        let mut args: Vec<&str> = vec!["train", "--out", fresh_s, "--quiet"];
        args.extend(more.iter().map(String::as_str));
        let o = burn_comm(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(expected.as_str()),
            "{args:?}:\n{err}\nlacks\n{expected}"
        );
        for internal in [
            "untagged",
            "invalid type",
            "data did not match",
            "preset simple-matrix",
        ] {
            assert!(!err.contains(internal), "{args:?}: {err}");
        }
        assert!(!fresh.exists(), "{args:?} created --out");
    }
    // A run directory's config.toml, on eval and resume.
    for command in [vec!["eval"], vec!["train", "--resume"]] {
        let mut args = command.clone();
        args.push(broken.to_str().unwrap());
        let o = burn_comm(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        let expected = format!(
            "dial.gamma = \"high\" (from {}): expected a number",
            at(&broken_config, &high, "gamma")
        );
        assert!(err.contains(&expected), "{args:?}: {err} lacks {expected}");
    }
    // A sweep's value.
    let jobs = tmp.join("jobs.txt");
    let o = burn_comm(&[
        "reproduce",
        "--experiments",
        "simple-matrix",
        "--methods",
        "dru",
        "--seeds",
        "1",
        "--sweep",
        "unit.noise_std=1,abc",
        "--emit-jobs",
        jobs.to_str().unwrap(),
        "--allow-dirty",
        "--out",
        fresh_s,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("unit.noise_std = abc (from --sweep): {schedule}")),
        "{err}"
    );
    assert!(!fresh.exists() && !jobs.exists());
    assert_eq!(snapshot(&tmp), before, "nothing written, nothing changed");
    std::fs::remove_dir_all(tmp).unwrap();
}

#[test]
fn verify_reruns_a_committed_run_and_names_what_differs_or_refuses_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/runs/simple-matrix/ste");
    let committed = root.join("seed-0");
    let before = snapshot(&committed);
    let dir = committed.to_str().unwrap();
    let o = burn_comm(&["verify", dir, "--iterations", "200", "--any-commit"]);
    let out = String::from_utf8_lossy(&o.stdout);
    let summary = std::fs::read_to_string(committed.join("summary.json")).unwrap();
    let here = burn_comm::device::cpu_caches().unwrap_or_default();
    if summary.contains(burn_comm::device::cpu_simd_level()) && summary.contains(&here) {
        assert!(o.status.success(), "{out}");
        assert!(
            out.contains("seed-0: identical: 3 rows (iterations 0–200)"),
            "{out}"
        );
    } else {
        assert!(out.contains("recorded on x86-64-v3"), "{out}");
    }
    // A recorded field changed by one part in a thousand.
    let tmp = tempdir("cli-verify");
    let copy = tmp.join("seed-0");
    std::fs::create_dir_all(&copy).unwrap();
    for f in ["config.toml", "summary.json"] {
        std::fs::copy(committed.join(f), copy.join(f)).unwrap();
    }
    let metrics = std::fs::read_to_string(committed.join("metrics.csv")).unwrap();
    let mut lines: Vec<String> = metrics.lines().map(String::from).collect();
    let column = lines[0].split(',').position(|c| c == "train_loss").unwrap();
    // Row 2: iteration 100, the first with a training loss.
    let mut fields: Vec<String> = lines[2].split(',').map(String::from).collect();
    fields[column] = (fields[column].parse::<f64>().unwrap() * 1.001).to_string();
    lines[2] = fields.join(",");
    std::fs::write(copy.join("metrics.csv"), lines.join("\n") + "\n").unwrap();
    let copy_s = copy.to_str().unwrap();
    let o = burn_comm(&["verify", copy_s, "--iterations", "200", "--any-commit"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("train_loss largest 9.99"), "{out}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("1 of 1 runs differ"));
    // Refused: another commit, no summary.json, iterations it cannot compare.
    let refusals: [(Vec<&str>, &str); 4] = [
        (
            vec![dir, "--iterations", "200"],
            "trained by commit 61ca2f086c944fd23b2896bad9cb981596c55bef, this burn-comm was built",
        ),
        (
            vec![root.to_str().unwrap(), "--any-commit"],
            "no summary.json: verify re-runs a finished run directory",
        ),
        (
            vec![dir, "--iterations", "250", "--any-commit"],
            "--iterations must be a multiple of eval_every (100)",
        ),
        (
            vec![dir, "--iterations", "99999", "--any-commit"],
            "--iterations must be between 1 and the last recorded iteration",
        ),
    ];
    for (args, expected) in refusals {
        let o = burn_comm(&[vec!["verify"], args.clone()].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(expected), "{args:?}: {err}");
    }
    assert_eq!(
        snapshot(&committed),
        before,
        "verify writes nothing into a run"
    );
    std::fs::remove_dir_all(tmp).unwrap();
}

#[test]
fn a_failure_while_running_exits_1_and_the_help_documents_the_codes() {
    let tmp = tempdir("cli-runtime");
    let file = tmp.join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let out = file.join("run");
    let mut args = vec!["train", "--out", out.to_str().unwrap(), "--quiet"];
    args.extend(FAST);
    let o = burn_comm(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "an unwritable --out: {err}");
    assert!(err.contains("a-file/run"), "{err}");
    let help = String::from_utf8_lossy(&burn_comm(&["--help"]).stdout).to_string();
    assert!(
        help.contains("Exit codes:") && help.contains("1  a failure while running"),
        "{help}"
    );
    let train = String::from_utf8_lossy(&burn_comm(&["train", "--help"]).stdout).to_string();
    assert!(
        train.contains("[possible values: ste, dru, gs, st-dru, st-gs, rial]"),
        "{train}"
    );
    std::fs::remove_dir_all(tmp).unwrap();
}

#[test]
fn completions_print_for_bash() {
    let o = burn_comm(&["completions", "bash"]);
    assert!(o.status.success());
    let script = String::from_utf8_lossy(&o.stdout);
    assert!(
        script.contains("_burn__comm()") && script.contains("complete -F"),
        "{script}"
    );
    assert!(script.contains("st-dru"), "the methods complete");
}

#[test]
fn logs_appear_with_rust_log_and_not_without() {
    let tmp = tempdir("cli-logs");
    let run = |dir: &str, log: Option<&str>| {
        let out = tmp.join(dir);
        let mut args = vec!["train", "--out", out.to_str().unwrap(), "--quiet"];
        args.extend(FAST);
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_burn-comm"));
        cmd.args(&args).env_remove("RUST_LOG");
        if let Some(l) = log {
            cmd.env("RUST_LOG", l);
        }
        let o = cmd.output().unwrap();
        assert!(o.status.success());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let logged = run("with", Some("burn_comm_train=debug"));
    for line in ["configuration resolved", "checkpoint written", "evaluation"] {
        assert!(logged.contains(line), "{line} missing from {logged}");
    }
    let quiet = run("without", None);
    assert!(quiet.trim().is_empty(), "quiet by default: {quiet}");
    std::fs::remove_dir_all(tmp).unwrap();
}

/// `metrics.csv` without its wall-time column.
fn metrics_without_wall(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(2);
            f.join(",")
        })
        .collect()
}

#[test]
fn seeds_train_as_one_population_writing_each_seeds_run_and_resume_together() {
    let tmp = tempdir("cli-seeds");
    let (pop, single) = (tmp.join("pop"), tmp.join("single"));
    let small = [
        "--set",
        "eval_every=2",
        "--set",
        "eval_episodes=4",
        "--set",
        "checkpoint_every=2",
        "--set",
        "dial.episodes_per_iteration=4",
        "--iterations",
        "6",
        "--quiet",
    ];
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--experiment", "simple-matrix"];
        args.extend(extra);
        args.extend(small);
        let o = burn_comm(&args);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    train(&["--seeds", "0-1", "--out", pop.to_str().unwrap()]);
    train(&["--seed", "1", "--out", single.to_str().unwrap()]);
    let member = pop.join("seed-1");
    for f in [
        "config.toml",
        "metrics.csv",
        "summary.json",
        "checkpoints/latest",
    ] {
        assert!(member.join(f).is_file(), "{f}");
    }
    assert_eq!(metrics_without_wall(&member), metrics_without_wall(&single));
    // Stopped as a crash would, then resumed as one population: the same rows.
    let resumed = tmp.join("resumed");
    let resumed_s = resumed.to_str().unwrap();
    train(&["--seeds", "0-1", "--out", resumed_s, "--stop-after", "3"]);
    let o = burn_comm(&["train", "--resume", resumed_s, "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for s in ["seed-0", "seed-1"] {
        assert_eq!(
            metrics_without_wall(&resumed.join(s)),
            metrics_without_wall(&pop.join(s)),
            "{s}"
        );
    }
    // `eval` reads a member's directory as any run's.
    let o = burn_comm(&["eval", member.to_str().unwrap(), "--episodes", "4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(tmp).unwrap();
}
