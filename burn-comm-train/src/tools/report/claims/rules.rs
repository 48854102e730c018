//! The rules that judge a claim on the runs: a paired difference over seeds, every pair of a
//! set, the experiment's 90 % level, the iterations to reach it, the evaluation-noise
//! ablation (the module's list in [`super`]).

use std::collections::BTreeMap;

use super::super::statistics::{OverSeeds, seed_finals};
use super::super::{METHODS, experiment_order};
use super::Assertion::*;
use super::{Assertion, BySeed, Grid, Verdict};

/// a − b over the seeds both have, as a statistic over seeds.
pub(super) fn paired(a: &BySeed, b: &BySeed) -> Option<OverSeeds> {
    let d: Vec<f64> = a.iter().filter_map(|(s, x)| Some(x - b.get(s)?)).collect();
    OverSeeds::of(&d)
}

/// `+0.123 [0.050, 0.200]`, signed.
fn signed(d: &OverSeeds, digits: usize) -> String {
    format!("{:+.d$} [{:.d$}, {:.d$}]", d.mean, d.lo, d.hi, d = digits)
}

/// Each pair of `set` × the other methods, as `(x, y, x − y)`.
fn pairs(grid: &Grid, experiment: &str, set: &[&str]) -> Option<Vec<(String, String, OverSeeds)>> {
    let methods = grid.methods(experiment);
    if set.iter().any(|m| !methods.contains(m)) || methods.len() <= set.len() {
        return None;
    }
    let mut v = Vec::new();
    for x in set {
        for y in methods.iter().filter(|m| !set.contains(m)) {
            v.push((x.to_string(), y.to_string(), grid.paired(experiment, x, y)?));
        }
    }
    Some(v)
}

/// Upper-case method names joined: `GS and ST-GS`.
fn names(set: &[&str]) -> String {
    let v: Vec<String> = set.iter().map(|m| m.to_uppercase()).collect();
    v.join(" and ")
}

/// A judged claim: where (the experiment), the rule, our statistic, the verdict.
type Judged = (String, String, String, Verdict);

/// Where and a rule without the runs it needs.
fn no_runs(where_: String, rule: String) -> Judged {
    (where_, rule, "—".to_string(), Verdict::NoRuns)
}

/// The rule's text, our statistic and the verdict of one assertion.
pub(super) fn judge(grid: &Grid, a: &Assertion) -> Judged {
    match a {
        Better { experiment, a, b } => better(grid, experiment, a, b),
        Best { experiment, set } => ranked(grid, experiment, set, true),
        Worst { experiment, set } => ranked(grid, experiment, set, false),
        Fastest { experiment, method } => fastest(grid, experiment, method),
        Fails { experiment, method } => fails(grid, experiment, method),
        NeverFails { method } => never_fails(grid, method),
        AmongBest { method } => among_best(grid, method),
        Algorithm { better, worse } => algorithm(grid, better, worse),
        WorseIn { set, than, several } => worse_in(grid, set, than, *several),
        EvaluationNoise {
            ablation,
            label,
            experiment,
        } => evaluation_noise(grid, (ablation, label), *experiment),
    }
}

/// Without the evaluation noise − with it, per experiment of the ablation (or `only` that one):
/// each ablation run against the preset run of its experiment, method and seed.
fn evaluation_noise(grid: &Grid, (ablation, label): (&str, &str), only: Option<&str>) -> Judged {
    let rule = format!(
        "without the noise − with it > 0{}, paired by method and seed: the same trained agents \
         (`ablations/{ablation}`, `{label}`)",
        if only.is_some() {
            ""
        } else {
            " in each experiment"
        }
    );
    let mut by_experiment: BTreeMap<(usize, String), Vec<f64>> = BTreeMap::new();
    for r in grid.ablations.get(ablation).into_iter().flatten() {
        let e = &r.config.experiment;
        if r.config.label.as_deref() != Some(label) || only.is_some_and(|o| o != e) {
            continue;
        }
        let preset = grid
            .runs(e, &r.config.unit_name())
            .and_then(|runs| runs.iter().find(|p| p.config.seed == r.config.seed));
        let (Some(preset), Some(&(_, off))) = (preset, seed_finals(&[r], None).first()) else {
            continue;
        };
        if let Some(&(_, on)) = seed_finals(&[preset], None).first() {
            let key = (experiment_order(grid.paper, e).0, e.clone());
            by_experiment.entry(key).or_default().push(off - on);
        }
    }
    let stats: Vec<(String, OverSeeds)> = by_experiment
        .into_iter()
        .filter_map(|((_, e), d)| Some((grid.title(&e), OverSeeds::of(&d)?)))
        .collect();
    if stats.is_empty() {
        return no_runs(only.map_or_else(|| "—".into(), |e| grid.title(e)), rule);
    }
    let where_ = stats
        .iter()
        .map(|(t, _)| t.clone())
        .collect::<Vec<_>>()
        .join(", ");
    let ours = stats
        .iter()
        .map(|(t, d)| {
            let at = if only.is_some() {
                String::new()
            } else {
                format!("{t}: ")
            };
            format!("{at}{} (n = {} runs)", signed(d, 3), d.n)
        })
        .collect::<Vec<_>>()
        .join("; ");
    let verdict = Verdict::all(stats.iter().map(|(_, d)| Verdict::above_zero(d)));
    (where_, rule, ours, verdict)
}

fn better(grid: &Grid, experiment: &str, a: &str, b: &str) -> Judged {
    let rule = format!(
        "{} − {} > 0, paired by seed",
        a.to_uppercase(),
        b.to_uppercase()
    );
    match grid.paired(experiment, a, b) {
        Some(d) => (
            grid.title(experiment),
            rule,
            format!("{} (n = {})", signed(&d, 3), d.n),
            Verdict::above_zero(&d),
        ),
        None => no_runs(grid.title(experiment), rule),
    }
}

/// Best (`best`) or worst: every pair of `set` against the other methods.
fn ranked(grid: &Grid, experiment: &str, set: &[&str], best: bool) -> Judged {
    let rule = format!(
        "{} {} every other method, paired by seed",
        names(set),
        if best { ">" } else { "<" }
    );
    let Some(pairs) = pairs(grid, experiment, set) else {
        return no_runs(grid.title(experiment), rule);
    };
    // Worst is best of the negated differences.
    let oriented = |d: &OverSeeds| {
        if best {
            *d
        } else {
            OverSeeds {
                mean: -d.mean,
                lo: -d.hi,
                hi: -d.lo,
                ..*d
            }
        }
    };
    let verdict = Verdict::all(
        pairs
            .iter()
            .map(|(_, _, d)| Verdict::above_zero(&oriented(d))),
    );
    // The pair that decides: the one furthest the wrong way, else the least clear.
    let key = |d: &OverSeeds| {
        let d = oriented(d);
        if verdict == Verdict::DoesNotHold {
            d.hi
        } else {
            d.lo
        }
    };
    let (x, y, d) = pairs
        .iter()
        .min_by(|p, q| key(&p.2).total_cmp(&key(&q.2)))
        .expect("at least one pair");
    (
        grid.title(experiment),
        rule,
        format!(
            "closest pair: {} − {} {} (n = {})",
            x.to_uppercase(),
            y.to_uppercase(),
            signed(d, 3),
            d.n
        ),
        verdict,
    )
}

fn fails(grid: &Grid, experiment: &str, method: &str) -> Judged {
    let rule = format!(
        "{} below the 90 % level (its interval wholly below)",
        method.to_uppercase()
    );
    let (Some(s), Some(level)) = (grid.over_seeds(experiment, method), grid.level(experiment))
    else {
        return no_runs(grid.title(experiment), rule);
    };
    let verdict = if s.hi < level {
        Verdict::Holds
    } else if s.lo >= level {
        Verdict::DoesNotHold
    } else {
        Verdict::Inconclusive
    };
    (
        grid.title(experiment),
        rule,
        format!("{} against the level {level:.3}", s.interval(3)),
        verdict,
    )
}

fn algorithm(grid: &Grid, better: &str, worse: &str) -> Judged {
    let rule = format!(
        "{} − {} > 0, paired by method and seed",
        grid.title(better),
        grid.title(worse)
    );
    let mut d = Vec::new();
    for m in METHODS.iter().map(|m| m.name()) {
        if let (Some(a), Some(b)) = (grid.finals(better, m), grid.finals(worse, m)) {
            d.extend(a.iter().filter_map(|(s, x)| Some(x - b.get(s)?)));
        }
    }
    let where_ = format!("{} / {}", grid.title(better), grid.title(worse));
    match OverSeeds::of(&d) {
        Some(d) => (
            where_,
            rule,
            format!("{} (n = {} pairs)", signed(&d, 3), d.n),
            Verdict::above_zero(&d),
        ),
        None => no_runs(where_, rule),
    }
}

fn fastest(grid: &Grid, experiment: &str, method: &str) -> Judged {
    let rule = format!(
        "every other method's iterations to the 90 % level − {}'s > 0, paired by seed",
        method.to_uppercase()
    );
    let title = grid.title(experiment);
    let Some(level) = grid.level(experiment) else {
        return (title, rule, "—".into(), Verdict::NoRuns);
    };
    let Some((mine, never)) = grid.to_level(experiment, method, level) else {
        return (title, rule, "—".into(), Verdict::NoRuns);
    };
    let mut diffs = Vec::new();
    for other in grid
        .methods(experiment)
        .into_iter()
        .filter(|m| *m != method)
    {
        if let Some((theirs, _)) = grid.to_level(experiment, other, level)
            && let Some(d) = paired(&theirs, &mine)
        {
            diffs.push((other, d));
        }
    }
    let own = OverSeeds::of(&mine.values().copied().collect::<Vec<_>>());
    let (Some(own), false) = (own, diffs.is_empty()) else {
        return (title, rule, "—".into(), Verdict::NoRuns);
    };
    let verdict = Verdict::all(diffs.iter().map(|(_, d)| Verdict::above_zero(d)));
    let (other, d) = diffs
        .iter()
        .min_by(|p, q| p.1.lo.total_cmp(&q.1.lo))
        .expect("at least one other method");
    let unreached = if never > 0 {
        let verb = if never == 1 { "reaches" } else { "reach" };
        format!("; {never} of its runs never {verb} it (counted at the budget)")
    } else {
        String::new()
    };
    (
        title,
        rule,
        format!(
            "{}: {} iterations to the level {level:.3}{unreached}; closest: {} − {} {}",
            method.to_uppercase(),
            own.interval(0),
            other.to_uppercase(),
            method.to_uppercase(),
            signed(d, 0)
        ),
        verdict,
    )
}

fn never_fails(grid: &Grid, method: &str) -> Judged {
    let rule = format!(
        "in no experiment {} below the 90 % level (its interval wholly below)",
        method.to_uppercase()
    );
    let mut verdicts = Vec::new();
    let mut closest: Option<(f64, String)> = None;
    for e in grid.experiments() {
        let (Some(s), Some(level)) = (grid.over_seeds(&e, method), grid.level(&e)) else {
            continue;
        };
        verdicts.push(if s.hi < level {
            Verdict::DoesNotHold
        } else if s.lo >= level {
            Verdict::Holds
        } else {
            Verdict::Inconclusive
        });
        let margin = s.lo - level;
        if closest.as_ref().is_none_or(|c| margin < c.0) {
            closest = Some((
                margin,
                format!("{}: {} against {level:.3}", grid.title(&e), s.interval(3)),
            ));
        }
    }
    let n = verdicts.len();
    let failed = verdicts
        .iter()
        .filter(|v| **v == Verdict::DoesNotHold)
        .count();
    match closest {
        Some((_, c)) => (
            format!("all {n}"),
            rule,
            format!("below in {failed} of {n}; closest: {c}"),
            Verdict::all(verdicts),
        ),
        None => ("all".into(), rule, "—".into(), Verdict::NoRuns),
    }
}

fn among_best(grid: &Grid, method: &str) -> Judged {
    let rule = format!(
        "in no experiment {} − the best other method < 0 (interval wholly below 0), paired by seed",
        method.to_uppercase()
    );
    let mut below = Vec::new();
    let mut worst: Option<(f64, String)> = None;
    let mut n = 0;
    for e in grid.experiments() {
        let best = grid
            .methods(&e)
            .into_iter()
            .filter(|m| *m != method)
            .filter_map(|m| Some((m, grid.over_seeds(&e, m)?.mean)))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((best, _)) = best else { continue };
        let Some(d) = grid.paired(&e, method, best) else {
            continue;
        };
        n += 1;
        if d.hi < 0.0 {
            below.push(grid.title(&e));
        }
        if worst.as_ref().is_none_or(|w| d.hi < w.0) {
            worst = Some((
                d.hi,
                format!(
                    "{}: {} − {} {}",
                    grid.title(&e),
                    method.to_uppercase(),
                    best.to_uppercase(),
                    signed(&d, 3)
                ),
            ));
        }
    }
    let Some((_, w)) = worst else {
        return ("all".into(), rule, "—".into(), Verdict::NoRuns);
    };
    let verdict = if below.is_empty() {
        Verdict::Holds
    } else {
        Verdict::DoesNotHold
    };
    (
        format!("all {n}"),
        rule,
        format!("below the best in {} of {n}; furthest: {w}", below.len()),
        verdict,
    )
}

fn worse_in(grid: &Grid, set: &[&str], than: &[&str], several: usize) -> Judged {
    let rule = format!(
        "mean of {} − mean of {} < 0 (paired by seed) in at least {several} experiments",
        names(set),
        names(than)
    );
    let mean_of = |e: &str, ms: &[&str]| -> Option<BySeed> {
        let each: Vec<BySeed> = ms
            .iter()
            .map(|m| grid.finals(e, m))
            .collect::<Option<_>>()?;
        let seeds = each[0]
            .keys()
            .filter(|s| each.iter().all(|f| f.contains_key(s)));
        Some(
            seeds
                .map(|s| {
                    (
                        *s,
                        each.iter().map(|f| f[s]).sum::<f64>() / each.len() as f64,
                    )
                })
                .collect(),
        )
    };
    let (mut worse, mut n) = (Vec::new(), 0);
    for e in grid.experiments() {
        let (Some(a), Some(b)) = (mean_of(&e, set), mean_of(&e, than)) else {
            continue;
        };
        let Some(d) = paired(&a, &b) else { continue };
        n += 1;
        if d.hi < 0.0 {
            worse.push(format!("{} {}", grid.title(&e), signed(&d, 3)));
        }
    }
    if n == 0 {
        return ("all".into(), rule, "—".into(), Verdict::NoRuns);
    }
    let verdict = match worse.len() {
        k if k >= several => Verdict::Holds,
        0 => Verdict::DoesNotHold,
        _ => Verdict::Inconclusive,
    };
    let list = if worse.is_empty() {
        String::new()
    } else {
        format!(": {}", worse.join("; "))
    };
    (
        format!("all {n}"),
        rule,
        format!("below in {} of {n}{list}", worse.len()),
        verdict,
    )
}
