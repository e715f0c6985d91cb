//! The ground-station router: where telemetry goes (`--gcs`, [`ground_station`]) and the UDP
//! socket ([`GcsLink`]) that forwards the firmware's frames to a ground station and takes
//! what it sends back.

use super::splitter::FrameSplitter;
use super::transport::{TransportError, parse_socket_address};
use std::net::{SocketAddr, UdpSocket};

/// Default ground station address (QGroundControl and MAVProxy listen here).
pub const DEFAULT_GCS: &str = "127.0.0.1:14550";

/// Parses `--gcs`: `none` or a UDP address ([`parse_socket_address`]).
pub fn parse_gcs_address(text: &str) -> Result<String, String> {
    if text == "none" {
        return Ok(text.to_string());
    }
    parse_socket_address(text)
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
    gcs: SocketAddr,
    /// Receive buffer of one datagram, reused (zeroing 64 KiB every tick was a quarter of
    /// a linked mission's time).
    datagram: Vec<u8>,
}

impl GcsLink {
    /// Sends to `gcs` from an ephemeral local port.
    pub fn new(gcs: &str) -> Result<Self, TransportError> {
        let address: SocketAddr = std::net::ToSocketAddrs::to_socket_addrs(gcs)
            .ok()
            .and_then(|mut addresses| addresses.next())
            .ok_or_else(|| TransportError::Address(gcs.to_string()))?;
        let socket = UdpSocket::bind("127.0.0.1:0")
            .map_err(|e| TransportError::failed("binding the GCS socket", e))?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            gcs: address,
            datagram: vec![0; 65_536],
        })
    }

    /// Sends one tick's telemetry frames in one datagram (MAVLink receivers parse a
    /// datagram as a byte stream, so frames may share one).
    pub fn forward(&self, frames: &[u8]) {
        // Nobody listening is normal (ICMP port unreachable); telemetry is best effort.
        let _ = self.socket.send_to(frames, self.gcs);
    }

    /// Splits every datagram waiting on the socket that came from the ground station's
    /// address, each on its own; returns how many came from elsewhere (dropped unread: any
    /// local process can send to this port).
    pub fn poll(&mut self, splitter: &mut FrameSplitter) -> u64 {
        let mut foreign = 0;
        while let Ok((n, from)) = self.socket.recv_from(&mut self.datagram) {
            if from == self.gcs {
                splitter.push_datagram(self.datagram.get(..n).unwrap_or(&[]));
            } else {
                foreign += 1;
            }
        }
        foreign
    }
}
