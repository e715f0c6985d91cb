//! The flight stack: estimator, navigation, position and attitude loops and the mixer,
//! scheduled from one tick counter. This module only moves data between the pure
//! algorithms; it owns no physics and does no IO (paper Fig. 2a, the layered controller).

use crate::control::attitude::attitude_control;
use crate::control::disturbance::StepObserver;
use crate::control::mixer::{Mixer, MixerOutput};
use crate::control::position::{
    AttitudeTarget, Formulation, PositionController, PositionSetpoint, ThrustLimits,
};
use crate::estimator::{Estimator, EstimatorConfig, EstimatorState, NavigationEstimate};
use crate::failsafe::{
    ACCELERATION_REFERENCE_AGE_US, Failsafe, FailsafeMonitor, FailsafeSet, MonitorInputs,
    OdometryUse, Reaction, estimate_sound,
};
use crate::hal::{ActuatorFrame, MotorOutputs, SensorBus, SensorFrame};
use crate::imu_model::ModelImu;
use crate::math::{Quat, Vec3, rotate, vec3};
use crate::params::{FlightParams, MediumGains, RotorLimits, VehicleModel};
use crate::scheduler::{DueLoops, LoopRates, RateError, Scheduler};
use crate::trajectory::{KinematicState, Trajectory};
use shared::Medium;

mod hash;
pub use hash::flight_parameter_hash;

mod sensor_loss;
mod step_rejection;
pub use sensor_loss::IMU_MODEL_AFTER_US;

mod dead_reckoning;
pub use dead_reckoning::{AIR_STOP_DESCENT_MPS, AIR_STOP_DESCENT_RANGE_M, STOP_SIGMA_M};

/// Depth above which the pressure sensor declares the vehicle in water, m.
pub const WATER_ENTRY_DEPTH: f32 = 0.03;
/// Depth below which the pressure sensor declares the vehicle back in air, m.
pub const WATER_EXIT_DEPTH: f32 = 0.01;

/// Largest |coordinate| of a goal in the local frame, m (x, y and h alike): the range of
/// goals the stack flies to and the mission protocol stores (docs/reliability.md, "Bounds").
/// A cave mission spans tens of metres and one battery lasts well under 2 km of flight
/// (1.2 MJ at the hover power); beyond 1 km a goal is an error, not a destination.
pub const MAX_GOAL_COORDINATE_M: f32 = 1000.0;

/// Age of the oldest position measurement beyond which the position integral stops learning,
/// s (five odometry periods): an error against a dead-reckoned estimate is the estimate's
/// drift, and learning it leaves a push that outlasts the loss (`flight/dead_reckoning.rs`).
pub const INTEGRAL_MEASUREMENT_AGE_S: f32 = 0.1;

/// Vertical setpoint speed above which a surface crossing is under way, m/s.
pub const CROSSING_SPEED_MIN: f32 = 0.05;

/// Static configuration of the stack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightConfig {
    /// Loop rates.
    pub rates: LoopRates,
    /// Estimator tuning.
    pub estimator: EstimatorConfig,
    /// h of the water surface, m (from the mission's map; far away in open air or water).
    pub water_level: f32,
    /// Whether the trajectory generator applies the paper's pre-filter.
    pub prefilter: bool,
}

impl Default for FlightConfig {
    fn default() -> Self {
        FlightConfig {
            rates: LoopRates::default(),
            estimator: EstimatorConfig::default(),
            water_level: 1.0e3,
            prefilter: true,
        }
    }
}

/// What the vehicle is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    /// Rotors stopped.
    Disarmed,
    /// Holding a position.
    Hold,
    /// Following a trajectory.
    Trajectory,
}

/// A command the stack refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandError {
    /// The estimator has no valid state yet.
    EstimatorNotReady,
    /// The vehicle must be armed first.
    NotArmed,
    /// A coordinate was not finite.
    InvalidTarget,
    /// The trajectory generator could not join the nodes.
    TrajectoryFailed,
    /// A failsafe holds the vehicle (`crate::failsafe`): no new leg until it clears.
    FailsafeHold,
}

impl core::fmt::Display for CommandError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl CommandError {
    /// Every refusal.
    pub const ALL: [CommandError; 5] = [
        CommandError::EstimatorNotReady,
        CommandError::NotArmed,
        CommandError::InvalidTarget,
        CommandError::TrajectoryFailed,
        CommandError::FailsafeHold,
    ];

    /// The refusal's name, as mission outcomes print it (`crate::outcome`).
    pub fn name(self) -> &'static str {
        match self {
            CommandError::EstimatorNotReady => "estimator not ready",
            CommandError::NotArmed => "not armed",
            CommandError::InvalidTarget => "invalid target",
            CommandError::TrajectoryFailed => "trajectory failed",
            CommandError::FailsafeHold => "failsafe hold",
        }
    }
}

/// Everything a log or a telemetry stream wants from one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightStatus {
    /// Flight mode.
    pub mode: FlightMode,
    /// Medium from the depth sensor.
    pub medium: Medium,
    /// Submerged fraction of the hull, from the estimate.
    pub body_water_fraction: f32,
    /// Estimated state.
    pub estimate: NavigationEstimate,
    /// Current position setpoint.
    pub setpoint: PositionSetpoint,
    /// Current attitude target.
    pub attitude_target: AttitudeTarget,
    /// Last mixer result.
    pub mixer: MixerOutput,
    /// Electrical energy consumed according to the power monitor, J.
    pub energy_consumed: f32,
    /// Stack time, s.
    pub time: f64,
    /// True once the current trajectory has reached its end.
    pub trajectory_complete: bool,
    /// Active failsafes.
    pub failsafe: FailsafeSet,
}

/// The flight software of the AQWUA.
#[derive(Debug, Clone)]
pub struct FlightStack {
    model: VehicleModel,
    params: FlightParams,
    config: FlightConfig,
    scheduler: Scheduler,
    /// The loops due on the last tick stepped.
    due: DueLoops,
    estimator: Estimator,
    position_controller: PositionController,
    mixer: Mixer,
    mode: FlightMode,
    medium: Medium,
    body_water_fraction: f32,
    rotor_limits: [RotorLimits; 4],
    hold_position: Vec3,
    trajectory: Option<(Trajectory, f64)>,
    trajectory_complete: bool,
    /// Whether the trajectory being flown crosses the water surface (its start, node or goal
    /// on different sides): the position integral does not learn on such a leg.
    crossing_leg: bool,
    setpoint: PositionSetpoint,
    attitude_target: AttitudeTarget,
    mixer_output: MixerOutput,
    last_odometry_us: Option<u64>,
    last_battery_us: Option<u64>,
    energy_consumed: f32,
    failsafe: FailsafeMonitor,
    failsafe_hold: bool,
    imu_model: ModelImu,
    step_observer: StepObserver,
    /// A rotor's constants in air and under water (computed once: they need `f64`).
    medium_rotors: [RotorLimits; 2],
}

impl FlightStack {
    /// A disarmed stack.
    pub fn new(config: FlightConfig, params: FlightParams) -> Result<Self, RateError> {
        let model = VehicleModel::aqwua();
        let scheduler = Scheduler::new(config.rates)?;
        let air = RotorLimits::for_water_fraction(0.0);
        let hover = model.mass * model.gravity;
        Ok(FlightStack {
            model,
            params,
            config,
            scheduler,
            due: DueLoops::default(),
            estimator: Estimator::new(config.estimator),
            position_controller: PositionController::new(model, params.force_rate_filter),
            mixer: Mixer::new(&model),
            mode: FlightMode::Disarmed,
            medium: Medium::Air,
            body_water_fraction: 0.0,
            rotor_limits: [air; 4],
            hold_position: Vec3::zeros(),
            trajectory: None,
            trajectory_complete: false,
            crossing_leg: false,
            setpoint: PositionSetpoint::default(),
            attitude_target: AttitudeTarget {
                attitude: Quat::identity(),
                body_rates: Vec3::zeros(),
                thrust: 0.0,
                force: Vec3::new(0.0, 0.0, -hover),
            },
            mixer_output: MixerOutput {
                rotor_speed: [0.0; 4],
                rotor_thrust: [0.0; 4],
                roll_pitch_scale: 1.0,
                yaw_scale: 1.0,
                rejected_input: false,
            },
            last_odometry_us: None,
            last_battery_us: None,
            energy_consumed: 0.0,
            failsafe: FailsafeMonitor::new(),
            failsafe_hold: false,
            imu_model: ModelImu::new(),
            step_observer: StepObserver::new(),
            medium_rotors: [air, RotorLimits::for_water_fraction(1.0)],
        })
    }

    /// The vehicle model the controllers use.
    pub fn model(&self) -> &VehicleModel {
        &self.model
    }

    /// Tunable parameters.
    pub fn params(&self) -> &FlightParams {
        &self.params
    }

    /// Mutable access to the tunable parameters (the parameter protocol writes here).
    pub fn params_mut(&mut self) -> &mut FlightParams {
        &mut self.params
    }

    /// The failsafe monitor.
    pub fn failsafe(&self) -> &FailsafeMonitor {
        &self.failsafe
    }

    /// The failsafe monitor, for the conditions the mission and link layers report.
    pub fn failsafe_mut(&mut self) -> &mut FailsafeMonitor {
        &mut self.failsafe
    }

    /// True while a failsafe holds the vehicle.
    pub fn failsafe_holding(&self) -> bool {
        self.failsafe_hold
    }

    /// Static configuration.
    pub fn config(&self) -> &FlightConfig {
        &self.config
    }

    /// The estimator's filtered Mahony direction error (`Estimator::direction_error`), for
    /// logs and the threshold's measurement.
    pub fn imu_direction_error(&self) -> f32 {
        self.estimator.direction_error()
    }

    /// Stack time, s.
    pub fn time(&self) -> f64 {
        self.scheduler.tick() as f64 / f64::from(self.config.rates.base_hz)
    }

    /// Arms and holds the current estimated position.
    pub fn arm(&mut self) -> Result<(), CommandError> {
        if !self.armable() {
            return Err(CommandError::EstimatorNotReady);
        }
        if self.mode == FlightMode::Disarmed {
            self.hold_position = self.estimator.estimate().position;
            self.setpoint = PositionSetpoint {
                position: self.hold_position,
                ..Default::default()
            };
            self.position_controller.reset();
            self.step_observer.reset();
            self.mode = FlightMode::Hold;
            self.failsafe.set_stale_check(true);
        }
        Ok(())
    }

    /// Stops the rotors.
    pub fn disarm(&mut self) {
        self.failsafe.set_stale_check(false);
        self.mode = FlightMode::Disarmed;
        self.trajectory = None;
    }

    /// Holds position `target` (m), replacing any trajectory.
    pub fn hold(&mut self, target: [f32; 3]) -> Result<(), CommandError> {
        let target = vec3(target);
        if !target.iter().all(|c| c.is_finite()) {
            return Err(CommandError::InvalidTarget);
        }
        if self.mode == FlightMode::Disarmed {
            return Err(CommandError::NotArmed);
        }
        self.hold_position = target;
        self.trajectory = None;
        self.mode = FlightMode::Hold;
        Ok(())
    }

    /// A stop-stop maneuver from the current hold position at rest to `target` (paper Section
    /// II-E): the 3-node generator through the start, the midpoint and the target, which ends
    /// at rest.
    pub fn fly_to(&mut self, target: [f32; 3]) -> Result<(), CommandError> {
        let goal = vec3(target);
        if !goal
            .iter()
            .all(|c| c.is_finite() && c.abs() <= MAX_GOAL_COORDINATE_M)
        {
            return Err(CommandError::InvalidTarget);
        }
        if self.mode == FlightMode::Disarmed {
            return Err(CommandError::NotArmed);
        }
        if self.failsafe_hold {
            return Err(CommandError::FailsafeHold);
        }
        let start = self.hold_position;
        let mid = (start + goal) * 0.5;
        let state = KinematicState {
            position: to_f64(&start),
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
        };
        let (cruise, max_acceleration) = self.leg_limits(&start, &goal);
        let trajectory = Trajectory::through_nodes_limited(
            &state,
            to_f64(&mid),
            to_f64(&goal),
            cruise,
            max_acceleration,
            self.config.prefilter,
        )
        .map_err(|_| CommandError::TrajectoryFailed)?;
        self.trajectory = Some((trajectory, self.time()));
        self.trajectory_complete = false;
        self.crossing_leg = self.crosses_surface(&[start, goal]);
        self.hold_position = goal;
        self.mode = FlightMode::Trajectory;
        Ok(())
    }

    /// The receding-horizon step of paper Section III-D: a trajectory from the current
    /// setpoint state (position, velocity and acceleration of the trajectory being flown, or
    /// rest at the hold position) through `n1` to rest at `n2`. Returns the time until `n1`,
    /// s, where the caller hands over the next nodes.
    pub fn follow(&mut self, n1: [f32; 3], n2: [f32; 3]) -> Result<f64, CommandError> {
        let (n1, n2) = (vec3(n1), vec3(n2));
        if !(n1.iter().chain(n2.iter()).all(|c| c.is_finite())) {
            return Err(CommandError::InvalidTarget);
        }
        if self.mode == FlightMode::Disarmed {
            return Err(CommandError::NotArmed);
        }
        if self.failsafe_hold {
            return Err(CommandError::FailsafeHold);
        }
        let now = self.time();
        let state = match &self.trajectory {
            Some((trajectory, start)) => {
                let t = now - start;
                let s = trajectory.sample(t);
                if trajectory.settled_at(t) {
                    // A stop (n1 = n2) ends with a zero-length segment whose acceleration
                    // transient would start the next, possibly long, trajectory with metres
                    // of excursion; the setpoint is at its node and at rest.
                    KinematicState::at_rest(trajectory.goal())
                } else {
                    KinematicState {
                        position: s.position,
                        velocity: s.velocity,
                        acceleration: s.acceleration,
                    }
                }
            }
            None => KinematicState::at_rest(to_f64(&self.hold_position)),
        };
        let from = from_f64(state.position);
        let (cruise, max_acceleration) = self.leg_limits(&from, &n1);
        let trajectory = Trajectory::through_nodes_limited(
            &state,
            to_f64(&n1),
            to_f64(&n2),
            cruise,
            max_acceleration,
            self.config.prefilter,
        )
        .map_err(|_| CommandError::TrajectoryFailed)?;
        let node_time = trajectory.node_time();
        self.trajectory = Some((trajectory, now));
        self.trajectory_complete = false;
        self.crossing_leg = self.crosses_surface(&[from, n1, n2]);
        self.hold_position = n2;
        self.mode = FlightMode::Trajectory;
        Ok(node_time)
    }

    /// Whether `points` lie on both sides of (or on) the water surface.
    fn crosses_surface(&self, points: &[Vec3]) -> bool {
        let level = self.config.water_level;
        let below = points.iter().filter(|p| p.z > level).count();
        below != 0 && below != points.len()
    }

    /// Cruise speed and acceleration limit of a leg from `from` to `to`: those of the medium
    /// the vehicle is in, or the slower of the two media's when the leg crosses the surface.
    fn leg_limits(&self, from: &Vec3, to: &Vec3) -> (f64, f64) {
        let level = self.config.water_level;
        let (air, water) = (&self.params.air, &self.params.water);
        if (from.z - level) * (to.z - level) <= 0.0 {
            (
                f64::from(air.cruise_speed.min(water.cruise_speed)),
                f64::from(air.max_acceleration.min(water.max_acceleration)),
            )
        } else {
            let gains = self.current_gains();
            (
                f64::from(gains.cruise_speed),
                f64::from(gains.max_acceleration),
            )
        }
    }

    /// The trajectory being flown, if any.
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.trajectory.as_ref().map(|(t, _)| t)
    }

    /// The loops that were due on the last tick stepped (its `planning`: the planning tick).
    pub fn due(&self) -> DueLoops {
        self.due
    }

    /// What the vehicle is doing.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// True once the current trajectory has ended (holding at its goal).
    pub fn trajectory_complete(&self) -> bool {
        self.trajectory_complete
    }

    /// Which medium the vehicle is in.
    pub fn medium(&self) -> Medium {
        self.medium
    }

    /// True when [`Self::arm`] would be accepted: the pre-arm check (the estimator runs).
    pub fn armable(&self) -> bool {
        self.estimator.state() == EstimatorState::Running
    }

    /// Status for logs and telemetry.
    pub fn status(&self) -> FlightStatus {
        FlightStatus {
            mode: self.mode,
            medium: self.medium,
            body_water_fraction: self.body_water_fraction,
            estimate: self.estimator.estimate(),
            setpoint: self.setpoint,
            attitude_target: self.attitude_target,
            mixer: self.mixer_output,
            energy_consumed: self.energy_consumed,
            time: self.time(),
            trajectory_complete: self.trajectory_complete,
            failsafe: self.failsafe.active(),
        }
    }

    fn current_gains(&self) -> MediumGains {
        MediumGains::blend(
            &self.params.air,
            &self.params.water,
            self.body_water_fraction,
        )
    }

    /// One base tick on a board or in the simulator: read the sensors, step, drive the motors.
    pub fn run_tick<H: SensorBus + MotorOutputs>(&mut self, hardware: &mut H) {
        let frame = hardware.read();
        let command = self.step(&frame);
        hardware.write(&command);
    }

    /// One base tick: consume the sensor frame, run the loops that are due, command rotors.
    pub fn step(&mut self, frame: &SensorFrame) -> ActuatorFrame {
        let due = self.scheduler.advance();
        self.due = due;
        let dt = self.scheduler.base_period();
        let frame = self.failsafe.screen(frame);
        let medium = self.medium;
        self.fuse_sensors(&frame, dt);
        if self.medium != medium {
            self.position_controller.reset_integral();
            self.step_observer.reset();
            self.imu_model.forget_moment_bias();
        }
        self.update_medium();
        self.monitor_failsafes();

        if self.mode == FlightMode::Disarmed {
            return ActuatorFrame {
                rotor_speed: [0.0; 4],
                armed: false,
            };
        }
        let estimate = self.estimator.estimate();
        let gains = self.current_gains();
        if due.navigation {
            self.navigate();
        }
        if due.position {
            self.update_position(&estimate, &gains);
        }
        if due.attitude {
            // Without the IMU and without its model (`crate::imu_model`) the attitude and
            // rate estimates are frozen: feedback on them would hold a constant moment and
            // spin the vehicle up. Command the collective alone then.
            let frozen = self.imu_silent() && !self.imu_model.running();
            let moments = if frozen {
                Vec3::zeros()
            } else {
                attitude_control(
                    &self.attitude_target.attitude,
                    &self.attitude_target.body_rates,
                    &estimate.attitude,
                    &estimate.body_rates,
                    &gains.attitude,
                )
            };

            self.rotor_limits = self.estimated_rotor_limits(&estimate);
            self.mixer_output = self.mixer.mix(
                [self.attitude_target.thrust, moments.x, moments.y, moments.z],
                &self.rotor_limits,
            );
        }
        ActuatorFrame {
            rotor_speed: self.mixer_output.rotor_speed,
            armed: true,
        }
    }

    /// The position loop (paper Section II-B/C): the setpoint from the trajectory or the hold,
    /// the medium's formulation and thrust limits, then the controller.
    fn update_position(&mut self, estimate: &NavigationEstimate, gains: &MediumGains) {
        self.setpoint = self.position_setpoint();
        let open = self.dead_reckoning_open_axes();
        let (setpoint, estimate) = self.stopped_view(open, &self.setpoint, estimate);
        let f = self.body_water_fraction;
        let formulation = if f > 0.0 {
            Formulation::Water {
                buoyancy_factor: Medium::blended_buoyancy_factor(f64::from(f)) as f32,
                density: Medium::blended_density(f64::from(f)) as f32,
            }
        } else {
            Formulation::Air
        };
        // The integral learns only in one medium, on a leg that stays there, with the attitude
        // and the position measured: across the surface the model changes faster than it can
        // follow (and the exit's transient would wind it up), without the IMU the thrust
        // direction is open loop, and against a dead-reckoned position it would learn the
        // estimate's drift (docs/model.md, "Position loop").
        let imu_lost = self.failsafe.active().contains(Failsafe::ImuLost);
        let measured = self.estimator.unmeasured_for() <= INTEGRAL_MEASUREMENT_AGE_S;
        let crossing = self.crossing_leg && self.trajectory.is_some();
        let learning = (f == 0.0 || f >= 1.0) && !imu_lost && !crossing && measured;
        self.position_controller.set_integrating(learning);
        self.absorb_buoyancy_steps(!imu_lost && measured, crossing, &gains.position);
        let max_total: f32 = self.rotor_limits.iter().map(RotorLimits::max_thrust).sum();
        let limits = ThrustLimits {
            max_tilt: gains.max_tilt,
            min_lift: 0.1
                * Medium::blended_buoyancy_factor(f64::from(f)) as f32
                * self.model.mass
                * self.model.gravity,
            max_thrust: max_total,
            max_body_rate: self.params.max_body_rate,
        };
        self.attitude_target = self.position_controller.update(
            &setpoint,
            &estimate.position,
            &estimate.velocity,
            &estimate.attitude,
            &gains.position,
            formulation,
            &limits,
            self.scheduler.position_period(),
        );
    }

    /// Fuses a frame the failsafe monitor has screened (implausible samples removed).
    fn fuse_sensors(&mut self, frame: &SensorFrame, dt: f32) {
        let imu = self.imu_or_model(frame.imu.as_ref(), dt);
        if let Some(imu) = &imu {
            let reference_fresh = self
                .last_odometry_us
                .is_some_and(|t| frame.time_us.saturating_sub(t) <= ACCELERATION_REFERENCE_AGE_US);
            self.estimator
                .set_accelerometer_reference(self.accelerometer_reference(reference_fresh));
            self.estimator.predict(imu, dt, self.model.gravity);
        }
        if let Some(odometry) = &frame.odometry {
            let estimate = self.estimator.estimate();
            let running = self.estimator.position_sigma().is_some();
            match self
                .failsafe
                .gate_odometry(odometry, running.then_some(&estimate))
            {
                OdometryUse::Fuse => {
                    let since = self
                        .last_odometry_us
                        .map_or(0.0, |t| frame.time_us.saturating_sub(t) as f32 * 1e-6);
                    self.estimator.fuse_odometry(odometry, since);
                    self.last_odometry_us = Some(frame.time_us);
                }
                OdometryUse::Reset => {
                    self.estimator.reset_translation(odometry);
                    self.last_odometry_us = Some(frame.time_us);
                }
                OdometryUse::Reject => {}
            }
        }
        if let Some(depth) = frame.depth {
            self.estimator.fuse_depth(depth, self.config.water_level);
            if depth.is_finite() {
                if depth > WATER_ENTRY_DEPTH {
                    self.medium = Medium::Water;
                } else if depth < WATER_EXIT_DEPTH {
                    self.medium = Medium::Air;
                }
            }
        }
        if let Some(battery) = &frame.battery {
            if let Some(last) = self.last_battery_us {
                let power = battery.voltage * battery.current;
                let since = frame.time_us.saturating_sub(last) as f32 * 1e-6;
                if power.is_finite() && power >= 0.0 {
                    self.energy_consumed += power * since;
                }
            }
            self.last_battery_us = Some(frame.time_us);
        }
    }

    /// Evaluates the failsafes after fusion. A numerically unsound estimate restarts the
    /// estimator; on entering `ImuLost` or `EstimatorDiverged` the estimator gets back its gyro
    /// bias from before the fault (`Estimator::restore_good_bias`), and its bias snapshots
    /// rotate only while neither is active; a failsafe asking for a hold (`ImuInconsistent`
    /// among them) replaces the trajectory with a hold where the vehicle is estimated to be
    /// (hover in air, depth hold in water) until it clears.
    fn monitor_failsafes(&mut self) {
        let previous = self.failsafe.active();
        let sigma = self.estimator.position_sigma();
        let estimate = self.estimator.estimate();
        let active = self.failsafe.update(&MonitorInputs {
            medium: self.medium,
            estimate: &estimate,
            position_sigma_m: sigma,
            energy_consumed_j: self.energy_consumed,
            imu_inconsistent: self.estimator.gyro_inconsistent(),
            params: &self.params.failsafe,
        });
        if !estimate_sound(&estimate, None) {
            self.estimator = Estimator::new(self.config.estimator);
        }
        let untrusted = |set: FailsafeSet| {
            set.contains(Failsafe::ImuLost) || set.contains(Failsafe::EstimatorDiverged)
        };
        if untrusted(active.entered_since(previous)) {
            self.estimator.restore_good_bias();
        }
        self.estimator.set_bias_trusted(!untrusted(active));
        let hold = active.reaction(&self.params.failsafe) == Reaction::Hold;
        if hold && !self.failsafe_hold && self.mode != FlightMode::Disarmed {
            let here = estimate.position;
            if here.iter().all(|c| c.is_finite()) {
                self.hold_position = here;
            }
            self.trajectory = None;
            self.mode = FlightMode::Hold;
            self.setpoint = PositionSetpoint {
                position: self.hold_position,
                ..Default::default()
            };
        }
        self.failsafe_hold = hold;
    }

    /// The hull's submerged fraction from the estimated depth (the shared transition model).
    fn update_medium(&mut self) {
        let h = self.estimator.estimate().position.z;
        let depth = f64::from(h - self.config.water_level);
        self.body_water_fraction = shared::transition::body_fraction(depth) as f32;
    }

    /// Each rotor's constants from its estimated hub depth, predicted one motor time constant
    /// ahead so the commanded speed leads the rotor's lag through the surface, and shifted one
    /// transition height in the direction of travel: a descending rotor is treated as wet a
    /// little early (low thrust, the vehicle sinks through since `b < 1`), an ascending one as
    /// dry a little early (it pushes out). Without the shift the vehicle hangs at the surface,
    /// where thrust changes 800-fold over a few centimetres.
    fn estimated_rotor_limits(&self, estimate: &NavigationEstimate) -> [RotorLimits; 4] {
        let mut limits = self.rotor_limits;
        let lead = shared::vehicle::MOTOR_TIME_CONSTANT as f32;
        let vertical = self.setpoint.velocity.z;
        let shift = if vertical.abs() > CROSSING_SPEED_MIN {
            vertical.signum() * shared::vehicle::ROTOR_TRANSITION_HEIGHT as f32
        } else {
            0.0
        };
        for (limit, pos) in limits.iter_mut().zip(self.model.rotor_positions) {
            let hub = rotate(
                &estimate.attitude,
                &Vec3::new(pos[0], pos[1], -self.model.rotor_plane_height),
            );
            let h = estimate.position.z + estimate.velocity.z * lead + shift + hub.z;
            let depth = f64::from(h - self.config.water_level);
            *limit =
                RotorLimits::for_water_fraction(shared::transition::rotor_fraction(depth) as f32);
        }
        limits
    }

    fn navigate(&mut self) {
        if let Some((trajectory, start)) = &self.trajectory
            && self.time() - start >= trajectory.duration()
        {
            self.trajectory_complete = true;
            self.mode = FlightMode::Hold;
            self.trajectory = None;
        }
    }

    fn position_setpoint(&self) -> PositionSetpoint {
        match &self.trajectory {
            Some((trajectory, start)) => {
                let s = trajectory.sample(self.time() - start);
                PositionSetpoint {
                    position: from_f64(s.position),
                    velocity: from_f64(s.velocity),
                    acceleration: from_f64(s.acceleration),
                    yaw: 0.0,
                }
            }
            None => PositionSetpoint {
                position: self.hold_position,
                ..Default::default()
            },
        }
    }
}

fn to_f64(v: &Vec3) -> [f64; 3] {
    [f64::from(v.x), f64::from(v.y), f64::from(v.z)]
}

fn from_f64(v: [f64; 3]) -> Vec3 {
    Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::energy::{EdgeCost, EdgeEnergy};

    #[test]
    fn parameter_hash_changes_with_any_gain_and_rate_but_not_the_water_level() {
        let params = FlightParams::default();
        let config = FlightConfig::default();
        let base = flight_parameter_hash(&params, &config);
        let mut tuned = params;
        tuned.water.attitude.kd[2] += 0.01;
        assert_ne!(flight_parameter_hash(&tuned, &config), base);
        let mut faster = config;
        faster.rates.position_hz = 500;
        assert_ne!(flight_parameter_hash(&params, &faster), base);
        let moved = FlightConfig {
            water_level: 3.0,
            ..config
        };
        assert_eq!(flight_parameter_hash(&params, &moved), base);
    }

    #[test]
    fn embedded_energy_tables_match_the_current_flight_parameters() {
        let m = EdgeEnergy::embedded(EdgeCost::Dynamic).unwrap();
        let key = flight_parameter_hash(&FlightParams::default(), &FlightConfig::default());
        assert!(
            m.pass_through().is_built_for(key),
            "rebuild with `cargo run --release -p tools -- energy-table --dynamic`"
        );
        assert!(
            m.stop_stop().is_built_for(key),
            "rebuild with `cargo run --release -p tools -- energy-table`"
        );
    }
}
