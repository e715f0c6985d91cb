//! Byte transports to the firmware: the [`Transport`] trait, the firmware in this process
//! ([`InProcess`]), UDP, TCP and serial ports, and [`LinkSpec`], the `--link` that picks one.

use firmware::flight::FlightStack;
use firmware::link::{FlightProgram, Vehicle};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Why a transport failed. The message of each names its cause (there is no separate
/// `source`), so that it reads the same however it is printed.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// An operating system call failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// An operating system call failed while doing `what`.
    #[error("{what}: {cause}")]
    Failed {
        /// What the transport was doing.
        what: String,
        /// The operating system's error.
        cause: std::io::Error,
    },
    /// The firmware's end closed the link.
    #[error("{0}: the firmware closed the link")]
    Closed(&'static str),
    /// No datagram came from the firmware within the wait.
    #[error("no datagram from the firmware within {0:?}")]
    NoPeer(Duration),
    /// A UDP send before the firmware's first datagram told where it is.
    #[error("UDP: the firmware has not sent a datagram yet")]
    PeerUnknown,
    /// The in-process firmware panicked (its lock is poisoned).
    #[error("the in-process firmware panicked")]
    FirmwarePanicked,
    /// A serial port could not be opened.
    #[error("opening serial port {path}: {cause}")]
    SerialOpen {
        /// Device path.
        path: String,
        /// The serial port library's error.
        cause: serialport::Error,
    },
    /// A serial port setting failed.
    #[error(transparent)]
    Serial(#[from] serialport::Error),
    /// A ground station address that names no socket address.
    #[error("ground station address '{0}'")]
    Address(String),
}

impl TransportError {
    /// An I/O error while doing `what`.
    pub fn failed(what: impl Into<String>, cause: std::io::Error) -> Self {
        Self::Failed {
            what: what.into(),
            cause,
        }
    }
}

/// A bidirectional byte stream to the firmware.
pub trait Transport: Send {
    /// Sends all of `bytes`.
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
    /// Appends received bytes to `buffer`, waiting up to `timeout` for the first; returns how
    /// many arrived (0 after a timeout). A closed peer is an error.
    fn receive(&mut self, buffer: &mut Vec<u8>, timeout: Duration)
    -> Result<usize, TransportError>;
}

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

/// The firmware [`Vehicle`] in this process: sending runs it on the bytes at once. The
/// vehicle is shared so that the simulator can read the firmware's own records after a
/// flight (as from its onboard log).
#[derive(Debug)]
pub struct InProcess<P = FlightStack> {
    vehicle: Arc<Mutex<Vehicle<P>>>,
    received: Vec<u8>,
    /// Where the firmware persists its record, if anywhere.
    store: Option<crate::storage::FileStore>,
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
            store: None,
        }
    }

    /// The same link with the firmware persisting its record to `store` after each exchange
    /// (`Vehicle::persist`: written while disarmed after a change).
    pub fn with_store(mut self, store: Option<crate::storage::FileStore>) -> Self {
        self.store = store;
        self
    }

    /// The firmware.
    pub fn vehicle(&self) -> Arc<Mutex<Vehicle<P>>> {
        self.vehicle.clone()
    }
}

impl<P: FlightProgram + Send> Transport for InProcess<P> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let mut vehicle = self
            .vehicle
            .lock()
            .map_err(|_| TransportError::FirmwarePanicked)?;
        vehicle.receive(bytes);
        let pending = vehicle.pending_tx();
        self.received.extend_from_slice(pending);
        let sent = pending.len();
        vehicle.consume_tx(sent);
        if let Some(store) = &mut self.store {
            vehicle.persist(store);
        }
        Ok(())
    }

    fn receive(
        &mut self,
        buffer: &mut Vec<u8>,
        _timeout: Duration,
    ) -> Result<usize, TransportError> {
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
    pub fn bind(addr: &str) -> Result<Self, TransportError> {
        let socket = UdpSocket::bind(addr)
            .map_err(|e| TransportError::failed(format!("binding UDP {addr}"), e))?;
        Ok(Self {
            socket,
            peer: None,
            timeout: None,
        })
    }

    /// The firmware's end: sends an empty datagram to `addr` so the simulator learns it.
    pub fn connect(addr: &str) -> Result<Self, TransportError> {
        let socket = UdpSocket::bind("127.0.0.1:0")
            .map_err(|e| TransportError::failed("binding a UDP port", e))?;
        socket
            .connect(addr)
            .map_err(|e| TransportError::failed(format!("connecting UDP {addr}"), e))?;
        let peer = socket.peer_addr()?;
        socket.send(&[])?;
        Ok(Self {
            socket,
            peer: Some(peer),
            timeout: None,
        })
    }

    /// Local address.
    pub fn local_addr(&self) -> Result<SocketAddr, TransportError> {
        Ok(self.socket.local_addr()?)
    }

    /// Waits up to `timeout` for the peer's first datagram.
    pub fn wait_for_peer(&mut self, timeout: Duration) -> Result<SocketAddr, TransportError> {
        let mut buffer = Vec::new();
        let deadline = Instant::now() + timeout;
        while self.peer.is_none() {
            if Instant::now() > deadline {
                return Err(TransportError::NoPeer(timeout));
            }
            self.receive(&mut buffer, Duration::from_millis(100))?;
        }
        self.peer.ok_or(TransportError::NoPeer(timeout))
    }
}

impl Transport for Udp {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let peer = self.peer.ok_or(TransportError::PeerUnknown)?;
        // One frame per datagram at most MAX_FRAME_LEN; split on frame boundaries is not
        // needed by MAVLink receivers, which parse byte streams.
        for chunk in bytes.chunks(8192) {
            self.socket
                .send_to(chunk, peer)
                .map_err(|e| TransportError::failed("UDP send", e))?;
        }
        Ok(())
    }

    fn receive(
        &mut self,
        buffer: &mut Vec<u8>,
        timeout: Duration,
    ) -> Result<usize, TransportError> {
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
                Err(e) => return Err(TransportError::failed("UDP receive", e)),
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
    pub fn accept(listener: &TcpListener, timeout: Duration) -> Result<Self, TransportError> {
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
                Err(e) => {
                    return Err(TransportError::failed(
                        "waiting for the firmware's TCP connection",
                        e,
                    ));
                }
            }
        }
    }

    /// The firmware's end: connects to `addr`.
    pub fn connect(addr: &str) -> Result<Self, TransportError> {
        Self::from_stream(
            TcpStream::connect(addr)
                .map_err(|e| TransportError::failed(format!("connecting {addr}"), e))?,
        )
    }

    fn from_stream(stream: TcpStream) -> Result<Self, TransportError> {
        stream.set_nodelay(true)?;
        Ok(Self {
            stream,
            timeout: None,
        })
    }
}

fn read_some(
    reader: &mut dyn Read,
    buffer: &mut Vec<u8>,
    what: &'static str,
) -> Result<usize, TransportError> {
    let mut chunk = [0u8; 4096];
    match reader.read(&mut chunk) {
        Ok(0) => Err(TransportError::Closed(what)),
        Ok(n) => {
            buffer.extend_from_slice(chunk.get(..n).unwrap_or(&[]));
            Ok(n)
        }
        Err(e) if timed_out(&e) => Ok(0),
        Err(e) => Err(TransportError::failed(format!("{what} receive"), e)),
    }
}

impl Transport for Tcp {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.stream
            .write_all(bytes)
            .map_err(|e| TransportError::failed("TCP send", e))
    }

    fn receive(
        &mut self,
        buffer: &mut Vec<u8>,
        timeout: Duration,
    ) -> Result<usize, TransportError> {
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
    pub fn open(path: &str, baud: u32) -> Result<Self, TransportError> {
        let timeout = Duration::from_millis(100);
        let port = serialport::new(path, baud)
            .timeout(timeout)
            .open()
            .map_err(|cause| TransportError::SerialOpen {
                path: path.to_string(),
                cause,
            })?;
        Ok(Self { port, timeout })
    }
}

impl Transport for Serial {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.port
            .write_all(bytes)
            .map_err(|e| TransportError::failed("serial send", e))?;
        self.port
            .flush()
            .map_err(|e| TransportError::failed("serial flush", e))
    }

    fn receive(
        &mut self,
        buffer: &mut Vec<u8>,
        timeout: Duration,
    ) -> Result<usize, TransportError> {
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
    pub fn open_remote(
        &self,
        timeout: Duration,
    ) -> Result<Option<Box<dyn Transport>>, TransportError> {
        Ok(match self {
            Self::Direct | Self::InProcess | Self::Qemu => None,
            Self::Udp(addr) => {
                let mut udp = Udp::bind(addr)?;
                udp.wait_for_peer(timeout)?;
                Some(Box::new(udp))
            }
            Self::Tcp(addr) => {
                let listener = TcpListener::bind(addr)
                    .map_err(|e| TransportError::failed(format!("listening on {addr}"), e))?;
                Some(Box::new(Tcp::accept(&listener, timeout)?))
            }
            Self::Serial { path, baud } => Some(Box::new(Serial::open(path, *baud)?)),
        })
    }
}
