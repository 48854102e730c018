//! `burn-comm report DIR`: the paper's Table 5, learning curves with bootstrap confidence bands,
//! the complex matrix's communication amplitude and the error-correction protocols, from run
//! directories alone (any directory below DIR that holds a `config.toml` and a `metrics.csv`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use burn_comm::Method;
use burn_comm_envs::EnvRng;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;

use crate::checkpoint::write_atomic;
use crate::error::{TrainError, io_err};
use crate::experiment::config::RunConfig;
use crate::experiment::metrics::mean_std;
use crate::experiment::run::FINAL_FRACTION;

/// Bootstrap resamples per band point (the paper: 25).
pub const BOOTSTRAP_RESAMPLES: usize = 25;

/// The paper's Table 5 (`data/paper-table5.toml`).
pub const PAPER_TABLE: &str = include_str!("../../data/paper-table5.toml");

/// No-communication levels of the MPE experiments (team return as we report it), measured on
/// mpe2 1.1.1 with 1 000 episodes: speaker listener −15.3 per agent (the shared reward), simple
/// reference −17.5 per agent (our team return is the mean over the two agents), parallel
/// speaker listener −31.3 team.
pub const NO_COMMUNICATION: [(&str, f64); 4] = [
    ("speaker-listener-dial", -15.3),
    ("speaker-listener-coma", -15.3),
    ("simple-reference-coma", -17.5),
    ("parallel-speaker-listener-coma", -31.3),
];

#[derive(Deserialize)]
struct PaperTable {
    methods: Vec<String>,
    experiment: Vec<PaperRow>,
}

#[derive(Deserialize)]
struct PaperRow {
    name: String,
    title: String,
    mean: Vec<f64>,
    std: Vec<f64>,
}

/// One evaluation row of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Training iterations done.
    pub iteration: usize,
    /// Team return (mean over agents).
    pub team: f64,
    /// Sum over agents.
    pub sum: f64,
    /// Training communication amplitude since the previous row (NaN at iteration 0).
    pub train_amplitude: f64,
}

/// A run found below the report directory.
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// Its directory.
    pub dir: PathBuf,
    /// Its configuration.
    pub config: RunConfig,
    /// Its evaluations.
    pub points: Vec<Point>,
}

impl RunRecord {
    /// The evaluations of the final 10 % of training iterations.
    pub fn finals(&self) -> Vec<&Point> {
        let from = ((1.0 - FINAL_FRACTION) * self.config.iterations as f64).ceil() as usize;
        self.points
            .iter()
            .filter(|p| p.iteration >= from && p.iteration > 0)
            .collect()
    }

    /// Whether the run reached its configured iterations.
    pub fn finished(&self) -> bool {
        self.points
            .last()
            .is_some_and(|p| p.iteration >= self.config.iterations)
    }
}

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

/// Every run directory below `root` (a directory with `config.toml` and `metrics.csv`).
pub fn collect(root: &Path) -> Result<Vec<RunRecord>, TrainError> {
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| io_err(&dir, e))?;
        for entry in entries.flatten() {
            let p = entry.path();
            if p.is_dir() && entry.file_name() != "checkpoints" {
                stack.push(p);
            }
        }
        let (config, metrics) = (dir.join("config.toml"), dir.join("metrics.csv"));
        if config.is_file() && metrics.is_file() {
            let config = RunConfig::load(&config, &[])?;
            let text = std::fs::read_to_string(&metrics).map_err(|e| io_err(&metrics, e))?;
            let points = parse_points(&text)
                .map_err(|e| TrainError::Malformed(metrics.display().to_string(), e))?;
            found.push(RunRecord {
                dir,
                config,
                points,
            });
        }
    }
    found.sort_by(|a, b| a.dir.cmp(&b.dir));
    Ok(found)
}

fn parse_points(text: &str) -> Result<Vec<Point>, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| format!("no column `{name}`"))
    };
    let (it, team, sum, amp) = (
        col("iteration")?,
        col("eval_return_mean")?,
        col("eval_return_agent_sum")?,
        col("train_comm_amplitude")?,
    );
    lines
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let num = |c: usize| f.get(c).and_then(|v| v.parse::<f64>().ok());
            Ok(Point {
                iteration: f
                    .get(it)
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| format!("row {}: bad iteration", i + 1))?,
                team: num(team).ok_or_else(|| format!("row {}: bad eval_return_mean", i + 1))?,
                sum: num(sum).ok_or_else(|| format!("row {}: bad eval_return_agent_sum", i + 1))?,
                train_amplitude: num(amp).unwrap_or(f64::NAN),
            })
        })
        .collect()
}

/// The paper's five methods in its column order.
const METHODS: [Method; 5] = [
    Method::Dru,
    Method::Ste,
    Method::Gs,
    Method::StDru,
    Method::StGs,
];

/// Writes TABLE.md, the figures and REPORT.md into `out` from the runs below `root`; returns
/// the files written.
pub fn write_report(root: &Path, out: &Path) -> Result<Vec<PathBuf>, TrainError> {
    let runs = collect(root)?;
    if runs.is_empty() {
        return Err(TrainError::Checkpoint(
            root.display().to_string(),
            "no run directories (config.toml + metrics.csv) below it".into(),
        ));
    }
    super::register_font()?;
    let figures = out.join("figures");
    std::fs::create_dir_all(&figures).map_err(|e| io_err(&figures, e))?;
    let paper: PaperTable = toml::from_str(PAPER_TABLE).expect("the bundled paper table parses");
    let mut by_cell: BTreeMap<(String, Method), Vec<&RunRecord>> = BTreeMap::new();
    for r in runs.iter().filter(|r| r.finished()) {
        by_cell
            .entry((r.config.experiment.clone(), r.config.method))
            .or_default()
            .push(r);
    }
    let mut written = Vec::new();
    let table = table_markdown(&paper, &by_cell);
    let path = out.join("TABLE.md");
    write_atomic(&path, table.as_bytes())?;
    written.push(path);
    let mut rng = EnvRng::new(0x5eed_b007);
    let mut report = String::from("# burn-comm: reproduction of the paper's results\n\n");
    report.push_str("Generated by `burn-comm report` from the run directories; the table is [TABLE.md](TABLE.md).\n\n");
    let experiments: Vec<String> = paper
        .experiment
        .iter()
        .map(|e| e.name.clone())
        .filter(|e| by_cell.keys().any(|(x, _)| x == e))
        .collect();
    for exp in &experiments {
        let title = paper
            .experiment
            .iter()
            .find(|p| &p.name == exp)
            .map(|p| p.title.clone())
            .unwrap_or_else(|| exp.clone());
        let curves: Vec<(Method, Vec<&RunRecord>)> = METHODS
            .iter()
            .filter_map(|m| by_cell.get(&(exp.clone(), *m)).map(|r| (*m, r.clone())))
            .collect();
        let level = NO_COMMUNICATION
            .iter()
            .find(|(n, _)| n == exp)
            .map(|(_, v)| *v);
        let stem = figures.join(format!("{exp}-return"));
        let band = bands(&curves, |p| p.team, &mut rng);
        plot_curves(&stem, &title, "evaluation return (team)", &band, level)?;
        written.push(stem.with_extension("png"));
        written.push(stem.with_extension("svg"));
        let seeds: Vec<String> = curves
            .iter()
            .map(|(m, r)| format!("{m}: {}", r.len()))
            .collect();
        let _ = writeln!(
            report,
            "## {title}\n\nMean over seeds ({}) with the bootstrap 95 % band ({BOOTSTRAP_RESAMPLES} resamples).\n\n![{title}](figures/{exp}-return.png)\n",
            seeds.join(", ")
        );
        if exp == "complex-matrix" {
            let stem = figures.join("complex-matrix-comm-amplitude");
            let band = bands(&curves, |p| p.train_amplitude, &mut rng);
            plot_curves(
                &stem,
                "Complex Matrix: communication amplitude",
                "mean |x| of the unit inputs (training)",
                &band,
                None,
            )?;
            written.push(stem.with_extension("png"));
            written.push(stem.with_extension("svg"));
            report.push_str(
                "![communication amplitude](figures/complex-matrix-comm-amplitude.png)\n\n",
            );
        }
        if exp == "error-correction" {
            let (stem, overlaps) = plot_protocols(&figures, &curves)?;
            written.push(stem.with_extension("png"));
            report.push_str("![protocols](figures/error-correction-protocols.png)\n\n");
            report.push_str("Message codes whose corrupted forms overlap another input's (codes that reach a receiver for both input values), per seed:\n\n| method | overlapping codes |\n|---|---|\n");
            for (m, n) in overlaps {
                let _ = writeln!(report, "| {m} | {n} |");
            }
            report.push('\n');
        }
    }
    let response = super::response::ResponseOptions::default();
    written.extend(super::response::write_response_histograms(
        &response,
        &out.join("response"),
    )?);
    let _ = writeln!(
        report,
        "## The units' responses (Figures DRU_response … ST-GS_response)\n\n\
         {} draws per input, σ_G = {}, τ = {}; shade: the fraction of the draws at each input in \
         each output bin (√ scale), red: the mean output.\n\n\
         ![responses](response/response_histograms.png)\n",
        response.draws, response.noise_std, response.temperature
    );
    let path = out.join("REPORT.md");
    write_atomic(&path, report.as_bytes())?;
    written.push(path);
    Ok(written)
}

/// One curve per method: (method, points (iteration, mean, lo, hi)).
type Band = Vec<(Method, Vec<(f64, f64, f64, f64)>)>;

fn bands(curves: &[(Method, Vec<&RunRecord>)], value: fn(&Point) -> f64, rng: &mut EnvRng) -> Band {
    curves
        .iter()
        .map(|(m, runs)| {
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
                    let (lo, hi) = bootstrap_ci(&v, BOOTSTRAP_RESAMPLES, rng);
                    (it as f64, mean, lo, hi)
                })
                .collect();
            (*m, pts)
        })
        .collect()
}

fn color(m: Method) -> RGBColor {
    match m {
        Method::Dru => RGBColor(31, 119, 180),
        Method::Ste => RGBColor(255, 127, 14),
        Method::Gs => RGBColor(44, 160, 44),
        Method::StDru => RGBColor(214, 39, 40),
        Method::StGs => RGBColor(148, 103, 189),
    }
}

fn draw_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    band: &Band,
    level: Option<f64>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let all = band.iter().flat_map(|(_, p)| p.iter());
    let (mut x1, mut y0, mut y1) = (1.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, _, lo, hi) in all {
        x1 = x1.max(x);
        y0 = y0.min(lo);
        y1 = y1.max(hi);
    }
    if let Some(l) = level {
        y0 = y0.min(l);
        y1 = y1.max(l);
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.05).max(1e-3);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..x1, (y0 - pad)..(y1 + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("training iteration")
        .y_desc(y_desc)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (m, pts) in band {
        let c = color(*m);
        let mut poly: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.3)).collect();
        poly.extend(pts.iter().rev().map(|p| (p.0, p.2)));
        chart
            .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.1)),
                c.stroke_width(2),
            ))
            .map_err(err)?
            .label(m.to_string().to_uppercase())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    if let Some(l) = level {
        chart
            .draw_series(LineSeries::new(
                vec![(0.0, l), (x1, l)],
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(err)?
            .label("no communication")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.6)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}

/// Writes `stem.png` and `stem.svg` (900 × 560).
fn plot_curves(
    stem: &Path,
    title: &str,
    y_desc: &str,
    band: &Band,
    level: Option<f64>,
) -> Result<(), TrainError> {
    let fail = |e: String| TrainError::Io(stem.display().to_string(), e);
    let png = stem.with_extension("png");
    draw_curves(
        BitMapBackend::new(&png, (900, 560)).into_drawing_area(),
        title,
        y_desc,
        band,
        level,
    )
    .map_err(fail)?;
    let svg = stem.with_extension("svg");
    draw_curves(
        SVGBackend::new(&svg, (900, 560)).into_drawing_area(),
        title,
        y_desc,
        band,
        level,
    )
    .map_err(fail)
}

/// The `(stage, input value, code) → count` table of one run's `protocol.csv`.
fn read_protocol(dir: &Path) -> Option<BTreeMap<(String, usize, String), f64>> {
    let text = std::fs::read_to_string(dir.join("protocol.csv")).ok()?;
    let mut counts = BTreeMap::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if let (Some(v), Some(stage), Some(code), Some(c)) = (
            f.first().and_then(|v| v.parse::<usize>().ok()),
            f.get(1),
            f.get(2),
            f.get(3).and_then(|v| v.parse::<f64>().ok()),
        ) {
            counts.insert((stage.to_string(), v, code.to_string()), c);
        }
    }
    Some(counts)
}

/// How many message codes reach receivers for more than one input value.
fn overlapping_codes(counts: &BTreeMap<(String, usize, String), f64>) -> usize {
    let mut inputs: BTreeMap<&str, usize> = BTreeMap::new();
    for ((stage, _, code), &c) in counts {
        if stage == "received" && c > 0.0 {
            *inputs.entry(code.as_str()).or_default() += 1;
        }
    }
    inputs.values().filter(|&&n| n > 1).count()
}

/// Per method, the input value × message code distributions before and after the channel of its
/// lowest seed (as the paper's Figure confusion_matrices shows one run) as heat maps; returns
/// the image stem and, per method, the overlapping codes of every seed.
fn plot_protocols(
    figures: &Path,
    curves: &[(Method, Vec<&RunRecord>)],
) -> Result<(PathBuf, Vec<(Method, String)>), TrainError> {
    let mut tables = Vec::new();
    let mut overlaps = Vec::new();
    for (m, runs) in curves {
        let mut runs = runs.clone();
        runs.sort_by_key(|r| r.config.seed);
        let per_seed: Vec<String> = runs
            .iter()
            .filter_map(|r| {
                read_protocol(&r.dir)
                    .map(|c| format!("{} (seed {})", overlapping_codes(&c), r.config.seed))
            })
            .collect();
        overlaps.push((*m, per_seed.join(", ")));
        let Some((seed, counts)) = runs
            .iter()
            .find_map(|r| read_protocol(&r.dir).map(|c| (r.config.seed, c)))
        else {
            continue;
        };
        let mut codes: Vec<String> = counts.keys().map(|k| k.2.clone()).collect();
        codes.sort();
        codes.dedup();
        let values = counts.keys().map(|k| k.1).max().map_or(0, |v| v + 1);
        tables.push((*m, seed, codes, values, counts));
    }
    let stem = figures.join("error-correction-protocols");
    let png = stem.with_extension("png");
    let rows = tables.len().max(1);
    let root = BitMapBackend::new(&png, (1000, 180 * rows as u32 + 40)).into_drawing_area();
    let fail = |e: String| TrainError::Io(png.display().to_string(), e);
    let draw = || -> Result<(), String> {
        let e = |e: DrawingAreaErrorKind<_>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (head, body) = root.split_vertically(40);
        head.titled(
            "Error correction: input value (rows) × message code, sent (left) and received after the channel (right)",
            ("sans-serif", 16),
        )
        .map_err(e)?;
        let cells = body.split_evenly((rows, 2));
        for (i, (m, seed, codes, values, counts)) in tables.iter().enumerate() {
            for (j, stage) in ["sent", "received"].iter().enumerate() {
                let mut chart = ChartBuilder::on(&cells[i * 2 + j])
                    .caption(
                        format!("{} {stage} (seed {seed})", m.to_string().to_uppercase()),
                        ("sans-serif", 14),
                    )
                    .margin(6)
                    .x_label_area_size(24)
                    .y_label_area_size(30)
                    .build_cartesian_2d(
                        // A segmented range 0..n has n + 1 segments: the last index is n − 1.
                        (0..codes.len().saturating_sub(1)).into_segmented(),
                        (0..values.saturating_sub(1)).into_segmented(),
                    )
                    .map_err(e)?;
                let label = |v: &SegmentValue<usize>, names: &dyn Fn(usize) -> String| match v {
                    SegmentValue::CenterOf(i) => names(*i),
                    _ => String::new(),
                };
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_labels(codes.len())
                    .x_label_formatter(&|x| {
                        label(x, &|i| codes.get(i).cloned().unwrap_or_default())
                    })
                    .y_labels(*values)
                    .y_label_formatter(&|y| label(y, &|i| i.to_string()))
                    .label_style(("sans-serif", 11))
                    .draw()
                    .map_err(e)?;
                for v in 0..*values {
                    let count = |c: &String| {
                        counts
                            .get(&(stage.to_string(), v, c.clone()))
                            .copied()
                            .unwrap_or(0.0)
                    };
                    let total: f64 = codes.iter().map(count).sum();
                    for (x, c) in codes.iter().enumerate() {
                        let shade = if total > 0.0 { count(c) / total } else { 0.0 };
                        let mix = |c: f64| (255.0 - shade * (255.0 - c)) as u8;
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                [
                                    (SegmentValue::Exact(x), SegmentValue::Exact(v)),
                                    (SegmentValue::Exact(x + 1), SegmentValue::Exact(v + 1)),
                                ],
                                RGBColor(mix(8.0), mix(48.0), mix(107.0)).filled(),
                            )))
                            .map_err(e)?;
                    }
                }
            }
        }
        root.present().map_err(e)
    };
    draw().map_err(fail)?;
    Ok((stem, overlaps))
}

/// TABLE.md: ours (pooled mean ± std of the final-10 % evaluations over all seeds) beside the
/// paper's, per experiment and method, and the same in the other return convention.
fn table_markdown(
    paper: &PaperTable,
    cells: &BTreeMap<(String, Method), Vec<&RunRecord>>,
) -> String {
    let mut s = String::from(
        "# Table 5: return over the final 10 % of training iterations\n\n\
         Ours: mean ± std over every evaluation in the final 10 % of training iterations of every \
         seed (n = seeds); paper: Table 5 of Vanneste et al. (5 runs), from \
         `burn-comm-train/data/paper-table5.toml`. Return convention: the team return, the mean \
         over agents of their returns — with a shared reward (matrix games, speaker listener, \
         parallel speaker listener) the team reward counted once, and for simple reference the \
         mean over the two agents; these fit the paper's numbers (the sum over agents, below, \
         would put the paper beyond the goal-known level on speaker listener). A cell is marked \
         † when our mean is outside the paper's mean ± std.\n\n",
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
            match cells.get(&(row.name.clone(), *m)) {
                Some(runs) => {
                    let team: Vec<f64> = runs
                        .iter()
                        .flat_map(|r| r.finals())
                        .map(|p| p.team)
                        .collect();
                    let sum: Vec<f64> = runs
                        .iter()
                        .flat_map(|r| r.finals())
                        .map(|p| p.sum)
                        .collect();
                    let (mean, std) = mean_std(&team);
                    let outside = (mean - row.mean[i]).abs() > row.std[i];
                    let _ = write!(
                        s,
                        " {mean:.3} ± {std:.3}{} (n = {}) / {:.3} ± {:.3} |",
                        if outside { " †" } else { "" },
                        runs.len(),
                        row.mean[i],
                        row.std[i]
                    );
                    let (sm, ss) = mean_std(&sum);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bootstrap_interval_of_a_known_sample() {
        let mut rng = EnvRng::new(1);
        // A constant sample has a zero-width interval at its value.
        assert_eq!(bootstrap_ci(&[2.0; 5], 25, &mut rng), (2.0, 2.0));
        // Two values: every resample mean lies in [0, 1] and the interval covers 0.5.
        let (lo, hi) = bootstrap_ci(&[0.0, 1.0], 1000, &mut rng);
        assert!(
            (0.0..=0.5).contains(&lo) && (0.5..=1.0).contains(&hi),
            "{lo} {hi}"
        );
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), 2.0);
        assert_eq!(quantile(&[1.0, 3.0], 0.25), 1.5);
    }

    #[test]
    fn the_paper_table_is_complete() {
        let t: PaperTable = toml::from_str(PAPER_TABLE).unwrap();
        assert_eq!(t.experiment.len(), 7);
        assert!(
            t.experiment
                .iter()
                .all(|e| e.mean.len() == 5 && e.std.len() == 5)
        );
        assert_eq!(t.experiment[2].mean[1], 5.140, "error correction, STE");
    }
}
