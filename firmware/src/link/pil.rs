//! Processor-in-the-loop link: lockstep over a slow UART (the QEMU board, `docs/qemu.md`).
//!
//! QEMU's emulated UART carries only about 2-12 kB/s toward the firmware, far too little for
//! a full HIL_SENSOR at the 1 kHz base rate. So the simulator sends one compact
//! [`AQWUA_HIL_COMPACT`](AQWUA_HIL_COMPACT_DATA) sample (50 bytes on the wire) per exchange
//! and the firmware runs `ticks` base ticks on it with its loop structure unchanged: the IMU
//! sample is held for every tick of the batch (a zero-order hold at the exchange rate), the
//! other fresh samples (odometry, depth, battery) are delivered on the first tick only, as in
//! the simulator. It answers with one [`AQWUA_HIL_ACTUATORS`](AQWUA_HIL_ACTUATORS_DATA)
//! carrying the rotor command of every tick, and the simulator then steps its physics through
//! the same ticks in lockstep. Commands ([`AQWUA_HIL_COMMAND`](AQWUA_HIL_COMMAND_DATA)) go
//! between exchanges, exactly where the in-process simulator calls the stack's methods.
//!
//! The firmware opens the link with one HEARTBEAT once its UART receives ([`PilLink::announce`]):
//! bytes sent to an emulated UART before the firmware has enabled it are lost.
//!
//! Pure and IO-free: the board shell moves bytes between the UART and [`PilLink`], hands
//! commands to [`apply_command`] (the commander decides them) and runs the [`Batch`] it
//! returns on its [`PilVehicle`]; the simulator side uses [`encode_sample`] and
//! [`Answer::decode`].

use crate::commander::{Command, Commander, Refusal};
use crate::flight::{CommandError, FlightConfig, FlightMode, FlightStack};
use crate::hal::{
    ActuatorFrame, BatterySample, ImuSample, MotorOutputs, OdometrySample, SensorBus, SensorFrame,
};
use crate::link::frame::{FrameEncoder, FrameParser, MessageSpec, TxFull};
use crate::params::FlightParams;
use crate::timing::{Stopwatch, TickStats, TimingSummary};
use shared::mavlink::MessageData;
use shared::mavlink::aqwua::{
    AQWUA_HIL_ACTUATORS_DATA, AQWUA_HIL_COMMAND_DATA, AQWUA_HIL_COMPACT_DATA, AqwuaHilCommandKind,
    AqwuaHilCommandResult, AqwuaHilFresh, HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState,
    MavType,
};

/// Most base ticks one sample may cover (the rotor command slots of AQWUA_HIL_ACTUATORS).
pub const MAX_TICKS_PER_SAMPLE: usize = 20;
/// Rotors per tick in AQWUA_HIL_ACTUATORS.rotor_speed.
const ROTORS: usize = 4;
/// Gyro resolution, rad/s per count (range +-16.4 rad/s).
pub const GYRO_LSB: f32 = 5.0e-4;
/// Accelerometer resolution, m/s^2 per count (range +-65.5 m/s^2).
pub const ACCEL_LSB: f32 = 2.0e-3;
/// Odometry position resolution, m per count (range +-32.767 m).
pub const POSITION_LSB: f32 = 1.0e-3;
/// Largest odometry coordinate the compact sample carries, m.
pub const POSITION_RANGE: f32 = i16::MAX as f32 * POSITION_LSB;
/// Odometry velocity resolution, m/s per count.
pub const VELOCITY_LSB: f32 = 1.0e-3;
/// Battery voltage resolution, V per count.
pub const VOLTAGE_LSB: f32 = 1.0e-3;
/// Battery current resolution, A per count.
pub const CURRENT_LSB: f32 = 1.0e-2;
/// Rotor speed resolution, rad/s per count (range 0-1310 rad/s).
pub const ROTOR_SPEED_LSB: f32 = 0.02;

/// Messages the firmware side accepts.
pub static FIRMWARE_INBOUND: [MessageSpec; 2] = [
    MessageSpec::of::<AQWUA_HIL_COMPACT_DATA>(),
    MessageSpec::of::<AQWUA_HIL_COMMAND_DATA>(),
];
/// Messages the simulator side accepts.
pub static SIMULATOR_INBOUND: [MessageSpec; 2] = [
    MessageSpec::of::<HEARTBEAT_DATA>(),
    MessageSpec::of::<AQWUA_HIL_ACTUATORS_DATA>(),
];
/// MAVLink protocol version field of HEARTBEAT.
const MAVLINK_VERSION: u8 = 3;

/// `x / lsb` rounded and saturated to i16 (NaN maps to 0; callers mark such samples stale).
fn to_i16(x: f32, lsb: f32) -> i16 {
    libm::roundf(x / lsb) as i16
}

/// `x / lsb` rounded and saturated to u16.
fn to_u16(x: f32, lsb: f32) -> u16 {
    libm::roundf(x / lsb) as u16
}

fn scale3(counts: [i16; 3], lsb: f32) -> [f32; 3] {
    counts.map(|c| f32::from(c) * lsb)
}

fn finite(values: &[f32]) -> bool {
    values.iter().all(|v| v.is_finite())
}

/// The compact sample of `frame` for the batch starting at base tick `tick`, covering `ticks`
/// ticks (clamped to 1..=[`MAX_TICKS_PER_SAMPLE`]). A sample with a non-finite value is sent
/// as stale. The range scan is not carried.
pub fn encode_sample(frame: &SensorFrame, tick: u32, ticks: u8) -> AQWUA_HIL_COMPACT_DATA {
    let mut message = AQWUA_HIL_COMPACT_DATA {
        tick,
        ticks: ticks.clamp(1, MAX_TICKS_PER_SAMPLE as u8),
        fresh: AqwuaHilFresh::empty(),
        ..AQWUA_HIL_COMPACT_DATA::DEFAULT
    };
    if let Some(imu) = &frame.imu
        && finite(&imu.gyro)
        && finite(&imu.accel)
    {
        message.gyro = imu.gyro.map(|v| to_i16(v, GYRO_LSB));
        message.accel = imu.accel.map(|v| to_i16(v, ACCEL_LSB));
        message.fresh |= AqwuaHilFresh::AQWUA_HIL_FRESH_IMU;
    }
    if let Some(odometry) = &frame.odometry
        && finite(&odometry.position)
        && finite(&odometry.velocity)
    {
        message.position = odometry.position.map(|v| to_i16(v, POSITION_LSB));
        message.velocity = odometry.velocity.map(|v| to_i16(v, VELOCITY_LSB));
        message.fresh |= AqwuaHilFresh::AQWUA_HIL_FRESH_ODOMETRY;
    }
    if let Some(depth) = frame.depth
        && depth.is_finite()
    {
        message.depth = depth;
        message.fresh |= AqwuaHilFresh::AQWUA_HIL_FRESH_DEPTH;
    }
    if let Some(battery) = &frame.battery
        && finite(&[battery.voltage, battery.current])
    {
        message.voltage = to_u16(battery.voltage, VOLTAGE_LSB);
        message.current = to_u16(battery.current, CURRENT_LSB);
        message.fresh |= AqwuaHilFresh::AQWUA_HIL_FRESH_BATTERY;
    }
    message
}

/// The sensor frame of a compact sample at its first tick; `base_hz` converts ticks to time.
pub fn decode_sample(message: &AQWUA_HIL_COMPACT_DATA, base_hz: u32) -> SensorFrame {
    let fresh = message.fresh;
    let period_us = 1_000_000 / u64::from(base_hz.max(1));
    SensorFrame {
        time_us: u64::from(message.tick) * period_us,
        imu: fresh
            .contains(AqwuaHilFresh::AQWUA_HIL_FRESH_IMU)
            .then(|| ImuSample {
                gyro: scale3(message.gyro, GYRO_LSB),
                accel: scale3(message.accel, ACCEL_LSB),
            }),
        depth: fresh
            .contains(AqwuaHilFresh::AQWUA_HIL_FRESH_DEPTH)
            .then_some(message.depth),
        odometry: fresh
            .contains(AqwuaHilFresh::AQWUA_HIL_FRESH_ODOMETRY)
            .then(|| OdometrySample {
                position: scale3(message.position, POSITION_LSB),
                velocity: scale3(message.velocity, VELOCITY_LSB),
            }),
        battery: fresh
            .contains(AqwuaHilFresh::AQWUA_HIL_FRESH_BATTERY)
            .then(|| BatterySample {
                voltage: f32::from(message.voltage) * VOLTAGE_LSB,
                current: f32::from(message.current) * CURRENT_LSB,
            }),
        range: None,
    }
}

/// One batch of base ticks run on a held sample: the [`SensorBus`] and [`MotorOutputs`] the
/// board hands to [`FlightStack::run_tick`] until [`Batch::is_done`].
#[derive(Debug, Clone)]
pub struct Batch {
    first_tick: u32,
    ticks: u8,
    done: u8,
    period_us: u64,
    sample: SensorFrame,
    rotor_speed: [u16; MAX_TICKS_PER_SAMPLE * ROTORS],
    armed: bool,
}

impl Batch {
    fn new(message: &AQWUA_HIL_COMPACT_DATA, base_hz: u32) -> Self {
        Batch {
            first_tick: message.tick,
            ticks: message.ticks.clamp(1, MAX_TICKS_PER_SAMPLE as u8),
            done: 0,
            period_us: 1_000_000 / u64::from(base_hz.max(1)),
            sample: decode_sample(message, base_hz),
            rotor_speed: [0; MAX_TICKS_PER_SAMPLE * ROTORS],
            armed: false,
        }
    }

    /// True once every tick of the batch has run.
    pub fn is_done(&self) -> bool {
        self.done >= self.ticks
    }

    /// Base ticks the batch covers.
    pub fn ticks(&self) -> u8 {
        self.ticks
    }
}

impl SensorBus for Batch {
    /// The held sample: the IMU on every tick, the slower sensors on the first tick only.
    fn read(&mut self) -> SensorFrame {
        let mut frame = self.sample;
        frame.time_us = (u64::from(self.first_tick) + u64::from(self.done)) * self.period_us;
        if self.done > 0 {
            frame.odometry = None;
            frame.depth = None;
            frame.battery = None;
        }
        frame
    }
}

impl MotorOutputs for Batch {
    fn write(&mut self, command: &ActuatorFrame) {
        let start = usize::from(self.done) * ROTORS;
        if let Some(slots) = self.rotor_speed.get_mut(start..start + ROTORS) {
            for (slot, speed) in slots.iter_mut().zip(command.rotor_speed) {
                *slot = if command.armed {
                    to_u16(speed.max(0.0), ROTOR_SPEED_LSB)
                } else {
                    0
                };
            }
        }
        self.armed |= command.armed;
        self.done = self.done.saturating_add(1);
    }
}

/// What the firmware must act on.
// No heap to box the batch into; the request lives on the stack for one loop iteration.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum PilRequest {
    /// Run the base ticks of this batch ([`PilVehicle::run`]), then [`PilLink::answer`] it.
    Batch(Batch),
    /// Apply with [`apply_command`], then report with [`PilLink::set_command_result`].
    Command(AQWUA_HIL_COMMAND_DATA),
}

/// Firmware end of the link: parser, encoder and the pending command result.
#[derive(Debug)]
pub struct PilLink {
    parser: FrameParser,
    encoder: FrameEncoder,
    base_hz: u32,
    command_result: AqwuaHilCommandResult,
    decode_errors: u32,
}

impl PilLink {
    /// A link for a stack ticking at `base_hz`, speaking as `system_id` / `component_id`.
    pub fn new(base_hz: u32, system_id: u8, component_id: u8) -> Self {
        PilLink {
            parser: FrameParser::new(&FIRMWARE_INBOUND),
            encoder: FrameEncoder::new(system_id, component_id),
            base_hz,
            command_result: AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_NONE,
            decode_errors: 0,
        }
    }

    /// Queues the HEARTBEAT that tells the simulator the firmware is listening.
    pub fn announce(&mut self) -> Result<(), TxFull> {
        self.encoder.send(&HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED,
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: MAVLINK_VERSION,
        })
    }

    /// Valid frames whose payload did not decode.
    pub fn decode_errors(&self) -> u32 {
        self.decode_errors
    }

    /// Consumes received bytes from the front of `input` and returns the next request
    /// (`None` once `input` is exhausted).
    pub fn receive(&mut self, input: &mut &[u8]) -> Option<PilRequest> {
        loop {
            let frame = self.parser.next_frame(input)?;
            let version = frame.header.version;
            let request = match frame.header.message_id {
                AQWUA_HIL_COMPACT_DATA::ID => AQWUA_HIL_COMPACT_DATA::deser(version, frame.payload)
                    .ok()
                    .map(|m| PilRequest::Batch(Batch::new(&m, self.base_hz))),
                AQWUA_HIL_COMMAND_DATA::ID => AQWUA_HIL_COMMAND_DATA::deser(version, frame.payload)
                    .ok()
                    .map(PilRequest::Command),
                _ => None,
            };
            match request {
                Some(request) => return Some(request),
                None => self.decode_errors = self.decode_errors.wrapping_add(1),
            }
        }
    }

    /// Records the outcome of a command for the next answer, which reports ACCEPTED only if
    /// every command since the previous answer was, else the first refusal.
    pub fn set_command_result(&mut self, result: AqwuaHilCommandResult) {
        let all_accepted_so_far = matches!(
            self.command_result,
            AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_NONE
                | AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_ACCEPTED
        );
        if all_accepted_so_far {
            self.command_result = result;
        }
    }

    /// Queues the answer to a finished batch, with the vehicle's status and measured timing
    /// after it (`None` before a START: the batch is answered with stopped rotors).
    pub fn answer(&mut self, batch: &Batch, vehicle: Option<&PilVehicle>) -> Result<(), TxFull> {
        let mut message = AQWUA_HIL_ACTUATORS_DATA {
            tick: batch.first_tick,
            ticks: batch.done.min(batch.ticks),
            rotor_speed: batch.rotor_speed,
            command_result: self.command_result,
            ..AQWUA_HIL_ACTUATORS_DATA::DEFAULT
        };
        if let Some(vehicle) = vehicle {
            encode_timing(&mut message, &vehicle.timing.summary());
            let status = vehicle.stack.status();
            let q = status.estimate.attitude;
            let p = status.estimate.position;
            message.attitude = [q.w, q.i, q.j, q.k];
            message.position = [p.x, p.y, p.z];
            message.mode = mode_code(status.mode);
            message.trajectory_complete = u8::from(status.trajectory_complete);
        }
        self.command_result = AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_NONE;
        self.encoder.send(&message)
    }

    /// Bytes waiting for the UART.
    pub fn pending_tx(&self) -> &[u8] {
        self.encoder.pending()
    }

    /// Removes `count` transmitted bytes.
    pub fn consume_tx(&mut self, count: usize) {
        self.encoder.consume(count);
    }
}

fn mode_code(mode: FlightMode) -> u8 {
    match mode {
        FlightMode::Disarmed => 0,
        FlightMode::Hold => 1,
        FlightMode::Trajectory => 2,
    }
}

fn refusal(refusal: Refusal) -> AqwuaHilCommandResult {
    match refusal {
        Refusal::Flight(CommandError::EstimatorNotReady) => {
            AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_ESTIMATOR_NOT_READY
        }
        Refusal::Flight(CommandError::NotArmed) | Refusal::NotArmed => {
            AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_NOT_ARMED
        }
        Refusal::Flight(CommandError::InvalidTarget) | Refusal::NoMission | Refusal::ItemRange => {
            AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_INVALID
        }
        Refusal::Flight(CommandError::TrajectoryFailed | CommandError::FailsafeHold)
        | Refusal::InFlight(_) => AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_FAILED,
    }
}

/// The flight stack a board flies over the link, its commander, and the measured timing of
/// both since START.
#[derive(Debug)]
pub struct PilVehicle {
    /// The flight stack.
    pub stack: FlightStack,
    /// Its commander.
    pub commander: Commander,
    /// Instructions of every base tick and the worst commander call ([`PilVehicle::run_timed`],
    /// [`apply_timed_command`]).
    pub timing: TickStats,
}

impl PilVehicle {
    /// Runs every tick of `batch`, then follows the commanded goal.
    pub fn run(&mut self, batch: &mut Batch) {
        while !batch.is_done() {
            self.stack.run_tick(batch);
        }
        let _events = self.commander.follow(&mut self.stack, NO_GOALS);
    }

    /// [`PilVehicle::run`], timing every base tick (sensor intake to rotor command) and the
    /// commander's follow-up with `clock`.
    pub fn run_timed(&mut self, batch: &mut Batch, clock: &mut impl Stopwatch) {
        while !batch.is_done() {
            clock.start();
            self.stack.run_tick(batch);
            let instructions = clock.elapsed_instructions();
            self.timing.record_tick(instructions);
        }
        clock.start();
        let _events = self.commander.follow(&mut self.stack, NO_GOALS);
        let instructions = clock.elapsed_instructions();
        self.timing.record_commander(instructions);
    }
}

/// [`apply_command`], timing it with `clock` as a commander call unless it is START (which
/// builds a fresh vehicle and its statistics).
pub fn apply_timed_command(
    vehicle: &mut Option<PilVehicle>,
    command: &AQWUA_HIL_COMMAND_DATA,
    clock: &mut impl Stopwatch,
) -> AqwuaHilCommandResult {
    clock.start();
    let result = apply_command(vehicle, command);
    let instructions = clock.elapsed_instructions();
    if command.command != AqwuaHilCommandKind::AQWUA_HIL_COMMAND_START
        && let Some(vehicle) = vehicle.as_mut()
    {
        vehicle.timing.record_commander(instructions);
    }
    result
}

/// Writes the timing figures into the answer's extension fields.
fn encode_timing(message: &mut AQWUA_HIL_ACTUATORS_DATA, timing: &TimingSummary) {
    message.timed_ticks = timing.ticks;
    message.tick_worst = timing.worst;
    message.tick_p99 = timing.p99;
    message.tick_sum = timing.sum;
    message.tick_overruns = timing.overruns;
    message.tick_missed = timing.missed;
    message.commander_worst = timing.commander_worst;
}

/// The timing figures of an answer (all zero from a firmware that does not time).
fn decode_timing(message: &AQWUA_HIL_ACTUATORS_DATA) -> TimingSummary {
    TimingSummary {
        ticks: message.timed_ticks,
        worst: message.tick_worst,
        p99: message.tick_p99,
        sum: message.tick_sum,
        overruns: message.tick_overruns,
        missed: message.tick_missed,
        commander_worst: message.commander_worst,
    }
}

/// The link carries no goal list: goals come one at a time (FLY_TO).
const NO_GOALS: &[[f32; 3]] = &[];

/// The commander's command of a link command (`None` for START, which is the link's own).
/// A DISARM is forced: the simulator stops a run in flight.
pub fn command_of(command: &AQWUA_HIL_COMMAND_DATA) -> Option<Command> {
    match command.command {
        AqwuaHilCommandKind::AQWUA_HIL_COMMAND_ARM => Some(Command::Arm { force: false }),
        AqwuaHilCommandKind::AQWUA_HIL_COMMAND_DISARM => Some(Command::Disarm { force: true }),
        AqwuaHilCommandKind::AQWUA_HIL_COMMAND_HOLD => Some(Command::Hold {
            target: command.target,
        }),
        AqwuaHilCommandKind::AQWUA_HIL_COMMAND_FLY_TO => Some(Command::FlyTo {
            target: command.target,
        }),
        AqwuaHilCommandKind::AQWUA_HIL_COMMAND_START => None,
    }
}

/// The link command that carries `command` from the simulator, with its target, m (the
/// inverse of [`command_of`]; `None` for what the compact link does not carry: a forced
/// arm or disarm, mission start and return).
pub fn link_command(command: Command) -> Option<(AqwuaHilCommandKind, [f32; 3])> {
    match command {
        Command::Arm { force: false } => {
            Some((AqwuaHilCommandKind::AQWUA_HIL_COMMAND_ARM, [0.0; 3]))
        }
        Command::Disarm { force: false } => {
            Some((AqwuaHilCommandKind::AQWUA_HIL_COMMAND_DISARM, [0.0; 3]))
        }
        Command::Hold { target } => Some((AqwuaHilCommandKind::AQWUA_HIL_COMMAND_HOLD, target)),
        Command::FlyTo { target } => Some((AqwuaHilCommandKind::AQWUA_HIL_COMMAND_FLY_TO, target)),
        _ => None,
    }
}

/// Applies a link command: START replaces the vehicle with a fresh, disarmed one (default
/// loop rates and parameters, the water surface at the command's `water_level`); the others
/// go to its commander.
pub fn apply_command(
    vehicle: &mut Option<PilVehicle>,
    command: &AQWUA_HIL_COMMAND_DATA,
) -> AqwuaHilCommandResult {
    let accepted = AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_ACCEPTED;
    let Some(decided) = command_of(command) else {
        if !command.water_level.is_finite() {
            return AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_INVALID;
        }
        let config = FlightConfig {
            water_level: command.water_level,
            ..FlightConfig::default()
        };
        return match FlightStack::new(config, FlightParams::default()) {
            Ok(stack) => {
                *vehicle = Some(PilVehicle {
                    stack,
                    commander: Commander::new(),
                    timing: TickStats::new(),
                });
                accepted
            }
            Err(_) => AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_FAILED,
        };
    };
    let Some(PilVehicle {
        stack, commander, ..
    }) = vehicle.as_mut()
    else {
        return AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_NOT_STARTED;
    };
    let (result, _events) = commander.command(decided, stack, NO_GOALS);
    result.map_or_else(refusal, |()| accepted)
}

/// The firmware's answer to one sample, decoded on the simulator side.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// First base tick of the batch.
    pub tick: u32,
    /// Rotor commands, rad/s, one row per tick run.
    pub rotor_speed: heapless::Vec<[f32; ROTORS], MAX_TICKS_PER_SAMPLE>,
    /// Estimated attitude (w, x, y, z).
    pub attitude: [f32; 4],
    /// Estimated position, m.
    pub position: [f32; 3],
    /// Flight mode after the batch.
    pub mode: FlightMode,
    /// True once the current trajectory has ended.
    pub trajectory_complete: bool,
    /// Outcome of the command sent before the sample.
    pub command_result: AqwuaHilCommandResult,
    /// The board's measured timing since START.
    pub timing: TimingSummary,
}

impl Answer {
    /// Decodes an AQWUA_HIL_ACTUATORS message (`None` for an unknown mode).
    pub fn decode(message: &AQWUA_HIL_ACTUATORS_DATA) -> Option<Self> {
        let mode = match message.mode {
            0 => FlightMode::Disarmed,
            1 => FlightMode::Hold,
            2 => FlightMode::Trajectory,
            _ => return None,
        };
        let ticks = usize::from(message.ticks).min(MAX_TICKS_PER_SAMPLE);
        let rotor_speed = message
            .rotor_speed
            .chunks_exact(ROTORS)
            .take(ticks)
            .map(|row| {
                let mut speeds = [0.0f32; ROTORS];
                for (out, &count) in speeds.iter_mut().zip(row) {
                    *out = f32::from(count) * ROTOR_SPEED_LSB;
                }
                speeds
            })
            .collect();
        Some(Answer {
            tick: message.tick,
            rotor_speed,
            attitude: message.attitude,
            position: message.position,
            mode,
            trajectory_complete: message.trajectory_complete != 0,
            command_result: message.command_result,
            timing: decode_timing(message),
        })
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use crate::link::frame::FrameParser;
    use shared::mavlink::MavlinkVersion;

    fn frame() -> SensorFrame {
        SensorFrame {
            time_us: 40_000,
            imu: Some(ImuSample {
                gyro: [0.1234, -2.5, 16.0],
                accel: [0.3, -0.2, -9.81],
            }),
            depth: Some(1.25),
            odometry: Some(OdometrySample {
                position: [1.0, -2.0, 3.0005],
                velocity: [0.5, 0.0, -0.25],
            }),
            battery: Some(BatterySample {
                voltage: 22.2,
                current: 41.7,
            }),
            range: None,
        }
    }

    #[test]
    fn link_commands_round_trip_through_command_of() {
        for command in [
            Command::Arm { force: false },
            Command::Hold {
                target: [1.0, -2.0, 3.0],
            },
            Command::FlyTo {
                target: [0.5, 0.0, -1.5],
            },
        ] {
            let (kind, target) = link_command(command).unwrap();
            let message = AQWUA_HIL_COMMAND_DATA {
                target,
                water_level: 0.0,
                command: kind,
            };
            assert_eq!(command_of(&message), Some(command));
        }
        // The link's DISARM stops the rotors whatever the state (a forced disarm).
        let (kind, _) = link_command(Command::Disarm { force: false }).unwrap();
        assert_eq!(kind, AqwuaHilCommandKind::AQWUA_HIL_COMMAND_DISARM);
        assert_eq!(link_command(Command::Arm { force: true }), None);
        assert_eq!(link_command(Command::ReturnToStart), None);
    }

    /// A stopwatch that reads 1,000 instructions more on every measurement.
    struct Ramp(u32);

    impl Stopwatch for Ramp {
        fn start(&mut self) {}
        fn elapsed_instructions(&mut self) -> u32 {
            self.0 += 1_000;
            self.0
        }
    }

    #[test]
    fn timing_round_trips_through_the_answer() {
        let mut link = PilLink::new(1000, 1, 1);
        let mut vehicle = None;
        let mut clock = Ramp(0);
        let start = AQWUA_HIL_COMMAND_DATA {
            target: [0.0; 3],
            water_level: 1.0e3,
            command: AqwuaHilCommandKind::AQWUA_HIL_COMMAND_START,
        };
        apply_timed_command(&mut vehicle, &start, &mut clock);
        let arm = AQWUA_HIL_COMMAND_DATA {
            command: AqwuaHilCommandKind::AQWUA_HIL_COMMAND_ARM,
            ..start
        };
        // START is not a commander call; the refused ARM is (2,000 instructions).
        apply_timed_command(&mut vehicle, &arm, &mut clock);
        let mut batch = Batch::new(&encode_sample(&frame(), 0, 20), 1000);
        let v = vehicle.as_mut().unwrap();
        v.run_timed(&mut batch, &mut clock);
        // Ticks of 3,000 to 22,000 instructions, then the follow-up at 23,000.
        let want = v.timing.summary();
        assert_eq!(want.ticks, 20);
        assert_eq!(want.worst, 22_000);
        assert_eq!(want.sum, (3..=22).map(|k| k * 1_000).sum::<u64>());
        assert_eq!(want.overruns, 1);
        assert_eq!(want.commander_worst, 23_000);
        assert_eq!(want.p99, 22_000);
        link.answer(&batch, Some(&*v)).unwrap();
        let mut reply: &[u8] = link.pending_tx();
        let mut parser = FrameParser::new(&SIMULATOR_INBOUND);
        let frame = parser.next_frame(&mut reply).unwrap();
        let message = AQWUA_HIL_ACTUATORS_DATA::deser(MavlinkVersion::V2, frame.payload).unwrap();
        assert_eq!(Answer::decode(&message).unwrap().timing, want);
    }

    #[test]
    fn sample_round_trips_within_half_a_count() {
        let original = frame();
        let decoded = decode_sample(&encode_sample(&original, 40, 10), 1000);
        assert_eq!(decoded.time_us, 40_000);
        let (a, b) = (original.imu.unwrap(), decoded.imu.unwrap());
        for (x, y) in a.gyro.iter().zip(b.gyro) {
            assert!((x - y).abs() <= GYRO_LSB / 2.0 + 1e-6, "{x} vs {y}");
        }
        for (x, y) in a.accel.iter().zip(b.accel) {
            assert!((x - y).abs() <= ACCEL_LSB / 2.0 + 1e-6, "{x} vs {y}");
        }
        let (a, b) = (original.odometry.unwrap(), decoded.odometry.unwrap());
        for (x, y) in a.position.iter().zip(b.position) {
            assert!((x - y).abs() <= POSITION_LSB / 2.0 + 1e-6, "{x} vs {y}");
        }
        for (x, y) in a.velocity.iter().zip(b.velocity) {
            assert!((x - y).abs() <= VELOCITY_LSB / 2.0 + 1e-6, "{x} vs {y}");
        }
        assert_eq!(decoded.depth, Some(1.25));
        let battery = decoded.battery.unwrap();
        assert!((battery.voltage - 22.2).abs() <= VOLTAGE_LSB);
        assert!((battery.current - 41.7).abs() <= CURRENT_LSB);
    }

    #[test]
    fn out_of_range_saturates_and_non_finite_goes_stale() {
        let mut original = frame();
        original.odometry = Some(OdometrySample {
            position: [100.0, -100.0, 0.0],
            velocity: [0.0; 3],
        });
        original.imu = Some(ImuSample {
            gyro: [f32::NAN, 0.0, 0.0],
            accel: [0.0; 3],
        });
        original.depth = Some(f32::INFINITY);
        let decoded = decode_sample(&encode_sample(&original, 0, 1), 1000);
        let odometry = decoded.odometry.unwrap();
        assert!((odometry.position[0] - POSITION_RANGE).abs() < 1e-6);
        assert!((odometry.position[1] + POSITION_RANGE + POSITION_LSB).abs() < 1e-6);
        assert_eq!(decoded.imu, None);
        assert_eq!(decoded.depth, None);
    }

    #[test]
    fn compact_frame_fits_the_slow_uart() {
        let mut encoder = FrameEncoder::new(255, 0);
        encoder.send(&encode_sample(&frame(), 1, 10)).unwrap();
        // 10 header + 38 payload + 2 checksum bytes.
        assert_eq!(encoder.pending().len(), 50);
    }

    #[test]
    fn batch_holds_the_imu_and_delivers_slow_sensors_once() {
        let message = encode_sample(&frame(), 40, 5);
        let mut batch = Batch::new(&message, 1000);
        let mut frames = std::vec::Vec::new();
        while !batch.is_done() {
            frames.push(batch.read());
            batch.write(&ActuatorFrame {
                rotor_speed: [500.0, 501.0, 502.0, 503.0],
                armed: true,
            });
        }
        assert_eq!(frames.len(), 5);
        for (i, f) in frames.iter().enumerate() {
            assert_eq!(f.time_us, 40_000 + 1_000 * i as u64);
            assert_eq!(f.imu, frames[0].imu);
            assert_eq!(f.odometry.is_some(), i == 0);
            assert_eq!(f.depth.is_some(), i == 0);
            assert_eq!(f.battery.is_some(), i == 0);
        }
    }

    #[test]
    fn stack_flies_through_the_link_like_in_process() {
        // The same samples through the link and straight into a second stack give the same
        // rotor commands up to the link's quantisation.
        let mut link = PilLink::new(1000, 1, 1);
        let mut stack = None;
        let start = AQWUA_HIL_COMMAND_DATA {
            target: [0.0; 3],
            water_level: 1.0e3,
            command: AqwuaHilCommandKind::AQWUA_HIL_COMMAND_START,
        };
        assert_eq!(
            apply_command(&mut stack, &start),
            AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_ACCEPTED
        );
        let arm = AQWUA_HIL_COMMAND_DATA {
            command: AqwuaHilCommandKind::AQWUA_HIL_COMMAND_ARM,
            ..start
        };
        assert_eq!(
            apply_command(&mut stack, &arm),
            AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_ESTIMATOR_NOT_READY
        );
        let mut reference = FlightStack::new(
            FlightConfig {
                water_level: 1.0e3,
                ..FlightConfig::default()
            },
            FlightParams::default(),
        )
        .unwrap();
        let hover = SensorFrame {
            imu: Some(ImuSample {
                gyro: [0.0; 3],
                accel: [0.0, 0.0, -9.81],
            }),
            odometry: Some(OdometrySample::default()),
            depth: Some(0.0),
            ..frame()
        };
        let mut parser = FrameParser::new(&SIMULATOR_INBOUND);
        let mut host = FrameEncoder::new(255, 0);
        let mut tick = 0u32;
        for exchange in 0..30 {
            if exchange == 10 {
                host.send(&arm).unwrap();
                reference.arm().unwrap();
            }
            host.send(&encode_sample(&hover, tick, 10)).unwrap();
            let mut input: &[u8] = host.pending();
            let mut answered = false;
            while let Some(request) = link.receive(&mut input) {
                match request {
                    PilRequest::Command(c) => {
                        let result = apply_command(&mut stack, &c);
                        link.set_command_result(result);
                    }
                    PilRequest::Batch(mut batch) => {
                        let vehicle = stack.as_mut().unwrap();
                        vehicle.run(&mut batch);
                        link.answer(&batch, Some(&*vehicle)).unwrap();
                        answered = true;
                    }
                }
            }
            assert!(answered);
            let consumed = host.pending().len();
            host.consume(consumed);
            let mut reply: &[u8] = link.pending_tx();
            let frame = parser.next_frame(&mut reply).unwrap();
            let message =
                AQWUA_HIL_ACTUATORS_DATA::deser(MavlinkVersion::V2, frame.payload).unwrap();
            let answer = Answer::decode(&message).unwrap();
            let sent = link.pending_tx().len();
            link.consume_tx(sent);
            assert_eq!(answer.tick, tick);
            assert_eq!(answer.rotor_speed.len(), 10);
            if exchange == 10 {
                assert_eq!(
                    answer.command_result,
                    AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_ACCEPTED
                );
            }
            let quantised = decode_sample(&encode_sample(&hover, tick, 10), 1000);
            let mut held = Batch::new(&encode_sample(&quantised, tick, 10), 1000);
            for row in &answer.rotor_speed {
                let command = reference.step(&held.read());
                held.write(&command);
                for (got, want) in row.iter().zip(command.rotor_speed) {
                    assert!((got - want).abs() <= ROTOR_SPEED_LSB / 2.0 + 1e-3);
                }
            }
            assert_eq!(answer.mode == FlightMode::Hold, exchange >= 10);
            tick += 10;
        }
    }
}
