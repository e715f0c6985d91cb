//! `tools`: the paper's experiments and helpers around the flight stack.

mod cave;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "tools",
    version,
    about = "AQWUA tools: trajectory example, caves, energy table, planning, campaign"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Generate one procedural cave; describe it and export a PLY mesh and slice pictures.
    Cave(cave::CaveArgs),
}

fn main() {
    let cli: Cli = sitl::cli::parse_or_exit();
    let outcome = match &cli.command {
        Command::Cave(args) => cave::run(args),
    };
    if let Err(error) = outcome {
        sitl::cli::exit_failure(&error);
    }
}
