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
    /// The edge cost the planner uses (both predictions are recorded whatever it is).
    pub edge_cost: firmware::planning::dynamic_table::EdgeCost,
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
            edge_cost: firmware::planning::dynamic_table::EdgeCost::StopStop,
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
}

impl core::fmt::Display for MissionSetupError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MissionSetupError::Scenario(e) => write!(f, "{e}"),
            MissionSetupError::Setup(why) => write!(f, "{why}"),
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
}

/// The range sensors of the simulated vehicle, cast against the cave's truth from the voxel
/// the vehicle really is in.
struct TruthSensors<'a> {
    truth: &'a firmware::planning::voxel::VoxelMap,
    range_m: f32,
}

impl firmware::autopilot::RangeSensors for TruthSensors<'_> {
    fn sweep(&mut self, at: firmware::planning::voxel::Voxel) -> firmware::hal::RangeScan {
        // Cast from the node the vehicle is passing: it is within a voxel of its centre
        // (tracking errors are centimetres), and the firmware reads the sweep from there.
        crate::range_sensor::scan(self.truth, at, self.range_m)
    }

    fn probe(
        &mut self,
        from: firmware::planning::voxel::Voxel,
        to: firmware::planning::voxel::Voxel,
    ) -> Option<firmware::planning::voxel::Voxel> {
        use firmware::planning::voxel::Occupancy;
        firmware::planning::supercover::Supercover::new(from, to)
            .find(|c| self.truth.is_obstacle(c.voxel))
            .map(|c| c.voxel)
    }
}

/// Flies one cave mission in closed loop: the firmware's autopilot (mission logic, D* Lite,
/// trajectory, control) against the simulated vehicle in the cave.
pub fn run(spec: &MissionSpec, options: &MissionOptions) -> Result<MissionRun, MissionSetupError> {
    use crate::physics::{PhysicsConfig, RigidBodyState};
    use crate::sim::{SimConfig, SimulatedHardware};
    use firmware::autopilot::{Autopilot, MissionOutcome};
    use firmware::flight::{FlightConfig, FlightStack};
    use firmware::hal::{MotorOutputs, SensorBus};
    use firmware::mission::Mission;
    use firmware::planning::dynamic_table::EdgeEnergy;
    use firmware::planning::voxel::{Occupancy, Voxel};

    let scenario = crate::scenario::prepare(spec.seed, spec.problem, spec.vehicle)
        .map_err(MissionSetupError::Scenario)?;
    let table = EdgeEnergy::embedded(options.edge_cost)
        .map_err(|e| MissionSetupError::Setup(format!("energy table: {e}")))?;
    let planner = crate::scenario::build_planner(&scenario, &options.scenario, &table)
        .map_err(|e| MissionSetupError::Setup(format!("{e:#}")))?;
    let mission = Mission::new(
        *planner,
        scenario.start,
        scenario.goal,
        options.scenario.mission,
    )
    .map_err(|e| MissionSetupError::Setup(format!("start and goal nodes: {e:?}")))?;

    let water_level = scenario.cave.water_level;
    let physics = PhysicsConfig::with_surface(water_level);
    let flight_config = FlightConfig {
        water_level: water_level as f32,
        ..FlightConfig::default()
    };
    let config = SimConfig {
        physics,
        sensors: options.sensors,
        seed: spec.seed,
        flight: flight_config,
        params: options.params,
    };
    let start_m = scenario.prior.voxel_centre_m(scenario.start).map(f64::from);
    let medium = spec.problem;
    let initial = RigidBodyState {
        position: nalgebra::Vector3::from(start_m),
        rotor_speeds: [shared::rotor::RotorConstants::hover_speed(medium); 4],
        ..RigidBodyState::default()
    };
    let mut hardware = SimulatedHardware::new(&config, initial)
        .map_err(|e| MissionSetupError::Setup(e.to_string()))?;
    let flight = FlightStack::new(flight_config, options.params)
        .map_err(|e| MissionSetupError::Setup(format!("{e:?}")))?;
    let mut autopilot = Box::new(Autopilot::new(flight, mission, table));
    let range_m = options.scenario.mission.sensor_range_m;
    let truth = &*scenario.truth;
    let voxel_of = |p: &nalgebra::Vector3<f64>| {
        Voxel::new(p.x.round() as i32, p.y.round() as i32, p.z.round() as i32)
    };
    let mut ranges = TruthSensors { truth, range_m };

    let wall = std::time::Instant::now();
    for _ in 0..ALIGNMENT_TICKS {
        let frame = hardware.read();
        let command = autopilot.step(&frame, &mut ranges);
        hardware.write(&command);
        hardware.advance_clamped();
    }
    autopilot
        .flight_mut()
        .arm()
        .map_err(|e| MissionSetupError::Setup(format!("arming refused: {e:?}")))?;
    autopilot.start(&mut ranges);

    let t0 = hardware.time();
    let e0 = hardware.energy.energy();
    let mut trace = Vec::new();
    let mut nodes = vec![scenario.start.to_array()];
    let mut reached_count = 0u32;
    let mut path_length = 0.0f64;
    let mut last_position = hardware.physics.state().position;
    let mut medium_changes = 0u32;
    let mut in_water = hardware.physics.forces().body_water_fraction > 0.5;
    let mut tick = 0u64;
    let reason = loop {
        let frame = hardware.read();
        let command = autopilot.step(&frame, &mut ranges);
        hardware.write(&command);
        hardware.advance();
        tick += 1;
        let state = *hardware.physics.state();
        if !state
            .position
            .iter()
            .chain(state.velocity.iter())
            .all(|c| c.is_finite())
        {
            break "non-finite state".to_string();
        }
        path_length += (state.position - last_position).norm();
        last_position = state.position;
        let wet = hardware.physics.forces().body_water_fraction > 0.5;
        if wet != in_water {
            medium_changes += 1;
            in_water = wet;
        }
        let flown = autopilot.flown();
        if flown.nodes > reached_count {
            reached_count = flown.nodes;
            nodes.push(autopilot.mission().current().voxel.to_array());
        }
        if options.trace && tick.is_multiple_of(TRACE_EVERY) {
            let status = autopilot.flight().status();
            let f = |v: firmware::math::Vec3| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
            trace.push(MissionSample {
                time: hardware.time() - t0,
                position: state.position.into(),
                estimate: f(status.estimate.position),
                setpoint: f(status.setpoint.position),
                speed: state.velocity.norm(),
                power: hardware.energy.power(),
                energy: hardware.energy.energy() - e0,
                in_water: wet,
            });
        }
        if options.progress && tick.is_multiple_of(PROGRESS_EVERY) {
            eprint!(
                "\r  t {:6.0} s  position ({:5.1}, {:5.1}, {:5.1}) m  {:5}  energy {:8.0} J  re-plans {:4}",
                hardware.time() - t0,
                state.position.x,
                state.position.y,
                state.position.z,
                if wet { "water" } else { "air" },
                hardware.energy.energy() - e0,
                autopilot.mission().stats().replans
            );
        }
        let inner = (state.position
            - nalgebra::Vector3::from(voxel_of(&state.position).to_array().map(f64::from)))
        .amax()
            < COLLISION_DEPTH_M;
        if inner && truth.is_obstacle(voxel_of(&state.position)) {
            break "collision with the cave wall".to_string();
        }
        if hardware.energy.energy() - e0 > options.battery_j {
            break "battery exhausted".to_string();
        }
        if hardware.time() - t0 > MISSION_TIME_LIMIT_S {
            break "time limit".to_string();
        }
        if let Some(outcome) = autopilot.outcome() {
            // Let the vehicle come to rest at the end node before stopping the meter.
            let status = autopilot.flight().status();
            if status.mode == firmware::flight::FlightMode::Hold && state.velocity.norm() < 0.05 {
                break match outcome {
                    MissionOutcome::Arrived => "goal reached".to_string(),
                    MissionOutcome::NoPath { at_start: true } => {
                        "no path (returned to start)".to_string()
                    }
                    MissionOutcome::NoPath { at_start: false } => "no path (stranded)".to_string(),
                    MissionOutcome::Failed(e) => format!("planner failed: {e:?}"),
                    MissionOutcome::FlightRefused(e) => format!("flight refused a leg: {e:?}"),
                };
            }
        }
    };
    if options.progress {
        eprintln!();
    }
    let solved = reason == "goal reached";
    let duration_s = hardware.time() - t0;
    let stats = autopilot.mission().stats();
    let flown = autopilot.flown();
    let result = MissionResult {
        solved,
        reason,
        graph_cost_j: flown.graph_cost_j,
        dynamic_cost_j: flown.dynamic_cost_j,
        actual_energy_j: hardware.energy.energy() - e0,
        duration_s,
        path_length_m: path_length,
        graph_length_m: flown.graph_length_m,
        mean_speed_mps: if duration_s > 0.0 {
            path_length / duration_s
        } else {
            0.0
        },
        replans: stats.replans,
        medium_changes,
        nodes_final: stats.nodes_final as u32,
        real_time_factor: hardware.time() / wall.elapsed().as_secs_f64().max(1e-9),
    };
    Ok(MissionRun {
        result,
        trace,
        scenario,
        nodes,
    })
}

/// The closed-loop runner for the campaign.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClosedLoopRunner {
    /// Options of every mission.
    pub options: MissionOptions,
}

impl MissionRunner for ClosedLoopRunner {
    fn run(&self, spec: &MissionSpec) -> Result<MissionResult, String> {
        run(spec, &self.options)
            .map(|r| r.result)
            .map_err(|e| e.to_string())
    }

    fn code_version(&self) -> String {
        format!("sitl {}", env!("CARGO_PKG_VERSION"))
    }

    fn parameters_json(&self) -> String {
        let s = &self.options.scenario;
        serde_json::json!({
            "hybrid_nodes": s.hybrid_nodes,
            "r_max_edge_m": s.r_max_edge_m,
            "tick_budget": s.tick_budget,
            "edge_cost": self.options.edge_cost.name(),
            "battery_j": self.options.battery_j,
            "sensors": if self.options.sensors == crate::sensors::SensorConfig::ideal() { "ideal" } else { "default" },
            "flight_parameter_hash": firmware::planning::energy_table::flight_parameter_hash(&self.options.params, &firmware::flight::FlightConfig::default()),
        })
        .to_string()
    }
}
