//! `tools`: the paper's experiments and helpers around the flight stack.

mod cave;
mod supercover;
mod trajectory;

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
    /// The paper's pre-filter example (Section II-A): 1D 0 -> 1 -> 0 from rest.
    Trajectory(trajectory::TrajectoryArgs),
    /// Generate one procedural cave; describe it and export a PLY mesh and slice pictures.
    Cave(cave::CaveArgs),
    /// Voxels a segment between two voxel centres touches (paper collision rule).
    Supercover(supercover::SupercoverArgs),
    /// The paper's Monte Carlo campaign (Sections IV-V): fly, merge shards, report.
    Campaign(tools::campaign::CampaignArgs),
}

fn main() {
    let cli: Cli = sitl::cli::parse_or_exit();
    let outcome = match &cli.command {
        Command::Trajectory(args) => trajectory::run(args),
        Command::Cave(args) => cave::run(args),
        Command::Supercover(args) => {
            supercover::run(args);
            Ok(())
        }
        Command::Campaign(args) => tools::campaign::run(args, None),
    };
    if let Err(error) = outcome {
        sitl::cli::exit_failure(&error);
    }
}
