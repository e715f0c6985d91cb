//! `tools`: the paper's experiments and helpers around the flight stack.

use clap::{Parser, Subcommand};

mod supercover;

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
    /// Voxels a segment between two voxel centres touches (paper collision rule).
    Supercover(supercover::SupercoverArgs),
}

fn main() {
    let cli: Cli = sitl::cli::parse_or_exit();
    match cli.command {
        Command::Supercover(args) => supercover::run(&args),
    }
}
