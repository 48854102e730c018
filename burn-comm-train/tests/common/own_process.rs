//! Tests that each run in a process of their own, so that seeded training runs go side by side.
//!
//! Burn's CPU backends keep one RNG per process (Flex's and NdArray's `SEED`), so tests that seed
//! a device and train take turns on `burn_comm::device::rng_lock` in one test binary: a binary of
//! such tests uses one core however many test threads it has. A test whose body is
//! `in_own_process!({ … })` re-runs its binary with `--exact` for itself alone (the child process
//! has its own RNG and needs no lock), waits for it and fails with the child's output if the
//! child fails; the harness's test threads then run that many children at once.
//!
//! Included by path (`#[macro_use] #[path = "…/own_process.rs"] mod own_process;`) from the test
//! binaries of burn-comm-train and of the workspace root, as the module `own_process`.
#![allow(dead_code)]

use std::process::Command;

/// Set in a child to the path of the test it runs.
const CHILD: &str = "BURN_COMM_TEST_IN_OWN_PROCESS";

/// Runs `body` in a child process of this test binary that runs only the test `test` (its path
/// in the binary), or runs it here when this process is that child.
///
/// # Panics
/// When the child fails or runs no test (its stdout and stderr are printed first, as the test's
/// output).
pub fn run(test: &str, body: impl FnOnce()) {
    if std::env::var(CHILD).as_deref() == Ok(test) {
        // As the CLI trains: freed buffers kept for the next iteration (no number changes).
        burn_comm_train::allocator::keep_freed_memory();
        body();
        return;
    }
    let binary = std::env::current_exe().expect("the test binary's path");
    let output = Command::new(&binary)
        .args([test, "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD, test)
        .output()
        .expect("the test binary runs again");
    let stdout = String::from_utf8_lossy(&output.stdout);
    print!("{stdout}");
    eprint!("{}", String::from_utf8_lossy(&output.stderr));
    assert!(
        output.status.success(),
        "{test} failed in its own process ({}): its output is above",
        output.status
    );
    assert!(
        stdout.contains("test result: ok. 1 passed"),
        "{test}: its own process ran no test"
    );
}

/// The test's path in its binary from the type name of a function item declared in its body
/// (`binary::module::test::here`): without the binary's name and `::here`.
pub fn test_path(here: &str) -> &str {
    let inner = here.split_once("::").map_or(here, |(_, inner)| inner);
    inner.strip_suffix("::here").unwrap_or(inner)
}

/// `#[test] fn name() { in_own_process!({ body }); }`: `body` runs in a child process that runs
/// only this test.
macro_rules! in_own_process {
    ($body:block) => {{
        fn here() {}
        let test = crate::own_process::test_path(std::any::type_name_of_val(&here));
        crate::own_process::run(test, || $body);
    }};
}
