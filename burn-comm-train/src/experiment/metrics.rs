//! `metrics.csv`: one row per evaluation, appended and flushed as the run goes.
//!
//! Columns: iteration, env steps, wall time, the evaluation's team return (mean, std), its sum
//! over agents and communication amplitude; the training means since the previous row (loss,
//! return, amplitude, and for COMA-DIAL the critic loss and the actor's learning rate); each
//! agent's evaluation return.

use crate::stats::{EvalResult, IterationStats};

/// The header line of a run with `n_agents` agents.
pub(crate) fn metrics_header(n_agents: usize) -> String {
    let mut h = String::from(
        "iteration,env_steps,wall_time_s,eval_return_mean,eval_return_std,\
         eval_return_agent_sum,eval_comm_amplitude,train_loss,train_return,\
         train_comm_amplitude,train_critic_loss,actor_lr",
    );
    for a in 0..n_agents {
        h.push_str(&format!(",eval_return_agent_{a}"));
    }
    h.push('\n');
    h
}

/// The row of an evaluation `r` after `iteration` iterations (`env_steps` steps, `wall_s`
/// seconds), with the training means `train` since the previous row (none before training).
pub(crate) fn metrics_row(
    iteration: usize,
    env_steps: usize,
    wall_s: f64,
    r: &EvalResult,
    train: Option<&Accumulator>,
) -> String {
    let mut row = format!(
        "{iteration},{env_steps},{wall_s:.3},{},{},{},{}",
        r.team_mean, r.team_std, r.sum_mean, r.comm_amplitude
    );
    match train {
        Some(acc) => row.push_str(&acc.fields()),
        None => row.push_str(",,,,,"),
    }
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
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let it = f.first().and_then(|v| v.parse().ok());
            let ret = f.get(3).and_then(|v| v.parse().ok());
            it.zip(ret)
                .ok_or_else(|| format!("row {} is malformed: {line}", i + 1))
        })
        .collect()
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
    fn metrics_rows_parse_and_malformed_rows_are_named() {
        let text = "iteration,env_steps,w,ret\n0,0,0.1,1.5\n100,6400,2.0,2.5\n";
        assert_eq!(parse_metrics(text).unwrap(), vec![(0, 1.5), (100, 2.5)]);
        let err = parse_metrics("h\n0,0,0.1,x\n").unwrap_err();
        assert!(err.contains("row 1"), "{err}");
    }

    #[test]
    fn a_row_has_a_field_for_every_column_of_the_header() {
        let r = EvalResult::from_returns(&[1.0, 2.0], 2, 0.5);
        let header = metrics_header(2);
        let columns = header.trim_end().split(',').count();
        assert_eq!(
            metrics_row(0, 0, 0.0, &r, None)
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
        });
        let row = metrics_row(1, 2, 0.5, &r, Some(&acc));
        assert_eq!(row.trim_end().split(',').count(), columns);
        assert_eq!(row, "1,2,0.500,1.5,0,3,0.5,1,2,3,,,1,2\n");
    }
}
