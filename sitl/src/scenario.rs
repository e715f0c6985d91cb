//! A cave problem ready to plan (paper Section IV): the cave of a seed, the endpoints of its
//! air or water problem, the firmware map made from the prior, the truth for the simulated
//! sensor, and the roadmap of equal node density for the vehicle. Shared by the kinematic
//! planner run (`tools plan`) and the closed-loop mission (`sitl mission`).

use crate::cave::{Cave, CaveParams};
use crate::vehicle::Vehicle;
use firmware::mission::MissionConfig;
use firmware::planning::graph::{CostPolicy, EdgeCostModel, Roadmap};
use firmware::planning::planner::Planner;
use firmware::planning::prm::{build_roadmap, equal_density_node_count};
use firmware::planning::voxel::{Voxel, VoxelMap, VoxelState, WaterLevel};
use rand::SeedableRng;
use rand_pcg::Pcg32;
use shared::Medium;
use std::fmt;

/// Nodes of a hybrid roadmap over the whole default cave; single-medium roadmaps get the
/// same density over their medium. Leaves room in the firmware's 1024-node roadmap for
/// PRM on the go and the edge case.
pub const DEFAULT_HYBRID_NODES: usize = 640;
/// Default `r_MaxEdge`, m.
pub const DEFAULT_R_MAX_EDGE_M: f32 = 4.0;
/// Default D* Lite queue pops per planning tick.
pub const DEFAULT_TICK_BUDGET: u32 = 2_000;
/// Settings of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScenarioSettings {
    /// Nodes of a hybrid roadmap.
    pub hybrid_nodes: usize,
    /// r_MaxEdge, m.
    pub r_max_edge_m: f32,
    /// D* Lite queue pops per tick.
    pub tick_budget: u32,
    /// The mission's settings.
    pub mission: MissionConfig,
}

impl Default for ScenarioSettings {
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
pub enum ScenarioError {
    /// The vehicle cannot use the problem's medium.
    VehicleCannotUseMedium {
        /// The vehicle.
        vehicle: Vehicle,
        /// The problem's medium.
        problem: Medium,
    },
    /// The cave cannot host the problem (generation or endpoints failed).
    Cave(String),
    /// The roadmap could not be built (a node did not fit its capacity).
    Roadmap(firmware::planning::graph::InsertError),
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioError::VehicleCannotUseMedium { vehicle, problem } => write!(
                f,
                "a {}-only vehicle cannot fly the {} problem",
                vehicle.name(),
                problem.name()
            ),
            ScenarioError::Cave(why) => write!(f, "{why}"),
            ScenarioError::Roadmap(e) => write!(f, "building the roadmap: {e}"),
        }
    }
}

impl std::error::Error for ScenarioError {}

/// A cave and one of its problems, ready to plan.
#[derive(Debug)]
pub struct Scenario {
    /// The cave.
    pub cave: Cave,
    /// The problem's medium.
    pub problem: Medium,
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
pub fn prepare(seed: u64, problem: Medium, vehicle: Vehicle) -> Result<Scenario, ScenarioError> {
    if !vehicle.can_fly(problem) {
        return Err(ScenarioError::VehicleCannotUseMedium { vehicle, problem });
    }
    let cave = Cave::generate(seed, &CaveParams::default())
        .map_err(|e| ScenarioError::Cave(format!("cave {seed}: {e}")))?;
    let (start, goal) = cave
        .endpoints(problem)
        .map_err(|e| ScenarioError::Cave(format!("cave {seed}: {e}")))?;
    let to_voxel = |v: [usize; 3]| Voxel::new(v[0] as i32, v[1] as i32, v[2] as i32);
    let prior = cave_map(&cave, Cave::is_obstacle_prior, VoxelState::AssumedObstacle)?;
    let truth = cave_map(
        &cave,
        Cave::is_obstacle_truth,
        VoxelState::ConfirmedObstacle,
    )?;
    Ok(Scenario {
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
) -> Result<Box<VoxelMap>, ScenarioError> {
    let dims = cave.dims.map(|d| d as u32);
    // The surface h = water_level is a half-integer: the last air layer is its floor.
    let level = WaterLevel::below_layer(cave.water_level.floor() as i32);
    let mut map = Box::new(
        VoxelMap::new(dims, [0.0; 3], level)
            .map_err(|e| ScenarioError::Cave(format!("cave does not fit the map: {e}")))?,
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
/// [`equal_density_node_count`] nodes for the vehicle's mode, seeded from the cave, in a
/// roadmap of the capacity `N`, `E`, `D` asked for (`Planner<_>` is the board's).
pub fn build_planner<M: EdgeCostModel + Clone, const N: usize, const E: usize, const D: usize>(
    problem: &Scenario,
    settings: &ScenarioSettings,
    model: &M,
) -> Result<Box<Planner<M, N, E, D>>, ScenarioError> {
    let map = &problem.prior;
    let mode = problem.vehicle.mode();
    let mut roadmap = Box::new(Roadmap::<N, E, D>::new(
        map,
        settings.r_max_edge_m,
        mode,
        CostPolicy::Modified,
        model,
    ));
    let nodes = equal_density_node_count(map, mode, settings.hybrid_nodes);
    let mut rng = Pcg32::seed_from_u64(problem.cave.seed);
    build_roadmap(&mut roadmap, map, model, nodes, &mut rng).map_err(ScenarioError::Roadmap)?;
    Ok(Box::new(Planner::new(
        (**map).clone(),
        *roadmap,
        model.clone(),
        problem.cave.seed,
    )))
}
