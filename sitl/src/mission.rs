//! Cave missions (paper Sections III-IV): what one mission is and what it produced.

use firmware::outcome::Outcome;
use firmware::planning::graph::{
    BOARD_ROADMAP_NODES, LARGE_ROADMAP_NODES, dead_words, edge_pool_chunks,
};
use shared::Medium;

pub use crate::vehicle::Vehicle;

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
    fn run(&self, spec: &MissionSpec) -> Result<MissionResult, String>;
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

/// The range sensors of the simulated vehicle, cast against the cave's truth from the voxel
/// the vehicle really is in.
struct TruthSensors<'a> {
    truth: &'a firmware::planning::voxel::VoxelMap,
    range_m: f32,
    /// Injected ray faults.
    faults: crate::faults::RangeFaults,
    /// Simulated time of the current tick, microseconds since boot (for the fault windows).
    time_us: u64,
}

impl TruthSensors<'_> {
    fn scan(&mut self, at: firmware::planning::voxel::Voxel) -> firmware::hal::RangeScan {
        // Cast from the node the vehicle is passing: it is within a voxel of its centre
        // (tracking errors are centimetres), and the firmware reads the sweep from there.
        let mut scan = crate::range_sensor::scan(self.truth, at, self.range_m);
        self.faults
            .corrupt_scan(&mut scan, self.time_us, self.range_m);
        scan
    }

    fn first_rock(
        &mut self,
        from: firmware::planning::voxel::Voxel,
        to: firmware::planning::voxel::Voxel,
    ) -> Option<firmware::planning::voxel::Voxel> {
        use firmware::planning::voxel::Occupancy;
        let edge: Vec<_> = firmware::planning::supercover::Supercover::new(from, to)
            .map(|c| c.voxel)
            .collect();
        let found = edge.iter().copied().find(|&v| self.truth.is_obstacle(v));
        self.faults.corrupt_probe(found, &edge, self.time_us)
    }
}

impl firmware::autopilot::RangeSensors for TruthSensors<'_> {
    fn sweep(
        &mut self,
        at: firmware::planning::voxel::Voxel,
    ) -> Result<firmware::hal::RangeScan, firmware::autopilot::NotReady> {
        Ok(self.scan(at))
    }

    fn probe(
        &mut self,
        from: firmware::planning::voxel::Voxel,
        to: firmware::planning::voxel::Voxel,
    ) -> Result<Option<firmware::planning::voxel::Voxel>, firmware::autopilot::NotReady> {
        Ok(self.first_rock(from, to))
    }
}

/// The firmware's mission program: the autopilot priced by the embedded energy tables
/// (stop-stop, or dynamic with `--edge-cost dynamic`), with a roadmap of capacity `N`, `E`,
/// `D` (`firmware::planning::graph::Roadmap`).
pub type CaveAutopilot<const N: usize, const E: usize, const D: usize> =
    firmware::autopilot::Autopilot<firmware::planning::energy::EdgeEnergy<'static>, N, E, D>;

/// A mission ready for take-off: the scenario, the firmware's autopilot (with its prior map
/// and roadmap, as flashed before the flight), the simulated world and the start state.
struct Prepared<const N: usize, const E: usize, const D: usize> {
    scenario: crate::scenario::Scenario,
    autopilot: Box<CaveAutopilot<N, E, D>>,
    config: crate::sim::SimConfig,
    initial: crate::physics::RigidBodyState,
}

fn prepare<const N: usize, const E: usize, const D: usize>(
    spec: &MissionSpec,
    options: &MissionOptions,
) -> Result<Prepared<N, E, D>, MissionSetupError> {
    use crate::physics::{PhysicsConfig, RigidBodyState};
    use crate::sim::SimConfig;
    use firmware::autopilot::Autopilot;
    use firmware::flight::{FlightConfig, FlightStack};
    use firmware::mission::Mission;
    use firmware::planning::energy::EdgeEnergy;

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
    .map_err(|e| MissionSetupError::Setup(format!("start and goal nodes: {e}")))?;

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
    let initial = RigidBodyState {
        position: nalgebra::Vector3::from(start_m),
        rotor_speeds: [shared::rotor::RotorConstants::hover_speed(spec.problem); 4],
        ..RigidBodyState::default()
    };
    let flight = FlightStack::new(flight_config, options.params)
        .map_err(|e| MissionSetupError::Setup(format!("{e}")))?;
    let autopilot = Box::new(Autopilot::new(flight, mission, table));
    Ok(Prepared {
        scenario,
        autopilot,
        config,
        initial,
    })
}

/// What the firmware reports of itself at a tick, for the trace and the progress line.
#[derive(Debug, Clone, Copy)]
struct FirmwareSample {
    estimate: [f64; 3],
    setpoint: [f64; 3],
    replans: u32,
}

/// The simulator's own measurements of a mission, tick by tick.
struct Recorder {
    t0: f64,
    e0: f64,
    trace: Vec<MissionSample>,
    path_length: f64,
    last_position: nalgebra::Vector3<f64>,
    medium_changes: u32,
    in_water: bool,
    tick: u64,
    trace_on: bool,
    progress: bool,
    battery_j: f64,
}

impl Recorder {
    fn new(hardware: &crate::sim::SimulatedHardware, options: &MissionOptions) -> Self {
        Recorder {
            t0: hardware.time(),
            e0: hardware.energy.energy(),
            trace: Vec::new(),
            path_length: 0.0,
            last_position: hardware.physics.state().position,
            medium_changes: 0,
            in_water: hardware.physics.forces().body_water_fraction > 0.5,
            tick: 0,
            trace_on: options.trace,
            progress: options.progress,
            battery_j: options.battery_j,
        }
    }

    fn energy(&self, hardware: &crate::sim::SimulatedHardware) -> f64 {
        hardware.energy.energy() - self.e0
    }

    /// Books one flown tick; returns why the mission must stop, if it must.
    fn after_tick(
        &mut self,
        hardware: &crate::sim::SimulatedHardware,
        truth: &firmware::planning::voxel::VoxelMap,
        firmware: impl FnOnce() -> FirmwareSample,
    ) -> Option<Outcome> {
        use firmware::planning::voxel::{Occupancy, Voxel};
        self.tick += 1;
        let state = *hardware.physics.state();
        if !state
            .position
            .iter()
            .chain(state.velocity.iter())
            .all(|c| c.is_finite())
        {
            return Some(Outcome::NonFiniteState);
        }
        self.path_length += (state.position - self.last_position).norm();
        self.last_position = state.position;
        let wet = hardware.physics.forces().body_water_fraction > 0.5;
        if wet != self.in_water {
            self.medium_changes += 1;
            self.in_water = wet;
        }
        let sample_due = self.trace_on && self.tick.is_multiple_of(TRACE_EVERY);
        let progress_due = self.progress && self.tick.is_multiple_of(PROGRESS_EVERY);
        if sample_due || progress_due {
            let firmware = firmware();
            if sample_due {
                self.trace.push(MissionSample {
                    time: hardware.time() - self.t0,
                    position: state.position.into(),
                    estimate: firmware.estimate,
                    setpoint: firmware.setpoint,
                    speed: state.velocity.norm(),
                    power: hardware.energy.power(),
                    energy: self.energy(hardware),
                    in_water: wet,
                });
            }
            if progress_due {
                eprint!(
                    "\r  t {:6.0} s  position ({:5.1}, {:5.1}, {:5.1}) m  {:5}  energy {:8.0} J  re-plans {:4}",
                    hardware.time() - self.t0,
                    state.position.x,
                    state.position.y,
                    state.position.z,
                    if wet { "water" } else { "air" },
                    self.energy(hardware),
                    firmware.replans
                );
            }
        }
        let voxel = Voxel::new(
            state.position.x.round() as i32,
            state.position.y.round() as i32,
            state.position.z.round() as i32,
        );
        let inner = (state.position - nalgebra::Vector3::from(voxel.to_array().map(f64::from)))
            .amax()
            < COLLISION_DEPTH_M;
        if inner && truth.is_obstacle(voxel) {
            return Some(Outcome::Collision);
        }
        if self.energy(hardware) > self.battery_j {
            return Some(Outcome::BatteryExhausted);
        }
        if hardware.time() - self.t0 > MISSION_TIME_LIMIT_S {
            return Some(Outcome::TimeLimit);
        }
        None
    }

    /// The figures of the mission, with the firmware's own records of the flown path.
    fn result(
        &self,
        hardware: &crate::sim::SimulatedHardware,
        reason: Outcome,
        flown: firmware::autopilot::FlownPath,
        stats: firmware::mission::MissionStats,
        wall: std::time::Instant,
    ) -> MissionResult {
        if self.progress {
            eprintln!();
        }
        let duration_s = hardware.time() - self.t0;
        MissionResult {
            solved: reason.solved(),
            reason,
            graph_cost_j: flown.graph_cost_j,
            dynamic_cost_j: flown.dynamic_cost_j,
            actual_energy_j: self.energy(hardware),
            duration_s,
            path_length_m: self.path_length,
            graph_length_m: flown.graph_length_m,
            mean_speed_mps: if duration_s > 0.0 {
                self.path_length / duration_s
            } else {
                0.0
            },
            replans: stats.replans,
            medium_changes: self.medium_changes,
            nodes_final: stats.nodes_final as u32,
            real_time_factor: hardware.time() / wall.elapsed().as_secs_f64().max(1e-9),
        }
    }
}

/// Flies one cave mission in closed loop: the firmware's autopilot (mission logic, D* Lite,
/// trajectory, control) called directly against the simulated vehicle in the cave (the
/// campaign's runner; [`run_linked`] flies the same mission behind MAVLink), with the
/// roadmap capacity of `options.roadmap`.
pub fn run(spec: &MissionSpec, options: &MissionOptions) -> Result<MissionRun, MissionSetupError> {
    const BOARD: usize = BOARD_ROADMAP_NODES;
    const LARGE: usize = LARGE_ROADMAP_NODES;
    match options.roadmap {
        RoadmapCapacity::Board => {
            fly_direct::<BOARD, { edge_pool_chunks(BOARD) }, { dead_words(BOARD) }>(spec, options)
        }
        RoadmapCapacity::Large => {
            fly_direct::<LARGE, { edge_pool_chunks(LARGE) }, { dead_words(LARGE) }>(spec, options)
        }
    }
}

/// The cave mission [`run`] flies: the autopilot with the truth's range sensors.
type DirectCave<'a, const N: usize, const E: usize, const D: usize> = firmware::cave::CaveMission<
    firmware::planning::energy::EdgeEnergy<'static>,
    TruthSensors<'a>,
    N,
    E,
    D,
>;

/// Aligns the firmware on its stand, arms it and starts the cave mission, as [`run`] does
/// before the flight.
fn arm_and_start<const N: usize, const E: usize, const D: usize>(
    hardware: &mut crate::sim::SimulatedHardware,
    cave: &mut DirectCave<'_, N, E, D>,
    commander: &mut firmware::commander::Commander,
) -> Result<(), MissionSetupError> {
    use firmware::commander::Command;
    use firmware::hal::{MotorOutputs, SensorBus};
    const NO_GOALS: &[[f32; 3]] = &[];
    for _ in 0..ALIGNMENT_TICKS {
        let frame = hardware.read();
        cave.ranges_mut().time_us = frame.time_us;
        let command = cave.step(&frame);
        hardware.write(&command);
        hardware.advance_clamped();
    }
    let (armed, _) = commander.command(Command::Arm { force: false }, cave, NO_GOALS);
    armed.map_err(|e| MissionSetupError::Setup(format!("arming refused: {e}")))?;
    let start = Command::StartMission {
        first_item: 0,
        last_item: 0,
        resent: false,
    };
    let (started, _) = commander.command(start, cave, NO_GOALS);
    started.map_err(|e| MissionSetupError::Setup(format!("mission start refused: {e}")))
}

/// Flies the started mission of [`run`] tick by tick until the simulator stops it or the
/// autopilot's outcome is in and the vehicle rests; returns why, and the nodes reached
/// (`start` first).
fn fly_until_over<const N: usize, const E: usize, const D: usize>(
    hardware: &mut crate::sim::SimulatedHardware,
    cave: &mut DirectCave<'_, N, E, D>,
    commander: &mut firmware::commander::Commander,
    recorder: &mut Recorder,
    start: [i32; 3],
) -> (Outcome, Vec<[i32; 3]>) {
    use firmware::hal::{MotorOutputs, SensorBus};
    const NO_GOALS: &[[f32; 3]] = &[];
    let mut nodes = vec![start];
    let mut reached_count = 0u32;
    let reason = loop {
        let frame = hardware.read();
        cave.ranges_mut().time_us = frame.time_us;
        let command = cave.step(&frame);
        let _events = commander.follow(cave, NO_GOALS);
        hardware.write(&command);
        hardware.advance();
        let truth = cave.ranges().truth;
        let autopilot = cave.autopilot();
        let sample = || {
            let status = autopilot.flight().status();
            let f = |v: firmware::math::Vec3| [f64::from(v.x), f64::from(v.y), f64::from(v.z)];
            FirmwareSample {
                estimate: f(status.estimate.position),
                setpoint: f(status.setpoint.position),
                replans: autopilot.mission().stats().replans,
            }
        };
        if let Some(reason) = recorder.after_tick(hardware, truth, sample) {
            break reason;
        }
        let flown = autopilot.flown();
        if flown.nodes > reached_count {
            reached_count = flown.nodes;
            nodes.push(autopilot.mission().current().voxel.to_array());
        }
        if let Some(outcome) = autopilot.outcome() {
            // Let the vehicle come to rest at the end node before stopping the meter.
            let status = autopilot.flight().status();
            if status.mode == firmware::flight::FlightMode::Hold
                && hardware.physics.state().velocity.norm() < 0.05
            {
                break outcome;
            }
        }
    };
    (reason, nodes)
}

/// [`run`] at the roadmap capacity `N`, `E`, `D`.
fn fly_direct<const N: usize, const E: usize, const D: usize>(
    spec: &MissionSpec,
    options: &MissionOptions,
) -> Result<MissionRun, MissionSetupError> {
    use crate::sim::SimulatedHardware;
    use firmware::cave::CaveMission;
    use firmware::commander::Commander;

    let Prepared {
        scenario,
        autopilot,
        config,
        initial,
    } = prepare::<N, E, D>(spec, options)?;
    if options.faults.has(crate::faults::FaultLayer::Link) {
        return Err(MissionSetupError::Setup(
            "link faults need a MAVLink link (--link inproc|udp|tcp), not --link direct".into(),
        ));
    }
    let mut hardware = SimulatedHardware::new(&config, initial)
        .map_err(|e| MissionSetupError::Setup(e.to_string()))?;
    hardware.inject_faults(&options.faults, spec.seed);
    let truth = &*scenario.truth;
    let ranges = TruthSensors {
        truth,
        range_m: options.scenario.mission.sensor_range_m,
        faults: options.faults.range_faults(spec.seed),
        time_us: 0,
    };
    let mut cave: Box<DirectCave<'_, N, E, D>> = Box::new(CaveMission::new(*autopilot, ranges));
    let mut commander = Commander::new();

    let wall = std::time::Instant::now();
    arm_and_start(&mut hardware, &mut cave, &mut commander)?;

    let mut recorder = Recorder::new(&hardware, options);
    let start = scenario.start.to_array();
    let (reason, nodes) = fly_until_over(
        &mut hardware,
        &mut cave,
        &mut commander,
        &mut recorder,
        start,
    );
    let autopilot = cave.autopilot();
    let result = recorder.result(
        &hardware,
        reason,
        autopilot.flown(),
        autopilot.mission().stats(),
        wall,
    );
    let failsafes = autopilot.flight().failsafe().entered();
    let stats = autopilot.mission().stats();
    drop(cave);
    Ok(MissionRun {
        result,
        trace: std::mem::take(&mut recorder.trace),
        scenario,
        nodes,
        failsafes,
        stats,
    })
}

/// How a linked mission starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionStart {
    /// The simulator arms, uploads the scenario's goal and starts the mission over MAVLink,
    /// the way a ground station would.
    Scripted,
    /// The goal is uploaded; the vehicle stays disarmed on its stand until a ground station
    /// arms it and starts the mission.
    WaitForGcs,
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

/// The firmware vehicle of a cave mission.
pub type CaveVehicle = firmware::link::Vehicle<
    firmware::link::CaveProgram<firmware::planning::energy::EdgeEnergy<'static>>,
>;

/// What the firmware recorded of a linked mission, read from it after the flight (as from
/// its onboard log): the figures only it knows.
#[derive(Debug, Clone, Copy)]
pub struct FirmwareRecord {
    /// How the autopilot ended the mission, if it did.
    pub outcome: Option<Outcome>,
    /// The flown path priced by the stop-stop table.
    pub flown: firmware::autopilot::FlownPath,
    /// The mission logic's statistics.
    pub stats: firmware::mission::MissionStats,
    /// Range readings over the link.
    pub ranges: firmware::link::RangeLinkStats,
    /// Lockstep counters of the firmware side.
    pub lockstep: firmware::link::vehicle::LockstepStats,
    /// The firmware endpoint's counters.
    pub link: firmware::link::LinkStats,
    /// Every failsafe entered during the flight (`FailsafeMonitor::entered`).
    pub failsafes: firmware::failsafe::FailsafeSet,
}

impl FirmwareRecord {
    fn of(vehicle: &CaveVehicle) -> Self {
        let program = vehicle.program();
        let autopilot = program.autopilot();
        FirmwareRecord {
            outcome: autopilot.outcome(),
            flown: autopilot.flown(),
            stats: autopilot.mission().stats(),
            ranges: program.ranges().stats(),
            lockstep: vehicle.lockstep_stats(),
            link: vehicle.link_stats(),
            failsafes: vehicle.stack().failsafe().entered(),
        }
    }
}

/// A mission flown over MAVLink.
#[derive(Debug)]
pub struct LinkedMissionRun {
    /// The mission, as [`run`] reports it.
    pub run: MissionRun,
    /// The simulator's lockstep counters.
    pub lockstep: crate::link::LockstepCounters,
    /// The firmware's records.
    pub firmware: FirmwareRecord,
    /// What the injected link faults did (none without link faults).
    pub link_faults: Option<crate::link::FaultCounters>,
    /// What the scripted ground station had to repeat.
    pub script: crate::linked::ScriptCounters,
    /// Why the link failed, when the mission ended on [`Outcome::LinkFailed`].
    pub link_error: Option<String>,
}

/// Where the firmware of a linked mission runs.
enum FirmwareEnd {
    /// In this process, called by the transport.
    InProcess(std::sync::Arc<std::sync::Mutex<CaveVehicle>>),
    /// In a thread at the far end of a socket.
    Thread {
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
        handle: std::thread::JoinHandle<Result<FirmwareRecord, String>>,
    },
}

/// Stack of the firmware thread: the vehicle is built on the heap, but the autopilot's
/// planning works on large stack frames in debug builds.
const FIRMWARE_THREAD_STACK: usize = 64 << 20;

impl FirmwareEnd {
    /// Starts the firmware for `link` and returns the simulator's end of the transport. For
    /// UDP and TCP the firmware runs in a thread that connects to the simulator's socket, so
    /// every byte crosses the operating system's network stack.
    fn start(
        link: &crate::link::LinkSpec,
        vehicle: Box<CaveVehicle>,
    ) -> Result<(Box<dyn crate::link::Transport>, FirmwareEnd), MissionSetupError> {
        use crate::link::{InProcess, LinkSpec, Tcp, Transport, TransportError, Udp};
        use crate::linked::CONNECT_TIMEOUT;
        let setup = |e: TransportError| MissionSetupError::Setup(e.to_string());
        type Connect = Box<dyn FnOnce() -> Result<Box<dyn Transport>, TransportError> + Send>;
        let thread = |connect: Connect, mut vehicle: Box<CaveVehicle>| {
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let flag = stop.clone();
            let handle = std::thread::Builder::new()
                .name("firmware".into())
                .stack_size(FIRMWARE_THREAD_STACK)
                .spawn(move || {
                    let mut transport = connect().map_err(|e| e.to_string())?;
                    crate::link::serve_vehicle(&mut *vehicle, transport.as_mut(), &flag)
                        .map_err(|e| e.to_string())?;
                    Ok(FirmwareRecord::of(&vehicle))
                })
                .map_err(|e| MissionSetupError::Setup(format!("firmware thread: {e}")))?;
            Ok::<_, MissionSetupError>(FirmwareEnd::Thread { stop, handle })
        };
        match link {
            LinkSpec::InProcess => {
                let shared = std::sync::Arc::new(std::sync::Mutex::new(*vehicle));
                Ok((
                    Box::new(InProcess::shared(shared.clone())),
                    FirmwareEnd::InProcess(shared),
                ))
            }
            LinkSpec::Udp(addr) => {
                let mut udp = Udp::bind(addr).map_err(setup)?;
                let local = udp.local_addr().map_err(setup)?.to_string();
                let end = thread(
                    Box::new(move || Ok(Box::new(Udp::connect(&local)?) as Box<dyn Transport>)),
                    vehicle,
                )?;
                udp.wait_for_peer(CONNECT_TIMEOUT).map_err(setup)?;
                Ok((Box::new(udp), end))
            }
            LinkSpec::Tcp(addr) => {
                let listener = std::net::TcpListener::bind(addr)
                    .map_err(|e| MissionSetupError::Setup(format!("listening on {addr}: {e}")))?;
                let local = listener
                    .local_addr()
                    .map_err(|e| MissionSetupError::Setup(e.to_string()))?
                    .to_string();
                let end = thread(
                    Box::new(move || Ok(Box::new(Tcp::connect(&local)?) as Box<dyn Transport>)),
                    vehicle,
                )?;
                let tcp = Tcp::accept(&listener, CONNECT_TIMEOUT).map_err(setup)?;
                Ok((Box::new(tcp), end))
            }
            other => Err(MissionSetupError::Unsupported(
                unsupported_link(other).unwrap_or_default().to_string(),
            )),
        }
    }

    /// Stops the firmware (the simulator's end is closed) and reads its records.
    fn finish(self) -> Result<FirmwareRecord, String> {
        match self {
            FirmwareEnd::InProcess(vehicle) => vehicle
                .lock()
                .map(|v| FirmwareRecord::of(&v))
                .map_err(|_| "the in-process firmware panicked".to_string()),
            FirmwareEnd::Thread { stop, handle } => {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                handle
                    .join()
                    .map_err(|_| "the firmware thread panicked".to_string())?
            }
        }
    }
}

/// The voxel of a range request's wire coordinates.
fn wire_voxel([i, j, k]: [i16; 3]) -> firmware::planning::voxel::Voxel {
    firmware::planning::voxel::Voxel::new(i32::from(i), i32::from(j), i32::from(k))
}

/// Flies one cave mission with the firmware behind MAVLink: the [`CaveVehicle`] (the
/// autopilot as its flight program) over `link.link` in lockstep. The simulator answers the
/// firmware's range requests from the cave's truth (AQWUA_RANGE_SCAN, AQWUA_RANGE_PROBE),
/// starts the mission as a ground station would (or waits for one), and stops when the
/// vehicle reports the mission over and is at rest.
pub fn run_linked(
    spec: &MissionSpec,
    options: &MissionOptions,
    link: &crate::linked::LinkOptions,
    start: MissionStart,
) -> Result<LinkedMissionRun, MissionSetupError> {
    use crate::linked::LinkedSimulation;
    use crate::sim::{Pilot, SimError};
    use firmware::cave::CaveMission;
    use firmware::link::{FlightState, LinkRanges, Vehicle};
    use shared::mavlink::aqwua::{AQWUA_RANGE_PROBE_DATA, AqwuaRangeRequestKind};

    if let Some(why) = unsupported_link(&link.link) {
        return Err(MissionSetupError::Unsupported(why.to_string()));
    }
    if options.roadmap != RoadmapCapacity::Board {
        return Err(MissionSetupError::Unsupported(format!(
            "a mission over MAVLink flies the board's roadmap capacity ({BOARD_ROADMAP_NODES} nodes); use --link direct"
        )));
    }
    let Prepared {
        scenario,
        autopilot,
        config,
        initial,
    } = prepare(spec, options)?;
    let mut vehicle: Box<CaveVehicle> = Box::new(Vehicle::new(CaveMission::new(
        *autopilot,
        LinkRanges::default(),
    )));
    if let Some(key) = &link.signing_key {
        vehicle.set_signing_key(Some(key.clone()), crate::link::wall_clock_timestamp());
    }
    let (transport, firmware) = FirmwareEnd::start(&link.link, vehicle)?;
    let sim_error = |e: SimError| MissionSetupError::Setup(e.to_string());
    let (mut sim, link_faults) =
        LinkedSimulation::new_with_faults(&config, initial, transport, link, &options.faults)
            .map_err(sim_error)?;
    let truth = &*scenario.truth;
    let mut sensors = TruthSensors {
        truth,
        range_m: options.scenario.mission.sensor_range_m,
        faults: options.faults.range_faults(spec.seed),
        time_us: 0,
    };
    let goal = scenario.prior.voxel_centre_m(scenario.goal).map(f64::from);

    let wall = std::time::Instant::now();
    for _ in 0..ALIGNMENT_TICKS {
        sim.advance_clamped().map_err(sim_error)?;
    }
    match start {
        MissionStart::Scripted => {
            sim.arm().map_err(sim_error)?;
            sim.fly_to(goal).map_err(sim_error)?;
        }
        MissionStart::WaitForGcs => {
            sim.upload_mission(&[goal]).map_err(sim_error)?;
            sim.wait_for_mission_start(goal, crate::maneuver::GCS_WAIT_LIMIT)
                .map_err(sim_error)?;
        }
    }

    let mut recorder = Recorder::new(&sim.hardware, options);
    let mut nodes = Vec::new();
    let mut last_sweep = None;
    let mut replans = 0u32;
    let mut mission_seen = false;
    let mut fault = None;
    let mut link_error = None;
    loop {
        sensors.time_us = sim.hardware.time_us;
        for request in sim.take_range_requests() {
            let from = wire_voxel(request.origin);
            if request.kind == AqwuaRangeRequestKind::AQWUA_RANGE_REQUEST_SWEEP {
                if last_sweep != Some(request.seq) {
                    last_sweep = Some(request.seq);
                    nodes.push(from.to_array());
                }
                sim.deliver_range_scan(sensors.scan(from));
            } else {
                let rock = sensors.first_rock(from, wire_voxel(request.to));
                let answer = AQWUA_RANGE_PROBE_DATA {
                    time_usec: sim.hardware.time_us,
                    origin: request.origin,
                    to: request.to,
                    obstacle: rock.map_or([0; 3], |v| {
                        [v.i, v.j, v.k].map(|c| c.clamp(-32768, 32767) as i16)
                    }),
                    seq: request.seq,
                    hit: u8::from(rock.is_some()),
                };
                sim.deliver_sensor_message(&answer).map_err(sim_error)?;
            }
        }
        for text in sim.take_status_texts() {
            if let Some(n) = text.strip_prefix("re-plan ").and_then(|n| n.parse().ok()) {
                replans = n;
            }
        }
        if let Err(e) = sim.advance() {
            fault = Some(Outcome::LinkFailed);
            link_error = Some(format!("{e:#}"));
            break;
        }
        let view = sim.view();
        let sample = || FirmwareSample {
            estimate: view.position,
            setpoint: view.setpoint.map_or([f64::NAN; 3], |s| s[0]),
            replans,
        };
        if let Some(reason) = recorder.after_tick(&sim.hardware, truth, sample) {
            fault = Some(reason);
            break;
        }
        // The vehicle reports the mission over by leaving the mission state; let it come to
        // rest at the end node before stopping the meter. Over a slow or lossy link the
        // HEARTBEAT that says "Mission" can come after the start's ack: a Hold before it is
        // the state from before the start.
        match sim.flight_state() {
            Some(state) if state == FlightState::Mission as u32 => mission_seen = true,
            Some(state)
                if state == FlightState::Hold as u32
                    && mission_seen
                    && sim.hardware.physics.state().velocity.norm() < 0.05 =>
            {
                break;
            }
            _ => {}
        }
    }
    sim.finish().map_err(sim_error)?;
    let lockstep = sim.link().counters();
    let script = sim.script_counters();
    let record = firmware.finish().map_err(MissionSetupError::Setup)?;
    let reason = fault.or(record.outcome).unwrap_or(Outcome::Stopped);
    let result = recorder.result(&sim.hardware, reason, record.flown, record.stats, wall);
    let trace = std::mem::take(&mut recorder.trace);
    Ok(LinkedMissionRun {
        run: MissionRun {
            result,
            trace,
            scenario,
            nodes,
            failsafes: record.failsafes,
            stats: record.stats,
        },
        lockstep,
        firmware: record,
        link_faults: link_faults.and_then(|c| c.lock().ok().map(|c| *c)),
        script,
        link_error,
    })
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
    fn run(&self, spec: &MissionSpec) -> Result<MissionResult, String> {
        run(spec, &self.options)
            .map(|r| r.result)
            .map_err(|e| e.to_string())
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
