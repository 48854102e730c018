//! The estimators' study on the reconstruction game (`signalling_game.rs`): the six estimators
//! (DRU, STE, GS, ST-DRU, ST-GS, REINFORCE) × (4 symbols of K = 8; up to 4 symbols, symbol 0
//! ending a message) × seeds, every run with the game's defaults (4 attributes of 5 values, 125
//! of the 625 objects held out, 300 epochs, batch 32, Adam 1e-3, hidden 256, σ_G = 2, τ = 1,
//! REINFORCE's entropy 0.1), the same for every estimator. Per run: the held-out whole-object
//! and per-attribute accuracy, and the language over all 625 objects (topographic similarity,
//! PosDis, BosDis, mean length). Writes `OUT/runs.jsonl` (a line per run, appended and flushed;
//! runs already there are skipped, so an interrupted study resumes), `OUT/TABLE.md` (mean and
//! 95 % bootstrap interval over seeds, the provenance) and `OUT/figure.svg`.
//!
//! ```text
//! cargo run --release --features train --example signalling_study -- [--seeds 10] [--epochs 300] [--out results/signalling] [--estimators gs,st-gs]
//! ```
//!
//! A binary built from a checkout with uncommitted changes refuses to write (its commit could
//! not be checked out again) unless `--allow-dirty`.
#![allow(missing_docs)]

#[allow(dead_code)]
#[path = "signalling_game.rs"]
mod game;

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use burn_comm::Method;
use burn_comm_envs::EnvRng;
use burn_comm_train::tools::report::statistics::bootstrap_ci;
use game::{Estimator, GameConfig};

#[derive(Debug, clap::Parser)]
struct StudyArgs {
    /// Seeds per cell (0..N).
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// Epochs of every run.
    #[arg(long, default_value_t = 300)]
    epochs: usize,
    /// The results directory.
    #[arg(long, default_value = "results/signalling")]
    out: PathBuf,
    /// Write although the binary comes from a checkout with uncommitted changes.
    #[arg(long)]
    allow_dirty: bool,
    /// Run only these estimators (comma-separated names, e.g. `reinforce,st-gs`): a study
    /// split between processes, each with its own `--out`, whose `runs.jsonl` lines are then
    /// put together. The table covers the runs of `--out`.
    #[arg(long, value_delimiter = ',')]
    estimators: Vec<String>,
}

/// The measures of one run.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct RunRow {
    estimator: String,
    messages: String,
    seed: u64,
    epochs: usize,
    held_out_object: f64,
    held_out_attribute: f64,
    /// The language's measures: NaN where undefined (every message alike), which JSON writes
    /// as null.
    #[serde(deserialize_with = "nan_if_null")]
    topsim: f64,
    #[serde(deserialize_with = "nan_if_null")]
    posdis: f64,
    #[serde(deserialize_with = "nan_if_null")]
    bosdis: f64,
    mean_length: f64,
    wall_time_s: f64,
    /// The commit of the binary that ran it (absent in rows of older binaries).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    commit: Option<String>,
}

/// A number, or NaN for JSON's null (how serde_json writes a NaN).
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    use serde::Deserialize as _;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

const MEASURES: [&str; 6] = [
    "held-out object",
    "held-out attribute",
    "topographic similarity",
    "PosDis",
    "BosDis",
    "mean length",
];

fn measures(r: &RunRow) -> [f64; 6] {
    [
        r.held_out_object,
        r.held_out_attribute,
        r.topsim,
        r.posdis,
        r.bosdis,
        r.mean_length,
    ]
}

fn estimators() -> Vec<(String, Estimator)> {
    let units = Method::ALL
        .iter()
        .map(|&m| (m.to_string(), Estimator::Unit(m)));
    units
        .chain([("reinforce".to_string(), Estimator::Reinforce)])
        .collect()
}

const KINDS: [(&str, Option<usize>); 2] = [("4 symbols", None), ("up to 4", Some(4))];

fn config(unit: Estimator, max_len: Option<usize>, seed: u64, epochs: usize) -> GameConfig {
    GameConfig {
        unit,
        entropy: 0.1,
        vocab: 8,
        length: 4,
        binary: false,
        max_len,
        attributes: 4,
        values: 5,
        holdout: 0.2,
        hidden: 256,
        noise_std: 2.0,
        temperature: 1.0,
        epochs,
        batch_size: 32,
        learning_rate: 1e-3,
        seed,
        artifacts: None,
        dashboard: false,
    }
}

fn main() -> std::process::ExitCode {
    use clap::Parser as _;
    let args = StudyArgs::parse();
    if let Some(unknown) =
        (args.estimators.iter()).find(|e| !estimators().iter().any(|(n, _)| n == *e))
    {
        eprintln!("signalling_study: --estimators: unknown estimator `{unknown}`");
        return std::process::ExitCode::from(2);
    }
    let commit = burn_comm_train::built_from_commit().unwrap_or("unknown");
    if commit.ends_with("-dirty") && !args.allow_dirty {
        eprintln!(
            "signalling_study: built from {commit}, a checkout with uncommitted changes; commit \
             them and rebuild, or pass --allow-dirty"
        );
        return std::process::ExitCode::from(2);
    }
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        eprintln!("signalling_study: {}: {e}", args.out.display());
        return std::process::ExitCode::from(2);
    }
    let path = args.out.join("runs.jsonl");
    let mut rows = match read_rows(&path) {
        Ok(rows) => rows,
        Err(e) => {
            eprintln!("signalling_study: {}: {e}", path.display());
            return std::process::ExitCode::from(2);
        }
    };
    let device = burn_comm::device::default_cpu_device().autodiff();
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .expect("runs.jsonl opens for appending");
    let chosen =
        |name: &str| args.estimators.is_empty() || args.estimators.iter().any(|e| e == name);
    for (name, estimator) in estimators().into_iter().filter(|(n, _)| chosen(n)) {
        for (kind, max_len) in KINDS {
            for seed in 0..args.seeds {
                let done = rows.iter().any(|r| {
                    (r.estimator == name && r.messages == kind && r.seed == seed)
                        && r.epochs == args.epochs
                });
                if done {
                    continue;
                }
                let mut row = run(
                    &name,
                    (estimator, kind, max_len),
                    seed,
                    args.epochs,
                    &device,
                );
                row.commit = Some(commit.to_string());
                println!(
                    "{name} {kind} seed {seed}: held-out objects {:.3}, topsim {:.3}",
                    row.held_out_object, row.topsim
                );
                let line = serde_json::to_string(&row).expect("a row serializes");
                writeln!(file, "{line}")
                    .and_then(|()| file.flush())
                    .expect("runs.jsonl");
                rows.push(row);
            }
        }
    }
    let mut by_commit = BTreeMap::new();
    for r in &rows {
        *by_commit
            .entry(r.commit.as_deref().unwrap_or("unrecorded"))
            .or_insert(0) += 1;
    }
    let row_commits: Vec<String> = (by_commit.iter())
        .map(|(c, n)| format!("{c} ({n} runs)"))
        .collect();
    let provenance = format!(
        "table by commit {commit}; runs by {}; CPU {} ({}), {}; `cargo run --release --features \
         train --example signalling_study -- --seeds {} --epochs {} --out {}`",
        row_commits.join(", "),
        burn_comm::device::cpu_simd_level(),
        burn_comm::device::cpu_caches().unwrap_or_default(),
        burn_comm::device::machine(),
        args.seeds,
        args.epochs,
        args.out.display()
    );
    let cells = cells(&rows, args.epochs);
    std::fs::write(args.out.join("TABLE.md"), table(&cells, &provenance)).expect("TABLE.md");
    std::fs::write(args.out.join("figure.svg"), figure(&cells)).expect("figure.svg");
    println!("wrote {}", args.out.display());
    std::process::ExitCode::SUCCESS
}

fn read_rows(path: &Path) -> Result<Vec<RunRow>, String> {
    match std::fs::read_to_string(path) {
        Ok(text) => (text.lines().enumerate())
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| serde_json::from_str(l).map_err(|e| format!("line {}: {e}", i + 1)))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(e.to_string()),
    }
}

fn run(
    name: &str,
    (estimator, kind, max_len): (Estimator, &str, Option<usize>),
    seed: u64,
    epochs: usize,
    device: &burn::tensor::Device,
) -> RunRow {
    let start = std::time::Instant::now();
    let config = config(estimator, max_len, seed, epochs);
    let (model, train, held_out) = game::train(&config, device);
    let eval = device.clone().without_autodiff();
    let (attributes, object) = game::accuracy(&model, &held_out, &eval);
    let all: Vec<game::Object> = train.iter().chain(&held_out).cloned().collect();
    let language = game::language(&model, &all, &eval).expect("625 objects, messages alike");
    RunRow {
        estimator: name.to_string(),
        messages: kind.to_string(),
        seed,
        epochs,
        held_out_object: object,
        held_out_attribute: attributes.iter().sum::<f64>() / attributes.len() as f64,
        topsim: language.topsim.value,
        posdis: language.posdis,
        bosdis: language.bosdis,
        mean_length: language.mean_length,
        wall_time_s: start.elapsed().as_secs_f64(),
        commit: None,
    }
}

/// One measure of a cell over its seeds: the mean and 95 % bootstrap interval over the seeds
/// where it is defined, and how many those are (topographic similarity is undefined for a
/// language whose messages are all alike).
#[derive(Clone, Copy)]
struct Stat {
    mean: f64,
    lo: f64,
    hi: f64,
    defined: usize,
}

/// Per (estimator, messages): the seeds and each measure's [`Stat`].
type Cells = BTreeMap<(usize, usize), (usize, Vec<Stat>)>;

fn cells(rows: &[RunRow], epochs: usize) -> Cells {
    let names = estimators();
    let mut cells = Cells::new();
    for (e, (name, _)) in names.iter().enumerate() {
        for (k, (kind, _)) in KINDS.iter().enumerate() {
            let runs: Vec<&RunRow> = (rows.iter())
                .filter(|r| &r.estimator == name && r.messages == *kind && r.epochs == epochs)
                .collect();
            if runs.is_empty() {
                continue;
            }
            let stats = (0..MEASURES.len())
                .map(|m| {
                    let sample: Vec<f64> = (runs.iter().map(|r| measures(r)[m]))
                        .filter(|v| v.is_finite())
                        .collect();
                    let mean = sample.iter().sum::<f64>() / sample.len() as f64;
                    let mut rng = EnvRng::new(0);
                    let (lo, hi) = match sample.len() {
                        0 => (f64::NAN, f64::NAN),
                        _ => bootstrap_ci(&sample, 10_000, &mut rng),
                    };
                    Stat {
                        mean,
                        lo,
                        hi,
                        defined: sample.len(),
                    }
                })
                .collect();
            cells.insert((e, k), (runs.len(), stats));
        }
    }
    cells
}

fn table(cells: &Cells, provenance: &str) -> String {
    let names = estimators();
    let mut out = String::from(
        "# The estimators on the reconstruction game\n\nWritten by `examples/signalling_study.rs`. \
         Each cell: the mean over seeds [95 % bootstrap interval of the mean, 10 000 resamples]. \
         Held-out accuracies on the 125 objects never seen in training (whole objects: every \
         attribute right; chance 0.0016; per attribute: chance 0.2); the language over all 625 \
         objects (topographic similarity: Hamming between objects, Hamming between fixed-length \
         messages and edit distance between variable-length ones, undefined for a language \
         whose messages are all alike; PosDis; BosDis; mean length, the end symbol included). A \
         measure undefined in some seeds (every message alike: no pair of messages differs, no \
         symbol varies) is the mean over the others, counted \"(k of n)\".\n\n",
    );
    out += &format!("Provenance: {provenance}.\n\n| estimator | messages | seeds |");
    for m in MEASURES {
        out += &format!(" {m} |");
    }
    out += &format!("\n|---|---|---|{}\n", "---|".repeat(MEASURES.len()));
    for ((e, k), (n, stats)) in cells {
        out += &format!("| {} | {} | {n} |", names[*e].0, KINDS[*k].0);
        for st in stats {
            out += &match st.defined {
                0 => " undefined |".to_string(),
                d if d < *n => format!(
                    " {:.3} [{:.3}, {:.3}] ({d} of {n}) |",
                    st.mean, st.lo, st.hi
                ),
                _ => format!(" {:.3} [{:.3}, {:.3}] |", st.mean, st.lo, st.hi),
            };
        }
        out += "\n";
    }
    out
}

/// Held-out whole-object accuracy and topographic similarity per estimator, both kinds of
/// message side by side: the mean as a dot, the interval as a bar.
fn figure(cells: &Cells) -> String {
    let names = estimators();
    let (width, height, left, top, panel) = (760.0, 300.0, 60.0, 40.0, 320.0);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" \
         font-family=\"DejaVu Sans, sans-serif\" font-size=\"11\">\n<rect width=\"100%\" \
         height=\"100%\" fill=\"white\"/>\n"
    );
    let colours = ["#1f77b4", "#d62728"];
    for (p, (measure, index)) in [
        ("held-out object accuracy", 0),
        ("topographic similarity", 2),
    ]
    .into_iter()
    .enumerate()
    {
        let x0 = left + p as f64 * (panel + 60.0);
        let plot_h = height - top - 60.0;
        let y = |v: f64| top + plot_h * (1.0 - v.clamp(0.0, 1.0));
        svg += &format!(
            "<text x=\"{}\" y=\"20\" text-anchor=\"middle\" font-size=\"13\">{measure}</text>\n",
            x0 + panel / 2.0
        );
        svg += &format!(
            "<line x1=\"{x0}\" y1=\"{}\" x2=\"{x0}\" y2=\"{}\" stroke=\"black\"/>\n",
            y(1.0),
            y(0.0)
        );
        for tick in [0.0, 0.25, 0.5, 0.75, 1.0] {
            svg += &format!(
                "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{tick:.2}</text>\n<line x1=\"{x0}\" \
                 y1=\"{2}\" x2=\"{3}\" y2=\"{2}\" stroke=\"#ddd\"/>\n",
                x0 - 4.0,
                y(tick) + 4.0,
                y(tick),
                x0 + panel
            );
        }
        let step = panel / names.len() as f64;
        for (e, (name, _)) in names.iter().enumerate() {
            let cx = x0 + step * (e as f64 + 0.5);
            svg += &format!(
                "<text x=\"{cx}\" y=\"{}\" text-anchor=\"middle\">{name}</text>\n",
                height - 40.0
            );
            for (k, colour) in colours.iter().enumerate() {
                if let Some((_, stats)) = cells.get(&(e, k))
                    && stats[index].defined > 0
                {
                    let Stat { mean, lo, hi, .. } = stats[index];
                    let x = cx + (k as f64 - 0.5) * 12.0;
                    svg += &format!(
                        "<line x1=\"{x}\" y1=\"{}\" x2=\"{x}\" y2=\"{}\" stroke=\"{colour}\" \
                         stroke-width=\"2\"/>\n<circle cx=\"{x}\" cy=\"{}\" r=\"3.5\" \
                         fill=\"{colour}\"/>\n",
                        y(lo),
                        y(hi),
                        y(mean)
                    );
                }
            }
        }
    }
    for (k, colour) in colours.iter().enumerate() {
        let x = left + 200.0 * k as f64;
        svg += &format!(
            "<circle cx=\"{x}\" cy=\"{}\" r=\"4\" fill=\"{colour}\"/><text x=\"{}\" y=\"{}\">{}</text>\n",
            height - 15.0,
            x + 8.0,
            height - 11.0,
            KINDS[k].0
        );
    }
    svg + "</svg>\n"
}
