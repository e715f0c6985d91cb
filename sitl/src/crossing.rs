//! Surface crossings: from 2 m above the water to 2 m below and back up (issue 2).
//!
//! Reports, per crossing, the largest height error (true h minus the firmware's setpoint)
//! and attitude excursion, and the largest change of each environmental force between two
//! consecutive physics steps: with the continuous transition zone no force jumps.

use crate::linked::{LinkOptions, LinkedSimulation};
use crate::maneuver::{ALIGNMENT_TIME, PRE_MOVE_HOVER, TraceSample, sample, tilt_deg};
use crate::physics::{ForceBreakdown, PhysicsConfig, RigidBodyState};
use crate::sensors::SensorConfig;
use crate::sim::{FirmwareView, Pilot, SimConfig, SimError, Simulation};
use firmware::params::FlightParams;
use nalgebra::Vector3;
use shared::Medium;
use shared::rotor::RotorConstants;

/// Height of the start above the surface and of the dive below it, m.
pub const CROSSING_DEPTH: f64 = 2.0;
/// Time allowed for each leg beyond its trajectory, s.
pub const LEG_TIMEOUT: f64 = 20.0;
/// Hold at each end before the next leg, s.
pub const END_HOLD: f64 = 3.0;

/// Figures of one crossing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegReport {
    /// `"down"` (air to water) or `"up"`.
    pub direction: &'static str,
    /// Largest |h - h_setpoint| during the leg, m.
    pub max_height_error_m: f64,
    /// Largest tilt during the leg, deg.
    pub max_tilt_deg: f64,
    /// Largest horizontal drift from the vertical line, m.
    pub max_horizontal_error_m: f64,
    /// Largest change of buoyancy between consecutive physics steps, N.
    pub max_buoyancy_step_n: f64,
    /// Largest change of body drag between consecutive physics steps, N.
    pub max_drag_step_n: f64,
    /// Largest change of total rotor thrust between consecutive physics steps, N.
    pub max_thrust_step_n: f64,
    /// Whether the vehicle ended the leg within 5 cm of its target and in hold.
    pub reached: bool,
    /// Leg duration, s.
    pub duration_s: f64,
    /// Electrical energy of the leg, J.
    pub energy_j: f64,
}

/// Result of a crossing run.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossingReport {
    /// Down then up.
    pub legs: [LegReport; 2],
    /// Whether any state was non-finite.
    pub non_finite: bool,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Trace for plots (every 10 ms).
    pub trace: Vec<TraceSample>,
}

/// The world of a crossing: the surface at h = 0, the vehicle hovering 2 m above it.
fn setup(sensors: SensorConfig, seed: u64, params: FlightParams) -> (SimConfig, RigidBodyState) {
    let physics = PhysicsConfig::with_surface(0.0);
    let config = SimConfig {
        physics,
        sensors,
        seed,
        params,
    };
    let initial = RigidBodyState {
        position: Vector3::from(START),
        rotor_speeds: [RotorConstants::hover_speed(Medium::Air); 4],
        ..RigidBodyState::default()
    };
    (config, initial)
}

/// Where a crossing starts and ends: 2 m above the surface.
const START: [f64; 3] = [0.0, 0.0, -CROSSING_DEPTH];

/// Flies down through the surface at h = 0 and back up, the firmware called directly.
pub fn fly_crossing(
    sensors: SensorConfig,
    seed: u64,
    params: FlightParams,
) -> Result<CrossingReport, SimError> {
    let (config, initial) = setup(sensors, seed, params);
    let mut sim = Simulation::new(&config, initial)?;
    cross(&mut sim)
}

/// The same crossing with the firmware behind a MAVLink link.
pub fn fly_crossing_linked(
    sensors: SensorConfig,
    seed: u64,
    params: FlightParams,
    options: &LinkOptions,
) -> Result<CrossingReport, SimError> {
    let (config, initial) = setup(sensors, seed, params);
    let mut sim = LinkedSimulation::open(&config, initial, options)?;
    let report = cross(&mut sim)?;
    sim.finish()?;
    Ok(report)
}

/// The crossing with the faults of `plan` (realised from `seed`), the firmware called
/// directly (`link` `None`) or behind a MAVLink link; link faults need a link.
pub fn fly_crossing_with_faults(
    sensors: SensorConfig,
    seed: u64,
    params: FlightParams,
    link: Option<&LinkOptions>,
    plan: &crate::faults::FaultPlan,
) -> Result<CrossingReport, SimError> {
    let (config, initial) = setup(sensors, seed, params);
    match link {
        Some(options) => {
            let (mut sim, _) = LinkedSimulation::open_with_faults(&config, initial, options, plan)?;
            let report = cross(&mut sim)?;
            sim.finish()?;
            Ok(report)
        }
        None if plan.has(crate::faults::FaultLayer::Link) => Err(SimError::Link(
            "link faults need a MAVLink link, not direct".into(),
        )),
        None => {
            let mut sim = Simulation::new(&config, initial)?;
            sim.hardware.inject_faults(plan, seed);
            cross(&mut sim)
        }
    }
}

fn cross<P: Pilot>(sim: &mut P) -> Result<CrossingReport, SimError> {
    let wall = std::time::Instant::now();
    let hz = 1e6 / sim.hardware().step_us() as f64;
    for _ in 0..(ALIGNMENT_TIME * hz) as u32 {
        sim.advance_clamped()?;
    }
    sim.arm()?;
    for _ in 0..(PRE_MOVE_HOVER * hz) as u32 {
        sim.advance()?;
    }
    let mut trace = Vec::new();
    let t0 = sim.time();
    let mut non_finite = false;
    let mut legs = Vec::new();
    for (direction, target) in [("down", [0.0, 0.0, CROSSING_DEPTH]), ("up", START)] {
        let (report, finite) = fly_leg(sim, direction, target, &mut trace, t0)?;
        legs.push(report);
        if !finite {
            non_finite = true;
            break;
        }
    }
    let down = legs.first().copied();
    let up = legs.get(1).copied().or(down);
    let (Some(down), Some(up)) = (down, up) else {
        return Err(SimError::Refused("no crossing flown".to_string()));
    };
    let sim_time_s = sim.time();
    Ok(CrossingReport {
        legs: [down, up],
        non_finite,
        sim_time_s,
        real_time_factor: sim_time_s / wall.elapsed().as_secs_f64().max(1e-9),
        trace,
    })
}

impl LegReport {
    /// A leg `direction` not flown yet.
    fn new(direction: &'static str) -> Self {
        LegReport {
            direction,
            max_height_error_m: 0.0,
            max_tilt_deg: 0.0,
            max_horizontal_error_m: 0.0,
            max_buoyancy_step_n: 0.0,
            max_drag_step_n: 0.0,
            max_thrust_step_n: 0.0,
            reached: false,
            duration_s: 0.0,
            energy_j: 0.0,
        }
    }

    /// Books one tick: the state, the forces and those of the tick before, the firmware's view.
    fn observe(
        &mut self,
        state: &RigidBodyState,
        forces: &ForceBreakdown,
        previous: &ForceBreakdown,
        view: &FirmwareView,
    ) {
        if let Some([setpoint, _, _]) = view.setpoint {
            self.max_height_error_m = self
                .max_height_error_m
                .max((state.position.z - setpoint[2]).abs());
        }
        self.max_tilt_deg = self.max_tilt_deg.max(tilt_deg(state));
        self.max_horizontal_error_m = self.max_horizontal_error_m.max(state.position.xy().norm());
        self.max_buoyancy_step_n = self
            .max_buoyancy_step_n
            .max((forces.buoyancy - previous.buoyancy).norm());
        self.max_drag_step_n = self
            .max_drag_step_n
            .max((forces.drag - previous.drag).norm());
        self.max_thrust_step_n = self
            .max_thrust_step_n
            .max((forces.thrust - previous.thrust).norm());
    }
}

/// Flies one leg to `target` until the vehicle holds there for [`END_HOLD`] or the leg times
/// out, tracing every 10 ticks from `t0`; the leg's report, and whether the state stayed
/// finite.
fn fly_leg<P: Pilot>(
    sim: &mut P,
    direction: &'static str,
    target: [f64; 3],
    trace: &mut Vec<TraceSample>,
    t0: f64,
) -> Result<(LegReport, bool), SimError> {
    let hz = 1e6 / sim.hardware().step_us() as f64;
    sim.fly_to(target)?;
    let leg_start = sim.time();
    let energy_start = sim.hardware().energy.energy();
    let mut report = LegReport::new(direction);
    let mut previous = *sim.hardware().physics.forces();
    let mut hold_since: Option<f64> = None;
    let mut finite = true;
    let limit = ((2.0 * CROSSING_DEPTH + LEG_TIMEOUT) * hz) as u64;
    for tick in 0..limit {
        sim.advance()?;
        let state = *sim.hardware().physics.state();
        let forces = *sim.hardware().physics.forces();
        if !state
            .position
            .iter()
            .chain(state.velocity.iter())
            .all(|c| c.is_finite())
        {
            finite = false;
            break;
        }
        let view = sim.view();
        report.observe(&state, &forces, &previous, &view);
        previous = forces;
        if tick % 10 == 0 {
            trace.push(sample(sim, sim.time() - t0, 0.0));
        }
        let close = (state.position - Vector3::from(target)).norm() < 0.05;
        match (view.holding && close, hold_since) {
            (true, None) => hold_since = Some(sim.time()),
            (false, _) => hold_since = None,
            _ => {}
        }
        if hold_since.is_some_and(|since| sim.time() - since >= END_HOLD) {
            report.reached = true;
            break;
        }
    }
    report.duration_s = sim.time() - leg_start;
    report.energy_j = sim.hardware().energy.energy() - energy_start;
    Ok((report, finite))
}
