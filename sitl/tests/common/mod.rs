//! What the simulator's integration tests share so that they never interfere: a directory of
//! each test's own, and sockets bound and held before anyone is told their port.
// Each test binary uses some of these helpers.
#![allow(dead_code)]

use sitl::link::{FrameSplitter, Udp, frame_message};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A fresh directory for one test, `target/tmp/<name>-<pid>`: tests running in parallel
/// (and the same test in two processes) never share one. Removed when the test passes, kept
/// for a look when it fails.
#[derive(Debug)]
pub struct TestDir(PathBuf);

impl TestDir {
    /// Creates (empties) the directory of the test `name`.
    pub fn new(name: &str) -> TestDir {
        let dir =
            Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        TestDir(dir)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside it.
    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            std::fs::remove_dir_all(&self.0).ok();
        }
    }
}

/// The simulator's UDP end on a loopback port the system picks, bound before the firmware
/// is told its address (returned), and held for the whole flight.
pub fn bound_udp() -> (Udp, String) {
    let udp = Udp::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e:#}"));
    let addr = udp
        .local_addr()
        .unwrap_or_else(|e| panic!("{e:#}"))
        .to_string();
    (udp, addr)
}

/// A ground station of the test's own: a UDP socket bound on a loopback port the system
/// picks from its ephemeral range (never the ground-station default), and its address for
/// `--gcs`.
pub fn ground_station() -> (UdpSocket, String) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
    let addr = socket
        .local_addr()
        .unwrap_or_else(|e| panic!("{e}"))
        .to_string();
    (socket, addr)
}

/// The names of the MAVLink messages waiting at `socket`, read without blocking.
pub fn received_messages(socket: &UdpSocket) -> Vec<String> {
    use shared::mavlink::Message;
    socket
        .set_nonblocking(true)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut splitter = FrameSplitter::default();
    let mut datagram = vec![0u8; 65_536];
    let mut names = Vec::new();
    while let Ok(n) = socket.recv(&mut datagram) {
        splitter.push(&datagram[..n]);
        while let Some(frame) = splitter.next_frame() {
            if let Some(message) = frame_message(&frame) {
                names.push(message.message_name().to_string());
            }
        }
    }
    names
}

/// How long a test waits for a helper process to say it is ready: a failure bound, not a
/// pacing.
pub const READY_TIMEOUT: Duration = Duration::from_secs(60);
