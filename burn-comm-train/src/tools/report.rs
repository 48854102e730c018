//! `burn-comm report DIR`: from run directories alone (any directory below DIR that holds a
//! `config.toml` and a `metrics.csv`), grouped into cells by (experiment, method, label) as
//! their `config.toml` says — any preset, any `--config` file, any sweep — the paper's Table 5
//! for the paper's cells, a table of every cell with its provenance, learning curves with
//! bootstrap confidence bands (one line per method and label), the complex matrix's
//! communication amplitude and the error-correction protocols; directories it cannot use are
//! listed with the reason.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use burn_comm::Method;
use burn_comm_envs::EnvRng;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;

use crate::checkpoint::write_atomic;
use crate::error::{TrainError, io_err, read_err};
use crate::experiment::config::RunConfig;
use crate::experiment::metrics::{Metrics, mean_std};
use crate::experiment::run::{FINAL_FRACTION, Summary};

/// Bootstrap resamples per band point by default (the paper: 25).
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
    /// Its `summary.json`, when it has a readable one (provenance).
    pub summary: Option<Summary>,
}

/// A report's cell: the runs of one (experiment, unit, label), one per seed; the unit is a
/// method's name (`st-dru`) or a user's own unit's (`unit.custom`).
pub type CellKey = (String, String, Option<String>);

/// A directory below the report root that looked like a run but was left out, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// The directory.
    pub dir: PathBuf,
    /// Why.
    pub reason: String,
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

/// Where a results directory keeps its ablations: each `ablations/NAME` is a results
/// directory of its own (its own report), so their runs — an ablation's baseline is an
/// unlabelled preset run — never join the cells of the directory above.
pub const ABLATIONS: &str = "ablations";

/// Every run directory below `root` (a directory with a `config.toml`), not descending into
/// `checkpoints` or [`ABLATIONS`]: the usable runs, and those left out with the reason (a
/// configuration or metrics file that does not parse).
pub fn collect(root: &Path) -> Result<(Vec<RunRecord>, Vec<Skipped>), TrainError> {
    let (mut found, mut skipped) = (Vec::new(), Vec::new());
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| read_err(&dir, e))?;
        for entry in entries.flatten() {
            let p = entry.path();
            let name = entry.file_name();
            if p.is_dir() && name != "checkpoints" && name != ABLATIONS {
                stack.push(p);
            }
        }
        if !dir.join("config.toml").is_file() {
            continue;
        }
        match read_run(&dir) {
            Ok(r) => found.push(r),
            Err(reason) => skipped.push(Skipped { dir, reason }),
        }
    }
    found.sort_by(|a, b| a.dir.cmp(&b.dir));
    skipped.sort_by(|a, b| a.dir.cmp(&b.dir));
    Ok((found, skipped))
}

fn read_run(dir: &Path) -> Result<RunRecord, String> {
    let config = RunConfig::load(&dir.join("config.toml"), &[]).map_err(|e| e.to_string())?;
    let metrics = Metrics::read(&dir.join("metrics.csv")).map_err(|e| e.to_string())?;
    let points = points(&metrics).map_err(|e| format!("metrics.csv: {e}"))?;
    let summary = Summary::read(dir);
    Ok(RunRecord {
        dir: dir.to_path_buf(),
        config,
        points,
        summary,
    })
}

fn points(m: &Metrics) -> Result<Vec<Point>, String> {
    let iterations = m.iterations()?;
    let team = m.values("eval_return_mean")?;
    let sum = m.values("eval_return_agent_sum")?;
    let amplitude = m.values("train_comm_amplitude")?;
    Ok((0..iterations.len())
        .map(|i| Point {
            iteration: iterations[i],
            team: team[i],
            sum: sum[i],
            train_amplitude: amplitude[i],
        })
        .collect())
}

/// The paper's five methods in its column order.
const METHODS: [Method; 5] = [
    Method::Dru,
    Method::Ste,
    Method::Gs,
    Method::StDru,
    Method::StGs,
];

/// What `write_report` wrote and what it left out.
#[derive(Clone, Debug)]
pub struct ReportFiles {
    /// The files written.
    pub written: Vec<PathBuf>,
    /// The run directories left out, with the reason.
    pub skipped: Vec<Skipped>,
}

/// The paper's methods in its column order, then users' units by name.
fn unit_order(name: &str) -> (usize, String) {
    let i = METHODS.iter().position(|m| m.name() == name);
    (i.unwrap_or(METHODS.len()), name.to_string())
}

/// A cell's display name: `ST-DRU`, or `ST-DRU unit.noise_std=0.5` with a label.
fn cell_name(key: &CellKey) -> String {
    let m = key.1.to_uppercase();
    match &key.2 {
        Some(label) => format!("{m} {label}"),
        None => m,
    }
}

/// Experiments in the paper's order, then the others by name.
fn experiment_order(paper: &PaperTable, a: &str) -> (usize, String) {
    let i = paper.experiment.iter().position(|e| e.name == a);
    (i.unwrap_or(usize::MAX), a.to_string())
}

/// The hand-written section "Differences from the paper" that REPORT.md includes when the
/// output directory has it.
pub const DIFFERENCES: &str = "DIFFERENCES.md";

/// Writes TABLE.md, the figures and REPORT.md into `out` from the runs below `root`, with
/// `resamples` bootstrap resamples per band point; `out/DIFFERENCES.md`, where it exists, is
/// included before the skipped directories.
pub fn write_report(root: &Path, out: &Path, resamples: usize) -> Result<ReportFiles, TrainError> {
    if resamples == 0 {
        return Err(TrainError::Value {
            field: "--resamples".into(),
            expected: "at least 1".into(),
            value: "0".into(),
        });
    }
    let (runs, mut skipped) = collect(root)?;
    let mut finished = Vec::new();
    for r in runs {
        match r.points.last() {
            Some(p) if p.iteration >= r.config.iterations => finished.push(r),
            last => skipped.push(Skipped {
                dir: r.dir.clone(),
                reason: format!(
                    "unfinished: iteration {} of {}",
                    last.map_or(0, |p| p.iteration),
                    r.config.iterations
                ),
            }),
        }
    }
    if finished.is_empty() {
        return Err(TrainError::Checkpoint(
            root.display().to_string(),
            format!(
                "no finished run directories (config.toml + metrics.csv) below it{}",
                if skipped.is_empty() {
                    String::new()
                } else {
                    format!(" ({} skipped)", skipped.len())
                }
            ),
        ));
    }
    super::register_font()?;
    let figures = out.join("figures");
    std::fs::create_dir_all(&figures).map_err(|e| io_err(&figures, e))?;
    let paper: PaperTable = toml::from_str(PAPER_TABLE).expect("the bundled paper table parses");
    let mut cells: BTreeMap<CellKey, Vec<&RunRecord>> = BTreeMap::new();
    for r in &finished {
        let key = (
            r.config.experiment.clone(),
            r.config.unit_name(),
            r.config.label.clone(),
        );
        cells.entry(key).or_default().push(r);
    }
    let mut written = Vec::new();
    let table = table_markdown(&paper, &cells, &skipped);
    let path = out.join("TABLE.md");
    write_atomic(&path, table.as_bytes())?;
    written.push(path);
    let mut rng = EnvRng::new(0x5eed_b007);
    let mut report = String::from("# burn-comm: reproduction of the paper's results\n\n");
    report.push_str("Generated by `burn-comm report` from the run directories; the table is [TABLE.md](TABLE.md).\n\n");
    let mut experiments: Vec<String> = cells.keys().map(|k| k.0.clone()).collect();
    experiments.dedup();
    experiments.sort_by_key(|e| experiment_order(&paper, e));
    for exp in &experiments {
        let title = paper
            .experiment
            .iter()
            .find(|p| &p.name == exp)
            .map(|p| p.title.clone())
            .unwrap_or_else(|| exp.clone());
        let mut curves: Vec<(&CellKey, Vec<&RunRecord>)> = cells
            .iter()
            .filter(|(k, _)| &k.0 == exp)
            .map(|(k, r)| (k, r.clone()))
            .collect();
        curves.sort_by_key(|(k, _)| (unit_order(&k.1), k.2.clone()));
        let level = NO_COMMUNICATION
            .iter()
            .find(|(n, _)| n == exp)
            .map(|(_, v)| *v);
        let stem = figures.join(format!("{exp}-return"));
        let band = bands(&curves, |p| p.team, resamples, &mut rng);
        plot_curves(&stem, &title, "evaluation return (team)", &band, level)?;
        written.push(stem.with_extension("png"));
        written.push(stem.with_extension("svg"));
        let seeds: Vec<String> = curves
            .iter()
            .map(|(k, r)| format!("{}: {}", cell_name(k), r.len()))
            .collect();
        let _ = writeln!(
            report,
            "## {title}\n\nMean over seeds ({}) with the bootstrap 95 % band ({resamples} resamples).\n\n![{title}](figures/{exp}-return.png)\n",
            seeds.join(", ")
        );
        if exp == "complex-matrix" {
            let stem = figures.join("complex-matrix-comm-amplitude");
            let band = bands(&curves, |p| p.train_amplitude, resamples, &mut rng);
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
            report.push_str("Message codes whose corrupted forms overlap another input's (codes that reach a receiver for both input values), per seed:\n\n| cell | overlapping codes |\n|---|---|\n");
            for (m, n) in overlaps {
                let _ = writeln!(report, "| {m} | {n} |");
            }
            report.push('\n');
        }
        if let Some(base) = exp.strip_suffix("-symbols") {
            report.push_str(&binary_vs_symbols(&cells, base, exp));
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
    // Written by hand from evidence (ablations, diagnostics): kept beside the report and
    // included verbatim, so that regenerating the report never loses it.
    let differences = out.join(DIFFERENCES);
    if differences.is_file() {
        let text = std::fs::read_to_string(&differences).map_err(|e| read_err(&differences, e))?;
        report.push_str(text.trim_end());
        report.push_str("\n\n");
    }
    if !skipped.is_empty() {
        report.push_str("## Skipped directories\n\n| directory | why |\n|---|---|\n");
        for sk in &skipped {
            let _ = writeln!(report, "| {} | {} |", relative(&sk.dir, root), sk.reason);
        }
    }
    let path = out.join("REPORT.md");
    write_atomic(&path, report.as_bytes())?;
    written.push(path);
    Ok(ReportFiles { written, skipped })
}

/// Binary messages (`base`) beside categorical ones (`symbols`, the same preset with
/// `env.vocab_size`): per unit, the final-10 % team return of both.
fn binary_vs_symbols(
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
fn short_commit(commit: &str) -> String {
    let id = commit.trim_end_matches("-dirty");
    let mut short: String = id.chars().take(12).collect();
    short.push_str(&commit[id.len()..]);
    short
}

/// `dir` relative to `root` where it is below it.
fn relative(dir: &Path, root: &Path) -> String {
    dir.strip_prefix(root).unwrap_or(dir).display().to_string()
}

/// One curve per cell: (name, colour, points (iteration, mean, lo, hi)).
pub(crate) type Band = Vec<(String, RGBColor, Vec<(f64, f64, f64, f64)>)>;

fn bands(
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

/// The paper's methods' colours; a user's unit, the i-th curve, takes tab10's sixth colour on.
fn color(unit: &str, i: usize) -> RGBColor {
    match unit.parse::<Method>() {
        Ok(Method::Dru) => RGBColor(31, 119, 180),
        Ok(Method::Ste) => RGBColor(255, 127, 14),
        Ok(Method::Gs) => RGBColor(44, 160, 44),
        Ok(Method::StDru) => RGBColor(214, 39, 40),
        Ok(Method::StGs) => RGBColor(148, 103, 189),
        Err(_) => palette(5 + i),
    }
}

/// The i-th of ten distinguishable colours (matplotlib's tab10).
pub(crate) fn palette(i: usize) -> RGBColor {
    const TAB10: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = TAB10[i % 10];
    RGBColor(r, g, b)
}

/// An axis tick: an integer, or with `thousands` (an axis that reaches 10 000) in thousands
/// as `12k` — one style for every tick of an axis.
pub fn tick_label(v: f64, thousands: bool) -> String {
    let int_or = |x: f64, suffix: &str| {
        if (x - x.round()).abs() < 1e-9 {
            format!("{}{suffix}", x.round() as i64)
        } else {
            format!("{x:.1}{suffix}")
        }
    };
    if v == 0.0 {
        "0".into()
    } else if thousands {
        int_or(v / 1000.0, "k")
    } else if (v - v.round()).abs() < 1e-9 {
        int_or(v, "")
    } else {
        format!("{v}")
    }
}

pub(crate) fn draw_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    band: &Band,
    level: Option<f64>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let all = band.iter().flat_map(|(_, _, p)| p.iter());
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
        .x_label_formatter(&|x| tick_label(*x, x1 >= 10_000.0))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (name, c, pts) in band {
        let c = *c;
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
            .label(name.clone())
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
    curves: &[(&CellKey, Vec<&RunRecord>)],
) -> Result<(PathBuf, Vec<(String, String)>), TrainError> {
    let mut tables = Vec::new();
    let mut overlaps = Vec::new();
    for (key, runs) in curves {
        let m = cell_name(key);
        let mut runs = runs.clone();
        runs.sort_by_key(|r| r.config.seed);
        let per_seed: Vec<String> = runs
            .iter()
            .filter_map(|r| {
                read_protocol(&r.dir)
                    .map(|c| format!("{} (seed {})", overlapping_codes(&c), r.config.seed))
            })
            .collect();
        overlaps.push((m.clone(), per_seed.join(", ")));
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
        tables.push((m, seed, codes, values, counts));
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
                    .caption(format!("{m} {stage} (seed {seed})"), ("sans-serif", 14))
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

/// The pooled mean ± std of the final-10 % evaluations of `runs` (team, sum over agents).
fn final_stats(runs: &[&RunRecord]) -> ((f64, f64), (f64, f64)) {
    let finals: Vec<&Point> = runs.iter().flat_map(|r| r.finals()).collect();
    let team: Vec<f64> = finals.iter().map(|p| p.team).collect();
    let sum: Vec<f64> = finals.iter().map(|p| p.sum).collect();
    (mean_std(&team), mean_std(&sum))
}

/// The distinct values of `f` over `runs` (`not recorded` for runs without it), joined.
fn distinct(runs: &[&RunRecord], f: impl Fn(&Summary) -> Option<String>) -> String {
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
fn table_markdown(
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
fn table5_markdown(paper: &PaperTable, cells: &BTreeMap<CellKey, Vec<&RunRecord>>) -> String {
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
    fn runs_under_ablations_are_not_collected_with_the_directory_above() {
        let committed =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/runs/simple-matrix/ste/seed-0");
        let root = std::env::temp_dir().join(format!("burn-comm-ablations-{}", std::process::id()));
        for dir in ["runs/a", "ablations/x/runs/a"] {
            let d = root.join(dir);
            std::fs::create_dir_all(&d).unwrap();
            for f in ["config.toml", "metrics.csv"] {
                std::fs::copy(committed.join(f), d.join(f)).unwrap();
            }
        }
        let (runs, _) = collect(&root).unwrap();
        assert_eq!(runs.len(), 1, "only runs/a");
        let (inside, _) = collect(&root.join("ablations/x")).unwrap();
        assert_eq!(
            inside.len(),
            1,
            "an ablation is a results directory of its own"
        );
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_short_commit_keeps_the_dirty_mark() {
        let id = "0123456789abcdef0123456789abcdef01234567";
        assert_eq!(short_commit(id), "0123456789ab");
        assert_eq!(short_commit(&format!("{id}-dirty")), "0123456789ab-dirty");
    }

    #[test]
    fn ticks_are_integers_or_thousands() {
        assert_eq!(tick_label(2000.0, false), "2000");
        assert_eq!(tick_label(0.0, false), "0");
        assert_eq!(tick_label(0.5, false), "0.5");
        assert_eq!(tick_label(20000.0, true), "20k");
        assert_eq!(tick_label(2000.0, true), "2k");
        assert_eq!(tick_label(12500.0, true), "12.5k");
        assert_eq!(tick_label(0.0, true), "0");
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
