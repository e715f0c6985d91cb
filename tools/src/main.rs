//! `tools`: the paper's experiments and helpers around the flight stack.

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
enum Command {}

fn main() {
    let cli: Cli = sitl::cli::parse_or_exit();
    match cli.command {}
}
