//! The link faults of a run (`loss`, `latency`, `duplicate`, `reorder`, `corrupt`): the fate
//! of each packet between the simulator and the firmware (`crate::link::FaultyTransport`).

use super::{Fault, FaultPlan, ScheduledFault};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Random-stream id of the link faults, mixed into the run's seed.
const LINK_STREAM: u64 = 0x11c4_0f17;

/// What happens to one link packet.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PacketFate {
    /// Dropped.
    pub lost: bool,
    /// Delivered twice.
    pub duplicated: bool,
    /// Held back behind the next packet.
    pub reordered: bool,
    /// Index (modulo the length) and XOR mask (non-zero) of a corrupted byte.
    pub corruption: Option<(usize, u8)>,
    /// Wall-clock delay, s.
    pub delay_s: f64,
}

/// The link faults of a run: the fate of each packet.
///
/// A packet's fate is a function of the run's seed and the packet's identity (its content
/// and how often the same content went the same way at the same simulated time, from
/// [`PacketKey`]), never of how many packets went before it. The lockstep resends a tick
/// when its answer is slower than a wall-clock margin, so the number of packets depends on
/// the machine's load; with fates drawn in sequence one spurious resend shifted every later
/// fate, and the same seed flew a different mission (issue 13, "tests that never flake").
#[derive(Debug, Clone)]
pub struct LinkFaults {
    faults: Vec<ScheduledFault>,
    seed: u64,
}

/// The identity of one packet for its fate: the direction, the simulated time it went at,
/// a hash of its content without the per-send fields (sequence numbers, checksums,
/// signatures: a resend carries the same message under a new sequence number) and the
/// number of packets of the same content that went the same way at that time before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PacketKey {
    /// True from the simulator to the firmware.
    pub to_firmware: bool,
    /// Simulated time of the last HIL_SENSOR sent, us.
    pub time_us: u64,
    /// Hash of the content.
    pub content: u64,
    /// Earlier packets with the same direction, time and content.
    pub occurrence: u32,
}

impl PacketKey {
    fn mix(&self) -> u64 {
        let mut h = shared::energy_table::ParameterHasher::new();
        h.write_u32(u32::from(self.to_firmware));
        h.write_bytes(&self.time_us.to_le_bytes());
        h.write_bytes(&self.content.to_le_bytes());
        h.write_u32(self.occurrence);
        h.finish()
    }
}

impl Default for LinkFaults {
    fn default() -> Self {
        FaultPlan::NONE.link_faults(0)
    }
}

impl LinkFaults {
    /// The link faults `faults`, realised from `seed`.
    pub(super) fn new(faults: Vec<ScheduledFault>, seed: u64) -> Self {
        LinkFaults {
            faults,
            seed: seed ^ LINK_STREAM,
        }
    }

    /// Whether there is no link fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The longest latency any window of the plan holds, s.
    pub fn max_latency_s(&self) -> f64 {
        self.faults
            .iter()
            .filter_map(|f| match f.fault {
                Fault::Latency { milliseconds } => Some(milliseconds * 1e-3),
                _ => None,
            })
            .fold(0.0, f64::max)
    }

    /// The fate of the packet `key`. Each kind draws once per packet whether or not it is
    /// active, from a generator seeded with the run's seed and the key alone.
    pub fn fate(&self, key: &PacketKey) -> PacketFate {
        let mut fate = PacketFate::default();
        let mut rng = Pcg64Mcg::seed_from_u64(self.seed ^ key.mix());
        for f in &self.faults {
            let active = f.active(key.time_us);
            let draw: f64 = rng.random();
            let mask: u8 = rng.random_range(1..=u8::MAX);
            let index: usize = rng.random_range(0..usize::from(u16::MAX));
            match f.fault {
                Fault::Loss { probability } if active => fate.lost |= draw < probability,
                Fault::Duplicate { probability } if active => {
                    fate.duplicated |= draw < probability;
                }
                Fault::Reorder { probability } if active => fate.reordered |= draw < probability,
                Fault::Corrupt { probability } if active && draw < probability => {
                    fate.corruption = Some((index, mask));
                }
                Fault::Latency { milliseconds } if active => {
                    fate.delay_s = fate.delay_s.max(milliseconds * 1e-3);
                }
                _ => {}
            }
        }
        fate
    }
}
