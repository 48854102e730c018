//! The response histograms of the five discretization units (the paper's Figures DRU_response,
//! GS_response, ST-DRU_response and ST-GS_response; STE looks like DRU in evaluation).
//!
//! For each input value x of a grid, draws 10 000 outputs of each unit in training and in
//! evaluation mode, prints the mean output per x, and writes the histograms as PNG and SVG.
//!
//! ```text
//! cargo run --release --example response_histograms -- [--draws 10000] [--noise-std 2]
//!     [--temperature 1] [--seed 0] [--out results/response]
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use burn::tensor::{DType, Tensor, TensorData};
use burn_comm::{DiscretizerConfig, Method, Mode};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Input values of the printed table.
const GRID: [f32; 9] = [-3.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 3.0];
/// Input values drawn in the figures: 33 values in [−4, 4] (positive and negative, as the paper).
fn plotted() -> Vec<f32> {
    (0..33).map(|i| -4.0 + 0.25 * i as f32).collect()
}
/// Output bins of the histograms over [0, 1].
const BINS: usize = 25;

struct Args {
    draws: usize,
    noise_std: f64,
    temperature: f64,
    seed: u64,
    out: PathBuf,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        draws: 10_000,
        noise_std: 2.0,
        temperature: 1.0,
        seed: 0,
        out: PathBuf::from("results/response"),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        let bad = |v: &str| format!("invalid value `{v}` for {flag}");
        match flag.as_str() {
            "--draws" => args.draws = value()?.parse().map_err(|_| bad("--draws"))?,
            "--noise-std" => args.noise_std = value()?.parse().map_err(|_| bad("--noise-std"))?,
            "--temperature" => {
                args.temperature = value()?.parse().map_err(|_| bad("--temperature"))?
            }
            "--seed" => args.seed = value()?.parse().map_err(|_| bad("--seed"))?,
            "--out" => args.out = PathBuf::from(value()?),
            "-h" | "--help" => {
                println!(
                    "response_histograms [--draws N] [--noise-std σ_G] [--temperature τ] [--seed S] [--out DIR]"
                );
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument `{other}` (try --help)")),
        }
    }
    if args.draws == 0 {
        return Err("--draws must be at least 1, got 0".into());
    }
    Ok(args)
}

/// Outputs of one unit: `draws` per input value, one row per value.
fn responses(
    args: &Args,
    method: Method,
    mode: Mode,
    inputs: &[f32],
) -> Result<Vec<Vec<f32>>, String> {
    let device = burn_comm::device::default_cpu_device();
    device.seed(args.seed);
    let unit = DiscretizerConfig::new(method)
        .with_noise_std(args.noise_std)
        .with_temperature(args.temperature)
        .try_init()
        .map_err(|e| e.to_string())?;
    let data: Vec<f32> = inputs.iter().flat_map(|&x| vec![x; args.draws]).collect();
    let x = Tensor::<2>::from_data(
        TensorData::new(data, [inputs.len(), args.draws]),
        (&device, DType::F32),
    );
    let out = unit
        .forward(x, mode)
        .into_data()
        .try_into_vec_as::<f32>()
        .map_err(|e| format!("{e:?}"))?;
    Ok(out.chunks(args.draws).map(<[f32]>::to_vec).collect())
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

fn draw_figure<DB: DrawingBackend>(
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

fn run(args: &Args) -> Result<(), String> {
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        include_bytes!("../assets/fonts/DejaVuSans.ttf"),
    )
    .map_err(|_| "the bundled font could not be loaded".to_string())?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("cannot create {}: {e}", args.out.display()))?;

    println!(
        "Mean output over {} draws per input (σ_G = {}, τ = {}, seed {})",
        args.draws, args.noise_std, args.temperature, args.seed
    );
    print!("{:<14}", "unit / x");
    GRID.iter().for_each(|x| print!("{x:>8}"));
    println!();
    let mut all_panels = Vec::new();
    for method in Method::ALL {
        let mut panels = Vec::new();
        for mode in [Mode::Train, Mode::Eval] {
            let table = responses(args, method, mode, &GRID)?;
            print!(
                "{:<14}",
                format!(
                    "{method} {}",
                    if mode == Mode::Train { "train" } else { "eval" }
                )
            );
            for row in &table {
                print!(
                    "{:>8.3}",
                    row.iter().map(|&v| v as f64).sum::<f64>() / row.len() as f64
                );
            }
            println!();
            let title = format!(
                "{} — {}",
                method.name().to_uppercase(),
                if mode == Mode::Train {
                    "training"
                } else {
                    "evaluation"
                }
            );
            panels.push((title, responses(args, method, mode, &plotted())?));
        }
        let stem = args.out.join(format!("response_{}", method.name()));
        draw_figure(
            BitMapBackend::new(&stem.with_extension("png"), (1100, 420)).into_drawing_area(),
            &panels,
            2,
        )?;
        draw_figure(
            SVGBackend::new(&stem.with_extension("svg"), (1100, 420)).into_drawing_area(),
            &panels,
            2,
        )?;
        all_panels.extend(panels);
    }
    let all = args.out.join("response_histograms.png");
    draw_figure(
        BitMapBackend::new(&all, (1100, 2000)).into_drawing_area(),
        &all_panels,
        2,
    )?;
    println!(
        "\nwrote {} and response_<unit>.png/.svg beside it",
        all.display()
    );
    println!(
        "shade: fraction of the draws at each input in each output bin (√ scale); red: mean output"
    );
    Ok(())
}

fn main() -> ExitCode {
    match parse_args().and_then(|args| run(&args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}
