//! The `skillfield` command; everything lives in the `skillfield_cli` library.

fn main() -> std::process::ExitCode {
    skillfield_cli::main()
}
