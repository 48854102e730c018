//! The tools around training: the paper's grid of runs and sweeps ([`reproduce`]), its table
//! and figures ([`report`]), learning curves of any runs ([`plot`]), the units' response
//! histograms ([`response`]), COMA-DIAL's training diagnostics ([`diagnose`]), the re-run of
//! recorded runs behind `burn-comm verify` ([`verify`]) and the training-step benchmark behind
//! `burn-comm bench` ([`mod@bench`]).

pub mod bench;
pub mod diagnose;
pub mod plot;
pub mod report;
pub mod reproduce;
pub mod response;
pub mod verify;

use crate::error::TrainError;

/// DejaVu Sans, bundled so that plots render on machines without fonts.
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font as plotters' "sans-serif" (idempotent).
pub fn register_font() -> Result<(), TrainError> {
    plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
        .map_err(|_| TrainError::Unsupported("the bundled font could not be loaded".into()))
}
