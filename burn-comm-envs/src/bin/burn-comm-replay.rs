//! `burn-comm-replay INPUT --out OUTDIR`: replay MPE golden traces with burn-comm-envs.
//!
//! INPUT is a trace file or a directory searched recursively for `*.json`. Each trace's
//! scenario, initial state and actions are replayed and written to OUTDIR under the same
//! relative path, in the same schema (`docs/trace-schema.md` in burn-comm-envs), with the largest
//! deviation from the input printed. A bad file is reported by name and skipped; the exit code
//! is then 2.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use burn_comm_envs::trace::{max_deviation, replay};

const USAGE: &str = "usage: burn-comm-replay INPUT --out OUTDIR\n  INPUT: a trace file or a directory of them (searched recursively for *.json)";

fn collect(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p.is_dir() {
            collect(&p, out)?;
        } else if p.extension().is_some_and(|x| x == "json") {
            out.push(p);
        }
    }
    Ok(())
}

fn process(file: &Path, rel: &Path, out_dir: &Path) -> Result<f64, String> {
    let text = std::fs::read_to_string(file).map_err(|e| format!("cannot read: {e}"))?;
    let trace: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("malformed JSON: {e}"))?;
    let replayed = replay(&trace).map_err(|e| e.to_string())?;
    let deviation = max_deviation(&trace, &replayed).unwrap_or(f64::NAN);
    let target = out_dir.join(rel);
    if let Some(parent) = target.parent() {
        std::fs::create_dir_all(parent)
            .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
    }
    // Write then rename: an interrupted run never leaves a half-written trace.
    let tmp = target.with_extension("json.tmp");
    let body = serde_json::to_string_pretty(&replayed).map_err(|e| e.to_string())?;
    std::fs::write(&tmp, body + "\n")
        .map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, &target)
        .map_err(|e| format!("cannot write {}: {e}", target.display()))?;
    Ok(deviation)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "-h" || a == "--help") {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let (mut input, mut out) = (None, None);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = it.next().map(PathBuf::from),
            s if s.starts_with('-') => {
                eprintln!("error: unknown option `{s}`\n{USAGE}");
                return ExitCode::from(2);
            }
            s if input.is_none() => input = Some(PathBuf::from(s)),
            s => {
                eprintln!("error: unexpected argument `{s}`\n{USAGE}");
                return ExitCode::from(2);
            }
        }
    }
    let (Some(input), Some(out)) = (input, out) else {
        eprintln!("error: INPUT and --out OUTDIR are required\n{USAGE}");
        return ExitCode::from(2);
    };
    let mut files = Vec::new();
    let root = if input.is_dir() {
        if let Err(e) = collect(&input, &mut files) {
            eprintln!("error: cannot read {}: {e}", input.display());
            return ExitCode::from(2);
        }
        input.clone()
    } else if input.is_file() {
        files.push(input.clone());
        input.parent().map(Path::to_path_buf).unwrap_or_default()
    } else {
        eprintln!("error: {} does not exist", input.display());
        return ExitCode::from(2);
    };
    let mut failed = 0;
    for f in &files {
        let rel = f.strip_prefix(&root).unwrap_or(f);
        match process(f, rel, &out) {
            Ok(dev) => println!(
                "{}: replayed, max deviation from input {dev:.3e}",
                f.display()
            ),
            Err(e) => {
                failed += 1;
                eprintln!("error: {}: {e}", f.display());
            }
        }
    }
    println!(
        "{} of {} traces replayed into {}",
        files.len() - failed,
        files.len(),
        out.display()
    );
    if failed > 0 {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}
