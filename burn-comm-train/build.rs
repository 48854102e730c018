//! Records the git commit this crate is built from (`BURN_COMM_GIT_COMMIT`, with `-dirty` when
//! tracked files had uncommitted changes), for the provenance in every run's `summary.json`.
//! Outside a git checkout (a packaged crate) nothing is recorded.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let dir = std::env::var("CARGO_MANIFEST_DIR").ok()?;
    let out = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let (Some(commit), Some(git_dir)) = (
        git(&["rev-parse", "HEAD"]),
        git(&["rev-parse", "--absolute-git-dir"]),
    ) else {
        return;
    };
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let suffix = if dirty { "-dirty" } else { "" };
    println!("cargo:rustc-env=BURN_COMM_GIT_COMMIT={commit}{suffix}");
    // A new commit moves HEAD or the branch it names; staging changes the index; edits to the
    // sources change the crate's src (scanned recursively).
    for path in ["HEAD", "index", "packed-refs"] {
        println!("cargo:rerun-if-changed={git_dir}/{path}");
    }
    if let Some(head) = git(&["symbolic-ref", "-q", "HEAD"]) {
        println!("cargo:rerun-if-changed={git_dir}/{head}");
    }
    println!("cargo:rerun-if-changed=src");
    for sibling in ["../burn-comm/src", "../burn-comm-envs/src"] {
        if std::path::Path::new(sibling).is_dir() {
            println!("cargo:rerun-if-changed={sibling}");
        }
    }
}
