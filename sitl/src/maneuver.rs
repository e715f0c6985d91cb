//! Stop-stop maneuvers in open air, open water or across a water surface (paper Section II-E
//! and the appendix).
//!
//! The vehicle starts level and at rest, is aligned on a stand (the estimator converges),
//! armed, hovers, and then flies the 3-node trajectory to the target. The maneuver is complete
//! when the paper's 2 % settling criterion holds in x, y and h; its energy is the electrical
//! energy of the four motors from the start of the move to the settling time. The same runner
//! flies the entries of the stop-stop energy table ([`ManeuverSpec::for_table_entry`]).

use crate::linked::{LinkOptions, LinkedSimulation};
use crate::physics::{OPEN_MEDIUM_SURFACE_DISTANCE, PhysicsConfig, RigidBodyState};
use crate::sensors::SensorConfig;
use crate::sim::{FirmwareView, Pilot, SimConfig, SimError, Simulation};
use firmware::params::FlightParams;
use nalgebra::Vector3;
use shared::Medium;
use shared::energy_table::{Crossing, Entry};
use shared::rotor::RotorConstants;

/// Settling band as a fraction of the step (the paper's 2 % criterion).
pub const SETTLING_FRACTION: f64 = 0.02;
/// Smallest settling band, m: below the odometry's resolution a band means nothing.
pub const SETTLING_FLOOR: f64 = 0.01;
/// How long the response must stay inside the band to count as settled, s.
pub const SETTLING_HOLD: f64 = 2.0;
/// Alignment on the stand before arming, s.
pub const ALIGNMENT_TIME: f64 = 1.0;
/// Hover after arming before the move starts, s.
pub const PRE_MOVE_HOVER: f64 = 1.0;
/// Time allowed after the trajectory ends before a maneuver counts as unsettled, s.
pub const SETTLING_TIMEOUT: f64 = 20.0;
/// Largest coordinate of a maneuver target, m (the energy table spans +-8 m).
pub const MAX_COORDINATE: f64 = 100.0;

/// h of the water surface in the energy table's transition maneuvers, m.
pub const TABLE_SURFACE_H: f64 = 0.0;

/// The water around a maneuver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum World {
    /// Air everywhere (the surface far below).
    OpenAir,
    /// Water everywhere (the surface far above).
    OpenWater,
    /// A horizontal surface at h = `h_s` (m); below it (h > h_s) is water.
    Surface(f64),
}

impl World {
    /// The open world of `medium`.
    pub fn open(medium: Medium) -> Self {
        match medium {
            Medium::Air => World::OpenAir,
            Medium::Water => World::OpenWater,
        }
    }

    /// h of the water surface, m (far away in the open worlds).
    pub fn water_surface(self) -> f64 {
        match self {
            World::OpenAir => OPEN_MEDIUM_SURFACE_DISTANCE,
            World::OpenWater => -OPEN_MEDIUM_SURFACE_DISTANCE,
            World::Surface(h_s) => h_s,
        }
    }

    /// The medium at height `h` (m, down).
    pub fn medium_at(self, h: f64) -> Medium {
        if h > self.water_surface() {
            Medium::Water
        } else {
            Medium::Air
        }
    }
}

/// One maneuver to fly.
#[derive(Debug, Clone, Copy)]
pub struct ManeuverSpec {
    /// Open air, open water or a surface.
    pub world: World,
    /// Start position, m.
    pub from: [f64; 3],
    /// Target position, m.
    pub to: [f64; 3],
    /// Sensor noise model.
    pub sensors: SensorConfig,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Firmware parameters.
    pub params: FlightParams,
    /// Record a trace for plots and CSV (every `trace_every` ticks; 0 = none).
    pub trace_every: u32,
    /// Alignment, pre-move hover and settling hold.
    pub timing: ManeuverTiming,
    /// Injected faults (none by default), realised from `seed`.
    pub faults: crate::faults::FaultPlan,
}

/// The phases of a maneuver around the move itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManeuverTiming {
    /// Alignment on the stand before arming, s.
    pub alignment_s: f64,
    /// Hover after arming before the move starts, s.
    pub pre_move_hover_s: f64,
    /// How long the response must stay inside the band to count as settled, s.
    pub settling_hold_s: f64,
}

impl ManeuverTiming {
    /// The appendix maneuver's phases.
    pub const DEFAULT: ManeuverTiming = ManeuverTiming {
        alignment_s: ALIGNMENT_TIME,
        pre_move_hover_s: PRE_MOVE_HOVER,
        settling_hold_s: SETTLING_HOLD,
    };
}

impl Default for ManeuverTiming {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl ManeuverSpec {
    /// The appendix maneuver shape with ideal sensors and the default parameters.
    pub fn new(medium: Medium, from: [f64; 3], to: [f64; 3]) -> Self {
        ManeuverSpec {
            world: World::open(medium),
            from,
            to,
            sensors: SensorConfig::default(),
            seed: 1,
            params: FlightParams::default(),
            trace_every: 0,
            timing: ManeuverTiming::DEFAULT,
            faults: crate::faults::FaultPlan::NONE,
        }
    }

    /// The maneuver that prices `entry` of the energy table (paper Section II-E): from rest
    /// at the origin with ideal sensors and the default parameters; a transition flies the
    /// vertical edge across a surface at [`TABLE_SURFACE_H`].
    pub fn for_table_entry(entry: Entry, voxel_size_m: f64) -> Self {
        let (world, from, to) = match entry {
            Entry::StopStop {
                medium,
                displacement,
            } => (
                World::open(medium),
                [0.0; 3],
                displacement.map(|c| f64::from(c) * voxel_size_m),
            ),
            Entry::Transition {
                air_layers,
                water_layers,
                direction,
            } => {
                let air = TABLE_SURFACE_H - (f64::from(air_layers) - 0.5) * voxel_size_m;
                let water = TABLE_SURFACE_H + (f64::from(water_layers) - 0.5) * voxel_size_m;
                let (from_h, to_h) = match direction {
                    Crossing::Down => (air, water),
                    Crossing::Up => (water, air),
                };
                (
                    World::Surface(TABLE_SURFACE_H),
                    [0.0, 0.0, from_h],
                    [0.0, 0.0, to_h],
                )
            }
        };
        ManeuverSpec {
            world,
            sensors: SensorConfig::ideal(),
            ..ManeuverSpec::new(Medium::Air, from, to)
        }
    }
}

/// Energy of the energy-table entry `entry`, J, flown by [`ManeuverSpec::for_table_entry`];
/// NaN when the maneuver did not settle. The null displacement costs 0.
pub fn table_entry_energy(entry: Entry, voxel_size_m: f64) -> Result<f32, ManeuverError> {
    if entry.length_voxels() == 0.0 {
        return Ok(0.0);
    }
    let result = fly(&ManeuverSpec::for_table_entry(entry, voxel_size_m))?;
    Ok(if result.settled {
        result.energy_j as f32
    } else {
        f32::NAN
    })
}

/// Invalid maneuver input.
#[derive(Debug, Clone, PartialEq)]
pub enum ManeuverError {
    /// A coordinate is not finite or beyond [`MAX_COORDINATE`].
    OutOfLimits(String),
    /// The simulation could not be set up.
    Setup(SimError),
    /// The firmware refused a command.
    Refused(String),
}

impl core::fmt::Display for ManeuverError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ManeuverError::OutOfLimits(why) => write!(f, "{why}"),
            ManeuverError::Setup(e) => write!(f, "{e}"),
            ManeuverError::Refused(why) => write!(f, "firmware refused: {why}"),
        }
    }
}

impl std::error::Error for ManeuverError {}

/// One sample of a maneuver trace (the appendix figure's quantities).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceSample {
    /// Time since the move started, s (negative during the pre-move hover).
    pub time: f64,
    /// True position, m.
    pub position: [f64; 3],
    /// Setpoint position, m.
    pub position_target: [f64; 3],
    /// True velocity, m/s.
    pub velocity: [f64; 3],
    /// Setpoint velocity, m/s.
    pub velocity_target: [f64; 3],
    /// True acceleration, m/s^2.
    pub acceleration: [f64; 3],
    /// Setpoint acceleration, m/s^2.
    pub acceleration_target: [f64; 3],
    /// True roll, pitch, yaw, deg.
    pub euler_deg: [f64; 3],
    /// Desired roll, pitch, yaw, deg.
    pub euler_target_deg: [f64; 3],
    /// True body rates, deg/s.
    pub body_rates_deg: [f64; 3],
    /// Desired body rates, deg/s.
    pub body_rates_target_deg: [f64; 3],
    /// Rotor speeds, rpm.
    pub rotor_rpm: [f64; 4],
    /// Commanded rotor speeds, rpm.
    pub rotor_rpm_target: [f64; 4],
    /// Energy since the move started, J.
    pub energy: f64,
    /// Electrical power, W.
    pub power: f64,
    /// Estimated position, m.
    pub position_estimate: [f64; 3],
    /// Angle between estimated and true attitude, deg.
    pub attitude_error_deg: f64,
}

/// What a maneuver produced.
#[derive(Debug, Clone, PartialEq)]
pub struct ManeuverResult {
    /// Medium of the start.
    pub medium: Medium,
    /// Start, m.
    pub from: [f64; 3],
    /// Target, m.
    pub target: [f64; 3],
    /// Whether the 2 % criterion held in x, y and h.
    pub settled: bool,
    /// Time from the start of the move to settling, s (the whole run when unsettled).
    pub settling_time_s: f64,
    /// Largest overshoot over the axes with a non-zero step, % of the step.
    pub overshoot_pct: f64,
    /// Position at the end of the run, m.
    pub final_position: [f64; 3],
    /// Electrical energy from the start of the move to the settling time, J.
    pub energy_j: f64,
    /// Rotor speeds at the end, rpm.
    pub rotor_rpm: [f64; 4],
    /// Largest tilt during the move, deg.
    pub max_tilt_deg: f64,
    /// Largest estimator attitude error during the move, deg.
    pub max_attitude_error_deg: f64,
    /// Largest estimator position error during the move, m.
    pub max_position_error_m: f64,
    /// Duration of the planned trajectory, s.
    pub trajectory_duration_s: f64,
    /// Simulated time of the whole run, s.
    pub sim_time_s: f64,
    /// Simulated seconds per wall-clock second.
    pub real_time_factor: f64,
    /// True if any state or command was not finite.
    pub non_finite: bool,
    /// The trace, if requested.
    pub trace: Vec<TraceSample>,
}

/// Per-axis settling band of a step `delta` (m).
///
/// 2 % of the axis' own step; an axis with no step uses 2 % of the whole displacement;
/// never below [`SETTLING_FLOOR`].
pub fn settling_bands(delta: [f64; 3]) -> [f64; 3] {
    let total = (delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]).sqrt();
    delta.map(|d| {
        let base = if d.abs() > 1e-9 { d.abs() } else { total };
        (SETTLING_FRACTION * base).max(SETTLING_FLOOR)
    })
}

fn check_point(name: &str, p: [f64; 3]) -> Result<(), ManeuverError> {
    if p.iter().any(|c| !c.is_finite() || c.abs() > MAX_COORDINATE) {
        return Err(ManeuverError::OutOfLimits(format!(
            "{name} ({}, {}, {}) is outside +-{MAX_COORDINATE} m",
            p[0], p[1], p[2]
        )));
    }
    Ok(())
}

/// Flies one maneuver to completion.
pub fn fly(spec: &ManeuverSpec) -> Result<ManeuverResult, ManeuverError> {
    check_point("start", spec.from)?;
    check_point("target", spec.to)?;
    validate(spec)?;
    if spec.faults.has(crate::faults::FaultLayer::Link) {
        return Err(ManeuverError::OutOfLimits(
            "link faults need a MAVLink link (--link inproc, udp:ADDR, ...), not direct".into(),
        ));
    }
    let (config, initial) = setup(spec);
    let mut sim = Simulation::new(&config, initial).map_err(ManeuverError::Setup)?;
    sim.hardware.inject_faults(&spec.faults, spec.seed);
    let wall = std::time::Instant::now();
    let trace = scripted_start(spec, &mut sim)?;
    settle(spec, &mut sim, trace, wall)
}

/// Checks the parts of a spec the coordinates check does not cover.
fn validate(spec: &ManeuverSpec) -> Result<(), ManeuverError> {
    if let World::Surface(h_s) = spec.world {
        check_point("water surface", [0.0, 0.0, h_s])?;
    }
    let timing = spec.timing;
    for (name, t) in [
        ("alignment", timing.alignment_s),
        ("pre-move hover", timing.pre_move_hover_s),
        ("settling hold", timing.settling_hold_s),
    ] {
        if !(0.0..=SETTLING_TIMEOUT).contains(&t) {
            return Err(ManeuverError::OutOfLimits(format!(
                "{name} {t} s is outside 0..={SETTLING_TIMEOUT} s"
            )));
        }
    }
    Ok(())
}

/// How a maneuver over a MAVLink link begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ManeuverStart {
    /// The scenario aligns, arms, hovers and starts the move itself.
    Scripted,
    /// The vehicle stays on its stand, disarmed, until a ground station arms it and starts
    /// the mission; the goal is the mission's first item if the ground station uploaded one,
    /// else `spec.to` (uploaded beforehand).
    WaitForGcs,
}

/// Longest wait for a ground station to start the mission, simulated s.
pub const GCS_WAIT_LIMIT: f64 = 600.0;

/// Flies one maneuver with the firmware behind a MAVLink link.
pub fn fly_linked(
    spec: &ManeuverSpec,
    options: &LinkOptions,
    start: ManeuverStart,
) -> Result<ManeuverResult, ManeuverError> {
    fly_linked_report(spec, options, start).map(|flown| flown.result)
}

/// A maneuver flown over a MAVLink link and what the link went through.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkedManeuver {
    /// The maneuver's figures.
    pub result: ManeuverResult,
    /// The lockstep exchange's counters (simulator side).
    pub lockstep: crate::link::LockstepCounters,
    /// What the injected link faults did (zero without link faults).
    pub faults: crate::link::FaultCounters,
}

/// [`fly_linked`], also returning the link's counters.
pub fn fly_linked_report(
    spec: &ManeuverSpec,
    options: &LinkOptions,
    start: ManeuverStart,
) -> Result<LinkedManeuver, ManeuverError> {
    check_point("start", spec.from)?;
    check_point("target", spec.to)?;
    validate(spec)?;
    let (config, initial) = setup(spec);
    let opened = LinkedSimulation::open_with_faults(&config, initial, options, &spec.faults)
        .map_err(ManeuverError::Setup)?;
    fly_opened(spec, opened, start)
}

/// [`fly_linked_report`] over a transport the caller opened (the simulator's end of a socket
/// it bound and holds, say) instead of the one `options.link` names; `options.link` still
/// tells the kind of link (it sets the resend margin of a faulty link).
pub fn fly_linked_over(
    spec: &ManeuverSpec,
    transport: Box<dyn crate::link::Transport>,
    options: &LinkOptions,
    start: ManeuverStart,
) -> Result<LinkedManeuver, ManeuverError> {
    check_point("start", spec.from)?;
    check_point("target", spec.to)?;
    validate(spec)?;
    let (config, initial) = setup(spec);
    let opened =
        LinkedSimulation::new_with_faults(&config, initial, transport, options, &spec.faults)
            .map_err(ManeuverError::Setup)?;
    fly_opened(spec, opened, start)
}

/// Flies the maneuver on a linked simulation just set up, with the counters of its link
/// faults.
fn fly_opened(
    spec: &ManeuverSpec,
    (mut sim, fault_counters): (LinkedSimulation, Option<crate::link::SharedFaultCounters>),
    start: ManeuverStart,
) -> Result<LinkedManeuver, ManeuverError> {
    let wall = std::time::Instant::now();
    let mut spec = *spec;
    let trace = match start {
        ManeuverStart::Scripted => scripted_start(&spec, &mut sim)?,
        ManeuverStart::WaitForGcs => {
            sim.upload_mission(&[spec.to])
                .map_err(ManeuverError::Setup)?;
            spec.to = sim
                .wait_for_mission_start(spec.to, GCS_WAIT_LIMIT)
                .map_err(ManeuverError::Setup)?;
            Vec::new()
        }
    };
    let result = settle(&spec, &mut sim, trace, wall);
    sim.finish().map_err(ManeuverError::Setup)?;
    let faults = fault_counters
        .and_then(|c| c.lock().ok().map(|c| *c))
        .unwrap_or_default();
    Ok(LinkedManeuver {
        result: result?,
        lockstep: sim.link().counters(),
        faults,
    })
}

pub(crate) fn setup(spec: &ManeuverSpec) -> (SimConfig, RigidBodyState) {
    let medium = spec.world.medium_at(spec.from[2]);
    // The firmware's water level is the physics surface.
    let physics = PhysicsConfig::with_surface(spec.world.water_surface());
    let config = SimConfig {
        physics,
        sensors: spec.sensors,
        seed: spec.seed,
        params: spec.params,
    };
    let hover = RotorConstants::hover_speed(medium);
    let initial = RigidBodyState {
        position: Vector3::from(spec.from),
        rotor_speeds: [hover; 4],
        ..RigidBodyState::default()
    };
    (config, initial)
}

pub(crate) fn refused(e: SimError) -> ManeuverError {
    match e {
        SimError::Refused(why) => ManeuverError::Refused(why),
        other => ManeuverError::Setup(other),
    }
}

/// Alignment on the stand, arming, the pre-move hover and the start of the move; returns
/// the trace of the hover.
pub(crate) fn scripted_start<P: Pilot>(
    spec: &ManeuverSpec,
    sim: &mut P,
) -> Result<Vec<TraceSample>, ManeuverError> {
    let ticks_per_s = 1e6 / sim.hardware().step_us() as f64;
    for _ in 0..(spec.timing.alignment_s * ticks_per_s) as u32 {
        sim.advance_clamped().map_err(refused)?;
    }
    sim.arm().map_err(refused)?;
    sim.hold(spec.from).map_err(refused)?;
    let mut trace = Vec::new();
    let hover_ticks = (spec.timing.pre_move_hover_s * ticks_per_s) as u32;
    for tick in 0..hover_ticks {
        sim.advance().map_err(refused)?;
        if spec.trace_every > 0 && tick % spec.trace_every == 0 {
            trace.push(sample(
                sim,
                -spec.timing.pre_move_hover_s + f64::from(tick) / ticks_per_s,
                sim.hardware().energy.energy(),
            ));
        }
    }
    sim.fly_to(spec.to).map_err(refused)?;
    Ok(trace)
}

/// The settling and error bookkeeping of a maneuver, tick by tick from the start of the move.
#[derive(Debug)]
struct Settling {
    target: [f64; 3],
    delta: [f64; 3],
    bands: [f64; 3],
    hold_s: f64,
    /// When the firmware first reported holding again after the move started, s.
    trajectory_end: Option<f64>,
    /// Since when the vehicle is inside the bands (time, energy), s and J.
    inside_since: Option<(f64, f64)>,
    /// When it entered the bands for good (time, energy), s and J.
    settled_at: Option<(f64, f64)>,
    peak: [f64; 3],
    max_tilt: f64,
    max_attitude_error: f64,
    max_position_error: f64,
    non_finite: bool,
}

impl Settling {
    fn new(spec: &ManeuverSpec) -> Self {
        let delta = [0, 1, 2].map(|a| spec.to[a] - spec.from[a]);
        Settling {
            target: spec.to,
            delta,
            bands: settling_bands(delta),
            hold_s: spec.timing.settling_hold_s,
            trajectory_end: None,
            inside_since: None,
            settled_at: None,
            peak: [0.0; 3],
            max_tilt: 0.0,
            max_attitude_error: 0.0,
            max_position_error: 0.0,
            non_finite: false,
        }
    }

    /// Books the tick at `t` s after the start of the move, with the energy used since the
    /// start, J; true when the maneuver is over (settled, or the state is not finite).
    fn observe(
        &mut self,
        t: f64,
        state: &RigidBodyState,
        view: &FirmwareView,
        energy: f64,
    ) -> bool {
        if !(state.position.iter().chain(state.velocity.iter()))
            .chain(state.attitude.coords.iter())
            .all(|c| c.is_finite())
        {
            self.non_finite = true;
            return true;
        }
        if view.holding && self.trajectory_end.is_none() {
            self.trajectory_end = Some(t);
        }
        self.max_tilt = self.max_tilt.max(tilt_deg(state));
        self.max_attitude_error = self
            .max_attitude_error
            .max(view.attitude.angle_to(&state.attitude).to_degrees());
        let err = Vector3::from(view.position) - state.position;
        self.max_position_error = self.max_position_error.max(err.norm());
        for axis in 0..3 {
            if self.delta[axis].abs() > 1e-9 {
                let beyond = (state.position[axis] - self.target[axis]) * self.delta[axis].signum();
                self.peak[axis] = self.peak[axis].max(beyond / self.delta[axis].abs());
            }
        }
        let inside = (0..3).all(|a| (state.position[a] - self.target[a]).abs() <= self.bands[a]);
        match (inside, self.inside_since) {
            (true, None) => self.inside_since = Some((t, energy)),
            (false, Some(_)) => self.inside_since = None,
            _ => {}
        }
        if let Some((since, e)) = self.inside_since
            && self.trajectory_end.is_some()
            && t - since >= self.hold_s
        {
            self.settled_at = Some((since, e));
            return true;
        }
        false
    }
}

/// Flies from the start of the move until the 2 % criterion holds or time runs out.
///
/// The trajectory is the firmware's: the runner learns its end from the firmware reporting
/// that it holds again, and gives up `SETTLING_TIMEOUT` after the slowest cruise could have
/// covered the move four times.
pub(crate) fn settle<P: Pilot>(
    spec: &ManeuverSpec,
    sim: &mut P,
    mut trace: Vec<TraceSample>,
    wall: std::time::Instant,
) -> Result<ManeuverResult, ManeuverError> {
    let ticks_per_s = 1e6 / sim.hardware().step_us() as f64;
    let energy_at_start = sim.hardware().energy.energy();
    let start_time = sim.time();
    let mut settling = Settling::new(spec);
    let distance = settling.delta.iter().map(|d| d * d).sum::<f64>().sqrt();
    let slowest = f64::from(
        spec.params
            .air
            .cruise_speed
            .min(spec.params.water.cruise_speed),
    )
    .max(0.01);
    let max_ticks = ((4.0 * distance / slowest + SETTLING_TIMEOUT) * ticks_per_s) as u64;
    for tick in 0..max_ticks {
        sim.advance().map_err(refused)?;
        let t = sim.time() - start_time;
        let state = *sim.hardware().physics.state();
        let energy = sim.hardware().energy.energy() - energy_at_start;
        let view = sim.view();
        let over = settling.observe(t, &state, &view, energy);
        if spec.trace_every > 0 && tick % u64::from(spec.trace_every) == 0 && !settling.non_finite {
            trace.push(sample(sim, t, energy_at_start));
        }
        if over {
            break;
        }
    }
    let state = *sim.hardware().physics.state();
    let end = sim.time() - start_time;
    let (settling_time_s, energy_j) = settling
        .settled_at
        .unwrap_or((end, sim.hardware().energy.energy() - energy_at_start));
    let sim_time_s = sim.time();
    let wall_s = wall.elapsed().as_secs_f64().max(1e-9);
    Ok(ManeuverResult {
        medium: spec.world.medium_at(spec.from[2]),
        from: spec.from,
        target: spec.to,
        settled: settling.settled_at.is_some() && !settling.non_finite,
        settling_time_s,
        overshoot_pct: 100.0 * settling.peak.iter().copied().fold(0.0, f64::max),
        final_position: [state.position.x, state.position.y, state.position.z],
        energy_j,
        rotor_rpm: state.rotor_speeds.map(shared::frames::rad_s_to_rpm),
        max_tilt_deg: settling.max_tilt,
        max_attitude_error_deg: settling.max_attitude_error,
        max_position_error_m: settling.max_position_error,
        trajectory_duration_s: settling.trajectory_end.unwrap_or(end),
        sim_time_s,
        real_time_factor: sim_time_s / wall_s,
        non_finite: settling.non_finite,
        trace,
    })
}

/// Tilt of the thrust axis from the vertical, deg.
pub fn tilt_deg(state: &RigidBodyState) -> f64 {
    let axis = state
        .attitude
        .transform_vector(&Vector3::new(0.0, 0.0, -1.0));
    (-axis.z).clamp(-1.0, 1.0).acos().to_degrees()
}

fn euler_deg(q: &nalgebra::UnitQuaternion<f64>) -> [f64; 3] {
    let (r, p, y) = q.euler_angles();
    [r.to_degrees(), p.to_degrees(), y.to_degrees()]
}

/// One trace sample of the running simulation; energy counted from `energy_at_start`.
/// Quantities the firmware does not report over the link are NaN.
pub fn sample<P: Pilot + ?Sized>(sim: &P, time: f64, energy_at_start: f64) -> TraceSample {
    let hardware = sim.hardware();
    let state = hardware.physics.state();
    let forces = hardware.physics.forces();
    let view = sim.view();
    let unknown = [f64::NAN; 3];
    let [position_target, velocity_target, acceleration_target] =
        view.setpoint.unwrap_or([unknown; 3]);
    let (euler_target_deg, body_rates_target_deg) = view
        .attitude_target
        .map_or((unknown, unknown), |(q, rates)| {
            (euler_deg(&q), rates.map(f64::to_degrees))
        });
    TraceSample {
        time,
        position: state.position.into(),
        position_target,
        velocity: state.velocity.into(),
        velocity_target,
        acceleration: forces.acceleration.into(),
        acceleration_target,
        euler_deg: euler_deg(&state.attitude),
        euler_target_deg,
        body_rates_deg: state.body_rates.map(f64::to_degrees).into(),
        body_rates_target_deg,
        rotor_rpm: state.rotor_speeds.map(shared::frames::rad_s_to_rpm),
        rotor_rpm_target: hardware.commands.map(shared::frames::rad_s_to_rpm),
        energy: hardware.energy.energy() - energy_at_start,
        power: hardware.energy.power(),
        position_estimate: view.position,
        attitude_error_deg: view.attitude.angle_to(&state.attitude).to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worlds_put_the_surface_where_they_say() {
        assert_eq!(World::OpenAir.medium_at(50.0), Medium::Air);
        assert_eq!(World::OpenWater.medium_at(-50.0), Medium::Water);
        assert_eq!(World::Surface(2.0).medium_at(1.9), Medium::Air);
        assert_eq!(World::Surface(2.0).medium_at(2.1), Medium::Water);
    }

    #[test]
    fn table_transitions_start_and_end_half_a_voxel_off_the_surface() {
        let entry = Entry::Transition {
            air_layers: 2,
            water_layers: 1,
            direction: Crossing::Up,
        };
        let spec = ManeuverSpec::for_table_entry(entry, 1.0);
        assert_eq!(spec.world, World::Surface(TABLE_SURFACE_H));
        assert_eq!(spec.from, [0.0, 0.0, TABLE_SURFACE_H + 0.5]);
        assert_eq!(spec.to, [0.0, 0.0, TABLE_SURFACE_H - 1.5]);
        assert_eq!(spec.sensors, SensorConfig::ideal());
    }

    #[test]
    fn a_down_transition_crosses_the_surface_and_settles_in_water() {
        let entry = Entry::Transition {
            air_layers: 1,
            water_layers: 2,
            direction: Crossing::Down,
        };
        let result = fly(&ManeuverSpec::for_table_entry(entry, 1.0)).unwrap();
        assert_eq!(result.medium, Medium::Air);
        assert!(result.settled, "{result:?}");
        assert!((result.final_position[2] - (TABLE_SURFACE_H + 1.5)).abs() < 0.03);
        assert!(result.energy_j > 0.0);
        let energy = table_entry_energy(entry, 1.0).unwrap();
        assert_eq!(energy, result.energy_j as f32);
    }

    #[test]
    fn bad_timing_is_refused() {
        let mut spec = ManeuverSpec::new(Medium::Air, [0.0; 3], [1.0, 0.0, 0.0]);
        spec.timing.settling_hold_s = -1.0;
        assert!(matches!(fly(&spec), Err(ManeuverError::OutOfLimits(_))));
    }
}
