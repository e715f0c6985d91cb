//! The simulator's own measurements of a cave mission, tick by tick: path length, medium
//! changes, energy, the trace, collisions, the battery and the time limit.

use super::{
    COLLISION_DEPTH_M, MISSION_TIME_LIMIT_S, MissionOptions, MissionResult, MissionSample,
    PROGRESS_EVERY, TRACE_EVERY,
};
use firmware::outcome::Outcome;

/// What the firmware reports of itself at a tick, for the trace and the progress line.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FirmwareSample {
    pub(crate) estimate: [f64; 3],
    pub(crate) setpoint: [f64; 3],
    pub(crate) replans: u32,
}

/// The simulator's own measurements of a mission, tick by tick.
pub(crate) struct Recorder {
    t0: f64,
    e0: f64,
    pub(crate) trace: Vec<MissionSample>,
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
    pub(crate) fn new(hardware: &crate::sim::SimulatedHardware, options: &MissionOptions) -> Self {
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
    pub(crate) fn after_tick(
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
    pub(crate) fn result(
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
