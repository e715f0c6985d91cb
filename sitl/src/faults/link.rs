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
#[derive(Debug, Clone)]
pub struct LinkFaults {
    faults: Vec<ScheduledFault>,
    rng: Pcg64Mcg,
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
            rng: Pcg64Mcg::seed_from_u64(seed ^ LINK_STREAM),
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

    /// Draws the fate of one packet sent at simulated time `time_us`. Each kind draws once
    /// per packet whether or not it is active, so the stream of fates depends only on the
    /// seed and the packet count.
    pub fn fate(&mut self, time_us: u64) -> PacketFate {
        let mut fate = PacketFate::default();
        for f in &self.faults {
            let active = f.active(time_us);
            let draw: f64 = self.rng.random();
            let mask: u8 = self.rng.random_range(1..=u8::MAX);
            let index: usize = self.rng.random_range(0..usize::from(u16::MAX));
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
