//! `tools`: the paper's experiments and helpers around the flight stack.

mod cave;
mod energy_table;
mod supercover;
mod trajectory;

use clap::{Parser, Subcommand};
use tools::plan;

#[derive(Debug, Parser)]
#[command(
    name = "tools",
    version,
    about = "AQWUA tools: trajectory example, caves, energy table, planning, campaign, soak"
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
    /// Build the stop-stop energy table by flying every maneuver of the cube (Section II-E), or
    /// with --dynamic the pass-through tables of the dynamic edge cost.
    EnergyTable(energy_table::EnergyTableArgs),
    /// Voxels a segment between two voxel centres touches (paper collision rule).
    Supercover(supercover::SupercoverArgs),
    /// Fly one planning problem of a cave kinematically with the firmware's mission logic.
    Plan(plan::PlanArgs),
    /// Solved against connected: every problem of a seed range flown kinematically, beside
    /// the flood fill of the true cave (docs/planning.md).
    Completeness(tools::completeness::CompletenessArgs),
    /// The paper's Monte Carlo campaign (Sections IV-V): fly, merge shards, report.
    Campaign(tools::campaign::CampaignArgs),
    /// Many cave missions with random faults: panics, non-finite values, failsafes, missions
    /// solved and log integrity (docs/reliability.md, "Soak").
    Soak(tools::soak::SoakArgs),
    /// Judge the wall hits of a soak flown before (`tools soak --json` output) against the
    /// no-safe-action table of docs/reliability.md.
    SoakHits(tools::soak::wall_hits::SoakHitsArgs),
}

fn main() {
    let cli: Cli = sitl::cli::parse_or_exit();
    let outcome = match &cli.command {
        Command::Trajectory(args) => trajectory::run(args).map_err(anyhow::Error::from),
        Command::Cave(args) => cave::run(args).map_err(anyhow::Error::from),
        Command::EnergyTable(args) => energy_table::run(args).map_err(anyhow::Error::from),
        Command::Plan(args) => plan::run(args).map_err(anyhow::Error::from),
        Command::Completeness(args) => tools::completeness::run(args).map_err(anyhow::Error::from),
        Command::Supercover(args) => {
            supercover::run(args);
            Ok(())
        }
        Command::Campaign(args) => {
            if args.action.is_none()
                && let Err(e) = args.run.plan()
            {
                sitl::cli::exit_bad_input(&e);
            }
            let mut runner = sitl::mission::ClosedLoopRunner {
                options: sitl::mission::MissionOptions {
                    edge_cost: args.run.edge_cost,
                    roadmap: args.run.roadmap_nodes,
                    ..sitl::mission::MissionOptions::default()
                },
            };
            runner.options.faults = tools::campaign::fault_plan(&args.run)
                .unwrap_or_else(|e| sitl::cli::exit_bad_input(&tools::error::chain(&e)));
            tools::campaign::run(args, Some(&runner)).map_err(anyhow::Error::from)
        }
        Command::Soak(args) => tools::soak::run(args).map_err(anyhow::Error::from),
        Command::SoakHits(args) => {
            tools::soak::wall_hits::run_hits(args).map_err(anyhow::Error::from)
        }
    };
    if let Err(error) = outcome {
        sitl::cli::exit_failure(&error);
    }
}
