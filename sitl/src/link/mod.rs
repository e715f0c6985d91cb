//! Links between the simulated world and the firmware: byte transports, MAVLink framing,
//! the lockstep HIL exchange, ground station forwarding and `.tlog` recording.
//!
//! The firmware side is [`firmware::link::Vehicle`] behind any byte stream: in this process
//! ([`InProcess`], the fastest), or behind UDP, TCP or a serial port, where a board binary
//! (QEMU or real) or [`serve_vehicle`] in a thread runs it.
//!
//! - [`transport`]: the [`Transport`] trait, its four kinds and [`LinkSpec`] (`--link`);
//! - [`splitter`]: received bytes to whole frames ([`FrameSplitter`]), with the firmware's
//!   frame layout (`firmware::link::frame`);
//! - [`tlog`]: the `.tlog` writer and reader;
//! - [`router`]: the ground station (`--gcs`, [`GcsLink`]);
//! - [`signing`]: signing keys and the wall clock of signed frames;
//! - [`hil`]: the lockstep exchange ([`HilLink`]) and the firmware's side of it;
//! - [`faulty`]: a transport with seeded link faults ([`FaultyTransport`]).
//!
//! Each module imports only modules listed before it, so no two import each other.

pub mod faulty;
pub mod hil;
pub mod router;
pub mod signing;
pub mod splitter;
pub mod tlog;
pub mod transport;

pub use faulty::{FaultCounters, FaultyTransport, SharedFaultCounters};
pub use hil::{
    DEFAULT_ANSWER_TIMEOUT, DEGE7_PER_METRE, GCS_POLL_TICKS, HilError, HilLink, LINK_DEAD_AFTER,
    LockstepCounters, MAX_RESENDS, SIMULATOR_COMPONENT_ID, SIMULATOR_LINK_ID, SIMULATOR_SYSTEM_ID,
    TRUTH_HZ, serve_vehicle,
};
pub use router::{DEFAULT_GCS, GcsLink, ground_station, parse_gcs_address};
pub use signing::{parse_signing_key, wall_clock_timestamp, wall_clock_unix_us};
pub use splitter::{FrameSplitter, frame_message};
pub use tlog::{TLOG_EPOCH_US, TlogError, TlogReader, TlogRecord, TlogWriter, tlog_epoch_us};
pub use transport::{
    DEFAULT_BAUD, InProcess, LinkSpec, SOCKET_POLL_INTERVAL, SOCKET_TIMEOUT_OVERSHOOT, Serial, Tcp,
    Transport, TransportError, Udp, parse_socket_address,
};
