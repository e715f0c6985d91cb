//! `tools plan`: one planning problem of the paper's experiment (Section IV) flown
//! kinematically. The cave's prior becomes the firmware map, a PRM of equal node density is
//! built for the vehicle, and the firmware's mission logic (Section III-C) runs node to
//! node: at every node the range sensor scans the cave's truth and the mission re-plans,
//! until the goal or "no path".
//!
//! The executor moves straight from node to node. Before flying an edge it checks the
//! edge's supercover against the truth: the first rock voxel met is reported to the mission
//! as an obstacle seen en route (the vehicle stops and re-plans), so no flown edge crosses
//! rock.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use firmware::mission::{
    EdgeCaseProcedure, Mission, MissionConfig, MissionStats, MissionStatus, Waypoint,
};
use firmware::outcome::Outcome;
use firmware::planning::dstar::{NodeId, PlanningGraph};
use firmware::planning::graph::EdgeCostModel;
use firmware::planning::planner::{PATH_CAPACITY, Planner};
use firmware::planning::rays::DEFAULT_MAX_RANGE_M;
use firmware::planning::supercover::Supercover;
use firmware::planning::voxel::{Occupancy, Voxel, VoxelMap};
use serde::Serialize;
use shared::Medium;
use sitl::mission::Vehicle;
use sitl::scenario::{
    DEFAULT_HYBRID_NODES, DEFAULT_R_MAX_EDGE_M, DEFAULT_TICK_BUDGET, Scenario, ScenarioSettings,
    build_planner, prepare,
};

use crate::error::Error;

/// Ticks after which a run is abandoned (a bug guard; real runs end far earlier).
pub const TICK_LIMIT: u64 = 10_000_000;
/// Longest `--r-max-edge`, m: the embedded stop-stop energy table spans
/// +-[`shared::energy_table::PAPER_EXTENT`] voxels per axis, so longer edges have no cost.
pub const MAX_R_MAX_EDGE_M: f32 =
    shared::energy_table::PAPER_EXTENT as f32 * firmware::planning::voxel::VOXEL_SIZE_M;

/// Parses `--hybrid-nodes`: 2 (start and goal) up to the roadmap's capacity (the board's,
/// [`firmware::planning::graph::BOARD_ROADMAP_NODES`]: `tools plan` plans as the flight
/// controller does).
pub fn parse_hybrid_nodes(text: &str) -> Result<usize, String> {
    let capacity = firmware::planning::graph::BOARD_ROADMAP_NODES;
    match text.parse::<usize>() {
        Ok(n) if (2..=capacity).contains(&n) => Ok(n),
        _ => Err(format!(
            "'{text}' is not a node count in 2..={capacity} (the roadmap's capacity)"
        )),
    }
}

/// Parses `--r-max-edge`: metres in (0, [`MAX_R_MAX_EDGE_M`]].
pub fn parse_r_max_edge(text: &str) -> Result<f32, String> {
    match text.parse::<f32>() {
        Ok(r) if r > 0.0 && r <= MAX_R_MAX_EDGE_M => Ok(r),
        _ => Err(format!(
            "'{text}' is not a length in (0, {MAX_R_MAX_EDGE_M}] m (the energy table's extent)"
        )),
    }
}

/// Edge-case procedure on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EdgeCase {
    /// Add sensed voxels as nodes until a path exists or none is left.
    Complete,
    /// Conclude "no path" at once.
    Practical,
}

/// Arguments of `tools plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Cave seed.
    #[arg(long)]
    seed: u64,
    /// Endpoints: the air or the water problem of the cave.
    #[arg(long)]
    problem: Medium,
    /// Planner: hybrid, air (air-only) or water (water-only).
    #[arg(long)]
    vehicle: Vehicle,
    /// Print the result as one JSON line (the last line on stdout).
    #[arg(long)]
    json: bool,
    /// Draw cave slices with the flown path into this PNG.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Write the initial graph, endpoints and initial path as JSON to this file.
    #[arg(long, value_name = "FILE.json")]
    export_initial: Option<PathBuf>,
    /// Nodes of a hybrid roadmap (single-medium roadmaps: same density), 2 to the roadmap
    /// capacity.
    #[arg(long, default_value_t = DEFAULT_HYBRID_NODES, value_parser = parse_hybrid_nodes)]
    hybrid_nodes: usize,
    /// r_MaxEdge, m, in (0, 8].
    #[arg(long, default_value_t = DEFAULT_R_MAX_EDGE_M, value_parser = parse_r_max_edge)]
    r_max_edge: f32,
    /// D* Lite queue pops per planning tick, at least 1.
    #[arg(long, default_value_t = DEFAULT_TICK_BUDGET, value_parser = clap::value_parser!(u32).range(1..))]
    budget: u32,
    /// Edge-case procedure when no finite path exists.
    #[arg(long, value_enum, default_value_t = EdgeCase::Complete)]
    edge_case: EdgeCase,
}

/// The initial graph and plan, before the vehicle senses anything.
#[derive(Debug, Clone, Serialize)]
pub struct InitialGraph {
    /// Node voxels `[i, j, k]`, indexed by node id.
    pub nodes: Vec<[i32; 3]>,
    /// Directed edges `[from, to, cost J]` with finite cost.
    pub edges: Vec<(NodeId, NodeId, f32)>,
    /// The surface's h in voxel coordinates.
    pub water_level_h: f32,
    /// Start node.
    pub start: NodeId,
    /// Goal node.
    pub goal: NodeId,
    /// The initial path (node ids, start first); empty when there is none.
    pub path: Vec<NodeId>,
    /// Its cost, J (the planner's, cost modification included); `None` without a path.
    pub cost: Option<f32>,
}

/// Plans once on a copy of `planner` from the prior map alone.
pub fn initial_graph<M: EdgeCostModel + Clone>(
    planner: &Planner<M>,
    start: Voxel,
    goal: Voxel,
) -> crate::error::Result<InitialGraph> {
    let mut probe = Box::new(planner.clone());
    let (s, g) = probe.set_mission(start, goal).map_err(Error::Endpoints)?;
    probe.plan(u32::MAX).map_err(Error::InitialSearch)?;
    let roadmap = probe.roadmap();
    let nodes = (0..roadmap.node_count())
        .filter_map(|n| roadmap.voxel(n as NodeId).map(Voxel::to_array))
        .collect();
    let graph = probe.graph();
    let mut edges = Vec::new();
    for u in 0..roadmap.node_count() as NodeId {
        graph.for_each_successor(u, |v, c| {
            if c.is_finite() {
                edges.push((u, v, c));
            }
        });
    }
    let mut path: heapless::Vec<NodeId, PATH_CAPACITY> = heapless::Vec::new();
    let found = probe.path(&mut path).is_ok();
    Ok(InitialGraph {
        nodes,
        edges,
        water_level_h: probe.map().water_level().surface_k(),
        start: s,
        goal: g,
        path: path.to_vec(),
        cost: found.then(|| probe.path_cost()),
    })
}

/// Result of one kinematic run.
#[derive(Debug, Clone, Serialize)]
pub struct PlanReport {
    /// Cave seed.
    pub seed: u64,
    /// `air` or `water`.
    pub problem: &'static str,
    /// `hybrid`, `air-only` or `water-only`.
    pub vehicle: &'static str,
    /// Start voxel.
    pub start: [i32; 3],
    /// Goal voxel.
    pub goal: [i32; 3],
    /// True when the vehicle reached the goal.
    pub solved: bool,
    /// Why the run ended, as its words (`firmware::outcome`): `goal reached`, `no path
    /// (returned to start)`, `capacity: roadmap nodes (stranded)`, `tick limit`, ...
    #[serde(with = "sitl::mission::outcome_words")]
    pub reason: Outcome,
    /// Stop-stop energy of the edges flown, J (table values, no cost modification).
    pub graph_cost_j: f64,
    /// Length of the flown path, m.
    pub path_length_m: f64,
    /// Cost of the initial plan on the prior map, J (`None` without one).
    pub initial_cost_j: Option<f32>,
    /// Searches after graph-changing map updates.
    pub replans: u32,
    /// Re-plans that changed where the path went next.
    pub path_changes: u32,
    /// Roadmap nodes at the start (start and goal included).
    pub nodes_initial: usize,
    /// Roadmap nodes at the end.
    pub nodes_final: usize,
    /// Nodes reached.
    pub nodes_visited: u32,
    /// D* Lite expansions over the run.
    pub expansions_total: u64,
    /// Expansions of the initial search.
    pub expansions_initial: u64,
    /// Expansions of the largest re-plan.
    pub expansions_max_replan: u64,
    /// Obstacles met between nodes.
    pub obstacles_en_route: u32,
    /// Ticks spent in the edge-case procedure.
    pub edge_case_ticks: u32,
    /// First container that filled up without stopping the run (its name).
    pub capacity_exceeded: Option<&'static str>,
    /// Air-water transitions along the flown path.
    pub medium_changes: u32,
    /// Planning ticks.
    pub ticks: u64,
    /// Wall time of the longest re-plan (sensing, graph update and search), us.
    pub max_replan_us: u64,
    /// Wall time of the initial search with the first scan, us.
    pub initial_plan_us: u64,
    /// Flown voxels, start first.
    pub flown: Vec<[i32; 3]>,
}

/// Flies `problem` with `planner` node to node against the truth (see the module doc).
#[allow(clippy::boxed_local)] // the planner is ~150 KB: it stays on the heap
pub fn fly<M: EdgeCostModel + Clone>(
    problem: &Scenario,
    planner: Box<Planner<M>>,
    model: &M,
    settings: &ScenarioSettings,
) -> crate::error::Result<PlanReport> {
    let mut mission = Box::new(
        Mission::new(*planner, problem.start, problem.goal, settings.mission)
            .map_err(Error::MissionEndpoints)?,
    );
    let (status, flown) = fly_mission(&mut mission, &problem.truth, model, settings)?;
    let at_start = mission.current() == mission.origin();
    let reason = status
        .and_then(|s| Outcome::of_mission(s, at_start))
        .unwrap_or(Outcome::TickLimit);
    Ok(plan_report(problem, &mission.stats(), reason, &flown))
}

/// What the executor measured along the flight.
#[derive(Debug)]
struct Flown {
    /// Voxels reached, start first.
    voxels: Vec<Voxel>,
    /// Stop-stop energy of the edges flown, J.
    graph_cost_j: f64,
    /// Length of the edges flown, m.
    path_length_m: f64,
    /// Planning ticks.
    ticks: u64,
    /// When the current search began: at the start, then after each edge's rock check.
    search_started: Instant,
    /// Wall time of the first search, us (`None` until it ends).
    initial_plan_us: Option<u64>,
    /// Wall time of the longest later search, us.
    max_replan_us: u64,
}

impl Flown {
    /// Times the search that just ended.
    fn search_ended(&mut self) {
        let spent = self.search_started.elapsed().as_micros() as u64;
        match self.initial_plan_us {
            None => self.initial_plan_us = Some(spent),
            Some(_) => self.max_replan_us = self.max_replan_us.max(spent),
        }
    }
}

/// Ticks `mission` from its start scan until it ends, flying each edge it hands out; the
/// final status is `None` when the run hit [`TICK_LIMIT`].
fn fly_mission<M: EdgeCostModel + Clone>(
    mission: &mut Mission<M>,
    truth: &VoxelMap,
    model: &M,
    settings: &ScenarioSettings,
) -> crate::error::Result<(Option<MissionStatus>, Flown)> {
    let range = settings.mission.sensor_range_m;
    let origin = mission.origin();
    let mut flown = Flown {
        voxels: vec![origin.voxel],
        graph_cost_j: 0.0,
        path_length_m: 0.0,
        ticks: 0,
        search_started: Instant::now(),
        initial_plan_us: None,
        max_replan_us: 0,
    };
    mission.reached(
        origin.node,
        &sitl::range_sensor::scan(truth, origin.voxel, range),
    );
    let status = loop {
        flown.ticks += 1;
        if flown.ticks > TICK_LIMIT {
            break None;
        }
        let status = mission.tick(settings.tick_budget);
        if status == MissionStatus::Planning {
            continue;
        }
        flown.search_ended();
        let (MissionStatus::Ready { next } | MissionStatus::Returning { next }) = status else {
            break Some(status);
        };
        fly_edge(mission, truth, model, range, next[0], &mut flown)?;
    };
    Ok((status, flown))
}

/// Flies the edge from the current node to `to` unless its supercover meets rock: then the
/// mission learns of the first rock voxel. Either way the next search starts.
fn fly_edge<M: EdgeCostModel + Clone>(
    mission: &mut Mission<M>,
    truth: &VoxelMap,
    model: &M,
    range: f32,
    to: Waypoint,
    flown: &mut Flown,
) -> crate::error::Result<()> {
    let from = mission.current().voxel;
    let rock = Supercover::new(from, to.voxel).find(|c| truth.is_obstacle(c.voxel));
    flown.search_started = Instant::now();
    match rock {
        Some(rock) => mission.obstacle_seen(rock.voxel),
        None => {
            let energy = mission
                .planner()
                .roadmap()
                .base_cost(model, from, to.voxel)
                .ok_or(Error::UnpricedEdge)?;
            flown.graph_cost_j += f64::from(energy);
            flown.path_length_m += f64::from(from.distance_m(to.voxel));
            flown.voxels.push(to.voxel);
            mission.reached(to.node, &sitl::range_sensor::scan(truth, to.voxel, range));
        }
    }
    Ok(())
}

/// The report of a flight of `problem` that ended for `reason`.
fn plan_report(
    problem: &Scenario,
    stats: &MissionStats,
    reason: Outcome,
    flown: &Flown,
) -> PlanReport {
    PlanReport {
        seed: problem.cave.seed,
        problem: problem.problem.name(),
        vehicle: problem.vehicle.name(),
        start: problem.start.to_array(),
        goal: problem.goal.to_array(),
        solved: reason.solved(),
        reason,
        graph_cost_j: flown.graph_cost_j,
        path_length_m: flown.path_length_m,
        initial_cost_j: None,
        replans: stats.replans,
        path_changes: stats.path_changes,
        nodes_initial: stats.nodes_initial,
        nodes_final: stats.nodes_final,
        nodes_visited: stats.nodes_visited,
        expansions_total: stats.expansions_total,
        expansions_initial: stats.expansions_initial,
        expansions_max_replan: stats.expansions_max_replan,
        obstacles_en_route: stats.obstacles_reported,
        edge_case_ticks: stats.edge_case_ticks,
        capacity_exceeded: stats.capacity_exceeded.map(|c| c.name()),
        medium_changes: stats.medium_changes,
        ticks: flown.ticks,
        max_replan_us: flown.max_replan_us,
        initial_plan_us: flown.initial_plan_us.unwrap_or(0),
        flown: flown.voxels.iter().map(|v| v.to_array()).collect(),
    }
}

/// The edge costs `tools plan` uses: the embedded stop-stop energy table.
fn energy_table() -> crate::error::Result<firmware::planning::energy::EnergyTable<'static>> {
    firmware::planning::energy::EnergyTable::embedded().map_err(Error::EmbeddedTable)
}

/// Runs `tools plan`.
pub fn run(args: &PlanArgs) -> crate::error::Result<()> {
    let outputs = [&args.plot, &args.export_initial];
    if outputs[0].is_some() && outputs[0] == outputs[1] {
        sitl::cli::exit_bad_input("--plot and --export-initial name the same file");
    }
    let problem = prepare(args.seed, args.problem, args.vehicle)
        .unwrap_or_else(|e| sitl::cli::exit_bad_input(&e.to_string()));
    let settings = ScenarioSettings {
        hybrid_nodes: args.hybrid_nodes,
        r_max_edge_m: args.r_max_edge,
        tick_budget: args.budget,
        mission: MissionConfig {
            sensor_range_m: DEFAULT_MAX_RANGE_M,
            edge_case: match args.edge_case {
                EdgeCase::Complete => EdgeCaseProcedure::Complete,
                EdgeCase::Practical => EdgeCaseProcedure::Practical,
            },
        },
    };
    let model = energy_table()?;
    let planner = build_planner(&problem, &settings, &model)?;
    let initial = initial_graph(&planner, problem.start, problem.goal)?;
    if let Some(path) = &args.export_initial {
        write_json(path, &initial)?;
        println!("initial graph: {}", path.display());
    }
    let mut report = fly(&problem, planner, &model, &settings)?;
    report.initial_cost_j = initial.cost;
    if let Some(path) = &args.plot {
        let route: Vec<[f64; 3]> = report.flown.iter().map(|v| v.map(f64::from)).collect();
        problem.cave.write_slices_png_with_route(path, &route)?;
        println!("plot: {}", path.display());
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "cave {} {} problem, {} vehicle: {} ({}); {} nodes flown, {:.1} m, stop-stop cost {:.0} J",
            report.seed,
            report.problem,
            report.vehicle,
            if report.solved {
                "solved"
            } else {
                "not solved"
            },
            report.reason,
            report.nodes_visited,
            report.path_length_m,
            report.graph_cost_j
        );
        println!(
            "{} re-plans ({} path changes), {} expansions (initial {}, largest re-plan {}), \
             longest re-plan {} us; nodes {} -> {}; {} medium changes",
            report.replans,
            report.path_changes,
            report.expansions_total,
            report.expansions_initial,
            report.expansions_max_replan,
            report.max_replan_us,
            report.nodes_initial,
            report.nodes_final,
            report.medium_changes
        );
    }
    Ok(())
}

fn write_json(path: &Path, value: &impl Serialize) -> crate::error::Result<()> {
    let file = File::create(path).map_err(|source| crate::error::FileError::Create {
        path: path.to_path_buf(),
        source,
    })?;
    let mut writer = BufWriter::new(file);
    serde_json::to_writer(&mut writer, value)
        .map_err(std::io::Error::from)
        .and_then(|()| writer.flush())
        .map_err(|source| crate::error::FileError::Write {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(())
}
