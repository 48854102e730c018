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

fn run(args: &Args) -> Result<(), String> {
    burn_comm_train::tools::register_font().map_err(|e| e.to_string())?;
    let opts = ResponseOptions {
        draws: args.draws,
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
    match parse_args().and_then(|args| run(&args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}
