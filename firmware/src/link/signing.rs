//! MAVLink 2 message signing (MAVLink signing spec, <https://mavlink.io/en/guide/message_signing.html>;
//! design brief section 7: the mavlink crate's signing needs std, so this is a no_std SHA-256).
//!
//! A signed frame sets incompatibility flag 0x01 and appends 13 bytes: the link id (1), a
//! timestamp (6, little endian, 10 us units since 2015-01-01 00:00 UTC) and the first 6 bytes
//! of `SHA-256(secret_key ‖ header ‖ payload ‖ CRC ‖ link_id ‖ timestamp)`, the header counted
//! from the magic byte.
//!
//! - [`Signer`] signs outgoing frames with strictly increasing timestamps.
//! - [`Verifier`] checks incoming frames once a key is set: unsigned, wrongly signed and
//!   replayed frames (a timestamp not above the last one accepted on its stream, or a new
//!   stream more than [`NEW_STREAM_WINDOW`] behind the local clock) are refused, and so are
//!   implausible ones (a timestamp at or beyond [`TIMESTAMP_CEILING`], or, once the clock is
//!   synchronised, more than [`FORWARD_JUMP_LIMIT`] ahead of it), by reason in
//!   [`SigningStats`]. Streams are keyed by (link id, system id, component id) in a table of
//!   [`STREAM_CAPACITY`] entries; a new stream into a full table evicts the least recently used
//!   one, and the evicted stream's last timestamp becomes a floor every new stream must be
//!   above, so an evicted stream's frames cannot be replayed.
//!
//! The local clock is the timestamp of the key's installation (SETUP_SIGNING's
//! `initial_timestamp`, or the timestamp a key store restored at boot), advanced by the boot
//! time elapsed since and by every correctly signed frame received whose timestamp is ahead
//! (the spec's rule for a system without a real-time clock). A key installed by SETUP_SIGNING
//! comes with its sender's clock, so the clock is synchronised; a key restored at boot is not,
//! and the first correctly signed frame may move the clock forward by any plausible amount
//! (the vehicle may have been off for months).

use heapless::Vec;
use sha2::{Digest, Sha256};

/// Bytes of a secret key.
pub const SECRET_KEY_LEN: usize = 32;
/// Bytes of the truncated SHA-256 in a signature.
pub const SIGNATURE_HASH_LEN: usize = 6;
/// Bytes of the timestamp in a signature.
pub const TIMESTAMP_LEN: usize = 6;
/// Bytes of the signature trailer: link id, timestamp, hash.
pub const SIGNATURE_LEN: usize = 1 + TIMESTAMP_LEN + SIGNATURE_HASH_LEN;
/// Streams whose last timestamp is remembered (the C library's and ArduPilot's 16).
pub const STREAM_CAPACITY: usize = 16;
/// Microseconds per timestamp unit.
pub const TIMESTAMP_UNIT_US: u64 = 10;
/// A new stream may start at most one minute behind the local clock (timestamp units).
pub const NEW_STREAM_WINDOW: u64 = 60 * 1_000_000 / TIMESTAMP_UNIT_US;
/// 2015-01-01 00:00:00 UTC in microseconds since the Unix epoch.
pub const SIGNING_EPOCH_UNIX_US: u64 = 1_420_070_400 * 1_000_000;
/// Timestamps at or above this (2^47 units: about 44.6 years after 2015) are refused as
/// implausible, so one frame can never push the clock to the end of the 48-bit field, where
/// every later frame would read as a replay.
pub const TIMESTAMP_CEILING: u64 = 1 << 47;
/// Largest forward jump of the local clock one frame may cause once the clock is
/// synchronised: one day, in timestamp units.
pub const FORWARD_JUMP_LIMIT: u64 = 24 * 3600 * 1_000_000 / TIMESTAMP_UNIT_US;
/// Largest timestamp the 48-bit field holds.
pub const MAX_TIMESTAMP: u64 = (1 << (8 * TIMESTAMP_LEN)) - 1;

/// The signing timestamp of a Unix time in microseconds (0 before 2015).
pub fn timestamp_from_unix_us(unix_us: u64) -> u64 {
    (unix_us.saturating_sub(SIGNING_EPOCH_UNIX_US) / TIMESTAMP_UNIT_US).min(MAX_TIMESTAMP)
}

/// A 32-byte shared secret. Its `Debug` form does not show the bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct SecretKey([u8; SECRET_KEY_LEN]);

impl core::fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("SecretKey(..)")
    }
}

impl SecretKey {
    /// The key of these bytes.
    pub const fn new(bytes: [u8; SECRET_KEY_LEN]) -> Self {
        Self(bytes)
    }

    /// The key's bytes (for the persistent record, `crate::storage`).
    pub fn bytes(&self) -> &[u8; SECRET_KEY_LEN] {
        &self.0
    }

    /// True for the all-zero key, which SETUP_SIGNING uses to disable signing.
    pub fn is_zero(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }
}

/// `SHA-256(key ‖ signed_bytes)` truncated to [`SIGNATURE_HASH_LEN`] bytes; `signed_bytes` is
/// the frame from its magic byte through the signature's link id and timestamp.
pub fn signature_hash(key: &SecretKey, signed_bytes: &[u8]) -> [u8; SIGNATURE_HASH_LEN] {
    let digest = Sha256::new()
        .chain_update(key.0)
        .chain_update(signed_bytes)
        .finalize();
    let mut hash = [0u8; SIGNATURE_HASH_LEN];
    for (slot, &byte) in hash.iter_mut().zip(digest.iter()) {
        *slot = byte;
    }
    hash
}

/// The fields of a signature trailer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signature {
    /// Link id of the sender's stream.
    pub link_id: u8,
    /// Timestamp, 10 us units since 2015.
    pub timestamp: u64,
    /// Truncated SHA-256.
    pub hash: [u8; SIGNATURE_HASH_LEN],
}

impl Signature {
    /// The signature in the last [`SIGNATURE_LEN`] bytes of `frame`; `None` if shorter.
    pub fn of_frame(frame: &[u8]) -> Option<Self> {
        let start = frame.len().checked_sub(SIGNATURE_LEN)?;
        let [link_id, t0, t1, t2, t3, t4, t5, h0, h1, h2, h3, h4, h5] = *frame.get(start..)? else {
            return None;
        };
        Some(Self {
            link_id,
            timestamp: u64::from_le_bytes([t0, t1, t2, t3, t4, t5, 0, 0]),
            hash: [h0, h1, h2, h3, h4, h5],
        })
    }
}

/// Signs outgoing frames on one link.
#[derive(Debug, Clone)]
pub struct Signer {
    key: SecretKey,
    link_id: u8,
    clock: u64,
    last_sent: Option<u64>,
}

impl Signer {
    /// A signer with `key` on `link_id`, its clock at `timestamp`.
    pub fn new(key: SecretKey, link_id: u8, timestamp: u64) -> Self {
        Self {
            key,
            link_id,
            clock: timestamp,
            last_sent: None,
        }
    }

    /// The timestamp of the last frame signed.
    pub fn last_sent(&self) -> Option<u64> {
        self.last_sent
    }

    /// Moves the clock forward to `timestamp` (never back).
    pub fn observe(&mut self, timestamp: u64) {
        self.clock = self.clock.max(timestamp);
    }

    /// The trailer of `frame` (magic byte through checksum, incompatibility flag 0x01 set):
    /// the clock's timestamp, one above the last one sent if the clock has not moved.
    pub fn sign(&mut self, frame: &[u8]) -> [u8; SIGNATURE_LEN] {
        let timestamp = match self.last_sent {
            Some(last) => self.clock.max(last.saturating_add(1)),
            None => self.clock,
        }
        .min(MAX_TIMESTAMP);
        self.last_sent = Some(timestamp);
        let mut trailer = [0u8; SIGNATURE_LEN];
        // In bounds: 1 + TIMESTAMP_LEN < SIGNATURE_LEN by the constants' definitions.
        let (head, hash_slot) = trailer.split_at_mut(1 + TIMESTAMP_LEN);
        let stamp = timestamp.to_le_bytes();
        for (slot, &byte) in head
            .iter_mut()
            .zip(core::iter::once(&self.link_id).chain(stamp.iter()))
        {
            *slot = byte;
        }
        let digest = Sha256::new()
            .chain_update(self.key.0)
            .chain_update(frame)
            .chain_update(&*head)
            .finalize();
        for (slot, &byte) in hash_slot.iter_mut().zip(digest.iter()) {
            *slot = byte;
        }
        trailer
    }
}

/// Why a received frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// No signature while a key is set.
    Unsigned,
    /// The signature does not match the key.
    BadSignature,
    /// A timestamp not above its stream's last, or a new stream too far in the past (or not
    /// above the floor the evicted streams left).
    Replay,
    /// A timestamp at or beyond [`TIMESTAMP_CEILING`], or more than [`FORWARD_JUMP_LIMIT`]
    /// ahead of the synchronised clock.
    FutureTimestamp,
}

impl core::fmt::Display for Refusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Refusal::Unsigned => "unsigned frame while a key is set",
            Refusal::BadSignature => "signature does not match the key",
            Refusal::Replay => "replayed or stale timestamp",
            Refusal::FutureTimestamp => "timestamp implausibly far ahead of the clock",
        })
    }
}

/// Counters of the signature checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SigningStats {
    /// Signed frames accepted while a key was set.
    pub accepted: u32,
    /// Frames refused for having no signature.
    pub unsigned: u32,
    /// Frames refused for a wrong signature.
    pub bad_signature: u32,
    /// Frames refused as replays (old timestamp).
    pub replayed: u32,
    /// Frames refused for a timestamp implausibly far ahead.
    pub future_timestamp: u32,
    /// Streams evicted (least recently used) to make room for a new one; not a refusal.
    pub streams_evicted: u32,
}

impl SigningStats {
    /// Frames refused for any reason.
    pub fn refused(&self) -> u32 {
        self.unsigned
            .saturating_add(self.bad_signature)
            .saturating_add(self.replayed)
            .saturating_add(self.future_timestamp)
    }

    fn count(&mut self, refusal: Refusal) {
        let counter = match refusal {
            Refusal::Unsigned => &mut self.unsigned,
            Refusal::BadSignature => &mut self.bad_signature,
            Refusal::Replay => &mut self.replayed,
            Refusal::FutureTimestamp => &mut self.future_timestamp,
        };
        *counter = counter.wrapping_add(1);
    }
}

/// A signed stream: who sends on which link, and the last timestamp accepted from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct StreamTimestamp {
    link_id: u8,
    system_id: u8,
    component_id: u8,
    timestamp: u64,
    /// The verifier's use count when the stream last had a frame accepted.
    last_used: u32,
}

/// Checks incoming frames against the key (if any).
#[derive(Debug)]
pub struct Verifier {
    key: Option<SecretKey>,
    clock: u64,
    clock_at_us: Option<u64>,
    /// True once the clock came from a sender's clock (SETUP_SIGNING or a signed frame).
    synchronised: bool,
    streams: Vec<StreamTimestamp, STREAM_CAPACITY>,
    /// Every new stream's timestamp must be above this: the last timestamp of the streams
    /// evicted so far.
    evicted_floor: u64,
    /// Accepted frames so far, the streams' recency clock.
    uses: u32,
    stats: SigningStats,
}

impl Default for Verifier {
    fn default() -> Self {
        Self::new()
    }
}

impl Verifier {
    /// A verifier with no key: every frame is accepted.
    pub const fn new() -> Self {
        Self {
            key: None,
            clock: 0,
            clock_at_us: None,
            synchronised: false,
            streams: Vec::new(),
            evicted_floor: 0,
            uses: 0,
            stats: SigningStats {
                accepted: 0,
                unsigned: 0,
                bad_signature: 0,
                replayed: 0,
                future_timestamp: 0,
                streams_evicted: 0,
            },
        }
    }

    /// The key in force.
    pub fn key(&self) -> Option<&SecretKey> {
        self.key.as_ref()
    }

    /// Installs `key` (or removes it with `None`) and moves the clock forward to
    /// `timestamp`, a sender's clock (SETUP_SIGNING's `initial_timestamp`): the clock is
    /// synchronised. The stream table starts empty. A timestamp at or beyond
    /// [`TIMESTAMP_CEILING`] does not move the clock.
    pub fn set_key(&mut self, key: Option<SecretKey>, timestamp: u64) {
        self.install(key, timestamp);
        self.synchronised = true;
    }

    /// Installs `key` as a key store restored it at boot, with the clock at least at the
    /// stored `timestamp`. The clock is not synchronised: the first correctly signed frame
    /// may move it forward by any amount below [`TIMESTAMP_CEILING`].
    pub fn restore_key(&mut self, key: SecretKey, timestamp: u64) {
        self.install(Some(key), timestamp);
        self.synchronised = false;
    }

    fn install(&mut self, key: Option<SecretKey>, timestamp: u64) {
        self.key = key;
        if timestamp < TIMESTAMP_CEILING {
            self.clock = self.clock.max(timestamp);
        }
        self.streams.clear();
        self.evicted_floor = 0;
    }

    /// True once the clock has come from a sender's clock since the key was installed.
    pub fn synchronised(&self) -> bool {
        self.synchronised
    }

    /// Counters so far.
    pub fn stats(&self) -> SigningStats {
        self.stats
    }

    /// The local clock (timestamp units).
    pub fn timestamp(&self) -> u64 {
        self.clock
    }

    /// Advances the clock by the boot time elapsed since the last call (`now_us`, boot
    /// microseconds; an earlier time leaves it unchanged).
    pub fn advance(&mut self, now_us: u64) {
        let Some(at_us) = self.clock_at_us else {
            self.clock_at_us = Some(now_us);
            return;
        };
        let units = now_us.saturating_sub(at_us) / TIMESTAMP_UNIT_US;
        self.clock = self.clock.saturating_add(units).min(MAX_TIMESTAMP);
        self.clock_at_us = Some(at_us + units * TIMESTAMP_UNIT_US);
    }

    /// Checks a whole received frame (magic byte through signature) from `system_id` /
    /// `component_id`. With no key every frame passes; with a key only a correctly signed
    /// frame with a fresh timestamp does, and the refusal is counted.
    pub fn check(
        &mut self,
        frame: &[u8],
        signed: bool,
        system_id: u8,
        component_id: u8,
    ) -> Result<(), Refusal> {
        let result = self.verify(frame, signed, system_id, component_id);
        match result {
            Ok(true) => self.stats.accepted = self.stats.accepted.wrapping_add(1),
            Ok(false) => {}
            Err(refusal) => self.stats.count(refusal),
        }
        result.map(|_| ())
    }

    /// `Ok(true)` for a verified signature, `Ok(false)` when no key is set.
    fn verify(
        &mut self,
        frame: &[u8],
        signed: bool,
        system_id: u8,
        component_id: u8,
    ) -> Result<bool, Refusal> {
        let Some(key) = &self.key else {
            return Ok(false);
        };
        if !signed {
            return Err(Refusal::Unsigned);
        }
        let signature = Signature::of_frame(frame).ok_or(Refusal::Unsigned)?;
        let signed_len = frame.len().saturating_sub(SIGNATURE_HASH_LEN);
        let signed_bytes = frame.get(..signed_len).ok_or(Refusal::Unsigned)?;
        let expected = signature_hash(key, signed_bytes);
        // Compare every byte (no early exit on the first difference).
        let difference = expected
            .iter()
            .zip(signature.hash.iter())
            .fold(0u8, |acc, (a, b)| acc | (a ^ b));
        if difference != 0 {
            return Err(Refusal::BadSignature);
        }
        let timestamp = signature.timestamp;
        let jump_limit = if self.synchronised {
            self.clock.saturating_add(FORWARD_JUMP_LIMIT)
        } else {
            TIMESTAMP_CEILING
        };
        if timestamp >= TIMESTAMP_CEILING || timestamp > jump_limit {
            return Err(Refusal::FutureTimestamp);
        }
        let uses = self.uses.wrapping_add(1);
        let same_stream = |s: &&mut StreamTimestamp| {
            s.link_id == signature.link_id
                && s.system_id == system_id
                && s.component_id == component_id
        };
        match self.streams.iter_mut().find(same_stream) {
            Some(stream) if timestamp <= stream.timestamp => {
                return Err(Refusal::Replay);
            }
            Some(stream) => {
                stream.timestamp = timestamp;
                stream.last_used = uses;
            }
            None => {
                if timestamp.saturating_add(NEW_STREAM_WINDOW) < self.clock
                    || timestamp <= self.evicted_floor
                {
                    return Err(Refusal::Replay);
                }
                self.open_stream(StreamTimestamp {
                    link_id: signature.link_id,
                    system_id,
                    component_id,
                    timestamp,
                    last_used: uses,
                });
            }
        }
        self.uses = uses;
        self.synchronised = true;
        self.clock = self.clock.max(timestamp);
        Ok(true)
    }

    /// Adds `stream`, evicting the least recently used one when the table is full (its last
    /// timestamp raises the floor new streams must be above).
    fn open_stream(&mut self, stream: StreamTimestamp) {
        if self.streams.is_full() {
            let uses = self.uses;
            let oldest = self
                .streams
                .iter()
                .enumerate()
                .max_by_key(|(_, s)| uses.wrapping_sub(s.last_used))
                .map(|(i, _)| i);
            if let Some(i) = oldest {
                let evicted = self.streams.swap_remove(i);
                self.evicted_floor = self.evicted_floor.max(evicted.timestamp);
                self.stats.streams_evicted = self.stats.streams_evicted.wrapping_add(1);
            }
        }
        // Cannot fail: a slot was freed above when the table was full.
        let _ = self.streams.push(stream);
    }
}
