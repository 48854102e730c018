//! Checkpoints: a trainer's modules, optimizer states and small state files, written so that a
//! crash never leaves a half-written one.
//!
//! ```text
//! RUN/checkpoints/latest        the name of the newest complete checkpoint
//! RUN/checkpoints/iter-N/       what the trainer saves (DIAL: agents.bpk, target.bpk,
//!                               optimizer.bpk; COMA-DIAL: agents, critics, target critics,
//!                               both optimizers, coma_state.json) and state.json
//! ```
//! A checkpoint is written into a temporary directory and renamed into place, then `latest` is
//! replaced by write-then-rename ([`write_atomic`]), so the previous checkpoint stays usable
//! until the new one is complete. Modules and optimizers use Burn's burnpack format.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use burn::module::Module;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::{TrainError, io_err};

/// The run-level state of a checkpoint (`state.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct CheckpointState {
    /// Training iterations done.
    pub(crate) iteration: usize,
    /// Wall-clock seconds of the run so far.
    pub(crate) wall_time_s: f64,
    /// The CPUs that trained the run up to this checkpoint, carried through a crash and a
    /// resume on another machine into `summary.json`. Absent in checkpoints written before it
    /// was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) trained_on: Option<TrainedOn>,
}

/// The CPUs a run was trained on, as `summary.json` records them: each field is every machine's
/// value, distinct ones joined by `+` in the order they trained. A field is absent where one of
/// them is not known: a part trained on a GPU, a geometry gemm did not report, or iterations from
/// a checkpoint written before it was recorded.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct TrainedOn {
    /// The SIMD levels ([`burn_comm::device::cpu_simd_level`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) cpu_simd: Option<String>,
    /// The cache geometries ([`burn_comm::device::cpu_caches`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) cpu_caches: Option<String>,
    /// The machines ([`burn_comm::device::machine`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) machine: Option<String>,
}

impl TrainedOn {
    /// What trained the iterations before, then those on `now`: a field stays known only where
    /// both are.
    pub(crate) fn then(&self, now: &TrainedOn) -> TrainedOn {
        fn join(before: &Option<String>, now: &Option<String>) -> Option<String> {
            let (before, now) = (before.as_deref()?, now.as_deref()?);
            Some(if before.split('+').any(|v| v == now) {
                before.to_string()
            } else {
                format!("{before}+{now}")
            })
        }
        TrainedOn {
            cpu_simd: join(&self.cpu_simd, &now.cpu_simd),
            cpu_caches: join(&self.cpu_caches, &now.cpu_caches),
            machine: join(&self.machine, &now.machine),
        }
    }
}

/// Writes a checkpoint under `root` (`RUN/checkpoints`): `save` fills a temporary directory,
/// which is renamed to `iter-N` and named by `latest`; older checkpoints are removed after.
pub(crate) fn write_checkpoint(
    root: &Path,
    state: &CheckpointState,
    save: impl FnOnce(&Path) -> Result<(), TrainError>,
) -> Result<(), TrainError> {
    let name = format!("iter-{:08}", state.iteration);
    let tmp = root.join(format!(".tmp-{name}"));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
    }
    fs::create_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
    save(&tmp)?;
    save_json(state, &tmp, "state.json")?;
    let dest = root.join(&name);
    if dest.exists() {
        fs::remove_dir_all(&dest).map_err(|e| io_err(&dest, e))?;
    }
    fs::rename(&tmp, &dest).map_err(|e| io_err(&dest, e))?;
    write_atomic(&root.join("latest"), name.as_bytes())?;
    tracing::debug!(iteration = state.iteration, dir = %dest.display(), "checkpoint written");
    // Older checkpoints are no longer needed once `latest` names the new one.
    for entry in fs::read_dir(root).map_err(|e| io_err(root, e))?.flatten() {
        let n = entry.file_name().to_string_lossy().to_string();
        if n.starts_with("iter-") && n != name {
            fs::remove_dir_all(entry.path()).map_err(|e| io_err(&entry.path(), e))?;
        }
    }
    Ok(())
}

/// The newest complete checkpoint of run directory `run` and its state.
pub(crate) fn latest_checkpoint(run: &Path) -> Result<(PathBuf, CheckpointState), TrainError> {
    let latest = run.join("checkpoints").join("latest");
    let name = fs::read_to_string(&latest).map_err(|_| {
        TrainError::Checkpoint(
            run.display().to_string(),
            "no checkpoint to resume from (checkpoints/latest is missing)".into(),
        )
    })?;
    let dir = run.join("checkpoints").join(name.trim());
    let state: CheckpointState = load_json(&dir, "state.json")?;
    tracing::debug!(iteration = state.iteration, dir = %dir.display(), "checkpoint found");
    Ok((dir, state))
}

/// Writes `module` to `dir/name` (Burn's burnpack format).
pub(crate) fn save_module<M: Module>(module: &M, dir: &Path, name: &str) -> Result<(), TrainError> {
    let path = dir.join(name);
    module
        .clone()
        .save_file(&path)
        .map_err(|e| io_err(&path, e))
}

/// Loads `dir/name` into `module`; a missing or corrupt file is a checkpoint error naming it.
pub(crate) fn load_module<M: Module>(module: M, dir: &Path, name: &str) -> Result<M, TrainError> {
    let path = dir.join(name);
    module.try_load_file(&path).map_err(|e| corrupt(&path, &e))
}

/// Writes `value` as JSON to `dir/name`.
pub(crate) fn save_json<T: Serialize>(value: &T, dir: &Path, name: &str) -> Result<(), TrainError> {
    let path = dir.join(name);
    let json = serde_json::to_string(value).expect("checkpoint state serializes");
    fs::write(&path, json).map_err(|e| io_err(&path, e))
}

/// Reads the JSON file `dir/name`; a missing or malformed one is a checkpoint error naming it.
pub(crate) fn load_json<T: DeserializeOwned>(dir: &Path, name: &str) -> Result<T, TrainError> {
    let path = dir.join(name);
    let text = fs::read_to_string(&path).map_err(|e| corrupt(&path, &e))?;
    serde_json::from_str(&text).map_err(|e| corrupt(&path, &e))
}

fn corrupt(path: &Path, e: &dyn std::fmt::Display) -> TrainError {
    TrainError::Checkpoint(path.display().to_string(), format!("cannot load: {e}"))
}

/// Writes `bytes` to a temporary file beside `path`, then renames it over `path`: readers see
/// the old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let mut f = File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(|e| io_err(&tmp, e))?;
    fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::TrainedOn;

    fn on(simd: Option<&str>, caches: Option<&str>) -> TrainedOn {
        TrainedOn {
            cpu_simd: simd.map(str::to_string),
            cpu_caches: caches.map(str::to_string),
            machine: None,
        }
    }

    #[test]
    fn the_machines_are_joined_as_the_cpus_are() {
        let named = |machine: &str| TrainedOn {
            machine: Some(machine.to_string()),
            ..on(Some("x86-64-v3"), Some("L1d 32"))
        };
        let (a, b) = (
            named("AMD EPYC, 2 CPUs, linux x86_64"),
            named("Intel Xeon, 8 CPUs, linux x86_64"),
        );
        let both = a.then(&b);
        assert_eq!(
            both.machine.as_deref(),
            Some("AMD EPYC, 2 CPUs, linux x86_64+Intel Xeon, 8 CPUs, linux x86_64")
        );
        assert_eq!(both.then(&a), both);
        assert_eq!(b.then(&TrainedOn::default()).machine, None, "then on a GPU");
    }

    #[test]
    fn another_cpu_is_joined_once_in_the_order_it_trained() {
        let v3 = on(Some("x86-64-v3"), Some("L1d 32"));
        let v4 = on(Some("x86-64-v4"), Some("L1d 48"));
        let both = v3.then(&v4);
        assert_eq!(both, on(Some("x86-64-v3+x86-64-v4"), Some("L1d 32+L1d 48")));
        assert_eq!(
            both.then(&v3),
            both,
            "a machine already named is not named again"
        );
        assert_eq!(both.then(&v4), both);
        assert_eq!(v3.then(&v3), v3, "resumed on the same machine");
    }

    #[test]
    fn a_field_unknown_before_or_now_stays_unknown() {
        let cpu = on(Some("x86-64-v4"), Some("L1d 48"));
        let gpu = TrainedOn::default();
        assert_eq!(gpu.then(&cpu), gpu, "trained on a GPU, then on a CPU");
        assert_eq!(cpu.then(&gpu), gpu, "trained on a CPU, then on a GPU");
        let no_caches = on(Some("x86-64-v4"), None);
        assert_eq!(
            no_caches.then(&cpu),
            no_caches,
            "caches of the first part unknown"
        );
        assert_eq!(cpu.then(&no_caches), no_caches);
    }
}
