//! MAVLink 2 framing (v1 frames are accepted on input): a resynchronising byte-stream parser
//! with a fixed buffer, and an encoder into a bounded transmit buffer.
//!
//! Wire format per the MAVLink serialisation spec: `0xFD len incompat compat seq sysid compid
//! msgid[3] payload crc[2] (signature[13])` for v2, `0xFE len seq sysid compid msgid payload
//! crc[2]` for v1; the checksum is CRC-16/MCRF4XX over everything after the magic byte, then
//! the message's CRC_EXTRA. [`FrameLayout`] and [`FrameHeader::read`] are that layout, once:
//! the parser and the encoder here use them, and so do the host's frame splitter and `.tlog`
//! reader (`sitl::link`).

use super::signing::Signer;
use heapless::Vec;
use shared::mavlink::{MAGIC_V1, MAGIC_V2, MAX_PAYLOAD_LEN, MavlinkVersion, MessageData};

/// Header bytes of a MAVLink 2 frame, magic included.
pub const V2_HEADER_LEN: usize = 10;
/// Header bytes of a MAVLink 1 frame, magic included.
pub const V1_HEADER_LEN: usize = 6;
/// Checksum bytes.
pub const CHECKSUM_LEN: usize = 2;
/// Signature bytes appended to a signed MAVLink 2 frame.
pub const SIGNATURE_LEN: usize = super::signing::SIGNATURE_LEN;
/// Largest frame on the wire: a signed MAVLink 2 frame with a full payload.
pub const MAX_FRAME_LEN: usize = V2_HEADER_LEN + MAX_PAYLOAD_LEN + CHECKSUM_LEN + SIGNATURE_LEN;
/// Incompatibility flag: the frame carries a signature.
pub const INCOMPAT_FLAG_SIGNED: u8 = 0x01;
/// Capacity of the transmit buffer, bytes (a few telemetry frames per tick).
pub const TX_CAPACITY: usize = 1024;

/// Entries of one checksum table: one per byte value.
const CHECKSUM_TABLE_LEN: usize = 256;
/// Bytes the checksum consumes per step of its sliced loop (slicing-by-4).
const CHECKSUM_SLICE: usize = 4;

/// `CHECKSUM_TABLES[k][i]` is the checksum register after byte `i` and then `k` zero bytes,
/// from a register of zero. The byte step depends on the byte only through
/// `b ^ (crc & 0xFF)`, and the register is linear (XOR) in its inputs, so four bytes combine
/// from four look-ups. Built at compile time; every index is below its length by the loop
/// conditions.
const CHECKSUM_TABLES: [[u16; CHECKSUM_TABLE_LEN]; CHECKSUM_SLICE] = {
    let mut tables = [[0u16; CHECKSUM_TABLE_LEN]; CHECKSUM_SLICE];
    let mut index = 0;
    while index < CHECKSUM_TABLE_LEN {
        tables[0][index] = Checksum::step(0, index as u8);
        index += 1;
    }
    let mut slice = 1;
    while slice < CHECKSUM_SLICE {
        let mut index = 0;
        while index < CHECKSUM_TABLE_LEN {
            tables[slice][index] = Checksum::step(tables[slice - 1][index], 0);
            index += 1;
        }
        slice += 1;
    }
    tables
};

/// Accumulates the MAVLink checksum (CRC-16/MCRF4XX, "X.25" in the MAVLink docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checksum(u16);

impl Default for Checksum {
    fn default() -> Self {
        Self(0xFFFF)
    }
}

impl Checksum {
    /// The MCRF4XX byte step: the checksum after adding `byte` to `crc`.
    const fn step(crc: u16, byte: u8) -> u16 {
        let mut tmp = byte ^ (crc as u8);
        tmp ^= tmp << 4;
        let tmp = tmp as u16;
        (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    }

    /// Adds bytes to the checksum, four bytes per step (slicing-by-4), the rest byte-wise.
    pub fn update(&mut self, bytes: &[u8]) {
        let [t0, t1, t2, t3] = &CHECKSUM_TABLES;
        let mut chunks = bytes.chunks_exact(CHECKSUM_SLICE);
        for chunk in &mut chunks {
            let &[b0, b1, b2, b3] = chunk else {
                continue;
            };
            let [low, high] = (self.0 ^ u16::from_le_bytes([b0, b1])).to_le_bytes();
            // Every index is a `u8`, in range of the 256-entry tables by construction.
            self.0 = t3[usize::from(low)]
                ^ t2[usize::from(high)]
                ^ t1[usize::from(b2)]
                ^ t0[usize::from(b3)];
        }
        for &byte in chunks.remainder() {
            // The index is a `u8`, in range of the 256-entry table by construction.
            self.0 = (self.0 >> 8) ^ t0[usize::from(byte ^ (self.0 as u8))];
        }
    }

    /// Checksum of a frame's bytes after the magic byte, closed with the message's CRC_EXTRA.
    pub fn of_frame(bytes_after_magic: &[u8], crc_extra: u8) -> u16 {
        let mut checksum = Self::default();
        checksum.update(bytes_after_magic);
        checksum.update(&[crc_extra]);
        checksum.0
    }
}

/// What the parser must know about a message id to validate a frame carrying it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageSpec {
    /// Message id.
    pub id: u32,
    /// CRC_EXTRA seed of the message definition.
    pub crc_extra: u8,
    /// Encoded payload length with extensions; MAVLink 2 may send fewer bytes, never more.
    pub max_payload_len: usize,
}

impl MessageSpec {
    /// The spec of a generated message type.
    pub const fn of<M: MessageData>() -> Self {
        Self {
            id: M::ID,
            crc_extra: M::EXTRA_CRC,
            max_payload_len: M::ENCODED_LEN,
        }
    }
}

/// Header fields of a received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameHeader {
    /// Wire protocol version of the frame.
    pub version: MavlinkVersion,
    /// Sender's packet sequence number.
    pub sequence: u8,
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
    /// Message id.
    pub message_id: u32,
    /// True when a (not verified) MAVLink 2 signature followed the checksum.
    pub signed: bool,
}

impl FrameHeader {
    /// The header of the candidate frame at the start of `bytes`; `None` unless `bytes`
    /// starts with a magic byte and holds the whole header. The checksum is not looked at.
    pub fn read(bytes: &[u8]) -> Option<Self> {
        match *bytes {
            [
                MAGIC_V2,
                _len,
                incompat,
                _compat,
                sequence,
                system_id,
                component_id,
                id0,
                id1,
                id2,
                ..,
            ] => Some(Self {
                version: MavlinkVersion::V2,
                sequence,
                system_id,
                component_id,
                message_id: u32::from_le_bytes([id0, id1, id2, 0]),
                signed: incompat & INCOMPAT_FLAG_SIGNED != 0,
            }),
            [MAGIC_V1, _len, sequence, system_id, component_id, id, ..] => Some(Self {
                version: MavlinkVersion::V1,
                sequence,
                system_id,
                component_id,
                message_id: u32::from(id),
                signed: false,
            }),
            _ => None,
        }
    }
}

/// Bytes at the start of a candidate frame that fix its length: the magic byte, the payload
/// length and (MAVLink 2) the incompatibility flags.
pub const LAYOUT_PREFIX_LEN: usize = 3;

/// Where the parts of a frame lie, known from its first [`LAYOUT_PREFIX_LEN`] bytes: header,
/// payload, checksum, then the signature of a signed MAVLink 2 frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLayout {
    /// Wire protocol version (from the magic byte).
    pub version: MavlinkVersion,
    /// Payload bytes on the wire.
    pub payload_len: usize,
    /// Incompatibility flags (MAVLink 2; zero for MAVLink 1).
    pub incompat_flags: u8,
}

impl FrameLayout {
    /// The layout of the candidate frame at the start of `bytes`: `None` unless `bytes` starts
    /// with a magic byte and holds the payload length (and, for MAVLink 2, the
    /// incompatibility flags) after it.
    pub fn of_prefix(bytes: &[u8]) -> Option<Self> {
        match *bytes {
            [MAGIC_V2, len, incompat_flags, ..] => Some(Self {
                version: MavlinkVersion::V2,
                payload_len: usize::from(len),
                incompat_flags,
            }),
            [MAGIC_V1, len, ..] => Some(Self {
                version: MavlinkVersion::V1,
                payload_len: usize::from(len),
                incompat_flags: 0,
            }),
            _ => None,
        }
    }

    /// The layout of an unsigned (`signed` false) or signed MAVLink 2 frame with
    /// `payload_len` payload bytes.
    pub const fn v2(payload_len: usize, signed: bool) -> Self {
        Self {
            version: MavlinkVersion::V2,
            payload_len,
            incompat_flags: if signed { INCOMPAT_FLAG_SIGNED } else { 0 },
        }
    }

    /// True when a signature follows the checksum.
    pub const fn signed(&self) -> bool {
        matches!(self.version, MavlinkVersion::V2)
            && self.incompat_flags & INCOMPAT_FLAG_SIGNED != 0
    }

    /// Header bytes, magic included.
    pub const fn header_len(&self) -> usize {
        match self.version {
            MavlinkVersion::V1 => V1_HEADER_LEN,
            MavlinkVersion::V2 => V2_HEADER_LEN,
        }
    }

    /// Offset of the checksum: the end of the payload, and of the bytes it covers.
    pub const fn checksum_offset(&self) -> usize {
        self.header_len() + self.payload_len
    }

    /// Signature bytes after the checksum.
    pub const fn signature_len(&self) -> usize {
        if self.signed() { SIGNATURE_LEN } else { 0 }
    }

    /// Bytes of the whole frame, magic byte through checksum and signature.
    pub const fn total_len(&self) -> usize {
        self.checksum_offset() + CHECKSUM_LEN + self.signature_len()
    }

    /// Where the payload lies in the frame.
    pub const fn payload(&self) -> core::ops::Range<usize> {
        self.header_len()..self.checksum_offset()
    }

    /// Whether the checksum of the frame at the start of `bytes`, laid out as `self`, matches
    /// with the message's `crc_extra`; `None` while `bytes` is shorter than the whole frame.
    pub fn checksum_matches(&self, bytes: &[u8], crc_extra: u8) -> Option<bool> {
        if bytes.len() < self.total_len() {
            return None;
        }
        let crc_end = self.checksum_offset();
        let covered = bytes.get(1..crc_end)?;
        let &[crc_lo, crc_hi] = bytes.get(crc_end..crc_end + CHECKSUM_LEN)? else {
            return None;
        };
        Some(Checksum::of_frame(covered, crc_extra) == u16::from_le_bytes([crc_lo, crc_hi]))
    }
}

/// Total length of the candidate frame at the start of `bytes`, from its first
/// [`LAYOUT_PREFIX_LEN`] bytes ([`FrameLayout::of_prefix`]); `None` if they are not there.
pub fn frame_len(bytes: &[u8]) -> Option<usize> {
    FrameLayout::of_prefix(bytes).map(|layout| layout.total_len())
}

/// A frame whose checksum matched, borrowed from the parser's buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// Header fields.
    pub header: FrameHeader,
    /// Payload bytes as received (MAVLink 2 payloads may be truncated).
    pub payload: &'a [u8],
    /// The whole frame, magic byte through checksum and signature (for its verification).
    pub bytes: &'a [u8],
}

/// Counters of the receive path. Every byte fed to the parser ends up in exactly one of
/// `bytes_in_frames`, `bytes_discarded` or the bytes still buffered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ParserStats {
    /// Frames with a valid checksum.
    pub frames: u32,
    /// Bytes belonging to valid frames.
    pub bytes_in_frames: u32,
    /// Bytes dropped while searching for the next frame.
    pub bytes_discarded: u32,
    /// Candidate frames whose checksum did not match.
    pub bad_crc: u32,
    /// Candidate frames whose message id the endpoint does not know (no CRC_EXTRA).
    pub unknown_message: u32,
    /// Candidate frames longer than their message's encoded length.
    pub oversize_length: u32,
    /// MAVLink 2 candidate frames with incompatibility flags this endpoint does not support.
    pub incompatible_flags: u32,
}

/// What the buffered bytes amount to.
enum Examination {
    /// A valid frame of this header and layout starts the buffer.
    Frame(FrameHeader, FrameLayout),
    /// The candidate at the start of the buffer cannot be a valid frame.
    Reject,
    /// More bytes are needed to decide: nothing is decided before the buffer holds this many.
    NeedMore(usize),
}

/// Byte-stream MAVLink parser. A candidate frame that turns out invalid (bad checksum, unknown
/// id, oversize length, unsupported flags) costs only its magic byte: the search for the next
/// magic byte restarts right after it, so a valid frame hidden behind garbage is found.
#[derive(Debug)]
pub struct FrameParser {
    buffer: Vec<u8, MAX_FRAME_LEN>,
    specs: &'static [MessageSpec],
    returned_frame_len: usize,
    stats: ParserStats,
}

impl FrameParser {
    /// A parser that accepts the messages of `specs`.
    pub const fn new(specs: &'static [MessageSpec]) -> Self {
        Self {
            buffer: Vec::new(),
            specs,
            returned_frame_len: 0,
            stats: ParserStats {
                frames: 0,
                bytes_in_frames: 0,
                bytes_discarded: 0,
                bad_crc: 0,
                unknown_message: 0,
                oversize_length: 0,
                incompatible_flags: 0,
            },
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> ParserStats {
        self.stats
    }

    /// Bytes held while waiting for the rest of a candidate frame.
    pub fn buffered(&self) -> usize {
        self.buffer.len().saturating_sub(self.returned_frame_len)
    }

    /// Consumes bytes from the front of `input` until a valid frame is complete and returns it;
    /// `None` once `input` is exhausted. Call again with the rest of the input.
    pub fn next_frame<'s>(&'s mut self, input: &mut &[u8]) -> Option<Frame<'s>> {
        self.drop_front(self.returned_frame_len);
        self.returned_frame_len = 0;
        loop {
            match self.examine() {
                Examination::Frame(header, layout) => {
                    let len = layout.total_len();
                    self.returned_frame_len = len;
                    self.stats.frames = self.stats.frames.wrapping_add(1);
                    self.stats.bytes_in_frames =
                        self.stats.bytes_in_frames.wrapping_add(len as u32);
                    let payload = self.buffer.get(layout.payload()).unwrap_or(&[]);
                    let bytes = self.buffer.get(..len).unwrap_or(&[]);
                    return Some(Frame {
                        header,
                        payload,
                        bytes,
                    });
                }
                Examination::Reject => self.discard(1),
                Examination::NeedMore(wanted) => {
                    if input.is_empty() {
                        return None;
                    }
                    // No decision changes before the buffer holds `wanted` bytes, so they are
                    // taken at once rather than examined byte by byte. By construction the
                    // buffer holds fewer bytes than the candidate frame needs (at most
                    // MAX_FRAME_LEN), so there is room; the clamp to the free capacity keeps
                    // the copy in bounds regardless.
                    let free = self.buffer.capacity() - self.buffer.len();
                    let count = wanted
                        .saturating_sub(self.buffer.len())
                        .min(free)
                        .max(1)
                        .min(input.len());
                    let (taken, rest) = input.split_at_checked(count)?;
                    *input = rest;
                    if self.buffer.extend_from_slice(taken).is_err() {
                        // Only reachable with a full buffer: drop the oldest byte, keep one.
                        self.discard(1);
                        let _ = self.buffer.extend_from_slice(taken.get(..1).unwrap_or(&[]));
                    }
                }
            }
        }
    }

    fn drop_front(&mut self, count: usize) {
        let len = self.buffer.len();
        let count = count.min(len);
        if count == 0 {
            return;
        }
        self.buffer.copy_within(count.., 0);
        self.buffer.truncate(len - count);
    }

    fn discard(&mut self, count: usize) {
        let count = count.min(self.buffer.len());
        self.stats.bytes_discarded = self.stats.bytes_discarded.wrapping_add(count as u32);
        self.drop_front(count);
    }

    fn spec(&self, id: u32) -> Option<MessageSpec> {
        self.specs.iter().find(|spec| spec.id == id).copied()
    }

    fn examine(&mut self) -> Examination {
        let garbage = self
            .buffer
            .iter()
            .position(|&b| b == MAGIC_V2 || b == MAGIC_V1)
            .unwrap_or(self.buffer.len());
        self.discard(garbage);
        let (Some(layout), Some(header)) = (
            FrameLayout::of_prefix(&self.buffer),
            FrameHeader::read(&self.buffer),
        ) else {
            return match self.buffer.first() {
                Some(&MAGIC_V2) => Examination::NeedMore(V2_HEADER_LEN),
                Some(&MAGIC_V1) => Examination::NeedMore(V1_HEADER_LEN),
                _ => Examination::NeedMore(1),
            };
        };
        if layout.incompat_flags & !INCOMPAT_FLAG_SIGNED != 0 {
            self.stats.incompatible_flags = self.stats.incompatible_flags.wrapping_add(1);
            return Examination::Reject;
        }
        let Some(spec) = self.spec(header.message_id) else {
            self.stats.unknown_message = self.stats.unknown_message.wrapping_add(1);
            return Examination::Reject;
        };
        if layout.payload_len > spec.max_payload_len {
            self.stats.oversize_length = self.stats.oversize_length.wrapping_add(1);
            return Examination::Reject;
        }
        match layout.checksum_matches(&self.buffer, spec.crc_extra) {
            None => Examination::NeedMore(layout.total_len()),
            Some(true) => Examination::Frame(header, layout),
            Some(false) => {
                self.stats.bad_crc = self.stats.bad_crc.wrapping_add(1);
                Examination::Reject
            }
        }
    }
}

/// The transmit buffer had no room for a frame; the frame was dropped (and counted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TxFull;

/// Counters of the transmit path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EncoderStats {
    /// Frames queued for transmission.
    pub frames: u32,
    /// Frames dropped because the transmit buffer was full.
    pub dropped: u32,
}

/// The logical link a frame goes out on; each numbers its own frames (MAVLink's packet
/// sequence is per link, and a receiver counts a gap as lost packets).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TxLink {
    /// To the ground station (and every other peer): telemetry, replies, events.
    Ground = 0,
    /// To the simulator only, which keeps them: HIL_ACTUATOR_CONTROLS.
    Hil = 1,
}

/// Encodes MAVLink 2 frames, one message type at a time, into a bounded transmit buffer that
/// the board shell drains to its UART or socket; with a [`Signer`] every frame is signed.
/// Each [`TxLink`] has its own sequence counter.
#[derive(Debug)]
pub struct FrameEncoder {
    system_id: u8,
    component_id: u8,
    sequences: [u8; 2],
    buffer: Vec<u8, TX_CAPACITY>,
    stats: EncoderStats,
    signer: Option<Signer>,
}

impl FrameEncoder {
    /// An encoder sending as `system_id` / `component_id`.
    pub const fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequences: [0; 2],
            buffer: Vec::new(),
            stats: EncoderStats {
                frames: 0,
                dropped: 0,
            },
            signer: None,
        }
    }

    /// Signs every frame from now on with `signer` (`None`: frames go unsigned). A signer
    /// replacing another goes on above the last timestamp sent, so that a receiver's stream
    /// stays increasing across a key change.
    pub fn set_signer(&mut self, signer: Option<Signer>) {
        let last_sent = self.signer.as_ref().and_then(Signer::last_sent);
        self.signer = signer.map(|mut signer| {
            if let Some(last) = last_sent {
                signer.observe(last.saturating_add(1));
            }
            signer
        });
    }

    /// Moves the signer's clock forward to `timestamp` (no effect without a signer).
    pub fn observe_signing_clock(&mut self, timestamp: u64) {
        if let Some(signer) = &mut self.signer {
            signer.observe(timestamp);
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> EncoderStats {
        self.stats
    }

    /// Queues one message on [`TxLink::Ground`].
    pub fn send<M: MessageData>(&mut self, message: &M) -> Result<(), TxFull> {
        self.send_on(TxLink::Ground, message)
    }

    /// Queues one message on `link`.
    pub fn send_on<M: MessageData>(&mut self, link: TxLink, message: &M) -> Result<(), TxFull> {
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        // `ser` needs ENCODED_LEN bytes; no MAVLink message exceeds MAX_PAYLOAD_LEN.
        let len = message.ser(MavlinkVersion::V2, &mut payload);
        self.send_payload_on(link, M::ID, M::EXTRA_CRC, payload.get(..len).unwrap_or(&[]))
    }

    /// Queues a payload serialised by hand on [`TxLink::Ground`], trimming trailing zero bytes
    /// as MAVLink 2 requires.
    pub fn send_payload(
        &mut self,
        message_id: u32,
        crc_extra: u8,
        payload: &[u8],
    ) -> Result<(), TxFull> {
        self.send_payload_on(TxLink::Ground, message_id, crc_extra, payload)
    }

    /// [`Self::send_payload`] on `link`.
    pub fn send_payload_on(
        &mut self,
        link: TxLink,
        message_id: u32,
        crc_extra: u8,
        payload: &[u8],
    ) -> Result<(), TxFull> {
        let sequence = self.sequences.get(link as usize).copied().unwrap_or(0);
        let trimmed = payload
            .iter()
            .rposition(|&b| b != 0)
            .map_or(1, |last| last + 1);
        let payload = payload.get(..trimmed.min(payload.len())).unwrap_or(&[]);
        let Ok(payload_len) = u8::try_from(payload.len()) else {
            self.stats.dropped = self.stats.dropped.wrapping_add(1);
            return Err(TxFull);
        };
        let layout = FrameLayout::v2(payload.len(), self.signer.is_some());
        let frame_len = layout.total_len();
        if self.buffer.capacity() - self.buffer.len() < frame_len {
            self.stats.dropped = self.stats.dropped.wrapping_add(1);
            return Err(TxFull);
        }
        let [id0, id1, id2, _] = message_id.to_le_bytes();
        let header = [
            MAGIC_V2,
            payload_len,
            layout.incompat_flags,
            0,
            sequence,
            self.system_id,
            self.component_id,
            id0,
            id1,
            id2,
        ];
        let start = self.buffer.len();
        let mut checksum = Checksum::default();
        checksum.update(header.get(1..).unwrap_or(&[]));
        checksum.update(payload);
        checksum.update(&[crc_extra]);
        let queued = self
            .buffer
            .extend_from_slice(&header)
            .and_then(|()| self.buffer.extend_from_slice(payload))
            .and_then(|()| self.buffer.extend_from_slice(&checksum.0.to_le_bytes()))
            .and_then(|()| match &mut self.signer {
                Some(signer) => {
                    let trailer = signer.sign(self.buffer.get(start..).unwrap_or(&[]));
                    self.buffer.extend_from_slice(&trailer)
                }
                None => Ok(()),
            });
        if queued.is_err() {
            // Unreachable after the room check above; keep the buffer frame-aligned anyway.
            self.buffer.truncate(start);
            self.stats.dropped = self.stats.dropped.wrapping_add(1);
            return Err(TxFull);
        }
        if let Some(slot) = self.sequences.get_mut(link as usize) {
            *slot = sequence.wrapping_add(1);
        }
        self.stats.frames = self.stats.frames.wrapping_add(1);
        Ok(())
    }

    /// Bytes waiting for transmission.
    pub fn pending(&self) -> &[u8] {
        &self.buffer
    }

    /// Removes the first `count` transmitted bytes.
    pub fn consume(&mut self, count: usize) {
        let len = self.buffer.len();
        let count = count.min(len);
        self.buffer.copy_within(count.., 0);
        self.buffer.truncate(len - count);
    }
}
