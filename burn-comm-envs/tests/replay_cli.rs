//! `burn-comm-replay` as a user runs it.

use std::path::PathBuf;
use std::process::Command;

use burn_comm_envs::trace::{max_deviation, replay};

fn golden(scenario: &str, seed: u64) -> String {
    let p = manifest_dir()
        .join("tests/golden")
        .join(scenario)
        .join(format!("seed_{seed}.json"));
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn replays_a_directory_reports_bad_files_by_name_and_exits_2() {
    let dir = std::env::temp_dir().join(format!("burn-comm-replay-{}", std::process::id()));
    let (input, out) = (dir.join("in"), dir.join("out"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(input.join("sl")).unwrap();
    std::fs::create_dir_all(input.join("sr")).unwrap();
    std::fs::write(
        input.join("sl/a.json"),
        golden("simple_speaker_listener_v4", 1000),
    )
    .unwrap();
    std::fs::write(input.join("sr/b.json"), golden("simple_reference_v3", 2003)).unwrap();
    std::fs::write(input.join("sr/broken.json"), "{\"scenario\": ").unwrap();
    let unknown =
        golden("simple_reference_v3", 2004).replace("simple_reference_v3", "simple_push_v3");
    std::fs::write(input.join("unknown.json"), unknown).unwrap();

    let run = Command::new(env!("CARGO_BIN_EXE_burn-comm-replay"))
        .arg(&input)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("broken.json: malformed JSON"), "{stderr}");
    assert!(
        stderr.contains("unknown.json: unknown scenario `simple_push_v3`"),
        "{stderr}"
    );

    // The good traces were still written, under the same relative paths, and they replay
    // exactly: the written floats round-trip.
    for (rel, scenario, seed) in [
        ("sl/a.json", "simple_speaker_listener_v4", 1000),
        ("sr/b.json", "simple_reference_v3", 2003),
    ] {
        let written: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(rel)).unwrap()).unwrap();
        let reference: serde_json::Value = serde_json::from_str(&golden(scenario, seed)).unwrap();
        assert_eq!(max_deviation(&reference, &written).unwrap(), 0.0, "{rel}");
        assert_eq!(
            replay(&written).unwrap()["steps"],
            written["steps"],
            "{rel}"
        );
    }
    assert!(!out.join("sr/broken.json").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn missing_arguments_exit_2_with_usage() {
    let run = Command::new(env!("CARGO_BIN_EXE_burn-comm-replay"))
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&run.stderr).contains("usage: burn-comm-replay INPUT --out OUTDIR")
    );
}

/// The crate's directory: cargo's run-time value first, so that a test binary reused from a
/// target directory built at another checkout path still finds this checkout's files.
fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
