//! The lockstep HIL exchange, simulator side ([`HilLink`]), and the firmware side over a
//! transport ([`serve_vehicle`]).
//!
//! Each tick the simulator sends the sensor messages of [`firmware::link::hil`] and waits for
//! the HIL_ACTUATOR_CONTROLS of the same `time_usec`; a timeout resends the tick (counted
//! lost); answers to older ticks are counted late, second answers duplicated. Ground truth
//! (HIL_STATE_QUATERNION, for logs and scoring; the firmware ignores it) goes with the ticks
//! at [`TRUTH_HZ`], the rate of the firmware's estimate telemetry it is scored against.
//! Frames from a ground station ([`GcsLink`]) go to the firmware with the next tick, the
//! firmware's telemetry to the ground station once the tick is answered, and every frame
//! both ways to the `.tlog`.
//!
//! With a signing key ([`HilLink::sign_with`]) every HIL frame is signed on
//! [`SIMULATOR_LINK_ID`] with timestamps from the wall clock or, when ahead of it, from the
//! firmware's signed frames (as every MAVLink signer follows its peers' clocks), as a firmware
//! with the same key requires (`firmware::link::signing`).

use super::router::GcsLink;
use super::signing::wall_clock_timestamp;
use super::splitter::{FrameSplitter, frame_message, own_frames};
use super::tlog::{TlogError, TlogWriter};
use super::transport::{Transport, TransportError};
use firmware::hal::{ActuatorFrame, SensorFrame};
use firmware::link::frame::{FrameEncoder, FrameHeader, FrameLayout};
use firmware::link::hil;
use firmware::link::signing::{SecretKey, Signature, Signer};
use firmware::link::{FlightProgram, Vehicle};
use shared::mavlink::MessageData;
use shared::mavlink::aqwua::{HIL_STATE_QUATERNION_DATA, MISSION_ITEM_INT_DATA, MavMessage};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// System id the simulator sends HIL messages as: the vehicle's own system (the simulator
/// stands in for its sensors), a separate component (`firmware::link::hil::SIMULATOR_ID`, the
/// only sender the firmware takes HIL input from).
pub const SIMULATOR_SYSTEM_ID: u8 = firmware::link::hil::SIMULATOR_ID.0;
/// Component id of the simulator (MAV_COMP_ID_USER1).
pub const SIMULATOR_COMPONENT_ID: u8 = firmware::link::hil::SIMULATOR_ID.1;
/// Signing link id of the simulator's HIL frames.
pub const SIMULATOR_LINK_ID: u8 = 1;
/// Default wait for one HIL_ACTUATOR_CONTROLS answer before the tick is resent.
pub const DEFAULT_ANSWER_TIMEOUT: Duration = Duration::from_millis(500);
/// Rate of the ground truth HIL_STATE_QUATERNION, Hz: that of the firmware's
/// LOCAL_POSITION_NED and ATTITUDE_QUATERNION, so that every estimate sample in a log has the
/// truth of the same `time_usec` beside it.
pub const TRUTH_HZ: u64 = firmware::link::streams::STATE_HZ as u64;
/// The ground station socket is read every this many ticks (10 ms at the 1 kHz base rate,
/// faster than any ground station sends; one read per tick was a tenth of a mission's time).
pub const GCS_POLL_TICKS: u64 = 10;
/// Resends of one tick before the link is declared dead.
pub const MAX_RESENDS: u32 = 10;
/// Least wall time a tick goes unanswered before the link is declared dead, whatever the
/// resend count: the give-up must not depend on how fast the machine is. At the faulty
/// link's 2 ms margin 50 resends were 0.1 s, and on a loaded machine a firmware thread
/// descheduled that long ended a healthy mission as "link failed" (issue 13, "tests that
/// never flake"). Five seconds (the default link's ten resends at 500 ms) is far past any
/// scheduling stall and still ends a dead link soon.
pub const LINK_DEAD_AFTER: Duration = Duration::from_secs(5);
/// Degrees (x 1e7) per metre of the flat-earth mapping of the local frame onto latitude and
/// longitude in HIL_STATE_QUATERNION (origin at 0 N 0 E, WGS-84 equatorial radius).
pub const DEGE7_PER_METRE: f64 = 1.0e7 * 180.0 / (std::f64::consts::PI * 6_378_137.0);

/// Why a HIL exchange failed.
#[derive(Debug, thiserror::Error)]
pub enum HilError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The `.tlog` could not be written.
    #[error(transparent)]
    Tlog(#[from] TlogError),
    /// The simulator's encoder had no room for a message.
    #[error("simulator transmit buffer full")]
    TransmitBufferFull,
    /// The firmware answered none of the sends of one tick: the link is dead.
    #[error("no answer from the firmware for tick {tick_us} us after {resends} resends")]
    NoAnswer {
        /// The tick's sensor time, us.
        tick_us: u64,
        /// Resends made.
        resends: u32,
    },
}

/// Counters of the lockstep exchange, simulator side.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LockstepCounters {
    /// Ticks exchanged.
    pub ticks: u64,
    /// Ticks resent after no answer within the timeout.
    pub lost: u64,
    /// Answers for a tick already past.
    pub late: u64,
    /// Second answers for the current tick.
    pub duplicated: u64,
    /// Frames from the firmware other than HIL_ACTUATOR_CONTROLS.
    pub telemetry_frames: u64,
    /// Frames from the ground station passed to the firmware.
    pub gcs_frames: u64,
    /// Bytes from the firmware skipped as no frame (garbage, refused candidates).
    pub skipped_bytes: u64,
    /// Candidate frames from the firmware refused (bad checksum).
    pub rejected_frames: u64,
    /// Bytes from the ground station skipped as no frame.
    pub gcs_skipped_bytes: u64,
    /// Candidate frames from the ground station refused (bad checksum, or cut off by the end
    /// of their datagram).
    pub gcs_rejected_frames: u64,
    /// Frames from the ground station's address not forwarded: not a message a ground
    /// station sends (`firmware::link::is_ground_station_message`; HIL input, say).
    pub gcs_refused_messages: u64,
    /// Datagrams on the ground-station socket from another address than the ground
    /// station's, dropped unread.
    pub gcs_foreign_datagrams: u64,
}

/// The simulator's end of the HIL link.
pub struct HilLink {
    transport: Box<dyn Transport>,
    encoder: FrameEncoder,
    splitter: FrameSplitter,
    gcs_splitter: FrameSplitter,
    rx: Vec<u8>,
    outgoing: Vec<u8>,
    /// This tick's bytes to the firmware: queued and ground station frames, then the tick's.
    to_firmware: Vec<u8>,
    /// This tick's HIL frames, kept for a resend.
    tick_bytes: Vec<u8>,
    tlog: Option<TlogWriter>,
    gcs: Option<GcsLink>,
    /// Telemetry frames of this exchange, forwarded to the ground station in one datagram.
    gcs_tx: Vec<u8>,
    answer_timeout: Duration,
    max_resends: u32,
    counters: LockstepCounters,
    inbox: Vec<MavMessage>,
    /// Latest signing timestamp seen on the firmware's frames.
    peer_timestamp: u64,
    /// The first item of the last mission a ground station uploaded through this link.
    gcs_first_item: Option<MISSION_ITEM_INT_DATA>,
    /// Sensor time of the next ground truth frame, us.
    next_truth_us: u64,
}

impl std::fmt::Debug for HilLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HilLink")
            .field("counters", &self.counters)
            .finish()
    }
}

/// HIL_STATE_QUATERNION of the true state; `acceleration` is the inertial acceleration.
fn truth_message(
    time_usec: u64,
    state: &crate::physics::RigidBodyState,
    acceleration: [f64; 3],
) -> HIL_STATE_QUATERNION_DATA {
    let q = state.attitude.quaternion();
    let cm = |v: f64| (v * 100.0).clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
    let acceleration_mg = |a: f64| {
        (a / shared::frames::GRAVITY * 1000.0).clamp(f64::from(i16::MIN), f64::from(i16::MAX))
            as i16
    };
    HIL_STATE_QUATERNION_DATA {
        time_usec,
        attitude_quaternion: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        rollspeed: state.body_rates.x as f32,
        pitchspeed: state.body_rates.y as f32,
        yawspeed: state.body_rates.z as f32,
        lat: (state.position.x * DEGE7_PER_METRE).round() as i32,
        lon: (state.position.y * DEGE7_PER_METRE).round() as i32,
        alt: (-state.position.z * 1000.0).round() as i32,
        vx: cm(state.velocity.x),
        vy: cm(state.velocity.y),
        vz: cm(state.velocity.z),
        ind_airspeed: 0,
        true_airspeed: 0,
        xacc: acceleration_mg(acceleration[0]),
        yacc: acceleration_mg(acceleration[1]),
        zacc: acceleration_mg(acceleration[2]),
    }
}

/// Records the frames this process encoded itself (`bytes`) to `tlog`, if there is one.
fn record_own(tlog: &mut Option<TlogWriter>, now: u64, bytes: &[u8]) -> Result<(), TlogError> {
    if let Some(tlog) = tlog {
        for f in own_frames(bytes) {
            tlog.record(now, f)?;
        }
    }
    Ok(())
}

impl HilLink {
    /// A link over `transport`; telemetry goes to `gcs` if given, every frame to `tlog`.
    pub fn new(
        transport: Box<dyn Transport>,
        gcs: Option<GcsLink>,
        tlog: Option<TlogWriter>,
    ) -> Self {
        Self {
            transport,
            encoder: FrameEncoder::new(SIMULATOR_SYSTEM_ID, SIMULATOR_COMPONENT_ID),
            splitter: FrameSplitter::default(),
            gcs_splitter: FrameSplitter::default(),
            rx: Vec::new(),
            outgoing: Vec::new(),
            to_firmware: Vec::new(),
            tick_bytes: Vec::new(),
            tlog,
            gcs,
            gcs_tx: Vec::new(),
            answer_timeout: DEFAULT_ANSWER_TIMEOUT,
            max_resends: MAX_RESENDS,
            counters: LockstepCounters::default(),
            inbox: Vec::new(),
            peer_timestamp: 0,
            gcs_first_item: None,
            next_truth_us: 0,
        }
    }

    /// Sets how long the link waits for an answer before resending a tick (default
    /// [`DEFAULT_ANSWER_TIMEOUT`]; a faulty link with latency needs more than its round trip).
    pub fn set_answer_timeout(&mut self, timeout: Duration) {
        self.answer_timeout = timeout;
    }

    /// Sets how many resends of one tick go unanswered before the link is declared dead
    /// (default [`MAX_RESENDS`]).
    pub fn set_max_resends(&mut self, resends: u32) {
        self.max_resends = resends;
    }

    /// Counters so far.
    pub fn counters(&self) -> LockstepCounters {
        LockstepCounters {
            skipped_bytes: self.splitter.skipped,
            rejected_frames: self.splitter.rejected,
            gcs_skipped_bytes: self.gcs_splitter.skipped,
            gcs_rejected_frames: self.gcs_splitter.rejected,
            ..self.counters
        }
    }

    /// The signing timestamp to send with now: the wall clock's, or the latest one of the
    /// firmware's signed frames if that is ahead.
    pub fn signing_timestamp(&self) -> u64 {
        wall_clock_timestamp().max(self.peer_timestamp)
    }

    /// Signs every HIL frame from now on with `key`.
    pub fn sign_with(&mut self, key: SecretKey) {
        self.encoder.set_signer(Some(Signer::new(
            key,
            SIMULATOR_LINK_ID,
            wall_clock_timestamp(),
        )));
    }

    /// Messages from the firmware since the last call (HIL_ACTUATOR_CONTROLS excluded).
    pub fn take_received(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.inbox)
    }

    /// The first item of the last mission a ground station uploaded through this link, as
    /// sent (in its own frame: local, or global for the firmware to place).
    pub fn gcs_first_item(&self) -> Option<&MISSION_ITEM_INT_DATA> {
        self.gcs_first_item.as_ref()
    }

    /// Queues raw frames (e.g. from an onboard script acting as a ground station) to go to
    /// the firmware with the next tick.
    pub fn queue_to_firmware(&mut self, frames: &[u8]) {
        self.outgoing.extend_from_slice(frames);
    }

    /// Encodes `message` as the simulator and queues it to go to the firmware with the next
    /// tick (e.g. a sensor's answer to a request).
    pub fn queue_message<M: MessageData>(&mut self, message: &M) -> Result<(), HilError> {
        // Between exchanges the encoder holds nothing: its bytes went out with the last tick.
        self.encode(message)?;
        self.outgoing.extend_from_slice(self.encoder.pending());
        let queued = self.encoder.pending().len();
        self.encoder.consume(queued);
        Ok(())
    }

    /// Flushes the `.tlog`.
    pub fn flush(&mut self) -> Result<(), HilError> {
        match &mut self.tlog {
            Some(tlog) => Ok(tlog.flush()?),
            None => Ok(()),
        }
    }

    fn encode<M: MessageData>(&mut self, message: &M) -> Result<(), HilError> {
        self.encoder
            .send(message)
            .map_err(|_| HilError::TransmitBufferFull)
    }

    /// One lockstep exchange: sends `frame` (+ the ground truth) and returns the firmware's
    /// rotor commands for it.
    pub fn exchange(
        &mut self,
        frame: &SensorFrame,
        truth: &crate::physics::RigidBodyState,
        acceleration: [f64; 3],
    ) -> Result<ActuatorFrame, HilError> {
        let now = frame.time_us;
        self.gather_to_firmware(now)?;
        self.encode_tick(frame, truth, acceleration)?;
        self.to_firmware.extend_from_slice(&self.tick_bytes);
        record_own(&mut self.tlog, now, &self.tick_bytes)?;
        self.transport.send(&self.to_firmware)?;
        self.counters.ticks += 1;
        self.await_answer(now)
    }

    /// Starts this tick's bytes to the firmware: the queued frames, then those the ground
    /// station sent (its socket read every [`GCS_POLL_TICKS`] ticks), all recorded.
    fn gather_to_firmware(&mut self, now: u64) -> Result<(), HilError> {
        if let Some(gcs) = &mut self.gcs
            && self.counters.ticks.is_multiple_of(GCS_POLL_TICKS)
        {
            self.counters.gcs_foreign_datagrams += gcs.poll(&mut self.gcs_splitter);
        }
        self.to_firmware.clear();
        record_own(&mut self.tlog, now, &self.outgoing)?;
        self.to_firmware.append(&mut self.outgoing);
        while let Some(f) = self.gcs_splitter.next_frame_bytes() {
            let ground_station_message = FrameHeader::read(f)
                .is_some_and(|h| firmware::link::is_ground_station_message(h.message_id));
            if !ground_station_message {
                self.counters.gcs_refused_messages += 1;
                continue;
            }
            self.counters.gcs_frames += 1;
            if let Some(MavMessage::MISSION_ITEM_INT(item)) = frame_message(f)
                && item.seq == 0
            {
                self.gcs_first_item = Some(item);
            }
            if let Some(tlog) = &mut self.tlog {
                tlog.record(now, f)?;
            }
            self.to_firmware.extend_from_slice(f);
        }
        Ok(())
    }

    /// Encodes this tick's HIL frames into `tick_bytes`: the sensor messages of `frame`, the
    /// ground truth when due, HIL_SENSOR last.
    fn encode_tick(
        &mut self,
        frame: &SensorFrame,
        truth: &crate::physics::RigidBodyState,
        acceleration: [f64; 3],
    ) -> Result<(), HilError> {
        let now = frame.time_us;
        let messages = hil::sensor_messages(frame);
        self.encoder.observe_signing_clock(self.signing_timestamp());
        if let Some(m) = &messages.depth {
            self.encode(m)?;
        }
        if let Some(m) = &messages.odometry {
            self.encode(m)?;
        }
        if let Some(m) = &messages.power {
            self.encode(m)?;
        }
        if let Some(m) = &messages.range {
            self.encode(m)?;
        }
        if now >= self.next_truth_us {
            self.encode(&truth_message(now, truth, acceleration))?;
            let period = 1_000_000 / TRUTH_HZ;
            self.next_truth_us = (now / period + 1) * period;
        }
        self.encode(&messages.sensor)?;
        self.tick_bytes.clear();
        self.tick_bytes.extend_from_slice(self.encoder.pending());
        self.encoder.consume(self.tick_bytes.len());
        Ok(())
    }

    /// Waits for the answer to the tick of sensor time `now`, resending the tick after each
    /// answer timeout, and forwards the telemetry that came with it to the ground station.
    /// The link is dead after more than the resend limit and [`LINK_DEAD_AFTER`] both.
    fn await_answer(&mut self, now: u64) -> Result<ActuatorFrame, HilError> {
        let mut answer = None;
        let mut resends = 0;
        let mut first_resend: Option<Instant> = None;
        // The first look waits for nothing (an in-process firmware has answered already, and
        // reading no clock keeps that path cheap); the answer timeout runs from the second.
        let mut deadline: Option<Instant> = None;
        loop {
            let wait = match (answer.is_some(), deadline) {
                (false, Some(deadline)) => deadline.saturating_duration_since(Instant::now()),
                _ => Duration::ZERO,
            };
            self.transport.receive(&mut self.rx, wait)?;
            if !self.rx.is_empty() {
                self.splitter.push(&self.rx);
                self.rx.clear();
            }
            self.take_frames(now, &mut answer)?;
            if let Some(answer) = answer {
                if let Some(gcs) = &self.gcs
                    && !self.gcs_tx.is_empty()
                {
                    gcs.forward(&self.gcs_tx);
                    self.gcs_tx.clear();
                }
                return Ok(answer);
            }
            let Some(due) = deadline else {
                deadline = Some(Instant::now() + self.answer_timeout);
                continue;
            };
            if Instant::now() >= due {
                resends += 1;
                let waiting = first_resend.get_or_insert_with(Instant::now).elapsed();
                if resends > self.max_resends && waiting >= LINK_DEAD_AFTER {
                    return Err(HilError::NoAnswer {
                        tick_us: now,
                        resends,
                    });
                }
                self.counters.lost += 1;
                record_own(&mut self.tlog, now, &self.tick_bytes)?;
                self.transport.send(&self.tick_bytes)?;
                deadline = Some(Instant::now() + self.answer_timeout);
            }
        }
    }

    /// Takes the whole frames received from the firmware: each is recorded, its signing
    /// clock followed; the answer to the tick of sensor time `now` goes to `answer`, every
    /// other frame to the inbox and the ground station.
    fn take_frames(
        &mut self,
        now: u64,
        answer: &mut Option<ActuatorFrame>,
    ) -> Result<(), HilError> {
        while let Some(f) = self.splitter.next_frame_bytes() {
            if let Some(tlog) = &mut self.tlog {
                tlog.record(now, f)?;
            }
            if FrameLayout::of_prefix(f).is_some_and(|layout| layout.signed())
                && let Some(signature) = Signature::of_frame(f)
            {
                self.peer_timestamp = self.peer_timestamp.max(signature.timestamp);
            }
            match frame_message(f) {
                Some(MavMessage::HIL_ACTUATOR_CONTROLS(controls)) => {
                    if controls.time_usec == now {
                        if answer.is_some() {
                            self.counters.duplicated += 1;
                        } else {
                            *answer = Some(hil::actuator_frame(&controls));
                        }
                    } else {
                        self.counters.late += 1;
                    }
                }
                // Frames this dialect cannot decode (e.g. an ack echoing an unknown
                // command id) still go to the ground station.
                decoded => {
                    self.counters.telemetry_frames += 1;
                    if self.gcs.is_some() {
                        self.gcs_tx.extend_from_slice(f);
                    }
                    self.inbox.extend(decoded);
                }
            }
        }
        Ok(())
    }
}

/// Runs the firmware side over `transport` until `stop` is set or the link closes.
pub fn serve_vehicle<P: FlightProgram>(
    vehicle: &mut Vehicle<P>,
    transport: &mut dyn Transport,
    stop: &Arc<AtomicBool>,
    mut store: Option<&mut crate::storage::FileStore>,
) -> Result<(), TransportError> {
    let mut buffer = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        buffer.clear();
        if transport.receive(&mut buffer, Duration::from_millis(20))? > 0 {
            vehicle.receive(&buffer);
            let pending = vehicle.pending_tx().to_vec();
            if !pending.is_empty() {
                transport.send(&pending)?;
                vehicle.consume_tx(pending.len());
            }
            if let Some(store) = store.as_deref_mut() {
                vehicle.persist(store);
            }
        }
    }
    Ok(())
}
