//! The report's figures: learning curves with their bands, and the error-correction protocols
//! as heat maps.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn_comm::Method;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::TrainError;

use super::cell_name;
use super::collect::Point;
use super::collect::{CellKey, RunRecord};
use super::statistics::bootstrap_ci;
use crate::experiment::metrics::mean_std;
use burn_comm_envs::EnvRng;

/// The paper's methods' colours; a user's unit, the i-th curve, takes tab10's sixth colour on.
pub(super) fn color(unit: &str, i: usize) -> RGBColor {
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
pub(super) fn plot_curves(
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
pub(super) fn read_protocol(dir: &Path) -> Option<BTreeMap<(String, usize, String), f64>> {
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
pub(super) fn overlapping_codes(counts: &BTreeMap<(String, usize, String), f64>) -> usize {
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
pub(super) fn plot_protocols(
    figures: &Path,
    curves: &[(&CellKey, Vec<&RunRecord>)],
) -> Result<(PathBuf, Vec<(String, String)>), TrainError> {
    let (tables, overlaps) = protocol_tables(curves);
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
        for (i, table) in tables.iter().enumerate() {
            for (j, stage) in ["sent", "received"].iter().enumerate() {
                draw_protocol(&cells[i * 2 + j], table, stage)?;
            }
        }
        root.present().map_err(e)
    };
    draw().map_err(fail)?;
    Ok((stem, overlaps))
}

/// One method's protocol: its name, the seed drawn, the codes, the input values and the
/// `(stage, value, code) → count` table.
type ProtocolTable = (
    String,
    u64,
    Vec<String>,
    usize,
    BTreeMap<(String, usize, String), f64>,
);

/// Per method, the protocol of its lowest seed with a `protocol.csv`, and the overlapping codes
/// of every seed.
fn protocol_tables(
    curves: &[(&CellKey, Vec<&RunRecord>)],
) -> (Vec<ProtocolTable>, Vec<(String, String)>) {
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
    (tables, overlaps)
}

/// One panel: the input value × message code distribution of one stage (`sent`, `received`).
fn draw_protocol<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (m, seed, codes, values, counts): &ProtocolTable,
    stage: &str,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let mut chart = ChartBuilder::on(area)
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
        .x_label_formatter(&|x| label(x, &|i| codes.get(i).cloned().unwrap_or_default()))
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
    Ok(())
}
