//! `burn-comm verify DIR…`: re-runs run directories from what they record (configuration,
//! seed, commit, iterations) with this binary, and compares every `metrics.csv` column but the
//! wall time with the recorded rows.
//!
//! Equal text is equal bits (Rust prints the shortest decimal that reads back as the same
//! float), so a verdict is *identical* or lists, per column that differs, the largest
//! difference (relative, absolute below 1 in magnitude) and the first iteration where the two
//! part. Bit-equal re-runs need the recording's CPU: Flex's SIMD level and cache geometry
//! (`summary.json`'s `cpu_simd` and `cpu_caches`), which the verdict names.
//!
//! A directory is re-run as its single run. A member of a population (`train --seeds`,
//! `reproduce --population`) takes its mean columns from its population's `[P, n]` rows, and
//! those can part from its single run's in the last bits: `together` re-runs the directories
//! given as the one population they were trained in.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::tensor::Device;

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::members::Setup;
use crate::run::{Run, Summary};

/// What to verify, and how.
#[derive(Clone, Debug, Default)]
pub struct VerifyOptions {
    /// Verify only the rows up to this iteration (a multiple of the runs' `eval_every`).
    pub iterations: Option<usize>,
    /// Compare although the run's commit is not this binary's.
    pub any_commit: bool,
    /// Re-run the directories as one population (in the order given), as they were trained.
    pub together: bool,
}

/// One column that differs between the recording and the re-run.
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnDifference {
    /// The column.
    pub column: String,
    /// Its largest difference (relative; absolute below 1; infinite where a field is not a
    /// number or is missing on one side).
    pub largest: f64,
    /// The first iteration where the two differ.
    pub first_iteration: usize,
}

/// One directory's verdict.
#[derive(Clone, Debug)]
pub struct Verdict {
    /// The run directory.
    pub dir: PathBuf,
    /// The rows compared (iterations 0 to `iterations`).
    pub rows: usize,
    /// The last iteration compared.
    pub iterations: usize,
    /// Whether this CPU has the recording's SIMD level and cache geometry.
    pub same_cpu: bool,
    /// The recording's SIMD level and caches, as `summary.json` has them.
    pub recorded_cpu: String,
    /// The columns that differ (empty: identical), and a missing row count, as `rows`.
    pub differences: Vec<ColumnDifference>,
}

impl Verdict {
    /// Whether every compared field is equal.
    pub fn identical(&self) -> bool {
        self.differences.is_empty()
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let here = format!(
            "{} ({})",
            burn_comm::device::cpu_simd_level(),
            burn_comm::device::cpu_caches().unwrap_or_default()
        );
        let cpu = match self.same_cpu {
            true => format!("on the recording's CPU, {here}"),
            false => format!("recorded on {}, re-run on {here}", self.recorded_cpu),
        };
        let what = format!(
            "{} rows (iterations 0–{}), every column but wall_time_s",
            self.rows, self.iterations
        );
        if self.identical() {
            return write!(f, "{}: identical: {what}; {cpu}", self.dir.display());
        }
        let columns: Vec<String> = self
            .differences
            .iter()
            .map(|d| {
                format!(
                    "{} largest {:.3e}, first at iteration {}",
                    d.column, d.largest, d.first_iteration
                )
            })
            .collect();
        let n = self.differences.len();
        write!(
            f,
            "{}: differs in {n} column{}: {}; {what}; {cpu}",
            self.dir.display(),
            if n == 1 { "" } else { "s" },
            columns.join("; ")
        )
    }
}

/// A run directory as verify reads it.
struct Recorded {
    dir: PathBuf,
    config: RunConfig,
    summary: Summary,
    rows: Vec<Row>,
}

/// One `metrics.csv` row: column → field.
type Row = BTreeMap<String, String>;

/// Verifies `dirs` with this binary (`built_from`: its commit), on `device`.
pub fn verify(
    dirs: &[PathBuf],
    options: &VerifyOptions,
    built_from: Option<&str>,
    device: &Device,
    setup: &Setup,
) -> Result<Vec<Verdict>, TrainError> {
    let recorded = dirs
        .iter()
        .map(|d| read_recorded(d, options, built_from))
        .collect::<Result<Vec<_>, _>>()?;
    let iterations = recorded
        .iter()
        .map(|r| compared_iterations(r, options))
        .collect::<Result<Vec<_>, _>>()?;
    let groups: Vec<Vec<usize>> = match options.together {
        true => {
            check_one_population(&recorded, &iterations)?;
            vec![(0..recorded.len()).collect()]
        }
        false => (0..recorded.len()).map(|i| vec![i]).collect(),
    };
    let mut verdicts = Vec::new();
    for group in groups {
        let configs: Vec<RunConfig> = group
            .iter()
            .map(|&i| RunConfig {
                iterations: iterations[i],
                checkpoint_every: 0,
                ..recorded[i].config.clone()
            })
            .collect();
        let outs: Vec<PathBuf> = group
            .iter()
            .map(|i| {
                std::env::temp_dir().join(format!("burn-comm-verify-{}-{i}", std::process::id()))
            })
            .collect();
        let rerun = rerun(configs, &outs, device, setup);
        let rows: Vec<Result<Vec<Row>, TrainError>> = outs
            .iter()
            .map(|out| read_rows(&out.join("metrics.csv")))
            .collect();
        for out in &outs {
            let _ = std::fs::remove_dir_all(out);
        }
        rerun?;
        for (&i, got) in group.iter().zip(rows) {
            verdicts.push(compare(&recorded[i], iterations[i], &got?));
        }
    }
    Ok(verdicts)
}

fn rerun(
    configs: Vec<RunConfig>,
    outs: &[PathBuf],
    device: &Device,
    setup: &Setup,
) -> Result<(), TrainError> {
    let mut run = Run::create_members(configs, outs, true, device, setup)?;
    run.train(None, |_, _| {})?;
    Ok(())
}

/// A run directory's record: refused without `summary.json`, or trained by another commit
/// (unless `--any-commit`), or with networks or a unit the command line cannot rebuild.
fn read_recorded(
    dir: &Path,
    options: &VerifyOptions,
    built_from: Option<&str>,
) -> Result<Recorded, TrainError> {
    let name = dir.display().to_string();
    let summary_path = dir.join("summary.json");
    if !summary_path.is_file() {
        return Err(TrainError::Malformed(
            name,
            "no summary.json: verify re-runs a finished run directory (config.toml, metrics.csv, \
             summary.json)"
                .into(),
        ));
    }
    let summary = Summary::read(dir).ok_or_else(|| {
        TrainError::Malformed(summary_path.display().to_string(), "does not parse".into())
    })?;
    // An unrecorded commit matches nothing, not even a binary that has none.
    let same = summary.git_commit.is_some() && summary.git_commit.as_deref() == built_from;
    if !options.any_commit && !same {
        let show = |c: Option<&str>| c.unwrap_or("no recorded commit").to_string();
        return Err(TrainError::Unsupported(format!(
            "{name}: trained by commit {}, this burn-comm was built from {}: build that commit to \
             verify the run, or pass --any-commit to compare anyway",
            show(summary.git_commit.as_deref()),
            show(built_from)
        )));
    }
    let config = RunConfig::load(&dir.join("config.toml"), &[])?;
    if let Some(networks) = &config.networks {
        return Err(TrainError::Unsupported(format!(
            "{name}: trained with networks of its own (`{networks}`): re-run it through the \
             library with their factory (Training::networks)"
        )));
    }
    if let Some(unit) = &config.unit.custom {
        return Err(TrainError::Unsupported(format!(
            "{name}: trained with a unit of its own (`{unit}`): re-run it through the library \
             with the unit"
        )));
    }
    let rows = read_rows(&dir.join("metrics.csv"))?;
    Ok(Recorded {
        dir: dir.to_path_buf(),
        config,
        summary,
        rows,
    })
}

/// The last iteration to compare: `--iterations`, or the recording's last row.
fn compared_iterations(r: &Recorded, options: &VerifyOptions) -> Result<usize, TrainError> {
    let last = r.rows.last().map_or(0, iteration_of);
    let Some(n) = options.iterations else {
        return Ok(last);
    };
    let bad = |expected: String| TrainError::Value {
        field: "--iterations".into(),
        expected,
        value: n.to_string(),
    };
    if n == 0 || n > last {
        return Err(bad(format!(
            "between 1 and the last recorded iteration of {} ({last})",
            r.dir.display()
        )));
    }
    if !n.is_multiple_of(r.config.eval_every) {
        return Err(bad(format!(
            "a multiple of eval_every ({}) of {}",
            r.config.eval_every,
            r.dir.display()
        )));
    }
    Ok(n)
}

/// Directories re-run together must be one population's: the same configuration but the seed,
/// and the same iterations to compare.
fn check_one_population(recorded: &[Recorded], iterations: &[usize]) -> Result<(), TrainError> {
    let first = &recorded[0];
    for (r, &n) in recorded.iter().zip(iterations) {
        let same = RunConfig {
            seed: first.config.seed,
            ..r.config.clone()
        } == first.config;
        if !same || n != iterations[0] {
            return Err(TrainError::Unsupported(format!(
                "--together: {} and {} are not one population's members (configurations that \
                 differ in more than the seed, or other iterations to compare)",
                first.dir.display(),
                r.dir.display()
            )));
        }
    }
    Ok(())
}

fn iteration_of(row: &Row) -> usize {
    row.get("iteration")
        .and_then(|v| v.parse().ok())
        .unwrap_or(usize::MAX)
}

fn read_rows(path: &Path) -> Result<Vec<Row>, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::error::read_err(path, e))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    if !header.contains(&"iteration") {
        return Err(TrainError::Malformed(
            path.display().to_string(),
            "no `iteration` column".into(),
        ));
    }
    Ok(lines
        .map(|l| {
            header
                .iter()
                .map(|h| h.to_string())
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect())
}

/// |a − b| / max(1, |a|, |b|), infinite where either is not a number.
fn difference(a: &str, b: &str) -> f64 {
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(a), Ok(b)) if a.is_nan() && b.is_nan() => 0.0,
        (Ok(a), Ok(b)) => (a - b).abs() / a.abs().max(b.abs()).max(1.0),
        _ => f64::INFINITY,
    }
}

/// The recorded rows up to `iterations` against the re-run's.
fn compare(recorded: &Recorded, iterations: usize, got: &[Row]) -> Verdict {
    let want: Vec<&Row> = recorded
        .rows
        .iter()
        .filter(|r| iteration_of(r) <= iterations)
        .collect();
    let mut columns: BTreeMap<String, ColumnDifference> = BTreeMap::new();
    let mut note = |column: &str, d: f64, iteration: usize| {
        let entry = columns
            .entry(column.to_string())
            .or_insert(ColumnDifference {
                column: column.to_string(),
                largest: 0.0,
                first_iteration: iteration,
            });
        entry.largest = entry.largest.max(d);
    };
    for (w, g) in want.iter().zip(got) {
        let it = iteration_of(w);
        let keys: std::collections::BTreeSet<&String> = w.keys().chain(g.keys()).collect();
        for column in keys {
            if column == "wall_time_s" {
                continue;
            }
            // A column one side lacks (a file of an older schema) reads as empty.
            let (a, b) = (w.get(column), g.get(column));
            let (a, b) = (a.map_or("", String::as_str), b.map_or("", String::as_str));
            match (a, b) {
                (a, b) if a == b => {}
                ("", _) | (_, "") => note(column, f64::INFINITY, it),
                (a, b) => note(column, difference(a, b), it),
            }
        }
    }
    if want.len() != got.len() {
        let first = want.len().min(got.len());
        let at = want
            .get(first)
            .copied()
            .or(got.get(first))
            .map_or(0, iteration_of);
        note("rows", f64::INFINITY, at);
    }
    let s = &recorded.summary;
    let same_cpu = s.cpu_simd.as_deref() == Some(burn_comm::device::cpu_simd_level())
        && s.cpu_caches.is_some()
        && s.cpu_caches == burn_comm::device::cpu_caches();
    let unrecorded = || "unrecorded".to_string();
    Verdict {
        dir: recorded.dir.clone(),
        rows: want.len(),
        iterations,
        same_cpu,
        recorded_cpu: format!(
            "{} ({})",
            s.cpu_simd.clone().unwrap_or_else(unrecorded),
            s.cpu_caches.clone().unwrap_or_else(unrecorded)
        ),
        differences: columns.into_values().collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(fields: &[(&str, &str)]) -> Row {
        fields
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    fn recorded(rows: Vec<Row>) -> Recorded {
        Recorded {
            dir: PathBuf::from("run"),
            config: RunConfig::preset("simple-matrix").unwrap(),
            summary: serde_json::from_str(
                r#"{"experiment": "simple-matrix", "method": "dru", "seed": 0,
                "planned_iterations": 200, "final_evaluations": 1, "final_return_mean": 0,
                "final_return_std": 0, "best_return": 0, "wall_time_s": 1}"#,
            )
            .unwrap(),
            rows,
        }
    }

    #[test]
    fn a_run_without_a_recorded_commit_is_refused_without_any_commit() {
        let dir =
            std::env::temp_dir().join(format!("burn-comm-verify-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let config = RunConfig::preset("simple-matrix").unwrap();
        std::fs::write(dir.join("config.toml"), config.to_toml()).unwrap();
        std::fs::write(dir.join("metrics.csv"), "iteration,wall_time_s\n0,0.1\n").unwrap();
        let s = recorded(Vec::new()).summary;
        std::fs::write(dir.join("summary.json"), serde_json::to_string(&s).unwrap()).unwrap();
        let options = VerifyOptions::default();
        for built in [None, Some("abc")] {
            let e = read_recorded(&dir, &options, built).err().unwrap();
            assert!(
                e.to_string()
                    .contains("trained by commit no recorded commit"),
                "{e}"
            );
        }
        let any = VerifyOptions {
            any_commit: true,
            ..options
        };
        assert!(read_recorded(&dir, &any, None).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn equal_fields_are_identical_and_the_wall_time_is_not_compared() {
        let want = vec![
            row(&[("iteration", "0"), ("loss", "1.5"), ("wall_time_s", "0.1")]),
            row(&[
                ("iteration", "100"),
                ("loss", "0.5"),
                ("wall_time_s", "0.2"),
            ]),
        ];
        let got = vec![
            row(&[("iteration", "0"), ("loss", "1.5"), ("wall_time_s", "9")]),
            row(&[("iteration", "100"), ("loss", "0.5"), ("wall_time_s", "9")]),
        ];
        let v = compare(&recorded(want), 100, &got);
        assert!(v.identical(), "{v}");
        assert_eq!(v.rows, 2);
    }

    #[test]
    fn a_difference_names_its_column_largest_value_and_first_iteration() {
        let want = vec![
            row(&[("iteration", "0"), ("loss", "2"), ("ret", "1")]),
            row(&[("iteration", "100"), ("loss", "0.5"), ("ret", "3")]),
            row(&[("iteration", "200"), ("loss", "0.25"), ("ret", "4")]),
            row(&[("iteration", "300"), ("loss", "9"), ("ret", "9")]),
        ];
        let got = vec![
            row(&[("iteration", "0"), ("loss", "2"), ("ret", "1")]),
            row(&[("iteration", "100"), ("loss", "0.5001"), ("ret", "3")]),
            row(&[("iteration", "200"), ("loss", "0.26"), ("ret", "4")]),
        ];
        // Rows after the compared iterations are left out.
        let v = compare(&recorded(want.clone()), 200, &got);
        assert_eq!(v.differences.len(), 1, "{v}");
        let d = &v.differences[0];
        assert_eq!((d.column.as_str(), d.first_iteration), ("loss", 100));
        assert!(
            (d.largest - 0.01).abs() < 1e-12,
            "absolute below 1: {}",
            d.largest
        );
        // A row the re-run lacks.
        let v = compare(&recorded(want), 300, &got);
        let rows = v.differences.iter().find(|d| d.column == "rows").unwrap();
        assert_eq!((rows.largest, rows.first_iteration), (f64::INFINITY, 300));
        assert_eq!(difference("4", "2"), 0.5, "relative above 1");
        assert_eq!(difference("x", "2"), f64::INFINITY);
    }
}
