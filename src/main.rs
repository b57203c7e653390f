//! The `wdd` binary: a thin shell over the library (see `cli/`).

#![allow(clippy::needless_range_loop)]

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
