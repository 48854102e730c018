//! `burn-comm`: train, evaluate and benchmark discrete communication learning (DIAL and
//! COMA-DIAL) on the paper's experiments. Each command lives in `burn_comm_train::cli`.

fn main() -> std::process::ExitCode {
    burn_comm_train::cli::main()
}
