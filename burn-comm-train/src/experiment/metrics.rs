//! `metrics.csv`: one row per evaluation, appended and flushed as the run goes.
//!
//! Columns: iteration, env steps, wall time, the evaluation's team return (mean, std), its sum
//! over agents and communication amplitude; the training means since the previous row (loss,
//! return, amplitude, and for COMA-DIAL the critic loss and the actor's learning rate); the
//! unit's σ_G and τ; for COMA-DIAL the diagnostics (the critic loss over the first and the
//! second half of the steps, the spread max − min of the critic's counterfactual Q over an
//! agent's actions, the evaluation's mean policy entropy in nats and its greedy-action
//! fractions, `a₀;a₁;…` per acting role, roles joined by `|`); the evaluation's return over the
//! oracle's, where the environment has one; each agent's evaluation return.

use std::path::Path;

use crate::error::{TrainError, read_err};
use crate::stats::{EvalResult, IterationStats};

/// The version of the columns a run writes: 6 since `eval_return_normalised` (the return over
/// the oracle's, where the environment has one); 5 added `train_q_spread` (COMA-DIAL); 4 added the
/// COMA-DIAL diagnostics
/// `train_critic_loss_early`, `train_critic_loss_late`, `eval_policy_entropy` and
/// `eval_greedy_actions`; 3 added `unit_noise_std` and `unit_temperature` (the schedules'
/// values); 2 added `train_critic_loss` and `actor_lr` (COMA-DIAL); files of version 1 lack
/// all of them.
pub const METRICS_SCHEMA: u32 = 6;

/// Columns a file of an older schema may lack; migrated, they are empty ("not recorded").
const ADDED_SINCE_SCHEMA_1: [&str; 10] = [
    "train_critic_loss",
    "actor_lr",
    "unit_noise_std",
    "unit_temperature",
    "train_critic_loss_early",
    "train_critic_loss_late",
    "train_q_spread",
    "eval_policy_entropy",
    "eval_greedy_actions",
    "eval_return_normalised",
];

/// A metrics file read by column name: the one reader of `report`, `plot`, `eval`, resume and
/// the summary.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    /// The header's column names.
    pub columns: Vec<String>,
    /// The rows' fields, as written (empty where not measured).
    pub rows: Vec<Vec<String>>,
}

impl Metrics {
    /// Parses a metrics file; a row with another number of fields than the header is an error
    /// naming it.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header = lines.next().ok_or("empty file (no header)")?;
        let columns: Vec<String> = header.split(',').map(str::to_string).collect();
        let rows = lines
            .enumerate()
            .map(|(i, line)| {
                let fields: Vec<String> = line.split(',').map(str::to_string).collect();
                if fields.len() == columns.len() {
                    Ok(fields)
                } else {
                    Err(format!(
                        "row {} has {} fields, the header {}: {line}",
                        i + 1,
                        fields.len(),
                        columns.len()
                    ))
                }
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { columns, rows })
    }

    /// Reads and parses `path`.
    pub fn read(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| read_err(path, e))?;
        Self::parse(&text).map_err(|e| TrainError::Malformed(path.display().to_string(), e))
    }

    /// The index of column `name`.
    pub fn column(&self, name: &str) -> Result<usize, String> {
        self.columns
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| format!("no column `{name}`"))
    }

    /// Column `name` as numbers: NaN where the field is empty; an unparsable field is an error
    /// naming its row.
    pub fn values(&self, name: &str) -> Result<Vec<f64>, String> {
        let c = self.column(name)?;
        self.rows
            .iter()
            .enumerate()
            .map(|(i, r)| match r[c].as_str() {
                "" => Ok(f64::NAN),
                v => v
                    .parse::<f64>()
                    .map_err(|_| format!("row {}: `{v}` in column {name} is not a number", i + 1)),
            })
            .collect()
    }

    /// The `iteration` column.
    pub fn iterations(&self) -> Result<Vec<usize>, String> {
        let c = self.column("iteration")?;
        self.rows
            .iter()
            .enumerate()
            .map(|(i, r)| {
                r[c].parse()
                    .map_err(|_| format!("row {}: bad iteration `{}`", i + 1, r[c]))
            })
            .collect()
    }

    /// The CSV text.
    pub fn to_csv(&self) -> String {
        let mut out = self.columns.join(",");
        out.push('\n');
        for r in &self.rows {
            out.push_str(&r.join(","));
            out.push('\n');
        }
        out
    }

    /// This file in today's columns `expected` (the header a run writes today): itself
    /// when the columns are the same; the rows with empty fields in the columns an older
    /// schema lacks; an error naming the missing and unknown columns for anything else.
    pub fn migrate(&self, expected: &[String]) -> Result<Self, String> {
        self.migrate_filling(expected, |_, _| None)
    }

    /// [`Metrics::migrate`], with `fill(column, iteration)` giving the field of a missing
    /// column where it is known (the unit's σ_G and τ from the run's configuration), empty
    /// where it gives none.
    pub fn migrate_filling(
        &self,
        expected: &[String],
        fill: impl Fn(&str, usize) -> Option<String>,
    ) -> Result<Self, String> {
        if self.columns == expected {
            return Ok(self.clone());
        }
        let missing: Vec<&String> = expected
            .iter()
            .filter(|c| !self.columns.contains(c))
            .collect();
        let unknown: Vec<&String> = self
            .columns
            .iter()
            .filter(|c| !expected.contains(c))
            .collect();
        let in_order = expected
            .iter()
            .filter(|c| self.columns.contains(c))
            .eq(self.columns.iter());
        let older = unknown.is_empty()
            && in_order
            && missing
                .iter()
                .all(|c| ADDED_SINCE_SCHEMA_1.contains(&c.as_str()));
        if !older {
            let list = |v: &[&String]| {
                if v.is_empty() {
                    "none".to_string()
                } else {
                    v.iter().map(|c| c.as_str()).collect::<Vec<_>>().join(", ")
                }
            };
            return Err(format!(
                "its columns are not this version's (missing: {}; unknown: {}{})",
                list(&missing),
                list(&unknown),
                if in_order { "" } else { "; in another order" }
            ));
        }
        let its = self.iterations()?;
        let rows = self
            .rows
            .iter()
            .zip(its)
            .map(|(r, it)| {
                expected
                    .iter()
                    .map(|c| match self.columns.iter().position(|x| x == c) {
                        Some(i) => r[i].clone(),
                        None => fill(c, it).unwrap_or_default(),
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            columns: expected.to_vec(),
            rows,
        })
    }
}

/// The unit's σ_G or τ of `config` at `iteration`, as [`metrics_row`] writes it, for the
/// columns `unit_noise_std` and `unit_temperature` (None for any other column).
pub(crate) fn unit_field(
    config: &crate::experiment::config::RunConfig,
    column: &str,
    iteration: usize,
) -> Option<String> {
    match column {
        "unit_noise_std" => Some(config.unit.noise_std.at(iteration).to_string()),
        "unit_temperature" => Some(config.unit.temperature.at(iteration).to_string()),
        _ => None,
    }
}

/// Rewrites the metrics file `path` in today's columns if it is of an older schema (see
/// [`Metrics::migrate`]; σ_G and τ are filled in from the `config.toml` beside it); returns
/// whether it changed. Anything it cannot migrate is an error
/// and the file is left as it was.
pub fn migrate_file(path: &Path) -> Result<bool, TrainError> {
    let m = Metrics::read(path)?;
    let n_agents = m
        .columns
        .iter()
        .filter(|c| c.starts_with("eval_return_agent_") && *c != "eval_return_agent_sum")
        .count();
    let expected: Vec<String> = metrics_header(n_agents)
        .trim_end()
        .split(',')
        .map(str::to_string)
        .collect();
    let config = path
        .parent()
        .map(|d| d.join("config.toml"))
        .filter(|c| c.is_file())
        .and_then(|c| crate::experiment::config::RunConfig::load(&c, &[]).ok());
    let migrated = m
        .migrate_filling(&expected, |column, it| {
            unit_field(config.as_ref()?, column, it)
        })
        .map_err(|e| TrainError::Malformed(path.display().to_string(), e))?;
    if migrated == m {
        return Ok(false);
    }
    crate::checkpoint::write_atomic(path, migrated.to_csv().as_bytes())?;
    Ok(true)
}

/// The header line of a run with `n_agents` agents.
pub(crate) fn metrics_header(n_agents: usize) -> String {
    let mut h = String::from(
        "iteration,env_steps,wall_time_s,eval_return_mean,eval_return_std,\
         eval_return_agent_sum,eval_comm_amplitude,train_loss,train_return,\
         train_comm_amplitude,train_critic_loss,actor_lr,unit_noise_std,unit_temperature,\
         train_critic_loss_early,train_critic_loss_late,train_q_spread,eval_policy_entropy,\
         eval_greedy_actions,eval_return_normalised",
    );
    for a in 0..n_agents {
        h.push_str(&format!(",eval_return_agent_{a}"));
    }
    h.push('\n');
    h
}

/// The row of an evaluation `r` after `iteration` iterations (`env_steps` steps, `wall_s`
/// seconds), with the training means `train` since the previous row (none before training) and
/// the unit's σ_G and τ at `iteration` (their schedules' values).
pub(crate) fn metrics_row(
    iteration: usize,
    env_steps: usize,
    wall_s: f64,
    r: &EvalResult,
    train: Option<&Accumulator>,
    unit: (f64, f64),
) -> String {
    let mut row = format!(
        "{iteration},{env_steps},{wall_s:.3},{},{},{},{}",
        r.team_mean, r.team_std, r.sum_mean, r.comm_amplitude
    );
    match train {
        Some(acc) => row.push_str(&acc.fields()),
        None => row.push_str(",,,,,"),
    }
    row.push_str(&format!(",{},{}", unit.0, unit.1));
    match train {
        Some(acc) => row.push_str(&acc.diagnostics()),
        None => row.push_str(",,,"),
    }
    let entropy = r.policy_entropy.map(|h| h.to_string()).unwrap_or_default();
    row.push_str(&format!(",{entropy},{}", r.greedy_actions_field()));
    let normalised = r
        .normalised_return
        .map(|v| v.to_string())
        .unwrap_or_default();
    row.push_str(&format!(",{normalised}"));
    for a in &r.per_agent {
        row.push_str(&format!(",{a}"));
    }
    row.push('\n');
    row
}

/// Means of the training statistics since the previous metrics row.
#[derive(Default)]
pub(crate) struct Accumulator {
    n: usize,
    loss: f64,
    ret: f64,
    amp: f64,
    critic: Option<f64>,
    lr: Option<f64>,
    critic_early: Option<f64>,
    critic_late: Option<f64>,
    q_spread: Option<f64>,
}

impl Accumulator {
    pub(crate) fn add(&mut self, s: &IterationStats) {
        self.n += 1;
        self.loss += s.loss as f64;
        self.ret += s.team_return as f64;
        self.amp += s.comm_amplitude as f64;
        if let Some(c) = s.critic_loss {
            *self.critic.get_or_insert(0.0) += c as f64;
        }
        if let Some(l) = s.actor_lr {
            *self.lr.get_or_insert(0.0) += l as f64;
        }
        if let Some(c) = s.critic_loss_early {
            *self.critic_early.get_or_insert(0.0) += c as f64;
        }
        if let Some(c) = s.critic_loss_late {
            *self.critic_late.get_or_insert(0.0) += c as f64;
        }
        if let Some(q) = s.q_spread {
            *self.q_spread.get_or_insert(0.0) += q as f64;
        }
    }

    /// `,critic_loss_early,critic_loss_late,q_spread` (empty where not measured).
    fn diagnostics(&self) -> String {
        let n = self.n.max(1) as f64;
        let opt = |v: Option<f64>| v.map(|v| (v / n).to_string()).unwrap_or_default();
        format!(
            ",{},{},{}",
            opt(self.critic_early),
            opt(self.critic_late),
            opt(self.q_spread)
        )
    }

    /// The mean training loss since the previous row.
    pub(crate) fn mean_loss(&self) -> f64 {
        self.loss / self.n.max(1) as f64
    }

    /// `,loss,return,amplitude,critic_loss,actor_lr` (empty where not measured).
    fn fields(&self) -> String {
        let n = self.n.max(1) as f64;
        let opt = |v: Option<f64>| v.map(|v| (v / n).to_string()).unwrap_or_default();
        format!(
            ",{},{},{},{},{}",
            self.loss / n,
            self.ret / n,
            self.amp / n,
            opt(self.critic),
            opt(self.lr)
        )
    }
}

/// (iteration, eval_return_mean) of every row of a metrics file.
pub fn parse_metrics(text: &str) -> Result<Vec<(usize, f64)>, String> {
    let m = Metrics::parse(text)?;
    Ok(m.iterations()?
        .into_iter()
        .zip(m.values("eval_return_mean")?)
        .collect())
}

/// Mean and population standard deviation (NaN for an empty sample).
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_of_a_known_sample() {
        assert_eq!(mean_std(&[1.0, 3.0]), (2.0, 1.0));
        assert!(mean_std(&[]).0.is_nan());
    }

    #[test]
    fn metrics_rows_parse_by_name_and_malformed_rows_are_named() {
        let text = "iteration,env_steps,eval_return_mean\n0,0,1.5\n100,6400,2.5\n";
        assert_eq!(parse_metrics(text).unwrap(), vec![(0, 1.5), (100, 2.5)]);
        let err = parse_metrics("iteration,eval_return_mean\n0,x\n").unwrap_err();
        assert!(err.contains("row 1"), "{err}");
        let err = parse_metrics("iteration,eval_return_mean\n0,1,2\n").unwrap_err();
        assert!(err.contains("row 1 has 3 fields"), "{err}");
        let m = Metrics::parse("iteration,a\n0,\n").unwrap();
        assert!(
            m.values("a").unwrap()[0].is_nan(),
            "an empty field is not measured"
        );
        assert!(m.values("b").unwrap_err().contains("no column `b`"));
    }

    #[test]
    fn an_older_schema_migrates_and_any_other_header_is_refused() {
        let today: Vec<String> = metrics_header(1)
            .trim_end()
            .split(',')
            .map(String::from)
            .collect();
        let old = "iteration,env_steps,wall_time_s,eval_return_mean,eval_return_std,\
                   eval_return_agent_sum,eval_comm_amplitude,train_loss,train_return,\
                   train_comm_amplitude,eval_return_agent_0\n0,0,0.1,1,0,1,0.5,,,,1\n";
        let m = Metrics::parse(old).unwrap().migrate(&today).unwrap();
        assert_eq!(m.columns, today);
        assert_eq!(m.rows[0].join(","), "0,0,0.1,1,0,1,0.5,,,,,,,,,,,,,,1");
        let bad = Metrics::parse("iteration,eval_return_mean,extra\n0,1,2\n").unwrap();
        let err = bad.migrate(&today).unwrap_err();
        assert!(
            err.contains("missing: env_steps") && err.contains("unknown: extra"),
            "{err}"
        );
    }

    #[test]
    fn a_row_has_a_field_for_every_column_of_the_header() {
        let r = EvalResult::from_returns(&[1.0, 2.0], 2, 0.5);
        let header = metrics_header(2);
        let columns = header.trim_end().split(',').count();
        assert_eq!(
            metrics_row(0, 0, 0.0, &r, None, (2.0, 1.0))
                .trim_end()
                .split(',')
                .count(),
            columns
        );
        let mut acc = Accumulator::default();
        acc.add(&IterationStats {
            loss: 1.0,
            team_return: 2.0,
            comm_amplitude: 3.0,
            critic_loss: None,
            actor_lr: None,
            critic_loss_early: None,
            critic_loss_late: None,
            q_spread: None,
        });
        let row = metrics_row(1, 2, 0.5, &r, Some(&acc), (2.0, 0.5));
        assert_eq!(row.trim_end().split(',').count(), columns);
        assert_eq!(row, "1,2,0.500,1.5,0,3,0.5,1,2,3,,,2,0.5,,,,,,,1,2\n");
        let r = r.with_policy(1.25, vec![vec![0.5, 0.25, 0.25], vec![1.0, 0.0]]);
        let mut acc = Accumulator::default();
        acc.add(&IterationStats {
            loss: 1.0,
            team_return: 2.0,
            comm_amplitude: 3.0,
            critic_loss: Some(0.5),
            actor_lr: Some(0.001),
            critic_loss_early: Some(0.75),
            critic_loss_late: Some(0.25),
            q_spread: Some(1.5),
        });
        let row = metrics_row(1, 2, 0.5, &r, Some(&acc), (2.0, 0.5));
        assert_eq!(row.trim_end().split(',').count(), columns);
        assert_eq!(
            row,
            "1,2,0.500,1.5,0,3,0.5,1,2,3,0.5,0.0010000000474974513,2,0.5,0.75,0.25,1.5,1.25,\
             0.5;0.25;0.25|1;0,,1,2\n"
        );
    }
}
