//! The vehicle: a [`FlightProgram`] and its [`Commander`] behind their MAVLink endpoint. This
//! is what a board binary (or the simulator, in process) runs; it only translates between the
//! link and the commander. The program is the flight stack alone ([`FlightStack`]: fly to each
//! uploaded goal in turn) or the cave mission ([`CaveProgram`](super::CaveProgram)).
//!
//! - Commands: arm, disarm, start mission, return to start, the modes Hold, Mission and
//!   Return ([`super::modes`]), the mission's current item, decided by the commander
//!   (`crate::commander`) and answered with COMMAND_ACK (see [`Vehicle::execute`]); its
//!   events become HEARTBEAT and CURRENT_MODE (a state change), STATUSTEXT and
//!   MISSION_ITEM_REACHED; a new current item is followed by MISSION_CURRENT.
//! - HEARTBEAT and CURRENT_MODE at [`HEARTBEAT_HZ`].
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
//!   a sensor whose samples were rejected. The reactions are the commander's
//!   ([`Commander::react`]); a lost ground station (no GCS HEARTBEAT for `FS_GCS_TIMEOUT`) is
//!   reported to the failsafe monitor here and does what `FS_GCS_ACTION` says.
//! - HIL: every HIL_SENSOR steps the stack once and is answered by one
//!   HIL_ACTUATOR_CONTROLS with its time ([`hil`](super::hil)); a repeated HIL_SENSOR (the
//!   simulator retrying after a lost answer) is answered again without stepping.

use super::global::{self, Home};
use super::hil::{self, HilAdapter, HilStats};
use super::telemetry::{self, BatteryTelemetry, FlightState, SensorHealth, TelemetrySnapshot};
use super::{
    AUTOPILOT_COMPONENT_ID, CommandDecision, Endpoint, Inbound, LinkEvent, LinkStats,
    LocalWaypoint, PendingCommand, PlannerTelemetry, SecretKey, VEHICLE_SYSTEM_ID,
};
use crate::commander::{Command, Commander, Event, Events, GoalList, Program, Refusal, State};
use crate::failsafe::{self, Failsafe, FailsafeSet, Sensor};
use crate::flight::FlightStack;
use crate::geo::GeoOrigin;
use crate::hal::{ActuatorFrame, SensorFrame};
use core::fmt::Write as _;
use shared::Medium;
use shared::mavlink::MessageData as _;
use shared::mavlink::aqwua::{
    HOME_POSITION_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_REACHED_DATA, MavFrame, MavSeverity,
    MavType, MissionState, POSITION_TARGET_LOCAL_NED_DATA, PositionTargetTypemask,
};

pub use super::streams::{HEARTBEAT_HZ, PLANNER_HZ, STATE_HZ, SYSTEM_HZ};

/// What flies behind the endpoint, on the link's side: the commander's [`Program`] with its
/// flight stack, one tick at a time, and what it sends and receives over the link.
pub trait FlightProgram: Program {
    /// The flight stack.
    fn stack(&self) -> &FlightStack;
    /// The flight stack, mutable (parameters, the failsafe monitor's link input).
    fn stack_mut(&mut self) -> &mut FlightStack;
    /// One base tick; messages of the program go to `endpoint` (before the tick's answer).
    fn step(&mut self, frame: &SensorFrame, endpoint: &mut Endpoint) -> ActuatorFrame;
    /// A received message neither the endpoint's protocols nor the HIL adapter consumed.
    fn accept(&mut self, message: &Inbound);
    /// Planner status for AQWUA_PLANNER_STATUS, if the program plans.
    fn planner(&self) -> Option<PlannerTelemetry>;
}

/// The flight stack alone: no messages of its own.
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

    fn planner(&self) -> Option<PlannerTelemetry> {
        None
    }
}

/// The uploaded mission as the commander's goal list.
impl GoalList for [LocalWaypoint] {
    fn count(&self) -> usize {
        self.len()
    }

    fn goal(&self, index: usize) -> Option<[f32; 3]> {
        self.get(index).map(|w| w.position)
    }
}

/// The flight state a ground station sees of the commander's state.
pub fn flight_state(state: State) -> FlightState {
    match state {
        State::OnStand => FlightState::Standby,
        State::FlyingGoals(_) | State::FlyingCave(_) => FlightState::Mission,
        State::Returning => FlightState::ReturnToStart,
        State::Armed | State::Holding(_) | State::Arrived | State::Failed(_) => FlightState::Hold,
    }
}

/// A sensor with no finite sample for this long is reported unhealthy, microseconds.
pub const SENSOR_TIMEOUT_US: u64 = 500_000;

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
    /// HIL_SENSOR more than [`hil::HIL_TIME_JUMP_LIMIT_US`] ahead of the last step, refused.
    pub time_jumps: u32,
    /// HIL input from another sender than the simulator, or with HIL off, refused.
    pub foreign_input: u32,
}

/// A flight program, its commander and their MAVLink endpoint.
#[derive(Debug)]
pub struct Vehicle<P = FlightStack> {
    program: P,
    commander: Commander,
    endpoint: Endpoint,
    hil: HilAdapter,
    /// Who HIL input is accepted from (`None`: a board reading its own sensors, no HIL).
    hil_source: Option<(u8, u8)>,
    /// When the persistent record is written (`persist`).
    save: crate::storage::SavePolicy,
    /// Sequence number of the last record read or written.
    record_sequence: u32,
    /// The flight state reported (Boot until the first tick, then the commander's).
    state: FlightState,
    /// The flight state the last accepted command left (CURRENT_MODE's intended mode).
    intended: FlightState,
    medium: Medium,
    now_us: u64,
    last_step: Option<(u64, ActuatorFrame)>,
    sensors: SensorTimes,
    battery: BatteryTelemetry,
    lockstep: LockstepStats,
    failsafes: FailsafeSet,
    gcs_heartbeat_us: Option<u64>,
    /// Last finite depth sample, m (SCALED_PRESSURE while the depth sensor is fresh).
    depth_m: f32,
    /// Where the local frame sits on the earth (GLOBAL_POSITION_INT, GPS_GLOBAL_ORIGIN).
    origin: GeoOrigin,
    /// Where the vehicle was last armed (the origin before that), or where
    /// MAV_CMD_DO_SET_HOME put it: HOME_POSITION.
    home: Home,
    /// Whether MAV_CMD_DO_SET_HOME set the home (arming keeps it then, until a reboot).
    home_set_by_command: bool,
    /// The range sweep being sent as DISTANCE_SENSOR.
    sweep: distance::PendingSweep,
}

impl<P: FlightProgram> Vehicle<P> {
    /// A disarmed vehicle speaking as system [`VEHICLE_SYSTEM_ID`], the autopilot component.
    pub fn new(program: P) -> Self {
        Self {
            program,
            commander: Commander::new(),
            endpoint: Endpoint::new(VEHICLE_SYSTEM_ID, AUTOPILOT_COMPONENT_ID),
            hil: HilAdapter::default(),
            hil_source: Some(hil::SIMULATOR_ID),
            save: crate::storage::SavePolicy::default(),
            record_sequence: 0,
            state: FlightState::Boot,
            intended: FlightState::Boot,
            medium: Medium::Air,
            now_us: 0,
            last_step: None,
            sensors: SensorTimes::default(),
            battery: BatteryTelemetry::default(),
            lockstep: LockstepStats::default(),
            failsafes: FailsafeSet::EMPTY,
            gcs_heartbeat_us: None,
            depth_m: 0.0,
            origin: GeoOrigin::DEFAULT,
            home: Home::origin(&GeoOrigin::DEFAULT),
            home_set_by_command: false,
            sweep: distance::PendingSweep::default(),
        }
    }

    /// The vehicle of a board that reads its own sensors: no HIL input is accepted at all
    /// (counted as foreign).
    pub fn without_hil(program: P) -> Self {
        Self {
            hil_source: None,
            ..Self::new(program)
        }
    }

    /// The geodetic origin of the local frame.
    pub fn origin(&self) -> &GeoOrigin {
        &self.origin
    }

    /// The home position (set at arming).
    pub fn home(&self) -> &Home {
        &self.home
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

    /// The commander (its state, the start position).
    pub fn commander(&self) -> &Commander {
        &self.commander
    }

    /// The position where the vehicle was armed (the return-to-start goal).
    pub fn start_position(&self) -> Option<[f32; 3]> {
        self.commander.start_position()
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
        loop {
            let armed = self.armed();
            let mut params = origin::OriginGuard {
                table: self.program.stack_mut().params_mut(),
                armed,
            };
            let Some(event) = self.endpoint.receive(&mut input, self.now_us, &mut params) else {
                break;
            };
            match event {
                LinkEvent::Command(pending) => self.command(pending),
                LinkEvent::Geodetic(pending) => self.geodetic_command(pending),
                LinkEvent::MissionUploaded => {
                    self.commander.mission_replaced();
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
                LinkEvent::Message {
                    message: Inbound::SetGpsGlobalOrigin(request),
                    ..
                } => self.set_global_origin(&request),
                LinkEvent::Message {
                    message,
                    system_id,
                    component_id,
                } => {
                    if message.is_hil_input() && self.hil_source != Some((system_id, component_id))
                    {
                        self.lockstep.foreign_input = self.lockstep.foreign_input.wrapping_add(1);
                    } else if let Some(frame) = self.hil.accept(&message) {
                        self.hil_tick(&frame);
                    } else {
                        self.program.accept(&message);
                    }
                }
            }
        }
        self.refresh_origin();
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
            Some((time, _)) if frame.time_us - time > hil::HIL_TIME_JUMP_LIMIT_US => {
                self.lockstep.time_jumps = self.lockstep.time_jumps.wrapping_add(1);
                return;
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
        self.endpoint.set_armed(command.armed);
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
        self.send_distance_sensors(frame);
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
        let events = self
            .commander
            .react(entered.reaction(&params), &mut self.program);
        self.publish(&events);
    }

    fn report(&mut self, text: &str) {
        // A full queue counts the drop (LinkStats::status_dropped).
        let _dropped = self.endpoint.report(MavSeverity::MAV_SEVERITY_INFO, text);
    }

    fn set_state(&mut self, state: FlightState) {
        if state != self.state {
            self.state = state;
            self.endpoint.set_mode(self.state, self.intended);
            // Ground stations follow mode changes without waiting a heartbeat period.
            let _dropped = self
                .endpoint
                .send(&telemetry::heartbeat(&self.snapshot()))
                .and_then(|()| self.endpoint.send(&self.current_mode()));
        }
    }

    /// Advances through the mission when a leg ends (the commander's follower).
    /// The commander's mission-level decisions, at the planning tick (the flight stack's own
    /// reactions, a hold on a failsafe, were taken in the control tick itself).
    fn follow_mission(&mut self) {
        if !self.program.stack().due().planning {
            return;
        }
        let events = self
            .commander
            .follow(&mut self.program, self.endpoint.mission());
        self.publish(&events);
    }

    /// Reports the commander's events: a state change in HEARTBEAT (at once), a leg's goal
    /// in MISSION_ITEM_REACHED, the rest in STATUSTEXT.
    fn publish(&mut self, events: &Events) {
        for event in events {
            match *event {
                Event::State(state) => self.set_state(flight_state(state)),
                Event::Armed => {
                    // Home is where the vehicle arms, unless a ground station set it.
                    if !self.home_set_by_command {
                        self.move_home_here();
                    }
                    self.report("armed");
                }
                Event::ItemReached(item) => {
                    let _dropped = self
                        .endpoint
                        .send(&MISSION_ITEM_REACHED_DATA { seq: item as u16 });
                }
                event => {
                    // Every event's words fit one STATUSTEXT (crate::outcome's tests).
                    let mut text: heapless::String<{ telemetry::STATUS_TEXT_LEN }> =
                        heapless::String::new();
                    let _ = write!(text, "{event}");
                    self.report(&text);
                }
            }
        }
    }

    fn command(&mut self, pending: PendingCommand) {
        let decision = self.execute(pending.command());
        // A full transmit buffer drops the ack (counted); the sender retries the command.
        let _dropped = self.endpoint.acknowledge(pending, decision);
        if decision == CommandDecision::Accepted
            && matches!(pending.command(), Command::SetCurrentItem { .. })
        {
            // MAV_CMD_DO_SET_MISSION_CURRENT is followed by MISSION_CURRENT.
            let _dropped = self.endpoint.send(&self.mission_current());
        }
    }

    /// Executes a ground station command: the commander decides, and its refusal maps to
    /// the ack ([`CommandDecision::of`]). A refused disarm in flight is also said in a
    /// STATUSTEXT warning.
    pub fn execute(&mut self, command: Command) -> CommandDecision {
        let (result, events) =
            self.commander
                .command(command, &mut self.program, self.endpoint.mission());
        if let Err(refusal @ Refusal::InFlight(_)) = result {
            let mut text: heapless::String<{ telemetry::STATUS_TEXT_LEN }> =
                heapless::String::new();
            let _ = write!(text, "{refusal}");
            let _dropped = self
                .endpoint
                .report(MavSeverity::MAV_SEVERITY_WARNING, &text);
        }
        if result.is_ok() {
            // The mode the command leaves is the intended one (told with the change).
            self.intended = events
                .iter()
                .rev()
                .find_map(|e| match *e {
                    Event::State(state) => Some(flight_state(state)),
                    _ => None,
                })
                .unwrap_or(self.state);
            self.endpoint.set_mode(self.state, self.intended);
        }
        self.publish(&events);
        CommandDecision::answer(command, result)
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
}

#[path = "vehicle_streams.rs"]
mod streams;

#[path = "vehicle_persist.rs"]
mod persist;

#[path = "vehicle_origin.rs"]
mod origin;

#[path = "vehicle_distance.rs"]
mod distance;
pub use distance::DISTANCE_SENSORS_PER_TICK;
pub use persist::{PersistStats, RestoreError, Restored};
