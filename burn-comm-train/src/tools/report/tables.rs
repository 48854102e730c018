//! TABLE.md: the paper's Table 5 beside ours, every cell with its provenance, and the
//! directories left out; the binary-vs-symbols comparison of REPORT.md.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Deserialize;

use crate::run::Summary;

use super::collect::{CellKey, RunRecord, Skipped};
use super::statistics::final_stats;
use super::{METHODS, experiment_order, unit_order};

#[derive(Deserialize)]
pub(super) struct PaperTable {
    pub(super) methods: Vec<String>,
    pub(super) experiment: Vec<PaperRow>,
}

#[derive(Deserialize)]
pub(super) struct PaperRow {
    pub(super) name: String,
    pub(super) title: String,
    pub(super) mean: Vec<f64>,
    pub(super) std: Vec<f64>,
}

/// Binary messages (`base`) beside categorical ones (`symbols`, the same preset with
/// `env.vocab_size`): per unit, the final-10 % team return of both.
pub(super) fn binary_vs_symbols(
    cells: &BTreeMap<CellKey, Vec<&RunRecord>>,
    base: &str,
    symbols: &str,
) -> String {
    let describe = |exp: &str| {
        cells
            .iter()
            .find(|(k, _)| k.0 == exp)
            .map(|(_, r)| match r[0].config.message() {
                crate::experiment::config::Message::Bits(b) => format!("{b} bits"),
                crate::experiment::config::Message::Symbols { length, vocab } => {
                    format!("{length} symbol(s) of K = {vocab}")
                }
            })
            .unwrap_or_else(|| "—".into())
    };
    let mut units: Vec<&String> = cells
        .keys()
        .filter(|k| (k.0 == base || k.0 == symbols) && k.2.is_none())
        .map(|k| &k.1)
        .collect();
    units.sort_by_key(|u| unit_order(u));
    units.dedup();
    let mut s = format!(
        "### Binary vs categorical messages (beyond the paper)\n\n`{base}` and `{symbols}` differ \
         only in the message: {} vs {}, everything else the same preset (hyperparameters, budget, \
         seeds). Team return over the final 10 % of training iterations, mean ± std over every \
         evaluation of every seed (n = seeds).\n\n| unit | {} | {} |\n|---|---|---|\n",
        describe(base),
        describe(symbols),
        describe(base),
        describe(symbols)
    );
    for unit in units {
        let cell = |exp: &str| match cells.get(&(exp.to_string(), unit.clone(), None)) {
            Some(runs) => {
                let ((m, sd), _) = final_stats(runs);
                format!("{m:.3} ± {sd:.3} (n = {})", runs.len())
            }
            None => "—".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            unit.to_uppercase(),
            cell(base),
            cell(symbols)
        );
    }
    s.push('\n');
    s
}

/// The first 12 digits of a commit id, keeping a `-dirty` mark.
pub(super) fn short_commit(commit: &str) -> String {
    let id = commit.trim_end_matches("-dirty");
    let mut short: String = id.chars().take(12).collect();
    short.push_str(&commit[id.len()..]);
    short
}

/// The distinct values of `f` over `runs` (`not recorded` for runs without it), joined.
pub(super) fn distinct(runs: &[&RunRecord], f: impl Fn(&Summary) -> Option<String>) -> String {
    let mut v: Vec<String> = runs
        .iter()
        .map(|r| {
            r.summary
                .as_ref()
                .and_then(&f)
                .unwrap_or_else(|| "not recorded".into())
        })
        .collect();
    v.sort();
    v.dedup();
    v.join(", ")
}

/// TABLE.md: the paper's Table 5 for its cells (unlabelled runs of the paper's experiments),
/// ours beside the paper's; then every cell found, with its provenance; then the directories
/// left out.
pub(super) fn table_markdown(
    paper: &PaperTable,
    cells: &BTreeMap<CellKey, Vec<&RunRecord>>,
    skipped: &[Skipped],
) -> String {
    let mut s = String::from("# Results: return over the final 10 % of training iterations\n\n");
    let paper_cell = |name: &str, m: &str| {
        let row = paper.experiment.iter().find(|r| r.name == name)?;
        let i = METHODS.iter().position(|x| x.name() == m)?;
        Some((row.mean[i], row.std[i]))
    };
    if cells
        .keys()
        .any(|k| k.2.is_none() && paper_cell(&k.0, &k.1).is_some())
    {
        s.push_str(&table5_markdown(paper, cells));
    }
    s.push_str(
        "\n## Every cell\n\nOne row per (experiment, method, label) found in the run directories' \
         `config.toml`; n = seeds. Return: the team return (mean over agents), mean ± std over \
         every evaluation in the final 10 % of training iterations of every seed; the paper's \
         value only where the paper has the cell. Budget, iterations, code and the CPU's SIMD \
         level from each run's `summary.json` (`not recorded`: written before these fields \
         existed); runs re-run bit-equal on a CPU of the same level only.\n\n\
         | experiment | method | label | n | return (team) | sum over agents | paper | budget | iterations | burn-comm | commit | CPU SIMD |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut keys: Vec<&CellKey> = cells.keys().collect();
    keys.sort_by_key(|k| (experiment_order(paper, &k.0), unit_order(&k.1), k.2.clone()));
    for key in keys {
        let runs = &cells[key];
        let ((mean, std), (sum_mean, sum_std)) = final_stats(runs);
        let paper_value = match (&key.2, paper_cell(&key.0, &key.1)) {
            (None, Some((m, sd))) => {
                let outside = (mean - m).abs() > sd;
                format!("{m:.3} ± {sd:.3}{}", if outside { " †" } else { "" })
            }
            _ => "—".into(),
        };
        let iterations: Vec<String> = {
            let mut v: Vec<String> = runs
                .iter()
                .map(|r| r.config.iterations.to_string())
                .collect();
            v.dedup();
            v
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {mean:.3} ± {std:.3} | {sum_mean:.3} ± {sum_std:.3} | {paper_value} | {} | {} | {} | {} | {} |",
            key.0,
            key.1,
            key.2.as_deref().unwrap_or("—"),
            runs.len(),
            distinct(runs, |s| s.budget.clone()),
            iterations.join(", "),
            distinct(runs, |s| s.burn_comm_version.clone()),
            distinct(runs, |s| s.git_commit.as_deref().map(short_commit)),
            distinct(runs, |s| s.cpu_simd.clone()),
        );
    }
    if !skipped.is_empty() {
        s.push_str("\n## Skipped directories\n\n| directory | why |\n|---|---|\n");
        for sk in skipped {
            let _ = writeln!(s, "| {} | {} |", sk.dir.display(), sk.reason);
        }
    }
    s
}

/// The paper's Table 5 layout: ours (pooled mean ± std of the final-10 % evaluations over all
/// seeds) beside the paper's, per experiment and method, and the same in the other return
/// convention.
pub(super) fn table5_markdown(
    paper: &PaperTable,
    cells: &BTreeMap<CellKey, Vec<&RunRecord>>,
) -> String {
    let mut s = String::from(
        "## Table 5\n\n\
         Ours: mean ± std over every evaluation in the final 10 % of training iterations of every \
         seed (n = seeds); paper: Table 5 of Vanneste et al. (5 runs), from \
         `burn-comm-train/data/paper-table5.toml`. Return convention: the team return, the mean \
         over agents of their returns — with a shared reward (matrix games, speaker listener, \
         parallel speaker listener) the team reward counted once, and for simple reference the \
         mean over the two agents; these fit the paper's numbers (the sum over agents, below, \
         would put the paper beyond the goal-known level on speaker listener). A cell is marked \
         † when our mean is outside the paper's mean ± std. Only unlabelled runs of the paper's \
         presets count here; every cell is in the next table.\n\n",
    );
    let header = |s: &mut String| {
        s.push_str("| experiment |");
        for m in &paper.methods {
            let _ = write!(s, " {} |", m.to_uppercase());
        }
        s.push_str("\n|---|");
        for _ in &paper.methods {
            s.push_str("---|");
        }
        s.push('\n');
    };
    header(&mut s);
    let mut sums = String::new();
    for row in &paper.experiment {
        let _ = write!(s, "| {} |", row.title);
        let mut sum_row = format!("| {} |", row.title);
        let mut any = false;
        for (i, m) in METHODS.iter().enumerate() {
            match cells.get(&(row.name.clone(), m.name().to_string(), None)) {
                Some(runs) => {
                    let ((mean, std), (sm, ss)) = final_stats(runs);
                    let outside = (mean - row.mean[i]).abs() > row.std[i];
                    let _ = write!(
                        s,
                        " {mean:.3} ± {std:.3}{} (n = {}) / {:.3} ± {:.3} |",
                        if outside { " †" } else { "" },
                        runs.len(),
                        row.mean[i],
                        row.std[i]
                    );
                    let _ = write!(sum_row, " {sm:.3} ± {ss:.3} |");
                    any = true;
                }
                None => {
                    let _ = write!(s, " — / {:.3} ± {:.3} |", row.mean[i], row.std[i]);
                    sum_row.push_str(" — |");
                }
            }
        }
        s.push('\n');
        if any {
            sums.push_str(&sum_row);
            sums.push('\n');
        }
    }
    s.push_str("\nOurs in the other convention, the sum over agents of their returns:\n\n");
    header(&mut s);
    s.push_str(&sums);
    s
}
