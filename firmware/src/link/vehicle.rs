//! The vehicle: a [`FlightProgram`] behind its MAVLink endpoint. This is what a board binary
//! (or the simulator, in process) runs; it only moves data between the program and the link.
//! The program is the flight stack alone ([`FlightStack`]: fly to each uploaded goal in turn)
//! or the cave-mission autopilot ([`CaveProgram`](super::CaveProgram)).
//!
//! - Commands: arm, disarm, start mission (fly to each uploaded goal in turn, or to the
//!   program's own goal when none is uploaded), return to start (fly to the position where
//!   the vehicle was armed). Each is answered with COMMAND_ACK from the program's decision
//!   (see [`Vehicle::execute`]).
//! - Telemetry, paced by the sensor time: HEARTBEAT at [`HEARTBEAT_HZ`] and on every flight
//!   state change; ATTITUDE_QUATERNION, LOCAL_POSITION_NED and POSITION_TARGET_LOCAL_NED
//!   (the position controller's setpoint) and ATTITUDE at [`STATE_HZ`]; SYS_STATUS (with
//!   `battery_remaining` from the energy drawn and `FS_BATT_ENERGY`, and the pre-arm-check
//!   bit), BATTERY_STATUS, EXTENDED_SYS_STATE, MISSION_CURRENT and (while the depth sensor
//!   is fresh) SCALED_PRESSURE at [`SYSTEM_HZ`];
//!   MISSION_ITEM_REACHED when a mission leg reaches its goal; AQWUA_PLANNER_STATUS at [`PLANNER_HZ`] when the
//!   program plans; STATUSTEXT on arming, disarming, mission start and completion, return to
//!   start, medium change and the program's own events.
//! - Failsafes (`crate::failsafe`, docs/reliability.md): STATUSTEXT on every entry (severity
//!   from [`telemetry::failsafe_severity`]) and exit (NOTICE); HEARTBEAT `system_status`
//!   CRITICAL or EMERGENCY while one is active and armed; SYS_STATUS clears the health bit of
//!   a sensor whose samples were rejected. A hold failsafe ends a mission or return (the state
//!   becomes Hold; the ground station restarts the mission once it clears), the energy reserve
//!   turns a mission into a return to start, and a lost ground station (no GCS HEARTBEAT for
//!   `FS_GCS_TIMEOUT`) does what `FS_GCS_ACTION` says (continue by default).
//! - HIL: every HIL_SENSOR steps the stack once and is answered by one
//!   HIL_ACTUATOR_CONTROLS with its time ([`hil`](super::hil)); a repeated HIL_SENSOR (the
//!   simulator retrying after a lost answer) is answered again without stepping.

use super::hil::{self, HilAdapter, HilStats};
use super::telemetry::{self, BatteryTelemetry, FlightState, SensorHealth, TelemetrySnapshot};
use super::{
    AUTOPILOT_COMPONENT_ID, CommandDecision, Endpoint, Inbound, LinkEvent, LinkStats,
    LocalWaypoint, PendingCommand, PlannerTelemetry, SecretKey, VEHICLE_SYSTEM_ID, VehicleCommand,
};
use crate::failsafe::{self, Failsafe, FailsafeSet, Reaction, Sensor};
use crate::flight::{CommandError, FlightMode, FlightStack};
use crate::hal::{ActuatorFrame, SensorFrame};
use crate::outcome::Outcome;
use core::fmt::Write as _;
use shared::Medium;
use shared::mavlink::aqwua::{
    MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA, MavFrame, MavSeverity, MavType, MissionState,
    POSITION_TARGET_LOCAL_NED_DATA, PositionTargetTypemask,
};

/// HEARTBEAT rate, Hz.
pub const HEARTBEAT_HZ: u64 = 1;
/// ATTITUDE_QUATERNION and LOCAL_POSITION_NED rate, Hz.
pub const STATE_HZ: u64 = 50;
/// SYS_STATUS and BATTERY_STATUS rate, Hz.
pub const SYSTEM_HZ: u64 = 2;
/// AQWUA_PLANNER_STATUS rate, Hz.
pub const PLANNER_HZ: u64 = 1;

/// How the leg a [`FlightProgram`] flies is going.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegProgress {
    /// Under way.
    Flying,
    /// At the leg's goal, holding.
    Reached,
    /// Over without reaching the goal, for the reason given (holding); its words
    /// (`Outcome`'s `Display`) are the STATUSTEXT that reports it.
    Ended(Outcome),
}

/// What flies behind the endpoint: one tick at a time, legs toward mission goals.
pub trait FlightProgram {
    /// The flight stack.
    fn stack(&self) -> &FlightStack;
    /// The flight stack, mutable (arming, parameters).
    fn stack_mut(&mut self) -> &mut FlightStack;
    /// One base tick; messages and events of the program go to `endpoint` (before the
    /// tick's answer).
    fn step(&mut self, frame: &SensorFrame, endpoint: &mut Endpoint) -> ActuatorFrame;
    /// A received message neither the endpoint's protocols nor the HIL adapter consumed.
    fn accept(&mut self, message: &Inbound);
    /// The goal flown when a mission starts with none uploaded.
    fn own_goal(&self) -> Option<[f32; 3]>;
    /// Starts a leg toward `goal`.
    fn begin_leg(&mut self, goal: [f32; 3]) -> Result<(), CommandError>;
    /// Flies back to `start`, the position where the vehicle was armed.
    fn return_to_start(&mut self, start: [f32; 3]) -> Result<(), CommandError>;
    /// How the current leg is going.
    fn leg(&self) -> LegProgress;
    /// Planner status for AQWUA_PLANNER_STATUS, if the program plans.
    fn planner(&self) -> Option<PlannerTelemetry>;
    /// Whether the program rides out a hold failsafe by itself: it holds while the failsafe
    /// lasts and flies on once it clears, so its mission goes on (a cave mission, with no
    /// ground station to restart it). Otherwise a hold failsafe ends the mission and the
    /// ground station restarts it.
    fn resumes_after_hold(&self) -> bool {
        false
    }
}

/// The flight stack alone: each leg is the stop-stop maneuver of [`FlightStack::fly_to`].
impl FlightProgram for FlightStack {
    fn stack(&self) -> &FlightStack {
        self
    }

    fn stack_mut(&mut self) -> &mut FlightStack {
        self
    }

    fn step(&mut self, frame: &SensorFrame, _endpoint: &mut Endpoint) -> ActuatorFrame {
        FlightStack::step(self, frame)
    }

    fn accept(&mut self, _message: &Inbound) {}

    fn own_goal(&self) -> Option<[f32; 3]> {
        None
    }

    fn begin_leg(&mut self, goal: [f32; 3]) -> Result<(), CommandError> {
        self.fly_to(goal)
    }

    fn return_to_start(&mut self, start: [f32; 3]) -> Result<(), CommandError> {
        self.fly_to(start)
    }

    fn leg(&self) -> LegProgress {
        let status = self.status();
        if status.trajectory_complete && status.mode == FlightMode::Hold {
            LegProgress::Reached
        } else {
            LegProgress::Flying
        }
    }

    fn planner(&self) -> Option<PlannerTelemetry> {
        None
    }
}
/// STATUSTEXT of a refused disarm in air (at most the 50 characters of STATUSTEXT).
pub const DISARM_REFUSED_IN_AIR: &str = "disarm refused: in air (force: param2 21196)";
/// STATUSTEXT of a refused disarm in water.
pub const DISARM_REFUSED_IN_WATER: &str = "disarm refused: in water (force: param2 21196)";

/// A sensor with no finite sample for this long is reported unhealthy, microseconds.
pub const SENSOR_TIMEOUT_US: u64 = 500_000;

/// A periodic stream due at multiples of its period in sensor time.
#[derive(Debug, Clone, Copy)]
struct Stream {
    period_us: u64,
    next_us: u64,
}

impl Stream {
    const fn new(rate_hz: u64) -> Self {
        Self {
            period_us: 1_000_000 / rate_hz,
            next_us: 0,
        }
    }

    /// True when due at `now_us`; schedules the next time (skipping missed periods).
    fn due(&mut self, now_us: u64) -> bool {
        if now_us < self.next_us {
            return false;
        }
        let periods = (now_us - self.next_us) / self.period_us + 1;
        self.next_us += periods * self.period_us;
        true
    }
}

/// Last time each sensor delivered a finite sample.
#[derive(Debug, Clone, Copy, Default)]
struct SensorTimes {
    imu: Option<u64>,
    depth: Option<u64>,
    odometry: Option<u64>,
    range: Option<u64>,
    battery: Option<u64>,
}

fn fresh(last: Option<u64>, now_us: u64) -> bool {
    last.is_some_and(|t| now_us.saturating_sub(t) <= SENSOR_TIMEOUT_US)
}

/// Counters of the lockstep exchange.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LockstepStats {
    /// HIL_SENSOR ticks stepped.
    pub steps: u32,
    /// Repeated HIL_SENSOR answered again without stepping.
    pub repeated: u32,
    /// HIL_SENSOR older than the last step, answered with the last command.
    pub stale: u32,
}

/// Progress through the uploaded mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct MissionProgress {
    first: usize,
    current: usize,
    last: usize,
}

/// A flight program and its MAVLink endpoint.
#[derive(Debug)]
pub struct Vehicle<P = FlightStack> {
    program: P,
    endpoint: Endpoint,
    hil: HilAdapter,
    state: FlightState,
    start_position: Option<[f32; 3]>,
    mission: Option<MissionProgress>,
    medium: Medium,
    now_us: u64,
    last_step: Option<(u64, ActuatorFrame)>,
    heartbeat: Stream,
    state_stream: Stream,
    system_stream: Stream,
    planner_stream: Stream,
    sensors: SensorTimes,
    battery: BatteryTelemetry,
    lockstep: LockstepStats,
    failsafes: FailsafeSet,
    gcs_heartbeat_us: Option<u64>,
    /// The last mission flown was completed (MISSION_CURRENT's state until the next start).
    mission_complete: bool,
    /// Last finite depth sample, m (SCALED_PRESSURE while the depth sensor is fresh).
    depth_m: f32,
}

impl<P: FlightProgram> Vehicle<P> {
    /// A disarmed vehicle speaking as system [`VEHICLE_SYSTEM_ID`], the autopilot component.
    pub fn new(program: P) -> Self {
        Self {
            program,
            endpoint: Endpoint::new(VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID),
            hil: HilAdapter::default(),
            state: FlightState::Boot,
            start_position: None,
            mission: None,
            medium: Medium::Air,
            now_us: 0,
            last_step: None,
            heartbeat: Stream::new(HEARTBEAT_HZ),
            state_stream: Stream::new(STATE_HZ),
            system_stream: Stream::new(SYSTEM_HZ),
            planner_stream: Stream::new(PLANNER_HZ),
            sensors: SensorTimes::default(),
            battery: BatteryTelemetry::default(),
            lockstep: LockstepStats::default(),
            failsafes: FailsafeSet::EMPTY,
            gcs_heartbeat_us: None,
            mission_complete: false,
            depth_m: 0.0,
        }
    }

    /// The flight stack.
    pub fn stack(&self) -> &FlightStack {
        self.program.stack()
    }

    /// The flight program.
    pub fn program(&self) -> &P {
        &self.program
    }

    /// The flight state reported to the ground station.
    pub fn state(&self) -> FlightState {
        self.state
    }

    /// The position where the vehicle was armed (the return-to-start goal).
    pub fn start_position(&self) -> Option<[f32; 3]> {
        self.start_position
    }

    /// The stored mission.
    pub fn mission(&self) -> &[LocalWaypoint] {
        self.endpoint.mission()
    }

    /// Link counters.
    pub fn link_stats(&self) -> LinkStats {
        self.endpoint.stats()
    }

    /// Installs a signing key (or removes it with `None`) with the signing clock at least at
    /// `timestamp`, as a SETUP_SIGNING on a trusted link would (see [`super::signing`]).
    pub fn set_signing_key(&mut self, key: Option<SecretKey>, timestamp: u64) {
        self.endpoint.set_signing_key(key, timestamp);
    }

    /// HIL input counters.
    pub fn hil_stats(&self) -> HilStats {
        self.hil.stats()
    }

    /// Lockstep counters.
    pub fn lockstep_stats(&self) -> LockstepStats {
        self.lockstep
    }

    /// Bytes waiting to be transmitted.
    pub fn pending_tx(&self) -> &[u8] {
        self.endpoint.pending_tx()
    }

    /// Removes `count` transmitted bytes from the front of the transmit buffer.
    pub fn consume_tx(&mut self, count: usize) {
        self.endpoint.consume_tx(count);
    }

    /// Consumes received bytes: protocol requests are answered, commands executed, and
    /// each HIL_SENSOR steps the stack and is answered (see the module documentation).
    pub fn receive(&mut self, mut input: &[u8]) {
        while let Some(event) = self.endpoint.receive(
            &mut input,
            self.now_us,
            self.program.stack_mut().params_mut(),
        ) {
            match event {
                LinkEvent::Command(pending) => self.command(pending),
                LinkEvent::MissionUploaded => {
                    let _dropped = self
                        .endpoint
                        .report(MavSeverity::MAV_SEVERITY_INFO, "mission uploaded");
                }
                LinkEvent::Message {
                    message: Inbound::Heartbeat(beat),
                    ..
                } if beat.mavtype == MavType::MAV_TYPE_GCS => {
                    self.gcs_heartbeat_us = Some(self.now_us);
                }
                LinkEvent::Message { message, .. } => {
                    if let Some(frame) = self.hil.accept(&message) {
                        self.hil_tick(&frame);
                    } else {
                        self.program.accept(&message);
                    }
                }
            }
        }
    }

    /// One tick from sensors read on the board itself: steps the stack, runs the link's
    /// periodic work, and returns the rotor commands.
    pub fn step(&mut self, frame: &SensorFrame) -> ActuatorFrame {
        let command = self.program.step(frame, &mut self.endpoint);
        self.after_step(frame, command);
        command
    }

    fn hil_tick(&mut self, frame: &SensorFrame) {
        let command = match self.last_step {
            Some((time, command)) if time == frame.time_us => {
                self.lockstep.repeated = self.lockstep.repeated.wrapping_add(1);
                command
            }
            Some((time, command)) if time > frame.time_us => {
                self.lockstep.stale = self.lockstep.stale.wrapping_add(1);
                command
            }
            _ => {
                self.lockstep.steps = self.lockstep.steps.wrapping_add(1);
                let command = self.program.step(frame, &mut self.endpoint);
                let _dropped = self
                    .endpoint
                    .send_hil(&hil::actuator_controls(&command, frame.time_us));
                self.after_step(frame, command);
                return;
            }
        };
        let _dropped = self
            .endpoint
            .send_hil(&hil::actuator_controls(&command, frame.time_us));
    }

    fn after_step(&mut self, frame: &SensorFrame, command: ActuatorFrame) {
        self.now_us = frame.time_us;
        self.last_step = Some((frame.time_us, command));
        self.note_sensors(frame);
        if self.state == FlightState::Boot {
            self.set_state(FlightState::Standby);
        }
        self.watch_failsafes();
        self.follow_mission();
        let medium = self.program.stack().status().medium;
        if medium != self.medium {
            self.medium = medium;
            self.report(match medium {
                Medium::Water => "entered the water",
                Medium::Air => "surfaced into the air",
            });
        }
        self.send_telemetry();
        self.endpoint
            .tick(self.now_us, self.program.stack().params());
    }

    fn note_sensors(&mut self, frame: &SensorFrame) {
        let now = frame.time_us;
        let finite = |values: &[f32]| values.iter().all(|v| v.is_finite());
        if let Some(imu) = &frame.imu
            && finite(&imu.gyro)
            && finite(&imu.accel)
        {
            self.sensors.imu = Some(now);
        }
        if let Some(depth) = frame.depth.filter(|d| d.is_finite()) {
            self.sensors.depth = Some(now);
            self.depth_m = depth;
        }
        if let Some(o) = &frame.odometry
            && finite(&o.position)
            && finite(&o.velocity)
        {
            self.sensors.odometry = Some(now);
        }
        if let Some(scan) = &frame.range
            && scan.rays.iter().all(|r| r.distance.is_finite())
        {
            self.sensors.range = Some(now);
        }
        if let Some(b) = &frame.battery
            && finite(&[b.voltage, b.current])
        {
            if let Some(last) = self.sensors.battery {
                let hours = now.saturating_sub(last) as f32 / 3.6e9;
                self.battery.charge_consumed_ah += b.current.max(0.0) * hours;
            }
            self.sensors.battery = Some(now);
            self.battery.voltage = b.voltage;
            self.battery.current = b.current;
        }
    }

    /// Reports failsafe entries and exits and carries out the reaction of those entered. A
    /// lost ground station is reported to the stack here, after its step: a hold it asks for
    /// starts with the next tick.
    fn watch_failsafes(&mut self) {
        let params = self.program.stack().params().failsafe;
        let lost = failsafe::gcs_lost(self.gcs_heartbeat_us, self.now_us, &params);
        self.program
            .stack_mut()
            .failsafe_mut()
            .report(Failsafe::GcsLost, lost);
        let active = self.program.stack().failsafe().active();
        let (entered, left) = (
            active.entered_since(self.failsafes),
            self.failsafes.entered_since(active),
        );
        self.failsafes = active;
        for kind in entered.iter() {
            let _dropped = self
                .endpoint
                .report(telemetry::failsafe_severity(kind), kind.entry_text());
        }
        for kind in left.iter() {
            let _dropped = self
                .endpoint
                .report(MavSeverity::MAV_SEVERITY_NOTICE, kind.exit_text());
        }
        if !(entered.is_empty() && left.is_empty()) {
            // system_status changed: say so without waiting a heartbeat period.
            let _dropped = self.endpoint.send(&telemetry::heartbeat(&self.snapshot()));
        }
        if entered.is_empty() || !self.state.is_armed() {
            return;
        }
        match entered.reaction(&params) {
            // The stack holds by itself (FlightStack::failsafe_holding); an autonomous program
            // flies on once the failsafe clears, so its mission stays the state.
            Reaction::Hold if self.program.resumes_after_hold() => {}
            Reaction::Hold => {
                self.mission = None;
                self.set_state(FlightState::Hold);
            }
            Reaction::ReturnToStart if self.state == FlightState::Mission => {
                // A refusal (a hold failsafe at the same time) leaves the state as it is.
                let _decision = self.execute(VehicleCommand::ReturnToStart);
            }
            Reaction::ReturnToStart | Reaction::Continue => {}
        }
    }

    fn report(&mut self, text: &str) {
        // A full queue counts the drop (LinkStats::status_dropped).
        let _dropped = self.endpoint.report(MavSeverity::MAV_SEVERITY_INFO, text);
    }

    fn set_state(&mut self, state: FlightState) {
        if state != self.state {
            self.state = state;
            // Ground stations follow mode changes without waiting a heartbeat period.
            let _dropped = self.endpoint.send(&telemetry::heartbeat(&self.snapshot()));
        }
    }

    /// Advances through the mission when a leg ends; reports completion.
    fn follow_mission(&mut self) {
        let progress = self.program.leg();
        if progress == LegProgress::Flying {
            return;
        }
        if let (FlightState::Mission, Some(m), LegProgress::Reached) =
            (self.state, self.mission, progress)
        {
            let _dropped = self.endpoint.send(&MISSION_ITEM_REACHED_DATA {
                seq: m.current as u16,
            });
        }
        match (self.state, self.mission, progress) {
            (FlightState::Mission, _, LegProgress::Ended(outcome)) => {
                self.mission = None;
                self.set_state(FlightState::Hold);
                // Every outcome's words fit one STATUSTEXT (crate::outcome's tests).
                let mut text: heapless::String<{ telemetry::STATUS_TEXT_LEN }> =
                    heapless::String::new();
                let _ = write!(text, "{outcome}");
                self.report(&text);
            }
            (FlightState::Mission, Some(progress), _) if progress.current < progress.last => {
                let next = progress.current + 1;
                let goal = self.endpoint.mission().get(next).map(|w| w.position);
                match goal.map(|g| self.program.begin_leg(g)) {
                    Some(Ok(())) => {
                        self.mission = Some(MissionProgress {
                            current: next,
                            ..progress
                        });
                    }
                    _ => {
                        self.mission = None;
                        self.set_state(FlightState::Hold);
                        self.report("mission aborted");
                    }
                }
            }
            (FlightState::Mission, _, _) => {
                self.mission = None;
                self.mission_complete = true;
                self.set_state(FlightState::Hold);
                self.report("mission complete");
            }
            (FlightState::ReturnToStart, _, _) => {
                self.set_state(FlightState::Hold);
                self.report("returned to start");
            }
            _ => {}
        }
    }

    fn command(&mut self, pending: PendingCommand) {
        let decision = self.execute(pending.command());
        // A full transmit buffer drops the ack (counted); the sender retries the command.
        let _dropped = self.endpoint.acknowledge(pending, decision);
    }

    /// Executes a ground station command. Refusals of the stack map to: estimator not ready
    /// or a failsafe hold -> temporarily rejected (retry after alignment or once it
    /// clears); not armed or an invalid goal -> denied; no trajectory -> failed. Disarming
    /// without force (param2 21196) is denied while armed, in air and in water, with a
    /// STATUSTEXT warning (as PX4 and ArduPilot refuse it in flight: the vehicle leaves its
    /// stand when armed and has no landing detection); arming ignores the force flag (the only
    /// pre-arm check is the estimator, which cannot be skipped).
    pub fn execute(&mut self, command: VehicleCommand) -> CommandDecision {
        match command {
            VehicleCommand::Arm { .. } => {
                let was_armed = self.state.is_armed();
                if let Err(error) = self.program.stack_mut().arm() {
                    return refusal(error);
                }
                if !was_armed {
                    let p = self.program.stack().status().estimate.position;
                    self.start_position = Some([p.x, p.y, p.z]);
                    self.set_state(FlightState::Hold);
                    self.report("armed");
                }
                CommandDecision::Accepted
            }
            VehicleCommand::Disarm { force } => {
                // Armed is in flight: the vehicle leaves its stand when armed and never lands
                // (no landing detection), in air as in water.
                if self.state.is_armed() && !force {
                    let _dropped = self.endpoint.report(
                        MavSeverity::MAV_SEVERITY_WARNING,
                        match self.medium {
                            Medium::Air => DISARM_REFUSED_IN_AIR,
                            Medium::Water => DISARM_REFUSED_IN_WATER,
                        },
                    );
                    return CommandDecision::Denied;
                }
                self.program.stack_mut().disarm();
                self.mission = None;
                self.set_state(FlightState::Standby);
                self.report("disarmed");
                CommandDecision::Accepted
            }
            VehicleCommand::StartMission {
                first_item,
                last_item,
                resent,
            } => {
                let count = self.endpoint.mission().len();
                let first = usize::from(first_item);
                let last = if last_item == 0 {
                    count.saturating_sub(1)
                } else {
                    usize::from(last_item)
                };
                let already_flying = self.state == FlightState::Mission
                    && self
                        .mission
                        .as_ref()
                        .is_some_and(|m| m.first == first && m.last == last);
                if resent && already_flying {
                    // The retransmission of a start already obeyed: ack it, do not restart.
                    return CommandDecision::Accepted;
                }
                // With no mission uploaded, a program with a goal of its own flies there.
                let uploaded = self.endpoint.mission().get(first).map(|w| w.position);
                let own = (count == 0 && first == 0 && last == 0)
                    .then(|| self.program.own_goal())
                    .flatten();
                let Some(goal) = uploaded.or(own) else {
                    return CommandDecision::Denied;
                };
                if uploaded.is_some() && (last < first || last >= count) {
                    return CommandDecision::Denied;
                }
                if let Err(error) = self.program.begin_leg(goal) {
                    return refusal(error);
                }
                self.mission = Some(MissionProgress {
                    first,
                    current: first,
                    last,
                });
                self.mission_complete = false;
                self.set_state(FlightState::Mission);
                self.report("mission started");
                CommandDecision::Accepted
            }
            VehicleCommand::ReturnToStart => {
                let Some(start) = self.start_position.filter(|_| self.state.is_armed()) else {
                    return CommandDecision::Denied;
                };
                if let Err(error) = self.program.return_to_start(start) {
                    return refusal(error);
                }
                self.mission = None;
                self.set_state(FlightState::ReturnToStart);
                self.report("returning to start");
                CommandDecision::Accepted
            }
        }
    }

    /// The telemetry view of the current state.
    pub fn snapshot(&self) -> TelemetrySnapshot {
        let status = self.program.stack().status();
        let estimate = status.estimate;
        let q = estimate.attitude;
        let now = self.now_us;
        let monitor = self.program.stack().failsafe();
        TelemetrySnapshot {
            time_boot_ms: (now / 1000) as u32,
            state: self.state,
            attitude: [q.w, q.i, q.j, q.k],
            body_rate: [
                estimate.body_rates.x,
                estimate.body_rates.y,
                estimate.body_rates.z,
            ],
            position: [
                estimate.position.x,
                estimate.position.y,
                estimate.position.z,
            ],
            velocity: [
                estimate.velocity.x,
                estimate.velocity.y,
                estimate.velocity.z,
            ],
            battery: BatteryTelemetry {
                energy_consumed_j: status.energy_consumed,
                remaining: telemetry::battery_remaining(
                    status.energy_consumed,
                    self.program.stack().params().failsafe.battery_energy_j,
                ),
                ..self.battery
            },
            sensors: SensorHealth {
                imu: fresh(self.sensors.imu, now) && monitor.plausible(Sensor::Imu),
                depth: fresh(self.sensors.depth, now) && monitor.plausible(Sensor::Depth),
                odometry: fresh(self.sensors.odometry, now) && monitor.plausible(Sensor::Odometry),
                range: fresh(self.sensors.range, now) && monitor.plausible(Sensor::Range),
                battery: fresh(self.sensors.battery, now) && monitor.plausible(Sensor::Battery),
            },
            load: 0.0,
            failsafe: self.failsafes,
            armable: self.program.stack().armable(),
        }
    }

    /// MISSION_CURRENT: the item flown (or next to fly), the count, and the mission's state.
    fn mission_current(&self) -> MISSION_CURRENT_DATA {
        let total = self.endpoint.mission().len();
        let mission_state = match (total, self.mission, self.mission_complete) {
            (0, None, _) => MissionState::MISSION_STATE_NO_MISSION,
            (_, Some(_), _) if self.state == FlightState::Mission => {
                MissionState::MISSION_STATE_ACTIVE
            }
            (_, _, true) => MissionState::MISSION_STATE_COMPLETE,
            _ => MissionState::MISSION_STATE_NOT_STARTED,
        };
        MISSION_CURRENT_DATA {
            seq: self.mission.map_or(0, |m| m.current) as u16,
            total: total as u16,
            mission_state,
            ..MISSION_CURRENT_DATA::DEFAULT
        }
    }

    /// The current position setpoint (position, velocity and acceleration, NED).
    fn position_target(&self) -> POSITION_TARGET_LOCAL_NED_DATA {
        let setpoint = self.program.stack().status().setpoint;
        POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: (self.now_us / 1000) as u32,
            x: setpoint.position.x,
            y: setpoint.position.y,
            z: setpoint.position.z,
            vx: setpoint.velocity.x,
            vy: setpoint.velocity.y,
            vz: setpoint.velocity.z,
            afx: setpoint.acceleration.x,
            afy: setpoint.acceleration.y,
            afz: setpoint.acceleration.z,
            yaw: setpoint.yaw,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        }
    }

    fn send_telemetry(&mut self) {
        let now = self.now_us;
        let snapshot = self.snapshot();
        // A full transmit buffer drops the rest of this round (counted); the next is due soon.
        if self.heartbeat.due(now) {
            let _dropped = self.endpoint.send(&telemetry::heartbeat(&snapshot));
        }
        if self.state_stream.due(now) {
            let _dropped = self
                .endpoint
                .send(&telemetry::attitude_quaternion(&snapshot))
                .and_then(|()| self.endpoint.send(&telemetry::attitude(&snapshot)))
                .and_then(|()| {
                    self.endpoint
                        .send(&telemetry::local_position_ned(&snapshot))
                })
                .and_then(|()| self.endpoint.send(&self.position_target()));
        }
        if self.system_stream.due(now) {
            let comm_errors = self.endpoint.comm_errors();
            let _dropped = self
                .endpoint
                .send(&telemetry::sys_status(&snapshot, comm_errors))
                .and_then(|()| self.endpoint.send(&telemetry::battery_status(&snapshot)))
                .and_then(|()| {
                    self.endpoint
                        .send(&telemetry::extended_sys_state(&snapshot))
                })
                .and_then(|()| self.endpoint.send(&self.mission_current()))
                .and_then(|()| {
                    if snapshot.sensors.depth {
                        let depth = self.depth_m;
                        self.endpoint
                            .send(&telemetry::scaled_pressure(snapshot.time_boot_ms, depth))
                    } else {
                        Ok(())
                    }
                });
        }
        if let Some(planner) = self.program.planner()
            && self.planner_stream.due(now)
        {
            let _dropped = self
                .endpoint
                .send(&telemetry::planner_status(snapshot.time_boot_ms, &planner));
        }
    }
}

fn refusal(error: CommandError) -> CommandDecision {
    match error {
        CommandError::EstimatorNotReady | CommandError::FailsafeHold => {
            CommandDecision::TemporarilyRejected
        }
        CommandError::NotArmed | CommandError::InvalidTarget => CommandDecision::Denied,
        CommandError::TrajectoryFailed => CommandDecision::Failed,
    }
}
