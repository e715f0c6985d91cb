//! What the simulator's integration tests share so that they never interfere (a directory of
//! each test's own, sockets bound and held before anyone is told their port) and the start
//! of their closed-loop flights.
// Each test binary uses some of these helpers.
#![allow(dead_code)]

pub mod python;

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

/// The world `world` with default (noisy) sensors, `params` and `seed`, and the vehicle at
/// rest at `from` (h down) with its rotors at the medium's hover speed.
pub fn world_at_rest(
    world: sitl::maneuver::World,
    from: [f64; 3],
    params: firmware::params::FlightParams,
    seed: u64,
) -> (sitl::sim::SimConfig, sitl::physics::RigidBodyState) {
    let config = sitl::sim::SimConfig {
        physics: sitl::physics::PhysicsConfig::with_surface(world.water_surface()),
        sensors: sitl::sensors::SensorConfig::default(),
        seed,
        params,
    };
    let hover = shared::rotor::RotorConstants::hover_speed(world.medium_at(from[2]));
    let initial = sitl::physics::RigidBodyState {
        position: nalgebra::Vector3::from(from),
        rotor_speeds: [hover; 4],
        ..sitl::physics::RigidBodyState::default()
    };
    (config, initial)
}

/// The direct simulation of [`world_at_rest`] with `faults` (realised from `seed`), aligned
/// on the stand for 1 s and armed.
pub fn armed(
    world: sitl::maneuver::World,
    from: [f64; 3],
    faults: &[&str],
    params: firmware::params::FlightParams,
    seed: u64,
) -> sitl::sim::Simulation {
    use sitl::sim::Pilot;
    let (config, initial) = world_at_rest(world, from, params, seed);
    let mut sim = sitl::sim::Simulation::new(&config, initial).expect("a valid world");
    let plan = sitl::faults::FaultPlan::parse(faults).expect("faults in the grammar");
    sim.hardware.inject_faults(&plan, seed);
    while sim.time() < 1.0 {
        sim.step_clamped();
    }
    sim.arm().expect("armable after the alignment");
    sim
}
