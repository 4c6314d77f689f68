//! The `volgraph` command line: check, compile, render, bench, nodes, tf, view.
//! Exit status: 0 on success, 1 on bad input (diagnostics on stderr), 2 on
//! usage errors.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = volgraph::cli::Cli::parse();
    match volgraph::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprint!("{e}");
            if !e.ends_with('\n') {
                eprintln!();
            }
            ExitCode::from(1)
        }
    }
}
