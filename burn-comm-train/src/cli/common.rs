//! What the commands share: the backend by name, the value parsers, logs and progress bars.

use std::io::IsTerminal;

use crate::TrainError;
use burn::tensor::Device;
use burn_comm::Method;
use burn_comm::device::{BackendKind, default_cpu_device};
use indicatif::{ProgressBar, ProgressStyle};

/// `--method`: the five units by name, listed in `--help` and completions.
pub(super) fn method_parser() -> impl clap::builder::TypedValueParser<Value = MethodArg> {
    use clap::builder::TypedValueParser as _;
    let names = Method::ALL.map(Method::name).into_iter().chain(["rial"]);
    clap::builder::PossibleValuesParser::new(names).map(|s| match s.as_str() {
        "rial" => MethodArg::Rial,
        unit => MethodArg::Unit(unit.parse::<Method>().expect("a listed method")),
    })
}

/// `--method`: one of the five units, or RIAL (`[dial] rial`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum MethodArg {
    /// A discretization unit.
    Unit(Method),
    /// RIAL's Q-learned messages.
    Rial,
}

/// `--device`: `cpu` and the backends compiled into this binary.
pub(super) fn device_parser() -> clap::builder::PossibleValuesParser {
    let names = BackendKind::compiled().into_iter().map(|b| b.name());
    clap::builder::PossibleValuesParser::new(std::iter::once("cpu").chain(names))
}

/// Logs for `RUST_LOG` (e.g. `RUST_LOG=burn_comm_train=debug`: configuration, checkpoints,
/// evaluations), on stderr; only warnings without it.
pub(super) fn init_logs() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
}

pub(super) fn device(name: &str) -> Result<Device, TrainError> {
    let plain = if name.trim().eq_ignore_ascii_case("cpu") {
        default_cpu_device()
    } else {
        name.parse::<BackendKind>()?.device()?
    };
    Ok(plain.autodiff())
}

/// The progress bar of a run (hidden off a terminal or with --quiet).
pub(super) fn progress_bar(quiet: bool, len: usize, prefix: String) -> ProgressBar {
    if quiet || !std::io::stdout().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} {prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} it ({per_sec}, eta {eta}) {msg}",
        )
        .expect("valid template"),
    );
    bar.set_prefix(prefix);
    bar
}
