//! The closed loop over MAVLink: the simulated hardware talks to the firmware [`Vehicle`]
//! only through a [`HilLink`] (in process, UDP, TCP or serial), in lockstep. Scenario
//! commands go the way a ground station's would: COMMAND_LONG and the mission protocol,
//! from their own system id ([`SCRIPT_SYSTEM_ID`]).

use crate::energy::EnergyMeter;
use crate::link::{
    GcsLink, HilLink, InProcess, LinkSpec, TlogWriter, Transport, wall_clock_timestamp,
};
use crate::physics::{Physics, RigidBodyState};
use crate::sensors::Sensors;
use crate::sim::{FirmwareView, Pilot, SimConfig, SimError, SimulatedHardware};
use firmware::commander::Command;
use firmware::flight::FlightStack;
use firmware::hal::{MotorOutputs, RangeScan, SensorBus};
use firmware::link::frame::FrameEncoder;
use firmware::link::{FlightState, SecretKey, Signer, Vehicle};
use nalgebra::{Quaternion, UnitQuaternion};
use shared::mavlink::aqwua::{
    AQWUA_RANGE_REQUEST_DATA, MavCmd, MavMessage, MavMissionResult, MavResult, MavStandardMode,
};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

mod script;

/// System id of the scenario's own commands (a ground station id distinct from the usual
/// 255 of a real GCS).
pub const SCRIPT_SYSTEM_ID: u8 = 254;
/// Component id of the scenario's commands (MAV_COMP_ID_MISSIONPLANNER).
pub const SCRIPT_COMPONENT_ID: u8 = 190;
/// Signing link id of the onboard script's commands.
pub const SCRIPT_LINK_ID: u8 = 2;
/// Simulated ticks the scripted ground station waits for a COMMAND_ACK before it resends the
/// command with `confirmation` incremented (MAVLink command protocol): 20 ms at the 1 kHz
/// base rate. The lockstep makes simulated time the protocol's clock (a tick waits for its
/// answer whatever the wall-clock latency), and the firmware answers a command within the
/// tick that carried it: this is twenty round trips.
pub const COMMAND_ACK_TIMEOUT_TICKS: u32 = 20;
/// Transmissions of one command before the script reports "no answer". An attempt fails when
/// the command's packet or its answer's is lost: with probability 0.36 at 20 % loss each way
/// (0.36^30 ~ 5e-14) and 0.75 at 50 % (0.75^30 ~ 2e-4).
pub const COMMAND_MAX_ATTEMPTS: u8 = 30;
/// Simulated ticks the script waits for the next MISSION_REQUEST_INT or the MISSION_ACK
/// before it resends its last mission message (MISSION_COUNT or the last item sent): 20 ms
/// (twenty round trips, as [`COMMAND_ACK_TIMEOUT_TICKS`]), well inside the firmware's own re-request timeout
/// ([`firmware::link::mission::ITEM_TIMEOUT_US`], 1.5 s).
pub const MISSION_REPLY_TIMEOUT_TICKS: u32 = 20;
/// Transmissions of one mission message (MISSION_COUNT or one item) before the upload fails,
/// as [`COMMAND_MAX_ATTEMPTS`].
pub const MISSION_MAX_ATTEMPTS: u32 = 30;
/// How long a firmware outside this process has to connect.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);
/// True and estimated state are written to the CSV every this many ticks (50 Hz).
pub const CSV_EVERY_TICKS: u64 = 20;
/// Slowest pacing `--speed` accepts, simulated s per wall-clock s: a 60 s maneuver then
/// takes 100 minutes (slower is a stall, not a run; 1e-20 waited forever).
pub const MIN_SPEED: f64 = 0.01;
/// Fastest pacing `--speed` accepts; faster than this is `--speed max` (the lockstep runs a
/// mission at a few hundred times real time at most, so a larger factor paces nothing).
pub const MAX_SPEED: f64 = 1000.0;

/// Parses a `--speed` value: `max` (`None`, as fast as possible) or a factor in
/// [`MIN_SPEED`]..=[`MAX_SPEED`].
pub fn parse_speed(text: &str) -> Result<Option<f64>, String> {
    if text == "max" {
        return Ok(None);
    }
    match text.parse::<f64>() {
        Ok(v) if (MIN_SPEED..=MAX_SPEED).contains(&v) => Ok(Some(v)),
        _ => Err(format!(
            "speed '{text}' is not a factor in {MIN_SPEED}..={MAX_SPEED} or 'max'"
        )),
    }
}

/// Wait beyond the round-trip latency before a tick over a faulty link to a firmware
/// outside this process is resent. Over loopback UDP to a firmware thread on the loaded
/// 2-core development host (load 4) a cave mission's answers came within 0.26 ms but for
/// about one tick in 700 past 1 ms and one in 3500 past 2 ms (the scheduler); each tick lost
/// costs this wait, each answer later than it a spurious resend (harmless: the firmware
/// answers a repeated tick without stepping; counted late). docs/reliability.md has the
/// figures.
pub const FAULTY_LINK_ANSWER_MARGIN: Duration = Duration::from_millis(2);
/// The same margin for the in-process firmware, which answers within the send call.
pub const FAULTY_IN_PROCESS_ANSWER_MARGIN: Duration = Duration::from_millis(1);
/// Resends of one tick over a faulty link before it is declared dead: at 20 % loss each way
/// plus duplication, reordering and corruption an attempt fails with probability about 0.45,
/// and 0.45^51 is far below one in a billion billion ticks. The link must also have gone
/// [`crate::link::LINK_DEAD_AFTER`] without an answer (at the 2 ms margin 51 attempts are
/// only 0.1 s of wall time).
pub const FAULTY_LINK_MAX_RESENDS: u32 = 50;

/// The simulator's end of the link of `options`: a remote firmware (waiting up to
/// [`CONNECT_TIMEOUT`] for it) or one built from `config` in this process.
fn open_transport(
    config: &SimConfig,
    options: &LinkOptions,
) -> Result<Box<dyn Transport>, SimError> {
    Ok(
        match options
            .link
            .open_remote(CONNECT_TIMEOUT)
            .map_err(link_error)?
        {
            Some(remote) => remote,
            None => {
                let stack = FlightStack::new(config.flight(), config.params)
                    .map_err(|e| SimError::Rates(format!("{e}")))?;
                let mut vehicle = Vehicle::new(stack);
                let store = configure_firmware(&mut vehicle, options)?;
                Box::new(InProcess::new(vehicle).with_store(store))
            }
        },
    )
}

/// Configures a firmware of this process as `options` say: its persistent record restored
/// (`--storage`; the store it persists to is returned), then the signing key given at start
/// (`--signing-key`, which wins over a stored one), and the link's trust (`--trusted-link`).
pub fn configure_firmware<P: firmware::link::FlightProgram>(
    vehicle: &mut Vehicle<P>,
    options: &LinkOptions,
) -> Result<Option<crate::storage::FileStore>, SimError> {
    let store = options
        .storage
        .as_deref()
        .map(|path| crate::storage::restore_into(vehicle, path))
        .transpose()
        .map_err(|e| SimError::Storage(e.to_string()))?;
    if let Some(key) = &options.signing_key {
        vehicle.set_signing_key(Some(key.clone()), wall_clock_timestamp());
    }
    vehicle.set_link_trusted(options.trusted_link);
    Ok(store)
}

/// The resend timeout of a tick over a faulty link: twice the latency in force at the tick's
/// time (the plan's latency windows) plus a margin, so that a lost tick outside a latency
/// window waits only the margin.
#[derive(Debug, Clone)]
struct FaultyAnswerTimeout {
    margin: Duration,
    /// Latency windows of the plan and their one-way latency, s.
    latencies: Vec<(crate::faults::Window, f64)>,
}

impl FaultyAnswerTimeout {
    fn new(plan: &crate::faults::FaultPlan, margin: Duration) -> Self {
        let latencies = plan
            .iter()
            .filter_map(|f| match f.fault {
                crate::faults::Fault::Latency { milliseconds } => {
                    Some((f.window, milliseconds * 1e-3))
                }
                _ => None,
            })
            .collect();
        Self { margin, latencies }
    }

    fn at(&self, time_us: u64) -> Duration {
        let latency_s = self
            .latencies
            .iter()
            .filter(|(window, _)| window.contains(time_us))
            .map(|&(_, s)| s)
            .fold(0.0, f64::max);
        Duration::from_secs_f64(2.0 * latency_s) + self.margin
    }
}

/// How to reach the firmware and what to log.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkOptions {
    /// Transport (not [`LinkSpec::Direct`]).
    pub link: LinkSpec,
    /// Ground station UDP address, or none.
    pub gcs: Option<String>,
    /// `.tlog` path, or none.
    pub tlog: Option<PathBuf>,
    /// CSV of true and estimated state, or none.
    pub state_csv: Option<PathBuf>,
    /// Simulated seconds per wall-clock second; `None` runs as fast as possible.
    pub speed: Option<f64>,
    /// MAVLink 2 signing key: the in-process firmware gets it at start, and the simulator's
    /// HIL frames and script commands are signed with it (`firmware::link::signing`).
    pub signing_key: Option<SecretKey>,
    /// The firmware's persistent record (`--storage FILE`, mode 0600): restored at start,
    /// written while disarmed after a key or a parameter changed.
    pub storage: Option<PathBuf>,
    /// The link is trusted (`--trusted-link`): a ground station may install the signing key
    /// with SETUP_SIGNING while the vehicle is disarmed. Off by default: any local process can
    /// reach the simulator's ground-station port.
    pub trusted_link: bool,
}

/// What the scripted ground station had to repeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ScriptCounters {
    /// COMMAND_LONG resent (with `confirmation` incremented) after no COMMAND_ACK.
    pub command_resends: u32,
    /// Commands whose ack was lost but whose effect the HEARTBEAT showed, so they were not
    /// sent again.
    pub acks_inferred: u32,
    /// MISSION_COUNT or mission items resent after no MISSION_REQUEST_INT or MISSION_ACK.
    pub mission_resends: u32,
    /// Mission items sent again because the firmware requested them again.
    pub items_rerequested: u32,
}

/// What the telemetry said last.
#[derive(Debug, Clone, Copy, Default)]
struct Telemetry {
    custom_mode: Option<u32>,
    /// The geodetic origin and home the firmware last reported (GPS_GLOBAL_ORIGIN,
    /// HOME_POSITION): where it places a ground station's global-frame mission items.
    origin: Option<firmware::geo::GeoOrigin>,
    home: Option<firmware::link::global::Home>,
    position: Option<[f64; 3]>,
    attitude: Option<UnitQuaternion<f64>>,
    setpoint: Option<[[f64; 3]; 3]>,
    replans: u32,
}

/// Firmware behind a MAVLink link plus the simulated hardware.
pub struct LinkedSimulation {
    /// The world around the firmware.
    pub hardware: SimulatedHardware,
    link: HilLink,
    step_us: u64,
    telemetry: Telemetry,
    acks: Vec<(u16, MavResult)>,
    mission_requests: Vec<u16>,
    mission_acks: Vec<MavMissionResult>,
    script: FrameEncoder,
    pace: Option<(Instant, f64)>,
    csv: Option<std::io::BufWriter<std::fs::File>>,
    ticks: u64,
    range_requests: Vec<AQWUA_RANGE_REQUEST_DATA>,
    range_scan: Option<RangeScan>,
    status_texts: Vec<String>,
    script_counters: ScriptCounters,
    faulty_answer_timeout: Option<FaultyAnswerTimeout>,
}

impl std::fmt::Debug for LinkedSimulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LinkedSimulation")
            .field("link", &self.link)
            .finish()
    }
}

/// A link error as the simulation's (each link error's message names its cause).
fn link_error(e: impl std::error::Error) -> SimError {
    SimError::Link(e.to_string())
}

impl LinkedSimulation {
    /// Sets up the world and the link; an in-process link builds the firmware from
    /// `config`, a remote one waits up to [`CONNECT_TIMEOUT`] for it.
    pub fn open(
        config: &SimConfig,
        initial: RigidBodyState,
        options: &LinkOptions,
    ) -> Result<Self, SimError> {
        Self::new(config, initial, open_transport(config, options)?, options)
    }

    /// [`LinkedSimulation::open`] with the faults of `plan` (realised from `config.seed`):
    /// sensor and physical faults in the hardware, link faults in a
    /// [`crate::link::FaultyTransport`] whose counters are returned. Over a faulty link a
    /// tick is resent after twice the latency in force at its time plus
    /// [`FAULTY_LINK_ANSWER_MARGIN`] ([`FAULTY_IN_PROCESS_ANSWER_MARGIN`] in process).
    pub fn open_with_faults(
        config: &SimConfig,
        initial: RigidBodyState,
        options: &LinkOptions,
        plan: &crate::faults::FaultPlan,
    ) -> Result<(Self, Option<crate::link::SharedFaultCounters>), SimError> {
        let transport = open_transport(config, options)?;
        Self::new_with_faults(config, initial, transport, options, plan)
    }

    /// [`LinkedSimulation::new`] with the faults of `plan`, as [`Self::open_with_faults`].
    pub fn new_with_faults(
        config: &SimConfig,
        initial: RigidBodyState,
        mut transport: Box<dyn Transport>,
        options: &LinkOptions,
        plan: &crate::faults::FaultPlan,
    ) -> Result<(Self, Option<crate::link::SharedFaultCounters>), SimError> {
        let mut counters = None;
        let link_faults = plan.link_faults(config.seed);
        if !link_faults.is_empty() {
            let faulty = crate::link::FaultyTransport::new(transport, link_faults);
            counters = Some(faulty.shared_counters());
            transport = Box::new(faulty);
        }
        let mut sim = Self::new(config, initial, transport, options)?;
        sim.hardware.inject_faults(plan, config.seed);
        if counters.is_some() {
            let margin = if options.link == LinkSpec::InProcess {
                FAULTY_IN_PROCESS_ANSWER_MARGIN
            } else {
                FAULTY_LINK_ANSWER_MARGIN
            };
            sim.faulty_answer_timeout = Some(FaultyAnswerTimeout::new(plan, margin));
            sim.link.set_max_resends(FAULTY_LINK_MAX_RESENDS);
        }
        Ok((sim, counters))
    }

    /// Sets up the world around the firmware at the other end of `transport`.
    pub fn new(
        config: &SimConfig,
        initial: RigidBodyState,
        transport: Box<dyn Transport>,
        options: &LinkOptions,
    ) -> Result<Self, SimError> {
        config.check()?;
        let gcs = options
            .gcs
            .as_deref()
            .map(GcsLink::new)
            .transpose()
            .map_err(link_error)?;
        if let Some(local) = gcs.as_ref().and_then(GcsLink::listening_on) {
            // The port the system picked for `--gcs listen:IP:0`, for the ground station to
            // connect out to (the socket is bound and stays so for the whole run).
            println!("gcs: listening on {local}");
            std::io::Write::flush(&mut std::io::stdout()).ok();
        }
        let epoch_us = crate::link::tlog_epoch_us(options.speed, crate::link::wall_clock_unix_us());
        let tlog = options
            .tlog
            .as_deref()
            .map(|path| TlogWriter::create_with_epoch(path, epoch_us))
            .transpose()
            .map_err(link_error)?;
        let csv = match &options.state_csv {
            Some(path) => {
                let mut out = std::io::BufWriter::new(
                    std::fs::File::create(path)
                        .map_err(|e| SimError::Link(format!("{}: {e}", path.display())))?,
                );
                writeln!(
                    out,
                    "time_s,x,y,h,vx,vy,vh,qw,qx,qy,qz,x_est,y_est,h_est,qw_est,qx_est,qy_est,qz_est"
                )
                .map_err(|e| SimError::Link(e.to_string()))?;
                Some(out)
            }
            None => None,
        };
        let mut physics = Physics::new(config.physics);
        physics.set_state(initial);
        let energy = EnergyMeter::new(&physics);
        let mut link = HilLink::new(transport, gcs, tlog);
        let mut script = FrameEncoder::new(SCRIPT_SYSTEM_ID, SCRIPT_COMPONENT_ID);
        if let Some(key) = &options.signing_key {
            link.sign_with(key.clone());
            script.set_signer(Some(Signer::new(
                key.clone(),
                SCRIPT_LINK_ID,
                wall_clock_timestamp(),
            )));
        }
        Ok(Self {
            hardware: SimulatedHardware::from_parts(
                physics,
                Sensors::new(config.sensors, config.seed),
                energy,
                initial.rotor_speeds,
            ),
            link,
            step_us: (config.physics.time_step * 1e6).round() as u64,
            telemetry: Telemetry::default(),
            acks: Vec::new(),
            mission_requests: Vec::new(),
            mission_acks: Vec::new(),
            script,
            pace: options.speed.map(|speed| (Instant::now(), speed)),
            csv,
            ticks: 0,
            range_requests: Vec::new(),
            range_scan: None,
            status_texts: Vec::new(),
            script_counters: ScriptCounters::default(),
            faulty_answer_timeout: None,
        })
    }

    /// The link's counters.
    pub fn link(&self) -> &HilLink {
        &self.link
    }

    /// What the scripted ground station ([`Pilot::command`],
    /// [`Self::upload_mission`]) had to repeat so far.
    pub fn script_counters(&self) -> ScriptCounters {
        self.script_counters
    }

    /// Flushes the logs.
    pub fn finish(&mut self) -> Result<(), SimError> {
        self.link.flush().map_err(link_error)?;
        if let Some(csv) = &mut self.csv {
            csv.flush().map_err(|e| SimError::Link(e.to_string()))?;
        }
        Ok(())
    }

    fn tick(&mut self, move_physics: bool) -> Result<(), SimError> {
        if let Some((start, speed)) = self.pace {
            // A factor outside the parser's range (a library caller) paces nothing rather
            // than panicking on an unrepresentable duration.
            let due = Duration::try_from_secs_f64(self.time() / speed)
                .ok()
                .and_then(|d| start.checked_add(d));
            if let Some(wait) = due.and_then(|due| due.checked_duration_since(Instant::now())) {
                std::thread::sleep(wait);
            }
        }
        let mut frame = self.hardware.read();
        if let Some(scan) = self.range_scan.take() {
            frame.range = Some(scan);
        }
        if let Some(timeout) = &self.faulty_answer_timeout {
            self.link.set_answer_timeout(timeout.at(frame.time_us));
        }
        let state = *self.hardware.physics.state();
        let acceleration = self.hardware.physics.forces().acceleration.into();
        let command = self
            .link
            .exchange(&frame, &state, acceleration)
            .map_err(link_error)?;
        self.hardware.write(&command);
        if move_physics {
            let dt = self.hardware.physics.config().time_step;
            self.hardware.physics.step(&self.hardware.commands);
            self.hardware.energy.update(&self.hardware.physics, dt);
        }
        self.hardware.time_us += self.step_us;
        self.ticks += 1;
        self.absorb();
        if self.ticks.is_multiple_of(CSV_EVERY_TICKS) {
            self.write_csv()?;
        }
        Ok(())
    }

    fn write_csv(&mut self) -> Result<(), SimError> {
        let Some(csv) = &mut self.csv else {
            return Ok(());
        };
        let s = self.hardware.physics.state();
        let q = s.attitude.quaternion();
        let p = self.telemetry.position.unwrap_or([f64::NAN; 3]);
        let e = self
            .telemetry
            .attitude
            .map_or([f64::NAN; 4], |a| [a.w, a.i, a.j, a.k]);
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.hardware.time_us as f64 * 1e-6,
            s.position.x,
            s.position.y,
            s.position.z,
            s.velocity.x,
            s.velocity.y,
            s.velocity.z,
            q.w,
            q.i,
            q.j,
            q.k,
            p[0],
            p[1],
            p[2],
            e[0],
            e[1],
            e[2],
            e[3]
        )
        .map_err(|e| SimError::Link(e.to_string()))
    }

    fn absorb(&mut self) {
        let global = |lat_e7, lon_e7, alt_mm| firmware::geo::GlobalPosition {
            lat_e7,
            lon_e7,
            alt_mm,
        };
        for message in self.link.take_received() {
            match message {
                MavMessage::HEARTBEAT(h) => self.telemetry.custom_mode = Some(h.custom_mode),
                MavMessage::LOCAL_POSITION_NED(p) => {
                    self.telemetry.position =
                        Some([f64::from(p.x), f64::from(p.y), f64::from(p.z)]);
                }
                MavMessage::ATTITUDE_QUATERNION(a) => {
                    self.telemetry.attitude =
                        Some(UnitQuaternion::from_quaternion(Quaternion::new(
                            f64::from(a.q1),
                            f64::from(a.q2),
                            f64::from(a.q3),
                            f64::from(a.q4),
                        )));
                }
                MavMessage::POSITION_TARGET_LOCAL_NED(t) => {
                    let f = |x: f32, y: f32, z: f32| [f64::from(x), f64::from(y), f64::from(z)];
                    self.telemetry.setpoint = Some([
                        f(t.x, t.y, t.z),
                        f(t.vx, t.vy, t.vz),
                        f(t.afx, t.afy, t.afz),
                    ]);
                }
                MavMessage::GPS_GLOBAL_ORIGIN(o) => {
                    self.telemetry.origin =
                        firmware::geo::GeoOrigin::new(global(o.latitude, o.longitude, o.altitude))
                            .ok();
                }
                MavMessage::HOME_POSITION(h) => {
                    self.telemetry.home = Some(firmware::link::global::Home {
                        ned_m: [h.x, h.y, h.z],
                        global: global(h.latitude, h.longitude, h.altitude),
                    });
                }
                MavMessage::AQWUA_RANGE_REQUEST(r) => self.range_requests.push(r),
                MavMessage::AQWUA_PLANNER_STATUS(p) => self.telemetry.replans = p.replans,
                MavMessage::STATUSTEXT(t) => {
                    let text = t.text.to_str().unwrap_or_default().to_string();
                    self.status_texts.push(text);
                }
                MavMessage::COMMAND_ACK(a) if a.target_system == SCRIPT_SYSTEM_ID => {
                    self.acks.push((a.command as u16, a.result));
                }
                MavMessage::MISSION_REQUEST_INT(r) if r.target_system == SCRIPT_SYSTEM_ID => {
                    self.mission_requests.push(r.seq);
                }
                MavMessage::MISSION_ACK(a) if a.target_system == SCRIPT_SYSTEM_ID => {
                    self.mission_acks.push(a.mavtype);
                }
                _ => {}
            }
        }
    }

    /// Range readings the firmware asked for since the last call (AQWUA_RANGE_REQUEST).
    pub fn take_range_requests(&mut self) -> Vec<AQWUA_RANGE_REQUEST_DATA> {
        std::mem::take(&mut self.range_requests)
    }

    /// STATUSTEXT texts the firmware sent since the last call.
    pub fn take_status_texts(&mut self) -> Vec<String> {
        std::mem::take(&mut self.status_texts)
    }

    /// A sweep of the range array, sent with the next tick (AQWUA_RANGE_SCAN).
    pub fn deliver_range_scan(&mut self, scan: RangeScan) {
        self.range_scan = Some(scan);
    }

    /// A sensor message, sent ahead of the next tick's HIL messages.
    pub fn deliver_sensor_message<M: shared::mavlink::MessageData>(
        &mut self,
        message: &M,
    ) -> Result<(), SimError> {
        self.link.queue_message(message).map_err(link_error)
    }

    /// The mission's re-plans from the last AQWUA_PLANNER_STATUS (0 before the first).
    pub fn planner_replans(&self) -> u32 {
        self.telemetry.replans
    }

    /// The flight state from the last HEARTBEAT.
    pub fn flight_state(&self) -> Option<u32> {
        self.telemetry.custom_mode
    }
}

impl Pilot for LinkedSimulation {
    fn hardware(&self) -> &SimulatedHardware {
        &self.hardware
    }

    fn advance(&mut self) -> Result<(), SimError> {
        self.tick(true)
    }

    fn advance_clamped(&mut self) -> Result<(), SimError> {
        self.tick(false)
    }

    /// The command as a ground station sends it: COMMAND_LONG, a goal as a mission of one
    /// uploaded and started, the Mission mode as the standard mode. Arming over MAVLink holds
    /// the estimated position; there is no hold command (a hold, and the Hold mode, are
    /// accepted as done), and the forced disarm and the item range of
    /// a start are not sent (the scenarios use neither).
    fn command(&mut self, command: Command) -> Result<(), SimError> {
        match command {
            Command::Arm { .. } => self.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
            Command::Disarm { .. } => self.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0),
            Command::StartMission { .. } => self.command_long(MavCmd::MAV_CMD_MISSION_START, 0.0),
            Command::ReturnToStart => self.command_long(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0),
            Command::Hold { .. } | Command::HoldPosition => Ok(()),
            Command::FlyMission => self.command_long(
                MavCmd::MAV_CMD_DO_SET_STANDARD_MODE,
                MavStandardMode::MAV_STANDARD_MODE_MISSION as u8 as f32,
            ),
            Command::SetCurrentItem { item } => {
                self.command_long(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, f32::from(item))
            }
            Command::FlyTo { target } => {
                self.upload_mission(&[target.map(f64::from)])?;
                self.command_long(MavCmd::MAV_CMD_MISSION_START, 0.0)
            }
        }
    }

    fn view(&self) -> FirmwareView {
        FirmwareView {
            holding: self.telemetry.custom_mode == Some(FlightState::Hold as u32),
            position: self.telemetry.position.unwrap_or([f64::NAN; 3]),
            attitude: self.telemetry.attitude.unwrap_or_default(),
            setpoint: self.telemetry.setpoint,
            attitude_target: None,
        }
    }
}
