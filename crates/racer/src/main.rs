//! `racer`: the command-line program built from source. Everything is in the library
//! (`src/lib.rs`), which the Python package's `racer` command runs too.

fn main() -> std::process::ExitCode {
    std::process::ExitCode::from(racer_cli::run(std::env::args_os()))
}
