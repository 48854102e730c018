//! `burn-comm report`, `diagnose`, `verify` and `migrate`: the table and figures of run
//! directories, COMA-DIAL's diagnostics of them, their re-runs compared with their records, and
//! older metrics files brought to today's columns.

use std::path::{Path, PathBuf};

use crate::TrainError;

pub(super) fn report(dir: &Path, out: &Path, resamples: usize) -> Result<(), TrainError> {
    let files = crate::tools::report::write_report(dir, out, resamples)?;
    for f in files.written {
        say!("wrote {}", f.display());
    }
    for s in files.skipped {
        say!("skipped {}: {}", s.dir.display(), s.reason);
    }
    Ok(())
}

pub(super) fn diagnose(dirs: &[PathBuf]) -> Result<(), TrainError> {
    let table = crate::tools::diagnose::diagnose(dirs)?;
    say!("{}", table.trim_end());
    Ok(())
}

pub(super) fn verify(
    dirs: &[PathBuf],
    options: &crate::tools::verify::VerifyOptions,
    device_name: &str,
    registry: &crate::experiment::registry::Registry,
) -> Result<(), TrainError> {
    let device = super::common::device(device_name)?;
    let setup = crate::Setup {
        registry: registry.clone(),
        unit: None,
    };
    let built_from = super::reproduce::BUILT_FROM;
    let verdicts = crate::tools::verify::verify(dirs, options, built_from, &device, &setup)?;
    for v in &verdicts {
        say!("{v}");
    }
    let differ = verdicts.iter().filter(|v| !v.identical()).count();
    match differ {
        0 => Ok(()),
        n => Err(TrainError::RunFailed(format!(
            "{n} of {} runs differ from their re-run",
            verdicts.len()
        ))),
    }
}

pub(super) fn migrate(dir: &Path) -> Result<(), TrainError> {
    let mut stack = vec![dir.to_path_buf()];
    let (mut changed, mut same) = (0, 0);
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d)
            .map_err(|e| TrainError::Read(d.display().to_string(), e.to_string()))?;
        for entry in entries.flatten() {
            if entry.path().is_dir() && entry.file_name() != "checkpoints" {
                stack.push(entry.path());
            }
        }
        let path = d.join("metrics.csv");
        if path.is_file() {
            if crate::experiment::metrics::migrate_file(&path)? {
                say!("migrated {}", path.display());
                changed += 1;
            } else {
                same += 1;
            }
        }
    }
    say!("{changed} metrics files migrated, {same} already in today's columns");
    Ok(())
}
