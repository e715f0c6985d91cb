//! Splitting received bytes into MAVLink frames on the host, streams and datagrams alike,
//! with the firmware's frame layout (`firmware::link::frame`) and the dialect's checksums.
//!
//! Unlike the firmware's [`firmware::link::FrameParser`], which accepts only the messages
//! the vehicle decodes, the splitter passes every frame whose checksum matches the dialect:
//! the simulator forwards frames it does not read (a ground station's to the firmware, the
//! firmware's to a ground station) and records them all.

use firmware::link::frame::{FrameHeader, FrameLayout, frame_len};
use shared::mavlink::aqwua::MavMessage;
use shared::mavlink::{MAGIC_V1, MAGIC_V2, Message};
use std::collections::VecDeque;

/// What a candidate frame starting with a magic byte amounts to.
enum Candidate {
    /// A whole frame of this many bytes whose checksum matches the dialect.
    Valid(usize),
    /// The checksum does not match: not a frame.
    Invalid,
    /// More bytes are needed to decide.
    Incomplete,
}

/// Examines the candidate frame at the start of `bytes` (which starts with a magic byte).
fn examine_candidate(bytes: &[u8]) -> Candidate {
    let (Some(layout), Some(header)) = (FrameLayout::of_prefix(bytes), FrameHeader::read(bytes))
    else {
        return Candidate::Incomplete;
    };
    match layout.checksum_matches(bytes, MavMessage::extra_crc(header.message_id)) {
        Some(true) => Candidate::Valid(layout.total_len()),
        Some(false) => Candidate::Invalid,
        None => Candidate::Incomplete,
    }
}

/// True when `bytes` is exactly one whole frame whose checksum matches the dialect: what
/// [`FrameSplitter`] would return for it.
pub fn is_whole_frame(bytes: &[u8]) -> bool {
    matches!(examine_candidate(bytes), Candidate::Valid(len) if len == bytes.len())
}

/// What [`scan_frame`] found.
struct Scan {
    /// Bytes to skip before the frame (or before the incomplete candidate that ends a stream).
    skipped: usize,
    /// Candidates refused on the way: a bad checksum, or cut off by the end of a datagram.
    rejected: u64,
    /// Length of the whole valid frame after the skipped bytes, if there is one.
    frame: Option<usize>,
}

/// Scans `bytes` for the first whole valid frame. On a stream (`whole` false) a candidate cut
/// off by the end of `bytes` waits for more input, and bytes after the last candidate that hold
/// no magic byte are not counted as skipped yet. A datagram (`whole`) is all there is: a
/// candidate it cuts off is refused like a bad checksum, so the search goes on at the next
/// magic byte (a stray 0xFD costs one byte, not every later frame).
fn scan_frame(bytes: &[u8], whole: bool) -> Scan {
    let mut scan = Scan {
        skipped: 0,
        rejected: 0,
        frame: None,
    };
    loop {
        let rest = bytes.get(scan.skipped..).unwrap_or(&[]);
        let Some(start) = rest.iter().position(|&b| b == MAGIC_V2 || b == MAGIC_V1) else {
            return scan;
        };
        scan.skipped += start;
        match examine_candidate(rest.get(start..).unwrap_or(&[])) {
            Candidate::Valid(len) => {
                scan.frame = Some(len);
                return scan;
            }
            Candidate::Incomplete if !whole => return scan,
            Candidate::Incomplete | Candidate::Invalid => {
                scan.rejected += 1;
                scan.skipped += 1;
            }
        }
    }
}

/// The frames of `bytes` that this process encoded itself, split by their length fields
/// alone (no checksum to re-check); a truncated tail is dropped.
pub fn own_frames(mut bytes: &[u8]) -> impl Iterator<Item = &[u8]> {
    std::iter::from_fn(move || {
        let (frame, rest) = bytes.split_at_checked(frame_len(bytes)?)?;
        bytes = rest;
        Some(frame)
    })
}

/// Splits received bytes into whole MAVLink frames whose checksum matches the dialect; other
/// bytes are skipped and refused candidates counted. Bytes come as a stream ([`Self::push`]:
/// TCP, serial, the HIL transports) or as datagrams ([`Self::push_datagram`]: a ground station
/// over UDP), where a frame never spans two datagrams: each datagram is split on its own and
/// what is left of it dropped, so garbage delays nothing after it.
#[derive(Debug, Default)]
pub struct FrameSplitter {
    buffer: Vec<u8>,
    /// Bytes of `buffer` already returned or skipped.
    consumed: usize,
    /// Ends of the datagrams in `buffer` not yet split, as offsets into it.
    datagram_ends: VecDeque<usize>,
    /// Bytes skipped while searching for frames.
    pub skipped: u64,
    /// Candidate frames refused: a bad checksum, or cut off by the end of their datagram.
    pub rejected: u64,
}

impl FrameSplitter {
    /// Adds bytes of a stream.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.drain(..self.consumed);
        for end in &mut self.datagram_ends {
            *end = end.saturating_sub(self.consumed);
        }
        self.consumed = 0;
        self.buffer.extend_from_slice(bytes);
    }

    /// Adds one whole datagram.
    pub fn push_datagram(&mut self, datagram: &[u8]) {
        self.push(datagram);
        self.datagram_ends.push_back(self.buffer.len());
    }

    /// The next whole frame, if buffered, borrowed from the splitter.
    pub fn next_frame_bytes(&mut self) -> Option<&[u8]> {
        loop {
            let datagram_end = self.datagram_ends.front().copied();
            let end = datagram_end.unwrap_or(self.buffer.len());
            let unread = self.buffer.get(self.consumed..end).unwrap_or(&[]);
            let scan = scan_frame(unread, datagram_end.is_some());
            self.skipped += scan.skipped as u64;
            self.rejected += scan.rejected;
            self.consumed += scan.skipped;
            if let Some(len) = scan.frame {
                let start = self.consumed;
                self.consumed += len;
                return self.buffer.get(start..self.consumed);
            }
            // A stream waits for more bytes; a datagram's rest (no magic byte) is dropped.
            self.datagram_ends.pop_front()?;
            self.skipped += end.saturating_sub(self.consumed) as u64;
            self.consumed = end;
        }
    }

    /// The next whole frame, if buffered.
    pub fn next_frame(&mut self) -> Option<Vec<u8>> {
        self.next_frame_bytes().map(<[u8]>::to_vec)
    }
}

/// The message of a whole frame; `None` if `frame` is no frame or its payload does not
/// decode in the dialect.
pub fn frame_message(frame: &[u8]) -> Option<MavMessage> {
    let layout = FrameLayout::of_prefix(frame)?;
    let header = FrameHeader::read(frame)?;
    MavMessage::parse(
        layout.version,
        header.message_id,
        frame.get(layout.payload())?,
    )
    .ok()
}

#[cfg(test)]
#[allow(clippy::panic)]
mod tests {
    use super::*;
    use firmware::link::FrameEncoder;
    use shared::mavlink::aqwua::HEARTBEAT_DATA;

    fn heartbeats(count: usize) -> Vec<u8> {
        let mut encoder = FrameEncoder::new(1, 1);
        for _ in 0..count {
            encoder
                .send(&HEARTBEAT_DATA::default())
                .unwrap_or_else(|_| panic!("room for {count} heartbeats"));
        }
        encoder.pending().to_vec()
    }

    #[test]
    fn own_frames_and_the_splitter_agree_on_the_frames_of_a_stream() {
        let bytes = heartbeats(3);
        let own: Vec<&[u8]> = own_frames(&bytes).collect();
        assert_eq!(own.len(), 3);
        assert!(own.iter().all(|f| is_whole_frame(f)));
        let mut splitter = FrameSplitter::default();
        splitter.push(&bytes);
        for frame in &own {
            assert_eq!(splitter.next_frame_bytes(), Some(*frame));
        }
        assert_eq!(splitter.next_frame_bytes(), None);
        assert!(matches!(
            own.first().and_then(|f| frame_message(f)),
            Some(MavMessage::HEARTBEAT(_))
        ));
        // A truncated tail is no frame of its own.
        assert_eq!(own_frames(&bytes[..bytes.len() - 1]).count(), 2);
    }

    #[test]
    fn a_damaged_frame_is_skipped_and_the_next_one_found() {
        let mut bytes = heartbeats(2);
        let first = own_frames(&bytes).next().map_or(0, <[u8]>::len);
        bytes[first - 1] ^= 0x40;
        assert!(!is_whole_frame(&bytes[..first]));
        let mut splitter = FrameSplitter::default();
        splitter.push(&bytes);
        assert_eq!(splitter.next_frame_bytes(), bytes.get(first..));
        assert_eq!(splitter.skipped, first as u64);
        assert_eq!(splitter.rejected, 1);
        assert_eq!(frame_message(&[0x00, 1, 2, 3]), None);
    }
}
