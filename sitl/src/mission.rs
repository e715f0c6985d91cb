//! Cave missions (paper Sections III-IV): what one mission is and what it produced.

use shared::Medium;

/// Which planner/vehicle flies (paper Section IV: hybrid, air-only, water-only on graphs of
/// equal node density).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Vehicle {
    /// Air and water, crossing the surface along vertical edges.
    Hybrid,
    /// Air voxels only.
    Air,
    /// Water voxels only.
    Water,
}

impl Vehicle {
    /// All vehicles.
    pub const ALL: [Vehicle; 3] = [Vehicle::Hybrid, Vehicle::Air, Vehicle::Water];

    /// Name on the command line and in the database.
    pub fn name(self) -> &'static str {
        match self {
            Vehicle::Hybrid => "hybrid",
            Vehicle::Air => "air",
            Vehicle::Water => "water",
        }
    }

    /// Parses [`Vehicle::name`].
    pub fn from_name(name: &str) -> Option<Vehicle> {
        Vehicle::ALL.into_iter().find(|v| v.name() == name)
    }

    /// The firmware roadmap's mode for this vehicle.
    pub fn mode(self) -> firmware::planning::graph::VehicleMode {
        use firmware::planning::graph::VehicleMode;
        match self {
            Vehicle::Hybrid => VehicleMode::Hybrid,
            Vehicle::Air => VehicleMode::AirOnly,
            Vehicle::Water => VehicleMode::WaterOnly,
        }
    }

    /// Whether this vehicle can fly a problem whose endpoints are in `medium`.
    pub fn can_fly(self, medium: Medium) -> bool {
        match self {
            Vehicle::Hybrid => true,
            Vehicle::Air => medium == Medium::Air,
            Vehicle::Water => medium == Medium::Water,
        }
    }
}

/// One mission: a cave, a problem (both endpoints in one medium) and a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionSpec {
    /// Cave seed.
    pub seed: u64,
    /// Medium of the start and goal.
    pub problem: Medium,
    /// Vehicle / planner.
    pub vehicle: Vehicle,
}

/// What a mission produced (the fields of `sitl mission --json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MissionResult {
    /// Whether the goal was reached.
    pub solved: bool,
    /// Why the mission ended (`goal reached`, `no path`, ...).
    pub reason: String,
    /// Stop-stop prediction of the flown path (sum of its edge costs), J.
    pub graph_cost_j: f64,
    /// Electrical energy the motors used, J.
    pub actual_energy_j: f64,
    /// Mission duration, s.
    pub duration_s: f64,
    /// Length of the flown trajectory, m.
    pub path_length_m: f64,
    /// Length of the graph path (sum of edge lengths), m.
    pub graph_length_m: f64,
    /// Mean speed over the mission, m/s.
    pub mean_speed_mps: f64,
    /// Number of re-plans.
    pub replans: u32,
    /// Number of air-water transitions flown.
    pub medium_changes: u32,
    /// Roadmap nodes at the end.
    pub nodes_final: u32,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
}

/// Flies missions for the Monte Carlo campaign (paper Section IV); `tools campaign` is generic
/// over it so that it can run the closed-loop simulator or a test double.
pub trait MissionRunner: Sync {
    /// Flies one mission. `Err` when the mission could not be flown at all (a cave that cannot
    /// host the problem, a simulator failure); the campaign records it and goes on.
    fn run(&self, spec: &MissionSpec) -> Result<MissionResult, String>;
    /// Version of the code that flies, recorded with every run.
    fn code_version(&self) -> String;
    /// Every parameter that shapes a result, as JSON; one campaign database holds one set.
    fn parameters_json(&self) -> String;
}
