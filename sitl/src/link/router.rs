//! The ground-station router: where telemetry goes (`--gcs`, [`ground_station`]) and the UDP
//! socket ([`GcsLink`]) that forwards the firmware's frames to a ground station and takes
//! what it sends back. `--gcs listen:IP:PORT` turns it round: the simulator binds that address
//! (port 0: one the system picks, printed) and answers the first ground station that sends to
//! it, as a client connecting out does (MAVSDK's `udpout://`, MAVProxy's `udpout:`).

use super::splitter::FrameSplitter;
use super::transport::{TransportError, parse_socket_address};
use std::net::{SocketAddr, UdpSocket};

/// Default ground station address (QGroundControl and MAVProxy listen here).
pub const DEFAULT_GCS: &str = "127.0.0.1:14550";

/// Prefix of `--gcs listen:IP:PORT`: the simulator listens there for a ground station.
pub const LISTEN_PREFIX: &str = "listen:";

/// Parses `--gcs`: `none`, a UDP address ([`parse_socket_address`]) to send to, or
/// `listen:` and the address to listen on.
pub fn parse_gcs_address(text: &str) -> Result<String, String> {
    if text == "none" {
        return Ok(text.to_string());
    }
    match text.strip_prefix(LISTEN_PREFIX) {
        Some(local) => parse_socket_address(local).map(|a| format!("{LISTEN_PREFIX}{a}")),
        None => parse_socket_address(text),
    }
}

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

/// The ground station side: a UDP socket that sends telemetry to the GCS address and
/// receives what the GCS sends back.
#[derive(Debug)]
pub struct GcsLink {
    socket: UdpSocket,
    /// The ground station: the address given, or (listening) the first sender; `None` while
    /// listening and nobody has sent yet (telemetry then goes nowhere).
    gcs: Option<SocketAddr>,
    /// Bound to a given address, waiting for a ground station to send first.
    listening: bool,
    /// Receive buffer of one datagram, reused (zeroing 64 KiB every tick was a quarter of
    /// a linked mission's time).
    datagram: Vec<u8>,
}

impl GcsLink {
    /// Sends to `gcs` from an ephemeral local port; `listen:ADDR` listens on ADDR instead
    /// ([`GcsLink::listen`]).
    pub fn new(gcs: &str) -> Result<Self, TransportError> {
        if let Some(local) = gcs.strip_prefix(LISTEN_PREFIX) {
            return Self::listen(local);
        }
        let address: SocketAddr = std::net::ToSocketAddrs::to_socket_addrs(gcs)
            .ok()
            .and_then(|mut addresses| addresses.next())
            .ok_or_else(|| TransportError::Address(gcs.to_string()))?;
        let socket = UdpSocket::bind("127.0.0.1:0")
            .map_err(|e| TransportError::failed("binding the GCS socket", e))?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            gcs: Some(address),
            listening: false,
            datagram: vec![0; 65_536],
        })
    }

    /// Binds `local` (kept for the whole run) and answers the first ground station that sends
    /// to it; datagrams from any other address are dropped and counted, as with a given one.
    pub fn listen(local: &str) -> Result<Self, TransportError> {
        let socket = UdpSocket::bind(local).map_err(|e| {
            TransportError::failed(format!("binding the GCS socket {local} (--gcs listen:)"), e)
        })?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            gcs: None,
            listening: true,
            datagram: vec![0; 65_536],
        })
    }

    /// The address this link listens on (`--gcs listen:`), `None` when it sends to a given
    /// ground station.
    pub fn listening_on(&self) -> Option<SocketAddr> {
        self.listening
            .then(|| self.socket.local_addr().ok())
            .flatten()
    }

    /// The ground station answered: the one given, or the first that sent when listening.
    pub fn ground_station(&self) -> Option<SocketAddr> {
        self.gcs
    }

    /// Sends one tick's telemetry frames in one datagram (MAVLink receivers parse a
    /// datagram as a byte stream, so frames may share one).
    pub fn forward(&self, frames: &[u8]) {
        // Nobody listening is normal (ICMP port unreachable); telemetry is best effort.
        if let Some(gcs) = self.gcs {
            let _ = self.socket.send_to(frames, gcs);
        }
    }

    /// Splits every datagram waiting on the socket that came from the ground station's
    /// address (listening: the first sender becomes the ground station), each on its own;
    /// returns how many came from elsewhere (dropped unread: any local process can send to
    /// this port).
    pub fn poll(&mut self, splitter: &mut FrameSplitter) -> u64 {
        let mut foreign = 0;
        while let Ok((n, from)) = self.socket.recv_from(&mut self.datagram) {
            if self.listening && self.gcs.is_none() {
                self.gcs = Some(from);
            }
            if self.gcs == Some(from) {
                splitter.push_datagram(self.datagram.get(..n).unwrap_or(&[]));
            } else {
                foreign += 1;
            }
        }
        foreign
    }
}
