//! `burn-comm plot RUN_DIR... [--out FILE] [--metric COLUMN]`: learning curves of any runs —
//! one run, or several compared — from their `metrics.csv`, as PNG or SVG (by the extension of
//! `--out`), 900 × 560.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::report::{Band, draw_curves, palette};
use crate::error::TrainError;
use crate::experiment::config::RunConfig;
use crate::experiment::metrics::Metrics;

/// The image size.
pub const SIZE: (u32, u32) = (900, 560);

/// A run's legend: `experiment method [label] seed S` from its `config.toml`, or its directory.
fn legend(dir: &Path) -> String {
    match RunConfig::load(&dir.join("config.toml"), &[]) {
        Ok(c) => {
            let label = c
                .label
                .as_ref()
                .map(|l| format!(" {l}"))
                .unwrap_or_default();
            format!(
                "{} {}{label} seed {}",
                c.experiment,
                c.unit_name().to_uppercase(),
                c.seed
            )
        }
        Err(_) => dir.display().to_string(),
    }
}

/// Plots column `metric` against `iteration` for every run directory in `dirs` into `out`.
pub fn plot_runs(dirs: &[PathBuf], out: &Path, metric: &str) -> Result<(), TrainError> {
    if dirs.is_empty() {
        return Err(TrainError::Value {
            field: "RUN_DIR".into(),
            expected: "at least one run directory".into(),
            value: "none".into(),
        });
    }
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
    if !matches!(ext, "png" | "svg") {
        return Err(TrainError::Value {
            field: "--out".into(),
            expected: "a file ending in .png or .svg".into(),
            value: out.display().to_string(),
        });
    }
    let mut band: Band = Vec::new();
    for (i, dir) in dirs.iter().enumerate() {
        let path = dir.join("metrics.csv");
        let m = Metrics::read(&path)?;
        let malformed = |e: String| TrainError::Malformed(path.display().to_string(), e);
        let its = m.iterations().map_err(malformed)?;
        let values = m.values(metric).map_err(malformed)?;
        let pts = its
            .into_iter()
            .zip(values)
            .filter(|(_, v)| v.is_finite())
            .map(|(it, v)| (it as f64, v, v, v))
            .collect();
        band.push((legend(dir), palette(i), pts));
    }
    super::register_font()?;
    let title = if dirs.len() == 1 {
        legend(&dirs[0])
    } else {
        format!("{} runs", dirs.len())
    };
    let fail = |e: String| TrainError::Io(out.display().to_string(), e);
    if ext == "png" {
        draw_curves(
            BitMapBackend::new(out, SIZE).into_drawing_area(),
            &title,
            metric,
            &band,
            None,
        )
    } else {
        draw_curves(
            SVGBackend::new(out, SIZE).into_drawing_area(),
            &title,
            metric,
            &band,
            None,
        )
    }
    .map_err(fail)
}
