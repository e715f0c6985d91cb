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

use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use firmware::mission::{
    EdgeCaseProcedure, Mission, MissionConfig, MissionError, MissionStats, MissionStatus,
};
use firmware::planning::dstar::{NodeId, PlanningGraph};
use firmware::planning::graph::{
    CapacityExceeded, CostPolicy, EdgeCostModel, InsertError, Roadmap, VehicleMode,
};
use firmware::planning::planner::{PATH_CAPACITY, Planner};
use firmware::planning::prm::{build_roadmap, equal_density_node_count};
use firmware::planning::rays::DEFAULT_MAX_RANGE_M;
use firmware::planning::supercover::Supercover;
use firmware::planning::voxel::{Occupancy, Voxel, VoxelMap, VoxelState, WaterLevel};
use rand::SeedableRng;
use rand_pcg::Pcg32;
use serde::Serialize;
use shared::Medium;
use sitl::cave::{Cave, CaveParams};

/// Nodes of a hybrid roadmap over the whole default cave; single-medium roadmaps get the
/// same density over their medium. Leaves room in the firmware's 1024-node roadmap for
/// PRM on the go and the edge case.
pub const DEFAULT_HYBRID_NODES: usize = 640;
/// Default `r_MaxEdge`, m.
pub const DEFAULT_R_MAX_EDGE_M: f32 = 4.0;
/// Default D* Lite queue pops per planning tick.
pub const DEFAULT_TICK_BUDGET: u32 = 2_000;
/// Ticks after which a run is abandoned (a bug guard; real runs end far earlier).
pub const TICK_LIMIT: u64 = 10_000_000;

/// Which endpoints of the cave.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Problem {
    /// Both endpoints in air.
    Air,
    /// Both endpoints in water.
    Water,
}

impl Problem {
    /// The problem's medium.
    pub fn medium(self) -> Medium {
        match self {
            Problem::Air => Medium::Air,
            Problem::Water => Medium::Water,
        }
    }
}

/// Which planner (paper Section IV).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Vehicle {
    /// Air and water.
    Hybrid,
    /// Air only.
    Air,
    /// Water only.
    Water,
}

impl Vehicle {
    /// The roadmap mode.
    pub fn mode(self) -> VehicleMode {
        match self {
            Vehicle::Hybrid => VehicleMode::Hybrid,
            Vehicle::Air => VehicleMode::AirOnly,
            Vehicle::Water => VehicleMode::WaterOnly,
        }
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
    #[arg(long, value_enum)]
    problem: Problem,
    /// Planner: hybrid, air-only or water-only.
    #[arg(long, value_enum)]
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
    /// Nodes of a hybrid roadmap (single-medium roadmaps: same density).
    #[arg(long, default_value_t = DEFAULT_HYBRID_NODES)]
    hybrid_nodes: usize,
    /// r_MaxEdge, m.
    #[arg(long, default_value_t = DEFAULT_R_MAX_EDGE_M)]
    r_max_edge: f32,
    /// D* Lite queue pops per planning tick.
    #[arg(long, default_value_t = DEFAULT_TICK_BUDGET)]
    budget: u32,
    /// Edge-case procedure when no finite path exists.
    #[arg(long, value_enum, default_value_t = EdgeCase::Complete)]
    edge_case: EdgeCase,
}

/// Settings of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanSettings {
    /// Nodes of a hybrid roadmap.
    pub hybrid_nodes: usize,
    /// r_MaxEdge, m.
    pub r_max_edge_m: f32,
    /// D* Lite queue pops per tick.
    pub tick_budget: u32,
    /// The mission's settings.
    pub mission: MissionConfig,
}

impl Default for PlanSettings {
    fn default() -> Self {
        Self {
            hybrid_nodes: DEFAULT_HYBRID_NODES,
            r_max_edge_m: DEFAULT_R_MAX_EDGE_M,
            tick_budget: DEFAULT_TICK_BUDGET,
            mission: MissionConfig::default(),
        }
    }
}

/// Input a run refuses (bad input, exit 2).
#[derive(Debug, Clone, PartialEq)]
pub enum PlanInputError {
    /// The vehicle cannot use the problem's medium.
    VehicleCannotUseMedium {
        /// The vehicle.
        vehicle: Vehicle,
        /// The problem.
        problem: Problem,
    },
    /// The cave cannot host the problem (generation or endpoints failed).
    Cave(String),
}

impl fmt::Display for PlanInputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PlanInputError::VehicleCannotUseMedium { vehicle, problem } => write!(
                f,
                "a {} vehicle cannot fly the {} problem",
                vehicle_name(*vehicle),
                problem.medium().name()
            ),
            PlanInputError::Cave(why) => write!(f, "{why}"),
        }
    }
}

impl std::error::Error for PlanInputError {}

fn vehicle_name(vehicle: Vehicle) -> &'static str {
    match vehicle {
        Vehicle::Hybrid => "hybrid",
        Vehicle::Air => "air-only",
        Vehicle::Water => "water-only",
    }
}

/// A cave and one of its problems, ready to plan.
#[derive(Debug)]
pub struct PlanProblem {
    /// The cave.
    pub cave: Cave,
    /// The problem.
    pub problem: Problem,
    /// The vehicle.
    pub vehicle: Vehicle,
    /// Start voxel.
    pub start: Voxel,
    /// Goal voxel.
    pub goal: Voxel,
    /// The firmware map made from the cave's prior.
    pub prior: Box<VoxelMap>,
    /// The cave's truth as a map (rock = obstacle) for the simulated sensor.
    pub truth: Box<VoxelMap>,
}

/// Generates the cave of `seed` (default parameters) and picks the problem's endpoints.
pub fn prepare(
    seed: u64,
    problem: Problem,
    vehicle: Vehicle,
) -> Result<PlanProblem, PlanInputError> {
    if !vehicle.mode().allows(problem.medium()) {
        return Err(PlanInputError::VehicleCannotUseMedium { vehicle, problem });
    }
    let cave = Cave::generate(seed, &CaveParams::default())
        .map_err(|e| PlanInputError::Cave(format!("cave {seed}: {e}")))?;
    let (start, goal) = cave
        .endpoints(problem.medium())
        .map_err(|e| PlanInputError::Cave(format!("cave {seed}: {e}")))?;
    let to_voxel = |v: [usize; 3]| Voxel::new(v[0] as i32, v[1] as i32, v[2] as i32);
    let prior = cave_map(&cave, Cave::is_obstacle_prior, VoxelState::AssumedObstacle)?;
    let truth = cave_map(
        &cave,
        Cave::is_obstacle_truth,
        VoxelState::ConfirmedObstacle,
    )?;
    Ok(PlanProblem {
        start: to_voxel(start),
        goal: to_voxel(goal),
        cave,
        problem,
        vehicle,
        prior,
        truth,
    })
}

/// A firmware map of the cave's grid whose rock (by `is_rock`) has `state`.
fn cave_map(
    cave: &Cave,
    is_rock: fn(&Cave, usize, usize, usize) -> bool,
    state: VoxelState,
) -> Result<Box<VoxelMap>, PlanInputError> {
    let dims = cave.dims.map(|d| d as u32);
    // The surface h = water_level is a half-integer: the last air layer is its floor.
    let level = WaterLevel::below_layer(cave.water_level.floor() as i32);
    let mut map = Box::new(
        VoxelMap::new(dims, [0.0; 3], level)
            .map_err(|e| PlanInputError::Cave(format!("cave does not fit the map: {e:?}")))?,
    );
    let [nx, ny, nh] = cave.dims;
    for k in 0..nh {
        for j in 0..ny {
            for i in 0..nx {
                if is_rock(cave, i, j, k) {
                    map.set_state(Voxel::new(i as i32, j as i32, k as i32), state);
                }
            }
        }
    }
    Ok(map)
}

/// The planner with its pre-processed roadmap (paper Section III-B): a PRM of
/// [`equal_density_node_count`] nodes for the vehicle's mode, seeded from the cave.
pub fn build_planner<M: EdgeCostModel + Clone>(
    problem: &PlanProblem,
    settings: &PlanSettings,
    model: &M,
) -> anyhow::Result<Box<Planner<M>>> {
    let map = &problem.prior;
    let mode = problem.vehicle.mode();
    let mut roadmap = Box::new(Roadmap::new(
        map,
        settings.r_max_edge_m,
        mode,
        CostPolicy::Modified,
        model,
    ));
    let nodes = equal_density_node_count(map, mode, settings.hybrid_nodes);
    let mut rng = Pcg32::seed_from_u64(problem.cave.seed);
    // A node left with fewer edges by a full neighbour stays in the roadmap: sample on.
    loop {
        match build_roadmap(&mut roadmap, map, model, nodes, &mut rng) {
            Ok(_) => break,
            Err(InsertError::Capacity(CapacityExceeded::Degree { .. })) => {}
            Err(e) => anyhow::bail!("building the roadmap: {e:?}"),
        }
    }
    Ok(Box::new(Planner::new(
        (**map).clone(),
        *roadmap,
        model.clone(),
        problem.cave.seed,
    )))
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
) -> anyhow::Result<InitialGraph> {
    let mut probe = Box::new(planner.clone());
    let (s, g) = probe
        .set_mission(start, goal)
        .map_err(|e| anyhow::anyhow!("start and goal nodes: {e:?}"))?;
    probe
        .plan(u32::MAX)
        .map_err(|e| anyhow::anyhow!("initial search: {e:?}"))?;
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
    /// `arrived`, `no path` (back at the start), `no path, stranded`, `capacity: ...`,
    /// `error: ...` or `tick limit`.
    pub reason: String,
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
    /// First container that filled up without stopping the run.
    pub capacity_exceeded: Option<String>,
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
    problem: &PlanProblem,
    planner: Box<Planner<M>>,
    model: &M,
    settings: &PlanSettings,
) -> anyhow::Result<PlanReport> {
    let mut mission = Box::new(
        Mission::new(*planner, problem.start, problem.goal, settings.mission)
            .map_err(|e| anyhow::anyhow!("start and goal nodes: {e:?}"))?,
    );
    let truth = &*problem.truth;
    let range = settings.mission.sensor_range_m;
    let origin = mission.origin();
    let mut flown = vec![origin.voxel];
    let (mut graph_cost_j, mut path_length_m) = (0.0f64, 0.0f64);
    let (mut ticks, mut max_replan_us, mut initial_plan_us) = (0u64, 0u64, None);
    let mut clock = Instant::now();
    mission.reached(
        origin.node,
        &sitl::range_sensor::scan(truth, origin.voxel, range),
    );
    let status = loop {
        ticks += 1;
        if ticks > TICK_LIMIT {
            break None;
        }
        let status = mission.tick(settings.tick_budget);
        if status == MissionStatus::Planning {
            continue;
        }
        let spent = clock.elapsed().as_micros() as u64;
        match initial_plan_us {
            None => initial_plan_us = Some(spent),
            Some(_) => max_replan_us = max_replan_us.max(spent),
        }
        let (MissionStatus::Ready { next } | MissionStatus::Returning { next }) = status else {
            break Some(status);
        };
        let (from, to) = (mission.current().voxel, next[0].voxel);
        let rock = Supercover::new(from, to).find(|c| truth.is_obstacle(c.voxel));
        clock = Instant::now();
        match rock {
            Some(rock) => mission.obstacle_seen(rock.voxel),
            None => {
                let energy = mission
                    .planner()
                    .roadmap()
                    .base_cost(model, from, to)
                    .context("a flown edge has no stop-stop energy")?;
                graph_cost_j += f64::from(energy);
                path_length_m += f64::from(from.distance_m(to));
                flown.push(to);
                mission.reached(next[0].node, &sitl::range_sensor::scan(truth, to, range));
            }
        }
    };
    let stats: MissionStats = mission.stats();
    let reason = match status {
        None => "tick limit".to_string(),
        Some(MissionStatus::Arrived) => "arrived".to_string(),
        Some(MissionStatus::NoPath { at_start: true }) => "no path".to_string(),
        Some(MissionStatus::NoPath { at_start: false }) => "no path, stranded".to_string(),
        Some(MissionStatus::Failed(MissionError::Capacity(c))) => {
            format!("capacity: {}", capacity_name(c))
        }
        Some(other) => format!("error: {other:?}"),
    };
    Ok(PlanReport {
        seed: problem.cave.seed,
        problem: problem.problem.medium().name(),
        vehicle: vehicle_name(problem.vehicle),
        start: problem.start.to_array(),
        goal: problem.goal.to_array(),
        solved: status == Some(MissionStatus::Arrived),
        reason,
        graph_cost_j,
        path_length_m,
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
        capacity_exceeded: stats.capacity_exceeded.map(capacity_name),
        medium_changes: stats.medium_changes,
        ticks,
        max_replan_us,
        initial_plan_us: initial_plan_us.unwrap_or(0),
        flown: flown.iter().map(|v| v.to_array()).collect(),
    })
}

fn capacity_name(c: CapacityExceeded) -> String {
    match c {
        CapacityExceeded::Nodes => "nodes".to_string(),
        CapacityExceeded::Edges => "edges".to_string(),
        CapacityExceeded::Degree { node } => format!("degree of node {node}"),
    }
}

/// The edge costs `tools plan` uses: the embedded stop-stop energy table.
fn energy_table() -> anyhow::Result<firmware::planning::energy_table::EnergyTable<'static>> {
    firmware::planning::energy_table::EnergyTable::embedded()
        .map_err(|e| anyhow::anyhow!("embedded energy table: {e}"))
}

/// Runs `tools plan`.
pub fn run(args: &PlanArgs) -> anyhow::Result<()> {
    let outputs = [&args.plot, &args.export_initial];
    if outputs[0].is_some() && outputs[0] == outputs[1] {
        sitl::cli::exit_bad_input("--plot and --export-initial name the same file");
    }
    if !(args.r_max_edge.is_finite() && args.r_max_edge > 0.0) {
        sitl::cli::exit_bad_input("--r-max-edge must be a positive number of metres");
    }
    let problem = prepare(args.seed, args.problem, args.vehicle)
        .unwrap_or_else(|e| sitl::cli::exit_bad_input(&e.to_string()));
    let settings = PlanSettings {
        hybrid_nodes: args.hybrid_nodes,
        r_max_edge_m: args.r_max_edge,
        tick_budget: args.budget,
        mission: MissionConfig {
            sensor_range_m: DEFAULT_MAX_RANGE_M,
            edge_case: match args.edge_case {
                EdgeCase::Complete => EdgeCaseProcedure::Complete,
                EdgeCase::Practical => EdgeCaseProcedure::Practical,
            },
            ..MissionConfig::default()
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

fn write_json(path: &Path, value: &impl Serialize) -> anyhow::Result<()> {
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut writer = BufWriter::new(file);
    serde_json::to_writer(&mut writer, value)
        .map_err(anyhow::Error::from)
        .and_then(|()| writer.flush().map_err(anyhow::Error::from))
        .with_context(|| format!("writing {}", path.display()))
}
