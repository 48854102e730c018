//! The report's statistics: the paper's final-10 % mean ± std, and bootstrap confidence
//! intervals (the learning curves' bands).

use std::collections::BTreeMap;

use burn_comm_envs::EnvRng;
use plotters::prelude::*;

use crate::experiment::metrics::mean_std;

use super::cell_name;
use super::collect::{CellKey, Point, RunRecord};
use super::figures::{color, palette};

/// Bootstrap resamples per band point by default (the paper: 25).
pub const BOOTSTRAP_RESAMPLES: usize = 25;

/// The `p`-quantile (0..=1) of a sorted sample, linearly interpolated.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    let pos = p * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// The bootstrap 95 % interval of the mean of `sample`: `resamples` resamples with replacement,
/// the 2.5 % and 97.5 % quantiles of their means.
pub fn bootstrap_ci(sample: &[f64], resamples: usize, rng: &mut EnvRng) -> (f64, f64) {
    let n = sample.len();
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| sample[rng.below(n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    (quantile(&means, 0.025), quantile(&means, 0.975))
}

/// One curve per cell: (name, colour, points (iteration, mean, lo, hi)).
pub(crate) type Band = Vec<(String, RGBColor, Vec<(f64, f64, f64, f64)>)>;

pub(super) fn bands(
    curves: &[(&CellKey, Vec<&RunRecord>)],
    value: fn(&Point) -> f64,
    resamples: usize,
    rng: &mut EnvRng,
) -> Band {
    let labelled = curves.iter().any(|(k, _)| k.2.is_some());
    curves
        .iter()
        .enumerate()
        .map(|(i, (key, runs))| {
            let mut at: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
            for r in runs {
                for p in &r.points {
                    let v = value(p);
                    if v.is_finite() {
                        at.entry(p.iteration).or_default().push(v);
                    }
                }
            }
            let pts = at
                .into_iter()
                .map(|(it, v)| {
                    let (mean, _) = mean_std(&v);
                    let (lo, hi) = bootstrap_ci(&v, resamples, rng);
                    (it as f64, mean, lo, hi)
                })
                .collect();
            // The paper's cells keep one colour per method across figures; a figure with
            // labelled cells colours them in order.
            let colour = if labelled {
                palette(i)
            } else {
                color(&key.1, i)
            };
            (cell_name(key), colour, pts)
        })
        .collect()
}

/// The pooled mean ± std of the final-10 % evaluations of `runs` (team, sum over agents).
pub(super) fn final_stats(runs: &[&RunRecord]) -> ((f64, f64), (f64, f64)) {
    let finals: Vec<&Point> = runs.iter().flat_map(|r| r.finals()).collect();
    let team: Vec<f64> = finals.iter().map(|p| p.team).collect();
    let sum: Vec<f64> = finals.iter().map(|p| p.sum).collect();
    (mean_std(&team), mean_std(&sum))
}
