//! Links between the simulated world and the firmware: byte transports, MAVLink framing,
//! the lockstep HIL exchange, ground station forwarding and `.tlog` recording.
//!
//! The firmware side is [`firmware::link::Vehicle`] behind any byte stream: in this process
//! ([`InProcess`], the fastest), or behind UDP, TCP or a serial port, where a board binary
//! (QEMU or real) or [`serve_vehicle`] in a thread runs it.
//!
//! Each tick the simulator sends the sensor messages of [`firmware::link::hil`] and waits for
//! the HIL_ACTUATOR_CONTROLS of the same `time_usec`; a timeout resends the tick (counted
//! lost); answers to older ticks are counted late, second answers duplicated. Ground truth
//! (HIL_STATE_QUATERNION, for logs and scoring; the firmware ignores it) goes with the ticks
//! at [`TRUTH_HZ`], the rate of the firmware's estimate telemetry it is scored against.
//!
//! With a signing key ([`HilLink::sign_with`]) every HIL frame is signed on
//! [`SIMULATOR_LINK_ID`] with timestamps from the wall clock or, when ahead of it, from the
//! firmware's signed frames (as every MAVLink signer follows its peers' clocks), as a firmware
//! with the same key requires (`firmware::link::signing`).

use crate::faults::{LinkFaults, PacketFate};
use anyhow::{Context, anyhow, bail};
use firmware::flight::FlightStack;
use firmware::hal::{ActuatorFrame, SensorFrame};
use firmware::link::frame::{Checksum, FrameEncoder, INCOMPAT_FLAG_SIGNED};
use firmware::link::hil;
use firmware::link::signing::{
    SECRET_KEY_LEN, SecretKey, Signature, Signer, timestamp_from_unix_us,
};
use firmware::link::{FlightProgram, Vehicle};
use shared::mavlink::aqwua::{HIL_STATE_QUATERNION_DATA, MavMessage};
use shared::mavlink::{MAGIC_V1, MAGIC_V2, MavlinkVersion, Message, MessageData};
use std::collections::VecDeque;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// System id the simulator sends HIL messages as: the vehicle's own system (the simulator
/// stands in for its sensors), a separate component.
pub const SIMULATOR_SYSTEM_ID: u8 = 1;
/// Component id of the simulator (MAV_COMP_ID_USER1).
pub const SIMULATOR_COMPONENT_ID: u8 = 25;
/// Signing link id of the simulator's HIL frames.
pub const SIMULATOR_LINK_ID: u8 = 1;
/// Default wait for one HIL_ACTUATOR_CONTROLS answer before the tick is resent.
pub const DEFAULT_ANSWER_TIMEOUT: Duration = Duration::from_millis(500);
/// Rate of the ground truth HIL_STATE_QUATERNION, Hz: that of the firmware's
/// LOCAL_POSITION_NED and ATTITUDE_QUATERNION, so that every estimate sample in a log has the
/// truth of the same `time_usec` beside it.
pub const TRUTH_HZ: u64 = firmware::link::vehicle::STATE_HZ;
/// The ground station socket is read every this many ticks (10 ms at the 1 kHz base rate,
/// faster than any ground station sends; one read per tick was a tenth of a mission's time).
pub const GCS_POLL_TICKS: u64 = 10;
/// Resends of one tick before the link is declared dead.
pub const MAX_RESENDS: u32 = 10;
/// Default ground station address (QGroundControl and MAVProxy listen here).
pub const DEFAULT_GCS: &str = "127.0.0.1:14550";

/// Checks a socket address of the command line: `IP:PORT` (`[IPv6]:PORT`) or
/// `localhost:PORT`; no name lookup, so a typo is an argument error at once.
pub fn parse_socket_address(text: &str) -> Result<String, String> {
    let well_formed = text.parse::<SocketAddr>().is_ok()
        || text
            .strip_prefix("localhost:")
            .is_some_and(|port| port.parse::<u16>().is_ok());
    if well_formed {
        Ok(text.to_string())
    } else {
        Err(format!(
            "'{text}' is not an address IP:PORT (e.g. 127.0.0.1:14551)"
        ))
    }
}

/// Parses `--gcs`: `none` or a UDP address ([`parse_socket_address`]).
pub fn parse_gcs_address(text: &str) -> Result<String, String> {
    if text == "none" {
        return Ok(text.to_string());
    }
    parse_socket_address(text)
}

/// Epoch of `.tlog` timestamps of runs not paced at real time: 2024-01-01T00:00:00Z,
/// microseconds since the Unix epoch. Frames are stamped with this plus the simulated time,
/// so identical runs give identical logs. At `--speed 1` the epoch is the wall clock at the
/// start instead ([`tlog_epoch_us`]).
pub const TLOG_EPOCH_US: u64 = 1_704_067_200_000_000;

/// Where telemetry goes: `gcs` as given (`none`: nowhere); without `--gcs`, to
/// [`DEFAULT_GCS`] only when the run is paced at real time or slower (`speed` at most 1) or
/// waits for a ground station (`wait_for_gcs`), so that a `--speed max` run does not flood a
/// ground station listening there.
pub fn ground_station(gcs: Option<&str>, speed: Option<f64>, wait_for_gcs: bool) -> Option<String> {
    match gcs {
        Some("none") => None,
        Some(address) => Some(address.to_string()),
        None => (wait_for_gcs || speed.is_some_and(|s| s <= 1.0)).then(|| DEFAULT_GCS.to_string()),
    }
}

/// The epoch of a run's `.tlog` stamps (stamp = epoch + simulated time): at `--speed 1` the
/// wall clock at `start_unix_us`, so that the stamps are wall-clock time; otherwise
/// [`TLOG_EPOCH_US`], where the stamps follow simulated time (identical runs, identical logs).
pub fn tlog_epoch_us(speed: Option<f64>, start_unix_us: u64) -> u64 {
    if speed == Some(1.0) {
        start_unix_us
    } else {
        TLOG_EPOCH_US
    }
}
/// Degrees (x 1e7) per metre of the flat-earth mapping of the local frame onto latitude and
/// longitude in HIL_STATE_QUATERNION (origin at 0 N 0 E, WGS-84 equatorial radius).
pub const DEGE7_PER_METRE: f64 = 1.0e7 * 180.0 / (std::f64::consts::PI * 6_378_137.0);

/// A bidirectional byte stream to the firmware.
pub trait Transport: Send {
    /// Sends all of `bytes`.
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()>;
    /// Appends received bytes to `buffer`, waiting up to `timeout` for the first; returns how
    /// many arrived (0 after a timeout). A closed peer is an error.
    fn receive(&mut self, buffer: &mut Vec<u8>, timeout: Duration) -> anyhow::Result<usize>;
}

/// The firmware [`Vehicle`] in this process: sending runs it on the bytes at once. The
/// vehicle is shared so that the simulator can read the firmware's own records after a
/// flight (as from its onboard log).
#[derive(Debug)]
pub struct InProcess<P = FlightStack> {
    vehicle: Arc<Mutex<Vehicle<P>>>,
    received: Vec<u8>,
}

impl<P> InProcess<P> {
    /// A link to `vehicle`.
    pub fn new(vehicle: Vehicle<P>) -> Self {
        Self::shared(Arc::new(Mutex::new(vehicle)))
    }

    /// A link to a vehicle the caller keeps a handle on.
    pub fn shared(vehicle: Arc<Mutex<Vehicle<P>>>) -> Self {
        Self {
            vehicle,
            received: Vec::new(),
        }
    }

    /// The firmware.
    pub fn vehicle(&self) -> Arc<Mutex<Vehicle<P>>> {
        self.vehicle.clone()
    }
}

impl<P: FlightProgram + Send> Transport for InProcess<P> {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        let mut vehicle = self
            .vehicle
            .lock()
            .map_err(|_| anyhow!("the in-process firmware panicked"))?;
        vehicle.receive(bytes);
        let pending = vehicle.pending_tx();
        self.received.extend_from_slice(pending);
        let sent = pending.len();
        vehicle.consume_tx(sent);
        Ok(())
    }

    fn receive(&mut self, buffer: &mut Vec<u8>, _timeout: Duration) -> anyhow::Result<usize> {
        let n = self.received.len();
        buffer.append(&mut self.received);
        Ok(n)
    }
}

fn timed_out(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}

/// Read timeouts of zero mean "block forever" to the socket API; the smallest wait instead.
fn socket_timeout(timeout: Duration) -> Option<Duration> {
    Some(timeout.max(Duration::from_micros(1)))
}

/// How far past its timeout a blocking socket read may return: the kernel rounds read
/// timeouts up to its scheduler tick (a 1 ms UDP read timeout measured 11.7 ms on the
/// development host, HZ = 100). The last this much of a wait is polled instead.
pub const SOCKET_TIMEOUT_OVERSHOOT: Duration = Duration::from_millis(12);
/// Sleep between the polls of the end of a wait (a sleep is precise to the timer slack,
/// 50 us by default, not to the scheduler tick).
pub const SOCKET_POLL_INTERVAL: Duration = Duration::from_micros(50);

/// MAVLink over UDP datagrams. A receive waits no longer than asked (to
/// [`SOCKET_POLL_INTERVAL`] plus the timer slack): the lockstep's resend timeout over a
/// faulty link is a millisecond or two, far below a blocking read's overshoot.
#[derive(Debug)]
pub struct Udp {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    /// The socket's read timeout; `None` while non-blocking.
    timeout: Option<Duration>,
}

impl Udp {
    /// The simulator's end: binds `addr`; the peer is whoever sends the first datagram.
    pub fn bind(addr: &str) -> anyhow::Result<Self> {
        let socket = UdpSocket::bind(addr).with_context(|| format!("binding UDP {addr}"))?;
        Ok(Self {
            socket,
            peer: None,
            timeout: None,
        })
    }

    /// The firmware's end: sends an empty datagram to `addr` so the simulator learns it.
    pub fn connect(addr: &str) -> anyhow::Result<Self> {
        let socket = UdpSocket::bind("127.0.0.1:0").context("binding a UDP port")?;
        socket
            .connect(addr)
            .with_context(|| format!("connecting UDP {addr}"))?;
        let peer = socket.peer_addr()?;
        socket.send(&[])?;
        Ok(Self {
            socket,
            peer: Some(peer),
            timeout: None,
        })
    }

    /// Local address.
    pub fn local_addr(&self) -> anyhow::Result<SocketAddr> {
        Ok(self.socket.local_addr()?)
    }

    /// Waits up to `timeout` for the peer's first datagram.
    pub fn wait_for_peer(&mut self, timeout: Duration) -> anyhow::Result<SocketAddr> {
        let mut buffer = Vec::new();
        let deadline = Instant::now() + timeout;
        while self.peer.is_none() {
            if Instant::now() > deadline {
                bail!("no datagram from the firmware within {timeout:?}");
            }
            self.receive(&mut buffer, Duration::from_millis(100))?;
        }
        self.peer.ok_or_else(|| anyhow!("no peer"))
    }
}

impl Transport for Udp {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        let peer = self
            .peer
            .ok_or_else(|| anyhow!("UDP: the firmware has not sent a datagram yet"))?;
        // One frame per datagram at most MAX_FRAME_LEN; split on frame boundaries is not
        // needed by MAVLink receivers, which parse byte streams.
        for chunk in bytes.chunks(8192) {
            self.socket.send_to(chunk, peer).context("UDP send")?;
        }
        Ok(())
    }

    fn receive(&mut self, buffer: &mut Vec<u8>, timeout: Duration) -> anyhow::Result<usize> {
        let deadline = Instant::now() + timeout;
        let mut datagram = [0u8; 65_536];
        let mut total = 0;
        loop {
            // Block until the overshoot before the deadline, then poll without blocking.
            let remaining = deadline.saturating_duration_since(Instant::now());
            let wanted = remaining
                .checked_sub(SOCKET_TIMEOUT_OVERSHOOT)
                .filter(|block| !block.is_zero());
            if self.timeout != wanted {
                self.socket.set_nonblocking(wanted.is_none())?;
                self.socket.set_read_timeout(wanted)?;
                self.timeout = wanted;
            }
            match self.socket.recv_from(&mut datagram) {
                Ok((n, from)) => {
                    if self.peer.is_none() {
                        self.peer = Some(from);
                    }
                    if Some(from) == self.peer {
                        buffer.extend_from_slice(datagram.get(..n).unwrap_or(&[]));
                        total += n;
                    }
                    if total > 0 {
                        return Ok(total);
                    }
                }
                Err(e) if timed_out(&e) => {
                    let remaining = deadline.saturating_duration_since(Instant::now());
                    if remaining.is_zero() {
                        return Ok(total);
                    }
                    if self.timeout.is_none() {
                        std::thread::sleep(remaining.min(SOCKET_POLL_INTERVAL));
                    }
                }
                Err(e) => return Err(e).context("UDP receive"),
            }
        }
    }
}

/// MAVLink over one TCP connection.
#[derive(Debug)]
pub struct Tcp {
    stream: TcpStream,
    timeout: Option<Duration>,
}

impl Tcp {
    /// The simulator's end: listens on `addr` and accepts one connection within `timeout`.
    pub fn accept(listener: &TcpListener, timeout: Duration) -> anyhow::Result<Self> {
        listener.set_nonblocking(true)?;
        let deadline = Instant::now() + timeout;
        loop {
            match listener.accept() {
                Ok((stream, _)) => {
                    stream.set_nonblocking(false)?;
                    return Self::from_stream(stream);
                }
                Err(e) if timed_out(&e) && Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                Err(e) => return Err(e).context("waiting for the firmware's TCP connection"),
            }
        }
    }

    /// The firmware's end: connects to `addr`.
    pub fn connect(addr: &str) -> anyhow::Result<Self> {
        Self::from_stream(TcpStream::connect(addr).with_context(|| format!("connecting {addr}"))?)
    }

    fn from_stream(stream: TcpStream) -> anyhow::Result<Self> {
        stream.set_nodelay(true)?;
        Ok(Self {
            stream,
            timeout: None,
        })
    }
}

fn read_some(reader: &mut dyn Read, buffer: &mut Vec<u8>, what: &str) -> anyhow::Result<usize> {
    let mut chunk = [0u8; 4096];
    match reader.read(&mut chunk) {
        Ok(0) => bail!("{what}: the firmware closed the link"),
        Ok(n) => {
            buffer.extend_from_slice(chunk.get(..n).unwrap_or(&[]));
            Ok(n)
        }
        Err(e) if timed_out(&e) => Ok(0),
        Err(e) => Err(e).context(format!("{what} receive")),
    }
}

impl Transport for Tcp {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.stream.write_all(bytes).context("TCP send")
    }

    fn receive(&mut self, buffer: &mut Vec<u8>, timeout: Duration) -> anyhow::Result<usize> {
        let wanted = socket_timeout(timeout);
        if self.timeout != wanted {
            self.stream.set_read_timeout(wanted)?;
            self.timeout = wanted;
        }
        read_some(&mut self.stream, buffer, "TCP")
    }
}

/// MAVLink over a serial port (or a pseudo-terminal).
pub struct Serial {
    port: Box<dyn serialport::SerialPort>,
    timeout: Duration,
}

impl std::fmt::Debug for Serial {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Serial")
            .field("port", &self.port.name())
            .finish()
    }
}

/// Default serial baud rate.
pub const DEFAULT_BAUD: u32 = 921_600;

impl Serial {
    /// Opens `path` at `baud` (8N1, no flow control).
    pub fn open(path: &str, baud: u32) -> anyhow::Result<Self> {
        let timeout = Duration::from_millis(100);
        let port = serialport::new(path, baud)
            .timeout(timeout)
            .open()
            .with_context(|| format!("opening serial port {path}"))?;
        Ok(Self { port, timeout })
    }
}

impl Transport for Serial {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.port.write_all(bytes).context("serial send")?;
        self.port.flush().context("serial flush")
    }

    fn receive(&mut self, buffer: &mut Vec<u8>, timeout: Duration) -> anyhow::Result<usize> {
        if self.timeout != timeout {
            self.port.set_timeout(timeout)?;
            self.timeout = timeout;
        }
        read_some(&mut self.port, buffer, "serial")
    }
}

/// Where the firmware is, from `--link`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkSpec {
    /// The firmware called directly, no MAVLink (the reference path).
    Direct,
    /// The firmware [`Vehicle`] in this process behind full MAVLink encode/decode.
    InProcess,
    /// `udp:ADDR`: the simulator binds ADDR, the firmware sends to it.
    Udp(String),
    /// `tcp:ADDR`: the simulator listens on ADDR, the firmware connects.
    Tcp(String),
    /// `qemu`: the board ELF under qemu-system-arm over its emulated UART (`sitl::qemu`).
    Qemu,
    /// `serial:PATH[:BAUD]`.
    Serial {
        /// Device path.
        path: String,
        /// Baud rate.
        baud: u32,
    },
}

impl LinkSpec {
    /// Parses `direct`, `inproc`, `qemu`, `udp:ADDR`, `tcp:ADDR` or `serial:PATH[:BAUD]`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (kind, rest) = text.split_once(':').unwrap_or((text, ""));
        match (kind, rest) {
            ("direct", "") => Ok(Self::Direct),
            ("inproc", "") => Ok(Self::InProcess),
            ("qemu", "") => Ok(Self::Qemu),
            ("udp", addr) if !addr.is_empty() => Ok(Self::Udp(
                parse_socket_address(addr).map_err(|e| format!("link '{text}': {e}"))?,
            )),
            ("tcp", addr) if !addr.is_empty() => Ok(Self::Tcp(
                parse_socket_address(addr).map_err(|e| format!("link '{text}': {e}"))?,
            )),
            ("serial", rest) if !rest.is_empty() => {
                let (path, baud) = match rest.rsplit_once(':') {
                    Some((path, baud)) if !path.is_empty() => (
                        path,
                        baud.parse::<u32>().ok().filter(|&b| b > 0).ok_or_else(|| {
                            format!("baud rate '{baud}' is not a positive whole number")
                        })?,
                    ),
                    _ => (rest, DEFAULT_BAUD),
                };
                Ok(Self::Serial {
                    path: path.to_string(),
                    baud,
                })
            }
            _ => Err(format!(
                "unknown link '{text}' (expected direct, inproc, qemu, udp:ADDR, tcp:ADDR or serial:PATH[:BAUD])"
            )),
        }
    }

    /// Opens the simulator's end for a firmware outside this process, waiting up to
    /// `timeout` for it to appear (UDP, TCP). `None` for the in-process kinds.
    pub fn open_remote(&self, timeout: Duration) -> anyhow::Result<Option<Box<dyn Transport>>> {
        Ok(match self {
            Self::Direct | Self::InProcess | Self::Qemu => None,
            Self::Udp(addr) => {
                let mut udp = Udp::bind(addr)?;
                udp.wait_for_peer(timeout)?;
                Some(Box::new(udp))
            }
            Self::Tcp(addr) => {
                let listener =
                    TcpListener::bind(addr).with_context(|| format!("listening on {addr}"))?;
                Some(Box::new(Tcp::accept(&listener, timeout)?))
            }
            Self::Serial { path, baud } => Some(Box::new(Serial::open(path, *baud)?)),
        })
    }
}

/// What a candidate frame starting with a magic byte amounts to.
enum Candidate {
    /// A whole frame of this many bytes whose checksum matches the dialect.
    Valid(usize),
    /// The checksum does not match: not a frame.
    Invalid,
    /// More bytes are needed to decide.
    Incomplete,
}

/// Examines the candidate frame at the start of `bytes` (which starts with a magic byte).
fn examine_candidate(bytes: &[u8]) -> Candidate {
    let Some(parsed) = candidate_layout(bytes) else {
        return Candidate::Incomplete;
    };
    let (header_len, signature_len, payload_len, id) = parsed;
    let crc_end = header_len + payload_len;
    let total = crc_end + 2 + signature_len;
    let (Some(covered), Some(&[crc_lo, crc_hi])) =
        (bytes.get(1..crc_end), bytes.get(crc_end..crc_end + 2))
    else {
        return Candidate::Incomplete;
    };
    if bytes.len() < total {
        return Candidate::Incomplete;
    }
    if Checksum::of_frame(covered, MavMessage::extra_crc(id))
        == u16::from_le_bytes([crc_lo, crc_hi])
    {
        Candidate::Valid(total)
    } else {
        Candidate::Invalid
    }
}

/// Header length, signature length, payload length and message id of the candidate frame at
/// the start of `bytes`; `None` while its header is incomplete.
fn candidate_layout(bytes: &[u8]) -> Option<(usize, usize, usize, u32)> {
    let magic = *bytes.first()?;
    let len = usize::from(*bytes.get(1)?);
    if magic == MAGIC_V2 {
        let flags = *bytes.get(2)?;
        let signature = if flags & 1 != 0 { 13 } else { 0 };
        let id = u32::from_le_bytes([*bytes.get(7)?, *bytes.get(8)?, *bytes.get(9)?, 0]);
        Some((10, signature, len, id))
    } else {
        Some((6, 0, len, u32::from(*bytes.get(5)?)))
    }
}

/// What [`scan_frame`] found.
struct Scan {
    /// Bytes to skip before the frame (or before the incomplete candidate that ends a stream).
    skipped: usize,
    /// Candidates refused on the way: a bad checksum, or cut off by the end of a datagram.
    rejected: u64,
    /// Length of the whole valid frame after the skipped bytes, if there is one.
    frame: Option<usize>,
}

/// Scans `bytes` for the first whole valid frame. On a stream (`whole` false) a candidate cut
/// off by the end of `bytes` waits for more input, and bytes after the last candidate that hold
/// no magic byte are not counted as skipped yet. A datagram (`whole`) is all there is: a
/// candidate it cuts off is refused like a bad checksum, so the search goes on at the next
/// magic byte (a stray 0xFD costs one byte, not every later frame).
fn scan_frame(bytes: &[u8], whole: bool) -> Scan {
    let mut scan = Scan {
        skipped: 0,
        rejected: 0,
        frame: None,
    };
    loop {
        let rest = bytes.get(scan.skipped..).unwrap_or(&[]);
        let Some(start) = rest.iter().position(|&b| b == MAGIC_V2 || b == MAGIC_V1) else {
            return scan;
        };
        scan.skipped += start;
        match examine_candidate(rest.get(start..).unwrap_or(&[])) {
            Candidate::Valid(len) => {
                scan.frame = Some(len);
                return scan;
            }
            Candidate::Incomplete if !whole => return scan,
            Candidate::Incomplete | Candidate::Invalid => {
                scan.rejected += 1;
                scan.skipped += 1;
            }
        }
    }
}

/// The frames of `bytes` that this process encoded itself, split by their length fields
/// alone (no checksum to re-check); a truncated tail is dropped.
fn own_frames(mut bytes: &[u8]) -> impl Iterator<Item = &[u8]> {
    std::iter::from_fn(move || {
        use firmware::link::frame::{CHECKSUM_LEN, SIGNATURE_LEN, V1_HEADER_LEN, V2_HEADER_LEN};
        let len = match bytes {
            [MAGIC_V2, payload, incompat, ..] => {
                let signature = if incompat & INCOMPAT_FLAG_SIGNED != 0 {
                    SIGNATURE_LEN
                } else {
                    0
                };
                V2_HEADER_LEN + usize::from(*payload) + CHECKSUM_LEN + signature
            }
            [MAGIC_V1, payload, ..] => V1_HEADER_LEN + usize::from(*payload) + CHECKSUM_LEN,
            _ => return None,
        };
        let (frame, rest) = bytes.split_at_checked(len)?;
        bytes = rest;
        Some(frame)
    })
}

/// Splits received bytes into whole MAVLink frames whose checksum matches the dialect; other
/// bytes are skipped and refused candidates counted. Bytes come as a stream ([`Self::push`]:
/// TCP, serial, the HIL transports) or as datagrams ([`Self::push_datagram`]: a ground station
/// over UDP), where a frame never spans two datagrams: each datagram is split on its own and
/// what is left of it dropped, so garbage delays nothing after it.
#[derive(Debug, Default)]
pub struct FrameSplitter {
    buffer: Vec<u8>,
    /// Bytes of `buffer` already returned or skipped.
    consumed: usize,
    /// Ends of the datagrams in `buffer` not yet split, as offsets into it.
    datagram_ends: VecDeque<usize>,
    /// Bytes skipped while searching for frames.
    pub skipped: u64,
    /// Candidate frames refused: a bad checksum, or cut off by the end of their datagram.
    pub rejected: u64,
}

impl FrameSplitter {
    /// Adds bytes of a stream.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.drain(..self.consumed);
        for end in &mut self.datagram_ends {
            *end = end.saturating_sub(self.consumed);
        }
        self.consumed = 0;
        self.buffer.extend_from_slice(bytes);
    }

    /// Adds one whole datagram.
    pub fn push_datagram(&mut self, datagram: &[u8]) {
        self.push(datagram);
        self.datagram_ends.push_back(self.buffer.len());
    }

    /// The next whole frame, if buffered, borrowed from the splitter.
    pub fn next_frame_bytes(&mut self) -> Option<&[u8]> {
        loop {
            let datagram_end = self.datagram_ends.front().copied();
            let end = datagram_end.unwrap_or(self.buffer.len());
            let unread = self.buffer.get(self.consumed..end).unwrap_or(&[]);
            let scan = scan_frame(unread, datagram_end.is_some());
            self.skipped += scan.skipped as u64;
            self.rejected += scan.rejected;
            self.consumed += scan.skipped;
            if let Some(len) = scan.frame {
                let start = self.consumed;
                self.consumed += len;
                return self.buffer.get(start..self.consumed);
            }
            // A stream waits for more bytes; a datagram's rest (no magic byte) is dropped.
            self.datagram_ends.pop_front()?;
            self.skipped += end.saturating_sub(self.consumed) as u64;
            self.consumed = end;
        }
    }

    /// The next whole frame, if buffered.
    pub fn next_frame(&mut self) -> Option<Vec<u8>> {
        self.next_frame_bytes().map(<[u8]>::to_vec)
    }
}

/// The message id and payload of a whole frame.
pub fn frame_message(frame: &[u8]) -> Option<MavMessage> {
    let (version, id, payload) = match frame.first()? {
        &MAGIC_V2 => {
            let len = usize::from(*frame.get(1)?);
            let id = u32::from_le_bytes([*frame.get(7)?, *frame.get(8)?, *frame.get(9)?, 0]);
            (MavlinkVersion::V2, id, frame.get(10..10 + len)?)
        }
        _ => {
            let len = usize::from(*frame.get(1)?);
            (
                MavlinkVersion::V1,
                u32::from(*frame.get(5)?),
                frame.get(6..6 + len)?,
            )
        }
    };
    MavMessage::parse(version, id, payload).ok()
}

/// Writes a MAVProxy-style `.tlog`: per frame, 8 bytes big-endian microseconds since the
/// Unix epoch, then the raw frame.
#[derive(Debug)]
pub struct TlogWriter {
    out: std::io::BufWriter<std::fs::File>,
    epoch_us: u64,
}

impl TlogWriter {
    /// Creates (truncates) `path`, making its folder; stamps are [`TLOG_EPOCH_US`] plus the
    /// simulated time.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        Self::create_with_epoch(path, TLOG_EPOCH_US)
    }

    /// [`Self::create`] with stamps `epoch_us` plus the simulated time (see [`tlog_epoch_us`]).
    pub fn create_with_epoch(path: &Path, epoch_us: u64) -> anyhow::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        Ok(Self {
            out: std::io::BufWriter::new(file),
            epoch_us,
        })
    }

    /// Records one frame at simulated time `sim_us`.
    pub fn record(&mut self, sim_us: u64, frame: &[u8]) -> anyhow::Result<()> {
        self.out
            .write_all(&self.epoch_us.saturating_add(sim_us).to_be_bytes())?;
        self.out.write_all(frame)?;
        Ok(())
    }

    /// Flushes to disk.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        Ok(self.out.flush()?)
    }
}

/// The ground station side: a UDP socket that sends telemetry to the GCS address and
/// receives what the GCS sends back.
#[derive(Debug)]
pub struct GcsLink {
    socket: UdpSocket,
    gcs: SocketAddr,
    /// Receive buffer of one datagram, reused (zeroing 64 KiB every tick was a quarter of
    /// a linked mission's time).
    datagram: Vec<u8>,
}

impl GcsLink {
    /// Sends to `gcs` from an ephemeral local port.
    pub fn new(gcs: &str) -> anyhow::Result<Self> {
        let gcs: SocketAddr = std::net::ToSocketAddrs::to_socket_addrs(gcs)
            .ok()
            .and_then(|mut addresses| addresses.next())
            .with_context(|| format!("ground station address '{gcs}'"))?;
        let socket = UdpSocket::bind("127.0.0.1:0").context("binding the GCS socket")?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            gcs,
            datagram: vec![0; 65_536],
        })
    }

    /// Sends one tick's telemetry frames in one datagram (MAVLink receivers parse a
    /// datagram as a byte stream, so frames may share one).
    fn forward(&self, frames: &[u8]) {
        // Nobody listening is normal (ICMP port unreachable); telemetry is best effort.
        let _ = self.socket.send_to(frames, self.gcs);
    }

    /// Splits every datagram waiting on the socket, each on its own.
    fn poll(&mut self, splitter: &mut FrameSplitter) {
        while let Ok((n, _)) = self.socket.recv_from(&mut self.datagram) {
            splitter.push_datagram(self.datagram.get(..n).unwrap_or(&[]));
        }
    }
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
}

/// The wall clock now, microseconds since the Unix epoch.
pub fn wall_clock_unix_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// The MAVLink signing timestamp of the wall clock now.
pub fn wall_clock_timestamp() -> u64 {
    timestamp_from_unix_us(wall_clock_unix_us())
}

/// A signing key from 64 hexadecimal digits (e.g. `sha256(passphrase)` as MAVProxy and
/// QGroundControl derive it).
pub fn parse_signing_key(text: &str) -> Result<SecretKey, String> {
    let text = text.trim();
    let digits = text.as_bytes();
    if digits.len() != 2 * SECRET_KEY_LEN {
        return Err(format!(
            "signing key must be {} hexadecimal digits, got {}",
            2 * SECRET_KEY_LEN,
            digits.len()
        ));
    }
    let mut key = [0u8; SECRET_KEY_LEN];
    for (byte, pair) in key.iter_mut().zip(digits.chunks_exact(2)) {
        let pair = std::str::from_utf8(pair).map_err(|_| "signing key is not ASCII".to_string())?;
        *byte = u8::from_str_radix(pair, 16)
            .map_err(|_| format!("'{pair}' in the signing key is not hexadecimal"))?;
    }
    Ok(SecretKey::new(key))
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
    gcs_first_goal: Option<firmware::link::mission::LocalWaypoint>,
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
            gcs_first_goal: None,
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

    /// The first goal of the last mission a ground station uploaded through this link.
    pub fn gcs_first_goal(&self) -> Option<[f64; 3]> {
        self.gcs_first_goal.map(|w| w.position.map(f64::from))
    }

    /// Queues raw frames (e.g. from an onboard script acting as a ground station) to go to
    /// the firmware with the next tick.
    pub fn queue_to_firmware(&mut self, frames: &[u8]) {
        self.outgoing.extend_from_slice(frames);
    }

    /// Encodes `message` as the simulator and queues it to go to the firmware with the next
    /// tick (e.g. a sensor's answer to a request).
    pub fn queue_message<M: MessageData>(&mut self, message: &M) -> anyhow::Result<()> {
        // Between exchanges the encoder holds nothing: its bytes went out with the last tick.
        self.encode(message)?;
        self.outgoing.extend_from_slice(self.encoder.pending());
        let queued = self.encoder.pending().len();
        self.encoder.consume(queued);
        Ok(())
    }

    /// Flushes the `.tlog`.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        match &mut self.tlog {
            Some(tlog) => tlog.flush(),
            None => Ok(()),
        }
    }

    fn encode<M: MessageData>(&mut self, message: &M) -> anyhow::Result<()> {
        self.encoder
            .send(message)
            .map_err(|_| anyhow!("simulator transmit buffer full"))?;
        Ok(())
    }

    /// One lockstep exchange: sends `frame` (+ the ground truth) and returns the firmware's
    /// rotor commands for it.
    pub fn exchange(
        &mut self,
        frame: &SensorFrame,
        truth: &crate::physics::RigidBodyState,
        acceleration: [f64; 3],
    ) -> anyhow::Result<ActuatorFrame> {
        let now = frame.time_us;
        if let Some(gcs) = &mut self.gcs
            && self.counters.ticks.is_multiple_of(GCS_POLL_TICKS)
        {
            gcs.poll(&mut self.gcs_splitter);
        }
        self.to_firmware.clear();
        if let Some(tlog) = &mut self.tlog {
            for f in own_frames(&self.outgoing) {
                tlog.record(now, f)?;
            }
        }
        self.to_firmware.append(&mut self.outgoing);
        while let Some(f) = self.gcs_splitter.next_frame_bytes() {
            self.counters.gcs_frames += 1;
            if let Some(MavMessage::MISSION_ITEM_INT(item)) = frame_message(f)
                && item.seq == 0
            {
                self.gcs_first_goal = Some(firmware::link::mission::LocalWaypoint {
                    position: [
                        item.x as f32 / firmware::link::mission::LOCAL_POSITION_SCALE,
                        item.y as f32 / firmware::link::mission::LOCAL_POSITION_SCALE,
                        item.z,
                    ],
                });
            }
            if let Some(tlog) = &mut self.tlog {
                tlog.record(now, f)?;
            }
            self.to_firmware.extend_from_slice(f);
        }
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
        self.to_firmware.extend_from_slice(&self.tick_bytes);
        if let Some(tlog) = &mut self.tlog {
            for f in own_frames(&self.tick_bytes) {
                tlog.record(now, f)?;
            }
        }
        self.transport.send(&self.to_firmware)?;
        self.counters.ticks += 1;

        let mut answer = None;
        let mut resends = 0;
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
            while let Some(f) = self.splitter.next_frame_bytes() {
                if let Some(tlog) = &mut self.tlog {
                    tlog.record(now, f)?;
                }
                if f.get(2)
                    .is_some_and(|flags| flags & INCOMPAT_FLAG_SIGNED != 0)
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
                                answer = Some(hil::actuator_frame(&controls));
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
                if resends > self.max_resends {
                    bail!(
                        "no answer from the firmware for tick {now} us after {} resends",
                        self.max_resends
                    );
                }
                self.counters.lost += 1;
                if let Some(tlog) = &mut self.tlog {
                    for f in own_frames(&self.tick_bytes) {
                        tlog.record(now, f)?;
                    }
                }
                self.transport.send(&self.tick_bytes)?;
                deadline = Some(Instant::now() + self.answer_timeout);
            }
        }
    }
}

/// Runs the firmware side over `transport` until `stop` is set or the link closes.
pub fn serve_vehicle<P: FlightProgram>(
    vehicle: &mut Vehicle<P>,
    transport: &mut dyn Transport,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<()> {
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
        }
    }
    Ok(())
}

/// What a [`FaultyTransport`] did to the packets it carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultCounters {
    /// Packets from the simulator to the firmware (send calls).
    pub packets_out: u64,
    /// Packets from the firmware to the simulator (received chunks).
    pub packets_in: u64,
    /// Packets dropped.
    pub lost: u64,
    /// Packets delivered twice.
    pub duplicated: u64,
    /// Packets held back behind the next one.
    pub reordered: u64,
    /// Packets with a corrupted byte.
    pub corrupted: u64,
    /// Packets delivered late.
    pub delayed: u64,
}

/// A packet waiting for its delivery time.
#[derive(Debug)]
struct DelayedPacket {
    due: Instant,
    bytes: Vec<u8>,
}

/// One direction of a [`FaultyTransport`]: packets in flight and the one held back.
#[derive(Debug, Default)]
struct FaultyLane {
    in_flight: std::collections::VecDeque<DelayedPacket>,
    held: Option<DelayedPacket>,
}

impl FaultyLane {
    /// Puts `bytes` on the lane with the fate drawn for it.
    fn carry(&mut self, mut bytes: Vec<u8>, fate: PacketFate, counters: &mut FaultCounters) {
        if fate.lost || bytes.is_empty() {
            counters.lost += u64::from(fate.lost);
            return;
        }
        if let Some((index, mask)) = fate.corruption {
            let len = bytes.len();
            if let Some(b) = bytes.get_mut(index % len) {
                *b ^= mask;
                counters.corrupted += 1;
            }
        }
        if fate.delay_s > 0.0 {
            counters.delayed += 1;
        }
        let due = Instant::now() + Duration::from_secs_f64(fate.delay_s);
        let copies = if fate.duplicated {
            counters.duplicated += 1;
            2
        } else {
            1
        };
        let packets = std::iter::repeat_n(bytes, copies).map(|bytes| DelayedPacket { due, bytes });
        if fate.reordered && self.held.is_none() {
            counters.reordered += 1;
            let mut packets = packets;
            self.held = packets.next();
            self.in_flight.extend(packets);
            return;
        }
        self.in_flight.extend(packets);
        if let Some(mut held) = self.held.take() {
            held.due = held.due.max(due);
            self.in_flight.push_back(held);
        }
    }

    /// Removes the packets due now, in order (a packet not yet due blocks those behind it).
    fn take_due(&mut self, now: Instant) -> Vec<Vec<u8>> {
        let mut due = Vec::new();
        while self.in_flight.front().is_some_and(|p| p.due <= now) {
            due.extend(self.in_flight.pop_front().map(|p| p.bytes));
        }
        due
    }

    fn next_due(&self) -> Option<Instant> {
        self.in_flight.front().map(|p| p.due)
    }
}

/// A [`Transport`] wrapper that loses, delays, duplicates, reorders and corrupts packets
/// (issue 6 link faults). It stands at the simulator's end and acts in both directions: a
/// packet is one `send` (simulator to firmware) or one received chunk (firmware to
/// simulator). The fate of each packet comes from [`LinkFaults`] (seeded); the fault windows
/// use the simulated time of the last HIL_SENSOR sent. Latency is wall-clock time: the
/// lockstep waits for delayed packets.
pub struct FaultyTransport {
    inner: Box<dyn Transport>,
    faults: LinkFaults,
    clock_us: u64,
    to_firmware: FaultyLane,
    from_firmware: FaultyLane,
    counters: FaultCounters,
    published: SharedFaultCounters,
    scratch: Vec<u8>,
}

impl std::fmt::Debug for FaultyTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaultyTransport")
            .field("counters", &self.counters)
            .finish()
    }
}

impl FaultyTransport {
    /// Wraps `inner` with `faults`.
    pub fn new(inner: Box<dyn Transport>, faults: LinkFaults) -> Self {
        Self {
            inner,
            faults,
            clock_us: 0,
            to_firmware: FaultyLane::default(),
            from_firmware: FaultyLane::default(),
            counters: FaultCounters::default(),
            published: SharedFaultCounters::default(),
            scratch: Vec::new(),
        }
    }

    /// The counters so far.
    pub fn counters(&self) -> FaultCounters {
        self.counters
    }

    /// A handle to the counters that stays readable once the transport is boxed away.
    pub fn shared_counters(&self) -> SharedFaultCounters {
        self.published.clone()
    }

    fn publish(&self) {
        if let Ok(mut c) = self.published.lock() {
            *c = self.counters;
        }
    }

    fn forward_due(&mut self) -> anyhow::Result<()> {
        for packet in self.to_firmware.take_due(Instant::now()) {
            self.inner.send(&packet)?;
        }
        Ok(())
    }
}

/// The counters of a [`FaultyTransport`], readable while a [`HilLink`] owns the transport.
pub type SharedFaultCounters = Arc<std::sync::Mutex<FaultCounters>>;

impl Transport for FaultyTransport {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        for f in own_frames(bytes) {
            if let Some(MavMessage::HIL_SENSOR(s)) = frame_message(f) {
                self.clock_us = s.time_usec;
            }
        }
        self.counters.packets_out += 1;
        let fate = self.faults.fate(self.clock_us);
        self.to_firmware
            .carry(bytes.to_vec(), fate, &mut self.counters);
        self.publish();
        self.forward_due()
    }

    fn receive(&mut self, buffer: &mut Vec<u8>, timeout: Duration) -> anyhow::Result<usize> {
        let deadline = Instant::now() + timeout;
        loop {
            self.forward_due()?;
            let now = Instant::now();
            let next_event = [self.to_firmware.next_due(), self.from_firmware.next_due()]
                .into_iter()
                .flatten()
                .fold(deadline, Instant::min);
            let wait = next_event.saturating_duration_since(now);
            self.scratch.clear();
            let asked = Instant::now();
            if self.inner.receive(&mut self.scratch, wait)? > 0 {
                self.counters.packets_in += 1;
                let fate = self.faults.fate(self.clock_us);
                let packet = std::mem::take(&mut self.scratch);
                self.from_firmware.carry(packet, fate, &mut self.counters);
                self.publish();
            }
            let mut delivered = 0;
            for packet in self.from_firmware.take_due(Instant::now()) {
                delivered += packet.len();
                buffer.extend_from_slice(&packet);
            }
            if delivered > 0 {
                return Ok(delivered);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(0);
            }
            // A transport that does not block (in process) would spin: wait for the event.
            if now.duration_since(asked) < wait {
                std::thread::sleep(next_event.saturating_duration_since(now));
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::panic)]
mod fault_tests {
    use super::*;
    use std::sync::Mutex;

    /// A transport that records what it is sent and answers nothing.
    #[derive(Default)]
    struct Recorder {
        sent: Arc<Mutex<Vec<Vec<u8>>>>,
    }

    impl Transport for Recorder {
        fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
            self.sent
                .lock()
                .map_err(|_| anyhow!("poisoned"))?
                .push(bytes.to_vec());
            Ok(())
        }

        fn receive(&mut self, _: &mut Vec<u8>, _: Duration) -> anyhow::Result<usize> {
            Ok(0)
        }
    }

    /// Sends packets 0..n (each `[k, k, k, k]`) through `faults` and returns what arrived.
    fn carry(faults: &[&str], n: u8) -> (Vec<Vec<u8>>, FaultCounters) {
        let plan = crate::faults::FaultPlan::parse(faults).unwrap_or_else(|e| panic!("{e}"));
        let recorder = Recorder::default();
        let sent = recorder.sent.clone();
        let mut faulty = FaultyTransport::new(Box::new(recorder), plan.link_faults(4));
        for k in 0..n {
            faulty.send(&[k; 4]).unwrap_or_else(|e| panic!("{e}"));
        }
        let mut nothing = Vec::new();
        faulty
            .receive(&mut nothing, Duration::from_millis(1))
            .unwrap_or_else(|e| panic!("{e}"));
        let arrived = sent.lock().map(|s| s.clone()).unwrap_or_default();
        (arrived, faulty.counters())
    }

    #[test]
    fn a_clean_faulty_transport_passes_everything_in_order() {
        let (arrived, counters) = carry(&[], 5);
        assert_eq!(arrived, (0..5).map(|k| vec![k; 4]).collect::<Vec<_>>());
        assert_eq!(counters.packets_out, 5);
    }

    #[test]
    fn loss_duplication_reordering_and_corruption_act_and_are_counted() {
        let (arrived, c) = carry(&["loss:0.3"], 200);
        assert_eq!(arrived.len() as u64, 200 - c.lost);
        assert!((40..80).contains(&c.lost), "{}", c.lost);
        let (arrived, c) = carry(&["duplicate:1"], 3);
        assert_eq!(
            arrived,
            vec![
                vec![0; 4],
                vec![0; 4],
                vec![1; 4],
                vec![1; 4],
                vec![2; 4],
                vec![2; 4]
            ]
        );
        assert_eq!(c.duplicated, 3);
        // Each packet is held back behind the next: pairs swap.
        let (arrived, c) = carry(&["reorder:1"], 4);
        assert_eq!(
            arrived,
            vec![vec![1; 4], vec![0; 4], vec![3; 4], vec![2; 4]]
        );
        assert_eq!(c.reordered, 2);
        let (arrived, c) = carry(&["corrupt:1"], 50);
        assert_eq!(c.corrupted, 50);
        for (k, packet) in arrived.iter().enumerate() {
            let changed = packet.iter().filter(|&&b| usize::from(b) != k).count();
            assert_eq!(changed, 1, "{packet:?}");
        }
    }

    #[test]
    fn latency_holds_packets_for_their_delay_in_wall_time() {
        let plan =
            crate::faults::FaultPlan::parse(&["latency:40"]).unwrap_or_else(|e| panic!("{e}"));
        let recorder = Recorder::default();
        let sent = recorder.sent.clone();
        let mut faulty = FaultyTransport::new(Box::new(recorder), plan.link_faults(1));
        let start = Instant::now();
        faulty.send(&[7; 3]).unwrap_or_else(|e| panic!("{e}"));
        let count = || sent.lock().map(|s| s.len()).unwrap_or_default();
        assert_eq!(count(), 0);
        let mut nothing = Vec::new();
        let received = faulty.receive(&mut nothing, Duration::from_millis(100));
        assert!(received.is_ok_and(|n| n == 0));
        assert_eq!(count(), 1);
        assert!(start.elapsed() >= Duration::from_millis(40));
        assert_eq!(faulty.counters().delayed, 1);
    }
}
