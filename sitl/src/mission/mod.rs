//! Cave missions (paper Sections III-IV): what one mission is and what it produced.

use firmware::outcome::Outcome;
use firmware::planning::graph::{BOARD_ROADMAP_NODES, LARGE_ROADMAP_NODES};
use shared::Medium;

mod direct;
mod harness;
mod linked;
mod recorder;
mod setup;

pub use crate::vehicle::Vehicle;
pub use direct::run;
pub use harness::{AT_REST_MPS, CaveEnd, CaveProgress, CaveRecord, Flown, MissionStart, fly};
pub use linked::{CaveVehicle, FirmwareRecord, LinkedMissionRun, run_linked};
pub use setup::CaveAutopilot;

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
    /// Whether the goal was reached (`reason.solved()`).
    pub solved: bool,
    /// Why the mission ended; in JSON and the campaign database its words (`goal reached`,
    /// `no path (returned to start)`, `capacity: roadmap nodes (stranded)`, ...).
    #[serde(with = "outcome_words")]
    pub reason: Outcome,
    /// Stop-stop prediction of the flown path (sum of its edge costs), J.
    pub graph_cost_j: f64,
    /// Dynamic prediction of the flown path: its edges priced with the speed at each end
    /// (rest where the vehicle stopped, passing elsewhere), J.
    pub dynamic_cost_j: f64,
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

/// Serde of an [`Outcome`] as its words (`firmware::outcome`), for
/// `#[serde(with = "sitl::mission::outcome_words")]`.
pub mod outcome_words {
    use firmware::outcome::Outcome;

    /// Writes the outcome's words.
    pub fn serialize<S: serde::Serializer>(outcome: &Outcome, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(outcome)
    }

    /// Reads an outcome from its words; other text is an error naming it.
    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Outcome, D::Error> {
        let words = <std::borrow::Cow<'de, str> as serde::Deserialize>::deserialize(d)?;
        Outcome::from_words(&words)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown mission outcome '{words}'")))
    }
}

impl MissionResult {
    /// Every floating-point figure of the result, in field order (for checks that must see
    /// all of them: non-finite values, bit-identical records).
    pub fn figures(&self) -> [f64; 8] {
        [
            self.graph_cost_j,
            self.dynamic_cost_j,
            self.actual_energy_j,
            self.duration_s,
            self.path_length_m,
            self.graph_length_m,
            self.mean_speed_mps,
            self.real_time_factor,
        ]
    }
}

/// Flies missions for the Monte Carlo campaign (paper Section IV); `tools campaign` is generic
/// over it so that it can run the closed-loop simulator or a test double.
pub trait MissionRunner: Sync {
    /// Flies one mission. `Err` when the mission could not be flown at all (a cave that cannot
    /// host the problem, a simulator failure); the campaign records it and goes on.
    fn run(&self, spec: &MissionSpec) -> Result<MissionResult, MissionSetupError>;
    /// Version of the code that flies, recorded with every run.
    fn code_version(&self) -> String;
    /// Every parameter that shapes a result, as JSON; one campaign database holds one set.
    fn parameters_json(&self) -> String;
}

/// The roadmap capacity a mission plans with (`firmware::planning::graph::Roadmap`'s const
/// parameters), picked at run time (`tools campaign --roadmap-nodes 1024|2048`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, clap::ValueEnum)]
pub enum RoadmapCapacity {
    /// The flight controller's: [`BOARD_ROADMAP_NODES`] (1024) nodes.
    #[default]
    #[value(name = "1024")]
    Board,
    /// Twice the board's: [`LARGE_ROADMAP_NODES`] (2048) nodes and the edge pool to match,
    /// for campaigns on a PC (the planner no longer fits the STM32F405's SRAM).
    #[value(name = "2048")]
    Large,
}

impl RoadmapCapacity {
    /// Node capacity.
    pub fn nodes(self) -> usize {
        match self {
            RoadmapCapacity::Board => BOARD_ROADMAP_NODES,
            RoadmapCapacity::Large => LARGE_ROADMAP_NODES,
        }
    }
}

/// Ticks of the alignment on the stand before arming.
pub const ALIGNMENT_TICKS: u32 = 1000;
/// Longest simulated mission, s: far beyond any battery (the runs end on energy first).
pub const MISSION_TIME_LIMIT_S: f64 = 7200.0;
/// How deep, m, the vehicle's centre may enter a rock voxel before it counts as a collision.
/// The voxelised rock is the true rock inflated by the vehicle's radius (paper Section
/// III-A), so the outer part of a rock voxel is clearance, not rock: a collision is the centre
/// reaching the inner half of a rock voxel (within 0.25 m of its centre on every axis).
pub const COLLISION_DEPTH_M: f64 = 0.25;
/// Period of the live progress line, ticks (10 simulated seconds).
pub const PROGRESS_EVERY: u64 = 10_000;
/// Trace sampling period of a mission, ticks.
pub const TRACE_EVERY: u64 = 50;

/// Options of a closed-loop mission run.
#[derive(Debug, Clone, Copy)]
pub struct MissionOptions {
    /// Sensor noise.
    pub sensors: crate::sensors::SensorConfig,
    /// Roadmap and planner settings.
    pub scenario: crate::scenario::ScenarioSettings,
    /// Firmware parameters.
    pub params: firmware::params::FlightParams,
    /// Battery energy; a mission that uses it up fails, J.
    pub battery_j: f64,
    /// Record a trace.
    pub trace: bool,
    /// Print a live progress line on stderr (every 10 simulated seconds).
    pub progress: bool,
    /// Injected faults (none by default), realised from the cave seed.
    pub faults: crate::faults::FaultPlan,
    /// The edge cost the planner uses (both predictions are recorded whatever it is).
    pub edge_cost: firmware::planning::energy::EdgeCost,
    /// The planner's roadmap capacity (the board's by default; a linked mission flies only
    /// the board's).
    pub roadmap: RoadmapCapacity,
}

impl Default for MissionOptions {
    fn default() -> Self {
        MissionOptions {
            sensors: crate::sensors::SensorConfig::default(),
            scenario: crate::scenario::ScenarioSettings::default(),
            params: firmware::params::FlightParams::default(),
            battery_j: shared::motor::BATTERY_ENERGY,
            trace: false,
            progress: false,
            faults: crate::faults::FaultPlan::NONE,
            edge_cost: firmware::planning::energy::EdgeCost::StopStop,
            roadmap: RoadmapCapacity::Board,
        }
    }
}

/// Why a mission could not be flown at all (bad input, exit 2).
#[derive(Debug)]
pub enum MissionSetupError {
    /// The cave or the vehicle cannot host the problem.
    Scenario(crate::scenario::ScenarioError),
    /// Anything else that failed before take-off.
    Setup(String),
    /// The mission cannot fly over the link asked for (bad input).
    Unsupported(String),
}

impl core::fmt::Display for MissionSetupError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MissionSetupError::Scenario(e) => write!(f, "{e}"),
            MissionSetupError::Setup(why) | MissionSetupError::Unsupported(why) => {
                write!(f, "{why}")
            }
        }
    }
}

impl std::error::Error for MissionSetupError {}

/// One sample of a mission trace.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MissionSample {
    /// Simulated time since take-off, s.
    pub time: f64,
    /// True position, m.
    pub position: [f64; 3],
    /// Estimated position, m.
    pub estimate: [f64; 3],
    /// Setpoint position, m.
    pub setpoint: [f64; 3],
    /// True speed, m/s.
    pub speed: f64,
    /// Electrical power, W.
    pub power: f64,
    /// Energy since take-off, J.
    pub energy: f64,
    /// Medium of the hull's centre (`true` = water).
    pub in_water: bool,
}

/// A flown mission: the result and, if asked for, the trace and the scenario.
#[derive(Debug)]
pub struct MissionRun {
    /// The figures of `sitl mission --json`.
    pub result: MissionResult,
    /// Trace (empty unless requested).
    pub trace: Vec<MissionSample>,
    /// The cave and problem flown.
    pub scenario: crate::scenario::Scenario,
    /// Node voxels reached, in order.
    pub nodes: Vec<[i32; 3]>,
    /// Every failsafe the firmware entered during the flight, read from its failsafe
    /// monitor (`FailsafeMonitor::entered`).
    pub failsafes: firmware::failsafe::FailsafeSet,
    /// The mission logic's own statistics (re-plans, obstacles reported, map evidence).
    pub stats: firmware::mission::MissionStats,
}

/// Why a cave mission cannot fly under QEMU (one line, for the command line).
pub const QEMU_REFUSAL: &str = "--link qemu cannot fly a cave mission: the planner alone needs ~127 KiB of static RAM (docs/performance.md), which with the flight stack and the link does not fit the emulated STM32F405's 128 KiB SRAM (QEMU has no CCM); use inproc, udp:ADDR or tcp:ADDR";

/// Why a cave mission cannot fly over `link`, if it cannot.
pub fn unsupported_link(link: &crate::link::LinkSpec) -> Option<&'static str> {
    use crate::link::LinkSpec;
    match link {
        LinkSpec::Qemu => Some(QEMU_REFUSAL),
        LinkSpec::Serial { .. } => Some(
            "--link serial cannot fly a cave mission: the firmware at the port's far end would need this cave's prior map and roadmap, which only this process has; use inproc, udp:ADDR or tcp:ADDR",
        ),
        LinkSpec::Direct => Some("--link direct flies without MAVLink (sitl::mission::run)"),
        LinkSpec::InProcess | LinkSpec::Udp(_) | LinkSpec::Tcp(_) => None,
    }
}

/// SHA-256 (first 16 hex digits) of the sources that shape a flight result: `shared`,
/// `firmware`, `sitl`, their manifests and data and the lock file, computed by `build.rs` from
/// the files alone (no `.git` needed).
pub const SOURCE_HASH: &str = env!("AQWUA_SOURCE_HASH");

/// The closed-loop runner for the campaign.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClosedLoopRunner {
    /// Options of every mission.
    pub options: MissionOptions,
}

impl MissionRunner for ClosedLoopRunner {
    fn run(&self, spec: &MissionSpec) -> Result<MissionResult, MissionSetupError> {
        run(spec, &self.options).map(|r| r.result)
    }

    fn code_version(&self) -> String {
        format!("sitl {} sources {}", env!("CARGO_PKG_VERSION"), SOURCE_HASH)
    }

    fn parameters_json(&self) -> String {
        let s = &self.options.scenario;
        let mut parameters = serde_json::json!({
            "hybrid_nodes": s.hybrid_nodes,
            "r_max_edge_m": s.r_max_edge_m,
            "tick_budget": s.tick_budget,
            "edge_cost": self.options.edge_cost.name(),
            "battery_j": self.options.battery_j,
            "sensors": if self.options.sensors == crate::sensors::SensorConfig::ideal() { "ideal" } else { "default" },
            "flight_parameter_hash": firmware::flight::flight_parameter_hash(&self.options.params, &firmware::flight::FlightConfig::default()),
        });
        // Recorded only when there are faults, so fault-free databases keep their identity.
        if !self.options.faults.is_empty()
            && let Some(map) = parameters.as_object_mut()
        {
            map.insert("faults".into(), self.options.faults.to_string().into());
        }
        // Recorded only when it is not the board's, for the same reason.
        let capacity = self.options.roadmap.nodes();
        if capacity != BOARD_ROADMAP_NODES
            && let Some(map) = parameters.as_object_mut()
        {
            map.insert("roadmap_capacity_nodes".into(), capacity.into());
        }
        parameters.to_string()
    }
}
