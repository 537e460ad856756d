//! `wheelgrid`: the command line of the wheelgrid server.

use clap::Parser;
use std::process::ExitCode;
use wheelgrid_server::cli::Cli;

fn main() -> ExitCode {
    wheelgrid_server::cli::run(Cli::parse())
}
