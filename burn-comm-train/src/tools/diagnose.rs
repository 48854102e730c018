//! `burn-comm diagnose DIR…`: COMA-DIAL's training diagnostics of run directories, one Markdown
//! row per cell (experiment, method, label), means over its seeds.
//!
//! Columns: the final return (the mean of the evaluations at iterations ≥ 90 % of the last,
//! then mean ± std over seeds), the evaluation's policy entropy (nats; ln 5 = 1.609 is uniform)
//! at iteration 100, 800 and at the end, the smallest greedy-action fraction at the end (a move
//! the greedy policy never takes is 0), the critic loss over the first ⌊T/2⌋ steps and over the
//! rest (first row after iteration 0, and the final 10 %), the mean actor learning rate over the
//! first 500 iterations (α_max there means the learning-rate scaling never slowed the actor),
//! and the spread max_u − min_u of the critic's counterfactual Q over an agent's actions (mean
//! over the first 500 iterations and over the final 10 %; "—" in files of schema 4, which lack
//! it). A column a file lacks reads as NaN (`nan`). Unfinished runs are left out.
//!
//! Reads each run's `config.toml` and `metrics.csv` through [`Metrics`], the one metrics reader.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::experiment::metrics::{Metrics, mean_std};

/// One finished run's diagnostics (NaN where its metrics lack the column).
#[derive(Clone, Debug, PartialEq)]
pub struct RunDiagnostics {
    /// (experiment, method, label; empty: the preset).
    pub cell: (String, String, String),
    /// Mean evaluation return over the rows at iterations ≥ 90 % of the last.
    pub final_return: f64,
    /// Policy entropy at iteration 100, 800 and the last row.
    pub entropy: [f64; 3],
    /// The smallest greedy-action fraction of the last row.
    pub min_greedy: f64,
    /// Critic loss, early and late steps, of the first row after iteration 0.
    pub critic_first: [f64; 2],
    /// Critic loss, early and late steps, over the final rows.
    pub critic_final: [f64; 2],
    /// Mean actor learning rate over the rows after iteration 0 up to iteration 500.
    pub lr_500: f64,
    /// Mean critic Q spread up to iteration 500 and over the final rows.
    pub q_spread: [f64; 2],
}

/// Every run directory below `root` (a directory holding `config.toml` and `metrics.csv`),
/// sorted by path.
fn run_dirs(root: &Path, out: &mut Vec<PathBuf>) -> Result<(), TrainError> {
    if root.join("config.toml").is_file() && root.join("metrics.csv").is_file() {
        out.push(root.to_path_buf());
    }
    let entries = std::fs::read_dir(root).map_err(|e| crate::error::read_err(root, e))?;
    for entry in entries.flatten() {
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            run_dirs(&entry.path(), out)?;
        }
    }
    Ok(())
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        f64::NAN
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Column `name` as numbers, all NaN where the file lacks it.
fn column(m: &Metrics, name: &str) -> Result<Vec<f64>, String> {
    if m.column(name).is_err() {
        return Ok(vec![f64::NAN; m.rows.len()]);
    }
    m.values(name)
}

/// The diagnostics of the run in `dir`; `None` if it has not reached its iterations.
pub fn run_diagnostics(dir: &Path) -> Result<Option<RunDiagnostics>, TrainError> {
    let config = RunConfig::load(&dir.join("config.toml"), &[])?;
    let path = dir.join("metrics.csv");
    let m = Metrics::read(&path)?;
    let bad = |e: String| TrainError::Malformed(path.display().to_string(), e);
    let it = m.iterations().map_err(bad)?;
    let Some(&last) = it.last() else {
        return Ok(None);
    };
    if last < config.iterations {
        return Ok(None);
    }
    let col = |name: &str| column(&m, name).map_err(bad);
    let final_rows: Vec<usize> = (0..it.len())
        .filter(|&i| it[i] as f64 >= 0.9 * last as f64)
        .collect();
    let early_rows: Vec<usize> = (1..it.len()).filter(|&i| it[i] <= 500).collect();
    let over = |v: &[f64], rows: &[usize]| mean(&rows.iter().map(|&i| v[i]).collect::<Vec<_>>());
    let at = |v: &[f64], iteration: usize| {
        it.iter()
            .position(|&i| i >= iteration)
            .map_or(f64::NAN, |i| v[i])
    };
    let second = |v: &[f64]| v.get(1).copied().unwrap_or(f64::NAN);
    let (entropy, lr) = (col("eval_policy_entropy")?, col("actor_lr")?);
    let (early, late) = (
        col("train_critic_loss_early")?,
        col("train_critic_loss_late")?,
    );
    let spread = col("train_q_spread")?;
    let greedy = m.column("eval_greedy_actions").ok().map_or(f64::NAN, |c| {
        let fractions = m.rows[m.rows.len() - 1][c]
            .split('|')
            .filter(|role| !role.is_empty())
            .flat_map(|role| {
                role.split(';')
                    .map(|v| v.parse::<f64>().unwrap_or(f64::NAN))
            });
        fractions.fold(f64::NAN, f64::min)
    });
    Ok(Some(RunDiagnostics {
        cell: (
            config.experiment.clone(),
            config.method.to_string(),
            config.label.clone().unwrap_or_default(),
        ),
        final_return: over(&col("eval_return_mean")?, &final_rows),
        entropy: [at(&entropy, 100), at(&entropy, 800), entropy[it.len() - 1]],
        min_greedy: greedy,
        critic_first: [second(&early), second(&late)],
        critic_final: [over(&early, &final_rows), over(&late, &final_rows)],
        lr_500: over(&lr, &early_rows),
        q_spread: [over(&spread, &early_rows), over(&spread, &final_rows)],
    }))
}

/// `v` as Python's `format(v, ".{digits}f")` writes it (`nan` for NaN).
fn fixed(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "nan".into()
    } else {
        format!("{v:.digits$}")
    }
}

/// `v` as `format(v, ".2e")` writes it: `1.00e-03`.
fn sci(v: f64) -> String {
    if v.is_nan() {
        return "nan".into();
    }
    let s = format!("{v:.2e}");
    let (mantissa, exp) = s.split_once('e').expect("an exponent");
    let (sign, digits) = match exp.strip_prefix('-') {
        Some(d) => ('-', d),
        None => ('+', exp),
    };
    format!("{mantissa}e{sign}{digits:0>2}")
}

/// The diagnostics table of every finished run below `roots`: one row per cell, means over its
/// seeds.
pub fn diagnose(roots: &[PathBuf]) -> Result<String, TrainError> {
    let mut dirs = Vec::new();
    for root in roots {
        if !root.is_dir() {
            return Err(crate::error::read_err(root, "not a directory"));
        }
        run_dirs(root, &mut dirs)?;
    }
    dirs.sort();
    let mut cells: BTreeMap<(String, String, String), Vec<RunDiagnostics>> = BTreeMap::new();
    for dir in &dirs {
        if let Some(d) = run_diagnostics(dir)? {
            cells.entry(d.cell.clone()).or_default().push(d);
        }
    }
    let mut out = String::from(
        "| experiment | method | change | seeds | final return | H(π) at 100 / 800 / end \
         | min greedy fraction (end) | critic loss early / late, first row | \
         critic loss early / late, final 10 % | mean α, iterations ≤ 500 | \
         Q spread, iterations ≤ 500 / final 10 % |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for ((experiment, method, label), runs) in &cells {
        let m = |f: &dyn Fn(&RunDiagnostics) -> f64| mean(&runs.iter().map(f).collect::<Vec<_>>());
        let finals: Vec<f64> = runs.iter().map(|r| r.final_return).collect();
        let std = if finals.len() > 1 {
            mean_std(&finals).1
        } else {
            0.0
        };
        let dash = |v: f64| {
            if v.is_nan() {
                "—".into()
            } else {
                fixed(v, 3)
            }
        };
        let _ = writeln!(
            out,
            "| {experiment} | {method} | {} | {} | {} ± {} | {} / {} / {} | {} | {} / {} | {} / {} | {} | {} / {} |",
            if label.is_empty() { "preset" } else { label },
            runs.len(),
            fixed(m(&|r| r.final_return), 2),
            fixed(std, 2),
            fixed(m(&|r| r.entropy[0]), 2),
            fixed(m(&|r| r.entropy[1]), 2),
            fixed(m(&|r| r.entropy[2]), 2),
            fixed(m(&|r| r.min_greedy), 3),
            fixed(m(&|r| r.critic_first[0]), 3),
            fixed(m(&|r| r.critic_first[1]), 3),
            fixed(m(&|r| r.critic_final[0]), 3),
            fixed(m(&|r| r.critic_final[1]), 3),
            sci(m(&|r| r.lr_500)),
            dash(m(&|r| r.q_spread[0])),
            dash(m(&|r| r.q_spread[1])),
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_as_the_table_always_wrote_them() {
        assert_eq!(sci(0.001), "1.00e-03");
        assert_eq!(sci(2.5e12), "2.50e+12");
        assert_eq!(sci(f64::NAN), "nan");
        assert_eq!(fixed(-17.456, 2), "-17.46");
        assert_eq!(fixed(f64::NAN, 3), "nan");
    }

    #[test]
    fn a_run_is_diagnosed_from_its_metrics_columns() {
        let dir = std::env::temp_dir().join(format!("diagnose-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut config = RunConfig::preset("speaker-listener-coma").unwrap();
        config.iterations = 1000;
        std::fs::write(dir.join("config.toml"), config.to_toml()).unwrap();
        let csv = "iteration,eval_return_mean,eval_policy_entropy,eval_greedy_actions,actor_lr,train_critic_loss_early,train_critic_loss_late,train_q_spread\n\
                   0,-50,1.6,0.2;0.2;0.2;0.2;0.2,,,,\n\
                   100,-40,1.5,0.1;0.3;0.2;0.2;0.2,0.001,2,4,0.5\n\
                   500,-30,1.2,0.1;0.3;0.2;0.2;0.2,0.0005,1,3,1.5\n\
                   900,-20,1.0,0;0.5;0.5;0;0|0.2;0.8,0.0002,0.5,1,2\n\
                   1000,-10,0.8,0;0.5;0.5;0;0|0.1;0.9,0.0001,0.25,0.5,3\n";
        std::fs::write(dir.join("metrics.csv"), csv).unwrap();
        let d = run_diagnostics(&dir).unwrap().expect("finished");
        assert_eq!(d.final_return, -15.0); // rows at iterations ≥ 900
        assert_eq!(d.entropy, [1.5, 1.0, 0.8]); // the first rows at ≥ 100 and ≥ 800, the last
        assert_eq!(d.min_greedy, 0.0);
        assert_eq!(d.critic_first, [2.0, 4.0]);
        assert_eq!(d.critic_final, [0.375, 0.75]);
        assert!((d.lr_500 - 0.00075).abs() < 1e-12); // iterations 100 and 500
        assert_eq!(d.q_spread, [1.0, 2.5]);
        let table = diagnose(std::slice::from_ref(&dir)).unwrap();
        let row = table.lines().nth(2).unwrap();
        assert_eq!(
            row,
            "| speaker-listener-coma | st-dru | preset | 1 | -15.00 ± 0.00 | 1.50 / 1.00 / 0.80 \
             | 0.000 | 2.000 / 4.000 | 0.375 / 0.750 | 7.50e-04 | 1.000 / 2.500 |"
        );
        // An unfinished run is left out.
        config.iterations = 2000;
        std::fs::write(dir.join("config.toml"), config.to_toml()).unwrap();
        assert!(run_diagnostics(&dir).unwrap().is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
