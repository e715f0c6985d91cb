//! A transport that damages what it carries ([`FaultyTransport`]): the link faults of
//! issue 6 (loss, latency, duplication, reordering, corruption), seeded and counted.

use super::splitter::{frame_message, own_frames};
use super::transport::{Transport, TransportError};
use crate::faults::{LinkFaults, PacketFate, PacketKey};
use firmware::link::frame::{FrameHeader, FrameLayout};
use shared::energy_table::ParameterHasher;
use shared::mavlink::aqwua::MavMessage;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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
    in_flight: VecDeque<DelayedPacket>,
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
    /// Packets of each (direction, content) seen at `clock_us` (cleared when it moves on).
    occurrences: HashMap<(bool, u64), u32>,
    occurrences_at_us: u64,
}

/// A hash of what `bytes` carry without the fields each send changes: per MAVLink frame its
/// message id, system, component and payload (not the sequence number, checksum or
/// signature); bytes that do not start a frame, raw.
fn content_hash(bytes: &[u8]) -> u64 {
    let mut h = ParameterHasher::new();
    let mut covered = 0;
    for frame in own_frames(bytes) {
        covered += frame.len();
        let (Some(layout), Some(header)) =
            (FrameLayout::of_prefix(frame), FrameHeader::read(frame))
        else {
            h.write_bytes(frame);
            continue;
        };
        h.write_u32(header.message_id);
        h.write_bytes(&[header.system_id, header.component_id]);
        h.write_bytes(frame.get(layout.payload()).unwrap_or(frame));
    }
    h.write_bytes(bytes.get(covered..).unwrap_or_default());
    h.finish()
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
            occurrences: HashMap::new(),
            occurrences_at_us: 0,
        }
    }

    /// The fate of `bytes` going one way now (`LinkFaults` explains why by identity).
    fn fate_of(&mut self, bytes: &[u8], to_firmware: bool) -> PacketFate {
        if self.occurrences_at_us != self.clock_us {
            self.occurrences.clear();
            self.occurrences_at_us = self.clock_us;
        }
        let content = content_hash(bytes);
        let seen = self.occurrences.entry((to_firmware, content)).or_insert(0);
        let key = PacketKey {
            to_firmware,
            time_us: self.clock_us,
            content,
            occurrence: *seen,
        };
        *seen = seen.saturating_add(1);
        self.faults.fate(&key)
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

    fn forward_due(&mut self) -> Result<(), TransportError> {
        for packet in self.to_firmware.take_due(Instant::now()) {
            self.inner.send(&packet)?;
        }
        Ok(())
    }
}

/// The counters of a [`FaultyTransport`], readable while a [`super::hil::HilLink`] owns the
/// transport.
pub type SharedFaultCounters = Arc<Mutex<FaultCounters>>;

impl Transport for FaultyTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        for f in own_frames(bytes) {
            if let Some(MavMessage::HIL_SENSOR(s)) = frame_message(f) {
                self.clock_us = s.time_usec;
            }
        }
        self.counters.packets_out += 1;
        let fate = self.fate_of(bytes, true);
        self.to_firmware
            .carry(bytes.to_vec(), fate, &mut self.counters);
        self.publish();
        self.forward_due()
    }

    fn receive(
        &mut self,
        buffer: &mut Vec<u8>,
        timeout: Duration,
    ) -> Result<usize, TransportError> {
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
                let packet = std::mem::take(&mut self.scratch);
                let fate = self.fate_of(&packet, false);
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
mod tests {
    use super::*;

    /// A transport that records what it is sent and answers nothing.
    #[derive(Default)]
    struct Recorder {
        sent: Arc<Mutex<Vec<Vec<u8>>>>,
    }

    impl Transport for Recorder {
        fn send(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
            self.sent
                .lock()
                .map_err(|_| TransportError::FirmwarePanicked)?
                .push(bytes.to_vec());
            Ok(())
        }

        fn receive(&mut self, _: &mut Vec<u8>, _: Duration) -> Result<usize, TransportError> {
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
