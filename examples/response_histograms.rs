//! The response histograms of the five discretization units (the paper's Figures DRU_response,
//! GS_response, ST-DRU_response and ST-GS_response; STE looks like DRU in evaluation).
//!
//! For each input value x of a grid, draws 10 000 outputs of each unit in training and in
//! evaluation mode, prints the mean output per x, and writes the histograms as PNG and SVG
//! (`burn_comm_train::tools::response`, which `burn-comm report` uses too).
//!
//! ```text
//! cargo run --release --example response_histograms -- [--draws 10000] [--noise-std 2]
//!     [--temperature 1] [--seed 0] [--out results/response]
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use burn_comm::Mode;
use burn_comm_train::tools::response::{
    GRID, ResponseOptions, mean_table, write_response_histograms,
};

/// Response histograms of the five discretization units (the paper's Figures *_response).
#[derive(clap::Parser, Debug)]
#[command(name = "response_histograms")]
struct Args {
    /// Outputs drawn per input value and unit (at least 1).
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u32).range(1..))]
    draws: u32,
    /// σ_G, the DRU noise's standard deviation.
    #[arg(long, default_value_t = 2.0)]
    noise_std: f64,
    /// τ, the Gumbel-Softmax temperature.
    #[arg(long, default_value_t = 1.0)]
    temperature: f64,
    /// The seed of the device RNG.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the figures.
    #[arg(long, default_value = "results/response")]
    out: PathBuf,
}

fn run(args: &Args) -> Result<(), String> {
    burn_comm_train::tools::register_font().map_err(|e| e.to_string())?;
    let opts = ResponseOptions {
        draws: args.draws as usize,
        noise_std: args.noise_std,
        temperature: args.temperature,
        seed: args.seed,
    };
    println!(
        "Mean output over {} draws per input (σ_G = {}, τ = {}, seed {})",
        args.draws, args.noise_std, args.temperature, args.seed
    );
    print!("{:<14}", "unit / x");
    GRID.iter().for_each(|x| print!("{x:>8}"));
    println!();
    for (method, mode, means) in mean_table(&opts).map_err(|e| e.to_string())? {
        let mode = if mode == Mode::Train { "train" } else { "eval" };
        print!("{:<14}", format!("{method} {mode}"));
        means.iter().for_each(|m| print!("{m:>8.3}"));
        println!();
    }
    let files = write_response_histograms(&opts, &args.out).map_err(|e| e.to_string())?;
    println!(
        "\nwrote {} and response_<unit>.png/.svg beside it",
        files
            .last()
            .map(|f| f.display().to_string())
            .unwrap_or_default()
    );
    println!(
        "shade: fraction of the draws at each input in each output bin (√ scale); red: mean output"
    );
    Ok(())
}

fn main() -> ExitCode {
    let args = <Args as clap::Parser>::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}
