//! Processor-in-the-loop: the firmware runs on an emulated Cortex-M4F (QEMU `netduinoplus2`,
//! STM32F405, the `board-qemu` crate) and flies the simulated vehicle through USART1.
//!
//! QEMU's UART carries only a few kB/s toward the firmware, so the link exchanges compact
//! frames (`firmware::link::pil`): one 50-byte AQWUA_HIL_COMPACT sample per exchange, on
//! which the firmware runs [`QemuConfig::ticks_per_exchange`] base ticks with the sample held,
//! answering with the rotor command of every tick. The physics then steps the same ticks in
//! lockstep. Compared with the in-process simulator, the firmware sees the IMU at the
//! exchange rate (zero-order hold) instead of every tick, the sensor values quantised to the
//! compact frame's resolution, and its default parameters; everything else, loop rates and
//! code included, is the same. `docs/qemu.md` has the details and the measured rates.
//!
//! QEMU runs with `-icount shift=0`: its virtual clock advances 1 ns per guest instruction, so
//! the board's SysTick counts instructions and every answer carries the control chain's
//! measured timing since START ([`TimingSummary`], converted to cycles of a 168 MHz
//! STM32F405 by `firmware::timing`; [`timing_line`], [`timing_json`]).

use crate::energy::EnergyMeter;
use crate::maneuver::{ManeuverError, ManeuverResult, ManeuverSpec, scripted_start, settle};
use crate::physics::{Physics, PhysicsConfig, RigidBodyState};
use crate::sensors::Sensors;
use crate::sim::{FirmwareView, Pilot, SimError, SimulatedHardware};
use firmware::commander::Command as VehicleCommand;
use firmware::flight::FlightMode;
use firmware::hal::{ActuatorFrame, MotorOutputs, SensorBus, SensorFrame};
use firmware::link::frame::{FrameEncoder, FrameParser};
use firmware::link::pil::{
    Answer, MAX_TICKS_PER_SAMPLE, POSITION_RANGE, SIMULATOR_INBOUND, encode_sample,
};
use firmware::params::FlightParams;
use firmware::timing::{self, TimingSummary};
use nalgebra::{Quaternion, UnitQuaternion};
use shared::mavlink::MessageData;
use shared::mavlink::aqwua::{
    AQWUA_HIL_ACTUATORS_DATA, AQWUA_HIL_COMMAND_DATA, AqwuaHilCommandKind, AqwuaHilCommandResult,
    HEARTBEAT_DATA,
};
use std::io::{Read, Write};
use std::net::{Ipv4Addr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Base ticks per exchange by default: 10 ticks of 1 ms, a 100 Hz exchange.
pub const DEFAULT_TICKS_PER_EXCHANGE: u8 = 10;
/// The board ELF, relative to the workspace root, as `cargo build -p board-qemu --release
/// --target thumbv7em-none-eabihf --target-dir target/board` writes it.
pub const BOARD_ELF: &str = "target/board/thumbv7em-none-eabihf/release/board-qemu";
/// The emulator executable (Debian/Ubuntu package `qemu-system-arm`).
pub const QEMU_PROGRAM: &str = "qemu-system-arm";
/// Longest wait for QEMU to connect its serial port to our listener, or for one firmware
/// answer.
pub const LINK_TIMEOUT: Duration = Duration::from_secs(20);
/// System and component id of the simulator on the link.
const SIMULATOR_ID: (u8, u8) = (255, 0);

/// The board ELF in this workspace ([`BOARD_ELF`] under the workspace root).
pub fn default_elf() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(BOARD_ELF)
}

/// True when `qemu-system-arm` can be started.
pub fn qemu_available() -> bool {
    Command::new(QEMU_PROGRAM)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// How to run the firmware under QEMU.
#[derive(Debug, Clone, clap::Args)]
pub struct QemuConfig {
    /// Board ELF for `--link qemu` (default: the workspace's target/board build).
    #[arg(long = "qemu-elf", value_name = "ELF", default_value_os_t = default_elf())]
    pub elf: PathBuf,
    /// Base ticks (1 ms each) the firmware runs per exchange with `--link qemu`, 1 to 20.
    #[arg(long = "exchange-ticks", value_name = "N", default_value_t = DEFAULT_TICKS_PER_EXCHANGE,
          value_parser = clap::value_parser!(u8).range(1..=MAX_TICKS_PER_SAMPLE as i64))]
    pub ticks_per_exchange: u8,
}

impl Default for QemuConfig {
    fn default() -> Self {
        QemuConfig {
            elf: default_elf(),
            ticks_per_exchange: DEFAULT_TICKS_PER_EXCHANGE,
        }
    }
}

/// A processor-in-the-loop run that failed.
#[derive(Debug)]
pub enum QemuError {
    /// The maneuver itself was invalid or refused.
    Maneuver(ManeuverError),
    /// QEMU or the ELF could not be started.
    Launch(String),
    /// The link broke or the firmware answered out of step; the text ends with QEMU's output.
    Link(String),
}

impl core::fmt::Display for QemuError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            QemuError::Maneuver(e) => write!(f, "{e}"),
            QemuError::Launch(why) => write!(f, "starting QEMU: {why}"),
            QemuError::Link(why) => write!(f, "QEMU link: {why}"),
        }
    }
}

impl std::error::Error for QemuError {}

/// Traffic of one run, and the board's measured timing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkStats {
    /// Samples exchanged.
    pub exchanges: u64,
    /// Bytes sent to the firmware.
    pub bytes_to_firmware: u64,
    /// Bytes received from the firmware.
    pub bytes_from_firmware: u64,
    /// Wall-clock time spent in exchanges (sending to answer received), s.
    pub exchange_wall_s: f64,
    /// The control chain's timing on the emulated board since START, from the last answer.
    pub timing: TimingSummary,
}

impl LinkStats {
    /// Bytes per second toward the firmware while exchanging.
    pub fn to_firmware_rate(&self) -> f64 {
        self.bytes_to_firmware as f64 / self.exchange_wall_s.max(1e-9)
    }

    /// Exchanges per wall-clock second.
    pub fn exchange_rate(&self) -> f64 {
        self.exchanges as f64 / self.exchange_wall_s.max(1e-9)
    }
}

/// Longest wait, after the link failed, for QEMU to exit and its last output (a panic
/// message of the firmware) to be read before the error quotes it.
const EXIT_GRACE: Duration = Duration::from_secs(1);

/// What the threads around a running QEMU report.
#[derive(Debug)]
enum BoardEvent {
    /// QEMU's serial client connected to the simulator's listener (or accepting failed).
    Connected(std::io::Result<TcpStream>),
    /// One of QEMU's output streams closed: it exited, and that stream is all read.
    OutputClosed,
}

/// A running QEMU with the board firmware, connected through its USART1. Killed on drop.
#[derive(Debug)]
pub struct QemuBoard {
    child: Child,
    stream: TcpStream,
    parser: FrameParser,
    encoder: FrameEncoder,
    output: Arc<Mutex<String>>,
    events: Receiver<BoardEvent>,
    /// Output streams seen closed (stdout and stderr: 2 when QEMU is gone and all is read).
    outputs_closed: u8,
    stats: LinkStats,
}

impl Drop for QemuBoard {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Collects what QEMU prints (the firmware's semihosting lines, a panic message), and reports
/// the stream's end.
fn drain_into(
    mut source: impl Read + Send + 'static,
    sink: Arc<Mutex<String>>,
    events: Sender<BoardEvent>,
) {
    std::thread::spawn(move || {
        let mut chunk = [0u8; 512];
        while let Ok(n) = source.read(&mut chunk) {
            if n == 0 {
                break;
            }
            if let Ok(mut text) = sink.lock() {
                text.push_str(&String::from_utf8_lossy(chunk.get(..n).unwrap_or(&[])));
            }
        }
        let _ = events.send(BoardEvent::OutputClosed);
    });
}

/// Starts QEMU on `elf` with USART1 as a TCP client of `port` on the loopback interface.
fn spawn_qemu(elf: &Path, port: u16) -> Result<Child, QemuError> {
    Command::new(QEMU_PROGRAM)
        .args([
            "-machine",
            "netduinoplus2",
            "-nographic",
            "-monitor",
            "none",
        ])
        .arg("-serial")
        .arg(format!("tcp:127.0.0.1:{port},server=off,nodelay=on"))
        .args(["-semihosting-config", "enable=on,target=native"])
        // Virtual time advances 1 ns per instruction: SysTick counts instructions
        // (firmware::timing), the same figures on every run.
        .args(["-icount", "shift=0"])
        .arg("-kernel")
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            QemuError::Launch(format!(
                "{QEMU_PROGRAM}: {e} (install it: apt-get install qemu-system-arm)"
            ))
        })
}

impl QemuBoard {
    /// Starts QEMU on `elf` with USART1 connected to a local TCP listener of ours.
    ///
    /// The listener is bound (to a port the system picks) before QEMU starts and held until
    /// QEMU's serial client has connected, so no other process can take the port in between;
    /// QEMU connects at start-up (`server=off`), and exits if it cannot.
    pub fn launch(elf: &Path) -> Result<Self, QemuError> {
        if !elf.is_file() {
            return Err(QemuError::Launch(format!(
                "no board ELF at {} (build it with `cargo build -p board-qemu --release \
                 --target thumbv7em-none-eabihf --target-dir target/board`)",
                elf.display()
            )));
        }
        let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))
            .map_err(|e| QemuError::Launch(format!("listening on a local port: {e}")))?;
        let port = listener
            .local_addr()
            .map_err(|e| QemuError::Launch(format!("the listener's port: {e}")))?
            .port();
        let mut child = spawn_qemu(elf, port)?;
        let (events_tx, events) = mpsc::channel();
        let output = Arc::new(Mutex::new(String::new()));
        if let Some(stdout) = child.stdout.take() {
            drain_into(stdout, Arc::clone(&output), events_tx.clone());
        }
        if let Some(stderr) = child.stderr.take() {
            drain_into(stderr, Arc::clone(&output), events_tx.clone());
        }
        let accepting = events_tx;
        std::thread::spawn(move || {
            let accepted = listener.accept().map(|(stream, _)| stream);
            let _ = accepting.send(BoardEvent::Connected(accepted));
        });
        let mut outputs_closed = 0;
        let connected = loop {
            match events.recv_timeout(LINK_TIMEOUT) {
                Ok(BoardEvent::Connected(accepted)) => break accepted.map_err(|e| e.to_string()),
                Ok(BoardEvent::OutputClosed) => {
                    outputs_closed += 1;
                    if outputs_closed == 2 {
                        break Err("QEMU exited before it connected".to_string());
                    }
                }
                Err(_) => break Err(format!("QEMU did not connect within {LINK_TIMEOUT:?}")),
            }
        };
        let stream = match connected {
            Ok(stream) => stream,
            Err(why) => {
                let _ = child.kill();
                let _ = child.wait();
                // Ends the accepting thread (it holds the listener) if QEMU never connected.
                let _ = TcpStream::connect((Ipv4Addr::LOCALHOST, port));
                let log = output.lock().map(|t| t.clone()).unwrap_or_default();
                return Err(QemuError::Launch(format!(
                    "no serial connection to port {port} ({why}); QEMU said: {}",
                    log.trim()
                )));
            }
        };
        let mut board = QemuBoard {
            child,
            stream,
            parser: FrameParser::new(&SIMULATOR_INBOUND),
            encoder: FrameEncoder::new(SIMULATOR_ID.0, SIMULATOR_ID.1),
            output,
            events,
            outputs_closed,
            stats: LinkStats::default(),
        };
        board
            .stream
            .set_nodelay(true)
            .and_then(|()| board.stream.set_read_timeout(Some(LINK_TIMEOUT)))
            .map_err(|e| QemuError::Launch(format!("socket set-up: {e}")))?;
        board.wait_for_heartbeat()?;
        Ok(board)
    }

    /// Traffic so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// What QEMU has printed so far (semihosting output of the firmware).
    pub fn output(&self) -> String {
        self.output.lock().map(|t| t.clone()).unwrap_or_default()
    }

    fn link_error(&mut self, why: impl core::fmt::Display) -> QemuError {
        // A firmware that panicked prints why and QEMU exits: wait (a bounded time) for both
        // output streams to close, so that the message is quoted whole.
        let deadline = Instant::now() + EXIT_GRACE;
        while self.outputs_closed < 2 {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(BoardEvent::OutputClosed) => self.outputs_closed += 1,
                Ok(BoardEvent::Connected(_)) => {}
                Err(_) => break,
            }
        }
        let status = match self.child.try_wait() {
            Ok(Some(status)) => format!("QEMU exited ({status})"),
            _ => "QEMU still running".to_string(),
        };
        QemuError::Link(format!(
            "{why}; {status}; QEMU said: {}",
            self.output().trim()
        ))
    }

    /// Waits for the firmware's HEARTBEAT: its UART receives from then on.
    fn wait_for_heartbeat(&mut self) -> Result<(), QemuError> {
        let mut chunk = [0u8; 64];
        loop {
            let n = match self.stream.read(&mut chunk) {
                Ok(0) => return Err(self.link_error("the firmware closed the serial link")),
                Ok(n) => n,
                Err(e) => return Err(self.link_error(format!("waiting for HEARTBEAT: {e}"))),
            };
            self.stats.bytes_from_firmware += n as u64;
            let mut input = chunk.get(..n).unwrap_or(&[]);
            while let Some(frame) = self.parser.next_frame(&mut input) {
                if frame.header.message_id == HEARTBEAT_DATA::ID {
                    return Ok(());
                }
            }
        }
    }

    /// Queues a command; it is sent with, and applied before, the next sample.
    pub fn command(&mut self, command: AqwuaHilCommandKind, target: [f32; 3], water_level: f32) {
        let message = AQWUA_HIL_COMMAND_DATA {
            target,
            water_level,
            command,
        };
        // The encoder's buffer holds many frames; it is emptied at every exchange.
        let _queued = self.encoder.send(&message);
    }

    /// Sends `frame` as the sample of base ticks `tick..tick + ticks` and waits for the
    /// firmware's answer.
    pub fn exchange(
        &mut self,
        frame: &SensorFrame,
        tick: u32,
        ticks: u8,
    ) -> Result<Answer, QemuError> {
        let started = Instant::now();
        if self
            .encoder
            .send(&encode_sample(frame, tick, ticks))
            .is_err()
        {
            return Err(self.link_error("transmit buffer full"));
        }
        let pending = self.encoder.pending().len();
        if let Err(e) = self.stream.write_all(self.encoder.pending()) {
            return Err(self.link_error(format!("sending: {e}")));
        }
        self.encoder.consume(pending);
        self.stats.bytes_to_firmware += pending as u64;
        let mut chunk = [0u8; 512];
        let answer = 'frames: loop {
            let n = match self.stream.read(&mut chunk) {
                Ok(0) => return Err(self.link_error("the firmware closed the serial link")),
                Ok(n) => n,
                Err(e) => return Err(self.link_error(format!("waiting for tick {tick}: {e}"))),
            };
            self.stats.bytes_from_firmware += n as u64;
            let mut input = chunk.get(..n).unwrap_or(&[]);
            while let Some(frame) = self.parser.next_frame(&mut input) {
                let decoded = AQWUA_HIL_ACTUATORS_DATA::deser(frame.header.version, frame.payload)
                    .ok()
                    .and_then(|m| Answer::decode(&m));
                if let Some(answer) = decoded {
                    if !input.is_empty() {
                        return Err(self.link_error("bytes after the answer"));
                    }
                    break 'frames answer;
                }
            }
        };
        self.stats.exchanges += 1;
        self.stats.exchange_wall_s += started.elapsed().as_secs_f64();
        self.stats.timing = answer.timing;
        if answer.tick != tick || answer.rotor_speed.len() != usize::from(ticks) {
            return Err(self.link_error(format!(
                "answer for ticks {}+{} to the sample of ticks {tick}+{ticks}",
                answer.tick,
                answer.rotor_speed.len()
            )));
        }
        Ok(answer)
    }
}

/// The simulated world around the firmware in QEMU, stepped in lockstep batches: one
/// exchange (a sample, the firmware's rows of rotor commands) every
/// [`QemuConfig::ticks_per_exchange`] ticks, the physics stepping one row per tick.
#[derive(Debug)]
pub struct PilSimulation {
    /// The emulated board.
    pub board: QemuBoard,
    /// Physics, sensors and energy meter.
    pub hardware: SimulatedHardware,
    /// The firmware's last answer.
    pub last: Option<Answer>,
    /// The next row of `last` to fly.
    row: usize,
    /// What the commands queued for the next exchange were (checked in its answer).
    awaiting: Option<&'static str>,
    ticks_per_exchange: u8,
    tick: u32,
    step_us: u64,
}

impl PilSimulation {
    /// Starts QEMU and a fresh flight stack on it, the vehicle in `initial` state.
    pub fn new(
        config: &QemuConfig,
        physics: PhysicsConfig,
        sensors: Sensors,
        initial: RigidBodyState,
    ) -> Result<Self, QemuError> {
        let mut board = QemuBoard::launch(&config.elf)?;
        let flight = physics.flight_config();
        let mut world = Physics::new(physics);
        world.set_state(initial);
        let energy = EnergyMeter::new(&world);
        board.command(
            AqwuaHilCommandKind::AQWUA_HIL_COMMAND_START,
            [0.0; 3],
            flight.water_level,
        );
        let sim = PilSimulation {
            board,
            hardware: SimulatedHardware::from_parts(world, sensors, energy, initial.rotor_speeds),
            last: None,
            row: 0,
            awaiting: Some("start"),
            ticks_per_exchange: config
                .ticks_per_exchange
                .clamp(1, MAX_TICKS_PER_SAMPLE as u8),
            tick: 0,
            step_us: 1_000_000 / u64::from(flight.rates.base_hz),
        };
        Ok(sim)
    }

    /// The control chain's measured timing on the board since START, from the last answer
    /// (print it with [`timing_line`]).
    pub fn timing(&self) -> TimingSummary {
        self.board.stats().timing
    }

    /// One exchange: sample the sensors and let the firmware run its ticks; a refusal of
    /// the commands sent with it is an error.
    fn exchange(&mut self) -> Result<(), QemuError> {
        let frame = self.hardware.read();
        let answer = self
            .board
            .exchange(&frame, self.tick, self.ticks_per_exchange)?;
        let result = answer.command_result;
        self.last = Some(answer);
        self.row = 0;
        if let Some(what) = self.awaiting.take()
            && result != AqwuaHilCommandResult::AQWUA_HIL_COMMAND_RESULT_ACCEPTED
        {
            return Err(QemuError::Maneuver(ManeuverError::Refused(format!(
                "{what}: {result:?}"
            ))));
        }
        Ok(())
    }

    /// One tick: the next row of the last answer (exchanging first when all are flown);
    /// `clamped`: on the stand, the physics holds.
    fn step(&mut self, clamped: bool) -> Result<(), QemuError> {
        let flown = self
            .last
            .as_ref()
            .is_none_or(|a| self.row >= a.rotor_speed.len());
        if flown {
            self.exchange()?;
        }
        let Some(answer) = &self.last else {
            return Err(self.board.link_error("no answer"));
        };
        let Some(row) = answer.rotor_speed.get(self.row) else {
            return Err(self.board.link_error("an answer without rotor commands"));
        };
        self.hardware.write(&ActuatorFrame {
            rotor_speed: *row,
            armed: answer.mode != FlightMode::Disarmed,
        });
        self.row += 1;
        if clamped {
            self.hardware.time_us += self.step_us;
        } else {
            self.hardware.advance();
        }
        self.tick += 1;
        Ok(())
    }
}

/// One figure of the timing report: `N instructions (C cycles, T us at 168 MHz)`.
fn figure(instructions: u64) -> String {
    format!(
        "{instructions} instructions ({} cycles, {:.1} us at {} MHz)",
        timing::cycles(instructions),
        timing::micros(instructions),
        timing::CPU_HZ / 1_000_000
    )
}

/// The report line of the control chain's measured timing.
pub fn timing_line(t: &TimingSummary) -> String {
    let mean = t.mean().round() as u64;
    format!(
        "control chain on the emulated Cortex-M4F: worst {}, p99 {}, mean {}, overruns {} of {} ticks \
         (budget {} us = {} cycles at {:.2} cycles per instruction), missed 1 ms deadlines {}; \
         worst commander call between ticks {}",
        figure(u64::from(t.worst)),
        figure(u64::from(t.p99)),
        figure(mean),
        t.overruns,
        t.ticks,
        timing::CONTROL_CHAIN_BUDGET_US,
        timing::CONTROL_CHAIN_BUDGET_CYCLES,
        timing::CENTICYCLES_PER_INSTRUCTION as f64 / 100.0,
        t.missed,
        figure(u64::from(t.commander_worst)),
    )
}

/// The measured timing as JSON (instructions, cycles and us of each figure).
pub fn timing_json(t: &TimingSummary) -> serde_json::Value {
    let figure = |instructions: u64| {
        serde_json::json!({
            "instructions": instructions,
            "cycles": timing::cycles(instructions),
            "us": timing::micros(instructions),
        })
    };
    serde_json::json!({
        "context": "control chain (FlightStack base tick), board-qemu under -icount shift=0",
        "cpu_hz": timing::CPU_HZ,
        "cycles_per_instruction": timing::CENTICYCLES_PER_INSTRUCTION as f64 / 100.0,
        "budget_us": timing::CONTROL_CHAIN_BUDGET_US,
        "budget_cycles": timing::CONTROL_CHAIN_BUDGET_CYCLES,
        "ticks": t.ticks,
        "worst": figure(u64::from(t.worst)),
        "p99": figure(u64::from(t.p99)),
        "mean_instructions": t.mean(),
        "mean": figure(t.mean().round() as u64),
        "overruns": t.overruns,
        "missed_deadlines": t.missed,
        "commander_worst": figure(u64::from(t.commander_worst)),
    })
}

fn pil_error(e: QemuError) -> SimError {
    match e {
        QemuError::Maneuver(ManeuverError::Refused(why)) => SimError::Refused(why),
        QemuError::Link(why) => SimError::Link(why),
        other => SimError::Link(other.to_string()),
    }
}

/// The firmware on the emulated board as a closed loop: commands go with the next exchange
/// and their refusal is reported at its tick; the view is the last answer's (its estimate
/// and mode after the batch).
impl Pilot for PilSimulation {
    fn hardware(&self) -> &SimulatedHardware {
        &self.hardware
    }

    fn advance(&mut self) -> Result<(), SimError> {
        self.step(false).map_err(pil_error)
    }

    fn advance_clamped(&mut self) -> Result<(), SimError> {
        self.step(true).map_err(pil_error)
    }

    fn command(&mut self, command: VehicleCommand) -> Result<(), SimError> {
        let name = crate::sim::command_name(command);
        let Some((kind, target)) = firmware::link::pil::link_command(command) else {
            return Err(SimError::Refused(format!(
                "{command:?} is not carried by the compact PIL link"
            )));
        };
        self.board.command(kind, target, 0.0);
        self.awaiting = Some(match self.awaiting {
            Some(earlier) if earlier != name => "commands",
            _ => name,
        });
        Ok(())
    }

    fn view(&self) -> FirmwareView {
        let Some(answer) = &self.last else {
            return FirmwareView {
                holding: false,
                position: [f64::NAN; 3],
                attitude: UnitQuaternion::identity(),
                setpoint: None,
                attitude_target: None,
            };
        };
        let [w, x, y, z] = answer.attitude.map(f64::from);
        FirmwareView {
            holding: answer.mode == FlightMode::Hold,
            position: answer.position.map(f64::from),
            attitude: UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
            setpoint: None,
            attitude_target: None,
        }
    }
}

fn check_point(name: &str, p: [f64; 3]) -> Result<(), QemuError> {
    if p.iter()
        .any(|c| !c.is_finite() || c.abs() >= f64::from(POSITION_RANGE))
    {
        return Err(QemuError::Maneuver(ManeuverError::OutOfLimits(format!(
            "{name} ({}, {}, {}) is outside the +-{POSITION_RANGE} m the compact link carries",
            p[0], p[1], p[2]
        ))));
    }
    Ok(())
}

/// Flies one maneuver with the firmware under QEMU, by the protocol of
/// [`crate::maneuver::fly`] itself (stand alignment, arm, hover, move, the 2 % settling
/// criterion) over a [`PilSimulation`]. The firmware flies its default parameters, so
/// `spec.params` must be the default; no trace is recorded.
pub fn fly_qemu(
    spec: &ManeuverSpec,
    config: &QemuConfig,
) -> Result<(ManeuverResult, LinkStats), QemuError> {
    check_point("start", spec.from)?;
    check_point("target", spec.to)?;
    if spec.params != FlightParams::default() {
        return Err(QemuError::Maneuver(ManeuverError::OutOfLimits(
            "the QEMU link flies the firmware's default parameters".to_string(),
        )));
    }
    let mut spec = *spec;
    spec.trace_every = 0;
    let (sim_config, initial) = crate::maneuver::setup(&spec);
    let wall = Instant::now();
    let mut sim = PilSimulation::new(
        config,
        sim_config.physics,
        Sensors::new(spec.sensors, spec.seed),
        initial,
    )?;
    let maneuver_error = |e: ManeuverError| match e {
        ManeuverError::Setup(SimError::Link(why)) => QemuError::Link(why),
        other => QemuError::Maneuver(other),
    };
    let trace = scripted_start(&spec, &mut sim).map_err(maneuver_error)?;
    let result = settle(&spec, &mut sim, trace, wall).map_err(maneuver_error)?;
    Ok((result, sim.board.stats()))
}
