//! The response histograms of the five discretization units (the paper's Figures DRU_response,
//! GS_response, ST-DRU_response and ST-GS_response; STE looks like DRU in evaluation): for each
//! input value x of a grid, `draws` outputs of each unit in training and in evaluation mode.
//! `burn-comm report` writes them into `results/response/`; so does the example
//! `response_histograms`, which also prints the mean output per x.

use std::path::{Path, PathBuf};

use burn::tensor::{DType, Tensor, TensorData};
use burn_comm::{DiscretizerConfig, Method, Mode};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{TrainError, io_err};

/// What to draw: the units' hyperparameters, the draws per input value, the seed.
#[derive(Clone, Debug, PartialEq)]
pub struct ResponseOptions {
    /// Draws per input value.
    pub draws: usize,
    /// σ_G of DRU and ST-DRU.
    pub noise_std: f64,
    /// τ of GS and ST-GS.
    pub temperature: f64,
    /// Seed of the device RNG.
    pub seed: u64,
}

impl Default for ResponseOptions {
    /// 10 000 draws, σ_G = 2, τ = 1, seed 0 (the presets' unit settings).
    fn default() -> Self {
        Self {
            draws: 10_000,
            noise_std: 2.0,
            temperature: 1.0,
            seed: 0,
        }
    }
}

/// Input values of the printed table.
pub const GRID: [f32; 9] = [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0];
/// Input values drawn in the figures: 33 values in [−4, 4] (positive and negative, as the paper).
fn plotted() -> Vec<f32> {
    (0..33).map(|i| -4.0 + 0.25 * i as f32).collect()
}
/// Output bins of the histograms over [0, 1].
const BINS: usize = 25;

/// Outputs of one unit: `draws` per input value, one row per value.
pub fn responses(
    opts: &ResponseOptions,
    method: Method,
    mode: Mode,
    inputs: &[f32],
) -> Result<Vec<Vec<f32>>, String> {
    let device = burn_comm::device::default_cpu_device();
    device.seed(opts.seed);
    let unit = DiscretizerConfig::new(method)
        .with_noise_std(opts.noise_std)
        .with_temperature(opts.temperature)
        .try_init()
        .map_err(|e| e.to_string())?;
    let data: Vec<f32> = inputs.iter().flat_map(|&x| vec![x; opts.draws]).collect();
    let x = Tensor::<2>::from_data(
        TensorData::new(data, [inputs.len(), opts.draws]),
        (&device, DType::F32),
    );
    let out = unit
        .forward(x, mode)
        .into_data()
        .try_into_vec_as::<f32>()
        .map_err(|e| format!("{e:?}"))?;
    Ok(out.chunks(opts.draws).map(<[f32]>::to_vec).collect())
}

fn histogram(row: &[f32]) -> [f64; BINS] {
    let mut h = [0.0; BINS];
    for &v in row {
        h[((v * BINS as f32) as usize).min(BINS - 1)] += 1.0 / row.len() as f64;
    }
    h
}

/// One panel: a 2-D histogram, input value x across, output value up; the shade of a cell is
/// the fraction of the draws at that x that fall in that output bin (square-root scale, so
/// that small masses stay visible); the red line is the mean output E[m | x].
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    rows: &[Vec<f32>],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let xs = plotted();
    let half = 0.125;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(
            (xs[0] as f64 - half)..(xs[xs.len() - 1] as f64 + half),
            0f64..1f64,
        )?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("unit input x")
        .y_desc("unit output")
        .label_style(("sans-serif", 14))
        .draw()?;
    let h = 1.0 / BINS as f64;
    chart.draw_series(xs.iter().zip(rows).flat_map(|(&x, row)| {
        histogram(row)
            .into_iter()
            .enumerate()
            .map(move |(b, frac)| {
                let shade = frac.sqrt();
                let mix = |c: f64| (255.0 - shade * (255.0 - c)) as u8;
                Rectangle::new(
                    [
                        (x as f64 - half, b as f64 * h),
                        (x as f64 + half, (b + 1) as f64 * h),
                    ],
                    RGBColor(mix(8.0), mix(48.0), mix(107.0)).filled(),
                )
            })
    }))?;
    let means = xs.iter().zip(rows).map(|(&x, row)| {
        (
            x as f64,
            row.iter().map(|&v| v as f64).sum::<f64>() / row.len() as f64,
        )
    });
    chart
        .draw_series(LineSeries::new(means, RED.stroke_width(2)))?
        .label("mean output")
        .legend(|(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 18, ly)], RED.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    Ok(())
}

pub(crate) fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[(String, Vec<Vec<f32>>)],
    cols: usize,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let rows = panels.len().div_ceil(cols);
    for (area, (title, data)) in root.split_evenly((rows, cols)).iter().zip(panels) {
        draw_panel(area, title, data).map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// The mean output of every unit and mode at the [`GRID`] inputs: (method, mode, means).
pub fn mean_table(opts: &ResponseOptions) -> Result<Vec<(Method, Mode, Vec<f64>)>, TrainError> {
    let mut rows = Vec::new();
    for method in Method::ALL {
        for mode in [Mode::Train, Mode::Eval] {
            let table = responses(opts, method, mode, &GRID).map_err(TrainError::Unsupported)?;
            let means = table
                .iter()
                .map(|row| row.iter().map(|&v| v as f64).sum::<f64>() / row.len() as f64)
                .collect();
            rows.push((method, mode, means));
        }
    }
    Ok(rows)
}

/// Writes `response_<unit>.png/.svg` (1100 × 420) and `response_histograms.png` (all units,
/// 1100 × 2000) into `out`; returns the files written. The bundled font must be registered
/// (as [`super::report::write_report`] does).
pub fn write_response_histograms(
    opts: &ResponseOptions,
    out: &Path,
) -> Result<Vec<PathBuf>, TrainError> {
    if opts.draws == 0 {
        return Err(TrainError::Value {
            field: "draws".into(),
            expected: "at least 1".into(),
            value: "0".into(),
        });
    }
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    let fail = |p: &Path, e: String| TrainError::Io(p.display().to_string(), e);
    let mut written = Vec::new();
    let mut all_panels = Vec::new();
    for method in Method::ALL {
        let mut panels = Vec::new();
        for mode in [Mode::Train, Mode::Eval] {
            let title = format!(
                "{} — {}",
                method.name().to_uppercase(),
                if mode == Mode::Train {
                    "training"
                } else {
                    "evaluation"
                }
            );
            let rows =
                responses(opts, method, mode, &plotted()).map_err(TrainError::Unsupported)?;
            panels.push((title, rows));
        }
        let stem = out.join(format!("response_{}", method.name()));
        let (png, svg) = (stem.with_extension("png"), stem.with_extension("svg"));
        draw_figure(
            BitMapBackend::new(&png, (1100, 420)).into_drawing_area(),
            &panels,
            2,
        )
        .map_err(|e| fail(&png, e))?;
        draw_figure(
            SVGBackend::new(&svg, (1100, 420)).into_drawing_area(),
            &panels,
            2,
        )
        .map_err(|e| fail(&svg, e))?;
        written.extend([png, svg]);
        all_panels.extend(panels);
    }
    let all = out.join("response_histograms.png");
    draw_figure(
        BitMapBackend::new(&all, (1100, 2000)).into_drawing_area(),
        &all_panels,
        2,
    )
    .map_err(|e| fail(&all, e))?;
    written.push(all);
    Ok(written)
}
