//! `burn-comm report`, `diagnose` and `migrate`: the table and figures of run directories,
//! COMA-DIAL's diagnostics of them, and older metrics files brought to today's columns.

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
