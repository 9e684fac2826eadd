//! The `otm-var` binary: see `otm_var::cli`.

fn main() -> std::process::ExitCode {
    otm_var::cli::main()
}
