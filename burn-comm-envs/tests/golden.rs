//! Replays the golden traces recorded from mpe2 1.1.1 (`tools/mpe_golden.py`): positions,
//! velocities, physical observations and rewards must match within 1e-9.

use std::path::PathBuf;

use burn_comm_envs::trace::{max_deviation, replay};

fn traces(scenario: &str) -> Vec<PathBuf> {
    let dir = manifest_dir().join("tests/golden").join(scenario);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
}

fn check(scenario: &str) {
    let files = traces(scenario);
    assert_eq!(files.len(), 10, "{scenario}: expected 10 golden episodes");
    let mut worst = 0.0f64;
    for f in files {
        let trace: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
        let replayed = replay(&trace).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let dev =
            max_deviation(&trace, &replayed).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(dev <= 1e-9, "{}: max deviation {dev:e}", f.display());
        worst = worst.max(dev);
    }
    println!("{scenario}: max deviation {worst:e}");
}

#[test]
fn speaker_listener_replays_mpe2_within_1e_9() {
    check("simple_speaker_listener_v4");
}

#[test]
fn simple_reference_replays_mpe2_within_1e_9() {
    check("simple_reference_v3");
}

#[test]
fn parallel_speaker_listener_replays_the_mpe2_core_within_1e_9() {
    check("parallel_speaker_listener");
}

#[test]
fn a_perturbed_trace_is_detected() {
    // The comparison must be able to fail: nudge one recorded reward.
    let f = &traces("simple_reference_v3")[0];
    let mut trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
    let r = trace["steps"][3]["rewards"]["agent_1"].as_f64().unwrap();
    trace["steps"][3]["rewards"]["agent_1"] = serde_json::json!(r + 1e-7);
    let replayed = replay(&trace).unwrap();
    let dev = max_deviation(&trace, &replayed).unwrap();
    assert!(dev > 9e-8 && dev < 1.1e-7, "{dev:e}");
}

#[test]
fn bad_traces_give_errors_that_name_the_problem() {
    let f = &traces("simple_speaker_listener_v4")[0];
    let trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
    let mut unknown = trace.clone();
    unknown["scenario"] = serde_json::json!("simple_tag_v3");
    assert!(
        replay(&unknown)
            .unwrap_err()
            .to_string()
            .starts_with("unknown scenario `simple_tag_v3`")
    );
    let mut short = trace.clone();
    short["steps"][2]["actions"]
        .as_object_mut()
        .unwrap()
        .remove("listener_0");
    assert_eq!(
        replay(&short).unwrap_err().to_string(),
        "step 3: expected 2 actions, got 1"
    );
}

/// The crate's directory: cargo's run-time value first, so that a test binary reused from a
/// target directory built at another checkout path still finds this checkout's files.
fn manifest_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
