//! The `nadir` command line: see `nadir --help`.

use std::process::ExitCode;

use clap::Parser;

mod cli;

fn main() -> ExitCode {
    match cli::run(cli::Cli::parse()) {
        Ok(code) => code,
        Err(err) => {
            // `{:#}` prints the whole chain of causes on one line.
            eprintln!("nadir: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
