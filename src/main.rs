//! The `hilgate` command line.

fn main() -> std::process::ExitCode {
    hilgate::cli::main()
}
