//! The vehicle's persistent record: the signing key, the signing clock, the geodetic origin
//! and the parameters, in one documented, checksummed layout for one flash sector (issue 13,
//! signing as ArduPilot does it: the key survives a reboot; issue 15, the origin persisted).
//!
//! Layout, little endian (`RECORD_VERSION` 2):
//!
//! | offset | bytes | field |
//! |---|---|---|
//! | 0 | 4 | magic `AQST` |
//! | 4 | 2 | version |
//! | 6 | 2 | parameter count `n` (at most [`MAX_PARAMS`]) |
//! | 8 | 4 | sequence: one more on every write |
//! | 12 | 1 | flags: bit 0, a signing key is present |
//! | 13 | 3 | zero |
//! | 16 | 32 | signing key (zero without one) |
//! | 48 | 8 | signing clock, 10 us units since 2015 (`link::signing`) |
//! | 56 | 4 | FNV-1a of the parameter names, NUL-terminated, in index order |
//! | 60 | 12 | the geodetic origin, exact: latitude and longitude in 1e-7 degree, altitude in mm above mean sea level, `i32` each (the `ORIGIN_*` parameters carry it only to the nearest `f32` degree) |
//! | 72 | 4 n | the parameter values, `f32`, in index order |
//! | 72 + 4 n | 4 | FNV-1a (`shared::energy_table::fnv1a32`) of every byte before |
//!
//! Version 1, written before the origin was persisted, has no origin field (the values start
//! at 60); it is still read, so an update keeps the key and the parameters.
//!
//! Erased flash reads all `0xFF`: [`RecordError::Erased`], a vehicle that never saved. The
//! parameter values are restored only when the name hash matches the firmware's table, so a
//! firmware with other parameters keeps its defaults (and the key).
//!
//! When to write is [`SavePolicy`]'s decision: only while disarmed, because erasing a sector of
//! the single-bank STM32F405 stalls instruction fetch for hundreds of milliseconds, which the
//! 1 kHz loop cannot afford in flight. A change made while armed is written at disarm.

use crate::geo::{GeoOrigin, GlobalPosition};
use crate::link::params::ParameterTable;
use crate::link::signing::{SECRET_KEY_LEN, SecretKey};
use heapless::Vec;
use shared::energy_table::{FNV1A32_BASIS, fnv1a32, fnv1a32_extend};

/// The record's first four bytes.
pub const RECORD_MAGIC: [u8; 4] = *b"AQST";
/// The layout version this firmware writes and reads.
pub const RECORD_VERSION: u16 = 2;
/// The layout before the origin (read, never written).
const RECORD_VERSION_1: u16 = 1;
/// Most parameters a record holds.
pub const MAX_PARAMS: usize = 64;
/// Bytes before the parameter values.
const HEADER_LEN: usize = 72;
/// Bytes before the parameter values in version 1.
const HEADER_LEN_V1: usize = 60;
/// Offset of the origin.
const ORIGIN_AT: usize = 60;
/// Bytes of the checksum.
const CHECKSUM_LEN: usize = 4;
/// Largest record: the bytes a store must hold.
pub const RECORD_CAPACITY: usize = HEADER_LEN + 4 * MAX_PARAMS + CHECKSUM_LEN;

/// Why stored bytes are not a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordError {
    /// All `0xFF` (or empty): nothing was ever saved.
    Erased,
    /// The magic bytes are wrong: not a record.
    BadMagic,
    /// A layout version this firmware does not read.
    UnsupportedVersion(u16),
    /// More parameters than [`MAX_PARAMS`].
    TooManyParams(u16),
    /// Fewer bytes than the header says.
    Truncated,
    /// The checksum does not match: a torn or corrupted write.
    Checksum,
    /// The parameter names differ from the firmware's table; the values were not applied.
    ParamsMismatch,
}

impl core::fmt::Display for RecordError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RecordError::Erased => f.write_str("nothing stored (erased)"),
            RecordError::BadMagic => f.write_str("not a parameter record (bad magic)"),
            RecordError::UnsupportedVersion(v) => write!(f, "record version {v} not supported"),
            RecordError::TooManyParams(n) => {
                write!(f, "record holds {n} parameters, more than {MAX_PARAMS}")
            }
            RecordError::Truncated => f.write_str("record truncated"),
            RecordError::Checksum => f.write_str("record checksum does not match"),
            RecordError::ParamsMismatch => {
                f.write_str("stored parameters belong to another parameter table")
            }
        }
    }
}

/// What the vehicle keeps across reboots.
#[derive(Debug, Clone, PartialEq)]
pub struct PersistentRecord {
    /// The signing key, if one is installed.
    pub key: Option<SecretKey>,
    /// The signing clock at the time of the write (10 us units since 2015).
    pub signing_timestamp: u64,
    /// [`params_hash`] of the table the values came from.
    pub params_hash: u32,
    /// Parameter values in index order.
    pub params: Vec<f32, MAX_PARAMS>,
    /// Writes so far (the record with the larger one is newer).
    pub sequence: u32,
    /// The geodetic origin (`None` in a version 1 record).
    pub origin: Option<GlobalPosition>,
}

/// FNV-1a of a table's parameter names, each followed by a NUL, in index order.
pub fn params_hash(table: &impl ParameterTable) -> u32 {
    (0..table.count()).fold(FNV1A32_BASIS, |hash, index| {
        let name = table.name(index).unwrap_or("");
        fnv1a32_extend(fnv1a32_extend(hash, name.as_bytes()), &[0])
    })
}

impl PersistentRecord {
    /// The state to save: `table`'s values (the first [`MAX_PARAMS`]), the origin, the key and
    /// clock.
    pub fn capture(
        table: &impl ParameterTable,
        origin: GlobalPosition,
        key: Option<&SecretKey>,
        signing_timestamp: u64,
        sequence: u32,
    ) -> Self {
        let params = (0..table.count())
            .take(MAX_PARAMS)
            .map(|i| table.get(i).unwrap_or(f32::NAN))
            .collect();
        Self {
            key: key.cloned(),
            signing_timestamp,
            params_hash: params_hash(table),
            params,
            sequence,
            origin: Some(origin),
        }
    }

    /// Writes the stored values into `table` when its names hash the same; returns how many
    /// it took (a value the table refuses, e.g. out of range, keeps the table's default).
    pub fn apply_params(&self, table: &mut impl ParameterTable) -> Result<u16, RecordError> {
        if self.params_hash != params_hash(table) || self.params.len() != usize::from(table.count())
        {
            return Err(RecordError::ParamsMismatch);
        }
        let mut taken = 0;
        for (index, &value) in (0u16..).zip(self.params.iter()) {
            if table.set(index, value).is_ok() {
                taken += 1;
            }
        }
        Ok(taken)
    }

    /// The record's bytes in `out`; returns their length.
    pub fn encode(&self, out: &mut [u8; RECORD_CAPACITY]) -> usize {
        out.fill(0);
        out[0..4].copy_from_slice(&RECORD_MAGIC);
        out[4..6].copy_from_slice(&RECORD_VERSION.to_le_bytes());
        out[6..8].copy_from_slice(&(self.params.len() as u16).to_le_bytes());
        out[8..12].copy_from_slice(&self.sequence.to_le_bytes());
        if let Some(key) = &self.key {
            out[12] = 1;
            out[16..48].copy_from_slice(key.bytes());
        }
        out[48..56].copy_from_slice(&self.signing_timestamp.to_le_bytes());
        out[56..60].copy_from_slice(&self.params_hash.to_le_bytes());
        let origin = self.origin.unwrap_or(GeoOrigin::DEFAULT.position());
        for (i, value) in [origin.lat_e7, origin.lon_e7, origin.alt_mm]
            .into_iter()
            .enumerate()
        {
            let at = ORIGIN_AT + 4 * i;
            out[at..at + 4].copy_from_slice(&value.to_le_bytes());
        }
        let mut at = HEADER_LEN;
        for value in &self.params {
            out[at..at + 4].copy_from_slice(&value.to_le_bytes());
            at += 4;
        }
        let sum = fnv1a32(&out[..at]);
        out[at..at + CHECKSUM_LEN].copy_from_slice(&sum.to_le_bytes());
        at + CHECKSUM_LEN
    }

    /// The record in `bytes` (a store's contents; trailing bytes are ignored).
    pub fn decode(bytes: &[u8]) -> Result<Self, RecordError> {
        if bytes.iter().all(|&b| b == 0xFF) {
            return Err(RecordError::Erased);
        }
        let field = |range: core::ops::Range<usize>| bytes.get(range).ok_or(RecordError::Truncated);
        if field(0..4)? != RECORD_MAGIC {
            return Err(RecordError::BadMagic);
        }
        let u16_at = |at: usize| -> Result<u16, RecordError> {
            let b = field(at..at + 2)?;
            Ok(u16::from_le_bytes([b[0], b[1]]))
        };
        let u32_at = |at: usize| -> Result<u32, RecordError> {
            let b = field(at..at + 4)?;
            Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        let version = u16_at(4)?;
        let header = match version {
            RECORD_VERSION => HEADER_LEN,
            RECORD_VERSION_1 => HEADER_LEN_V1,
            other => return Err(RecordError::UnsupportedVersion(other)),
        };
        let count = u16_at(6)?;
        if usize::from(count) > MAX_PARAMS {
            return Err(RecordError::TooManyParams(count));
        }
        let end = header + 4 * usize::from(count);
        if u32_at(end)? != fnv1a32(field(0..end)?) {
            return Err(RecordError::Checksum);
        }
        let key = if field(12..13)?[0] & 1 == 1 {
            let mut bytes = [0u8; SECRET_KEY_LEN];
            bytes.copy_from_slice(field(16..48)?);
            Some(SecretKey::new(bytes))
        } else {
            None
        };
        let mut timestamp = [0u8; 8];
        timestamp.copy_from_slice(field(48..56)?);
        let params = (0..usize::from(count))
            .map(|i| u32_at(header + 4 * i).map(f32::from_bits))
            .collect::<Result<Vec<f32, MAX_PARAMS>, RecordError>>()?;
        let i32_at = |at: usize| u32_at(at).map(|v| v as i32);
        let origin = if version == RECORD_VERSION {
            Some(GlobalPosition {
                lat_e7: i32_at(ORIGIN_AT)?,
                lon_e7: i32_at(ORIGIN_AT + 4)?,
                alt_mm: i32_at(ORIGIN_AT + 8)?,
            })
        } else {
            None
        };
        Ok(Self {
            key,
            signing_timestamp: u64::from_le_bytes(timestamp),
            params_hash: u32_at(56)?,
            params,
            sequence: u32_at(8)?,
            origin,
        })
    }
}

/// Why a store could not be read or written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoreError {
    /// The medium failed (erase, program or read error; the simulator's file IO).
    Io,
    /// The record is larger than the store.
    TooLarge,
}

impl core::fmt::Display for StoreError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            StoreError::Io => "storage read or write failed",
            StoreError::TooLarge => "record larger than the storage",
        })
    }
}

/// Reads the stored bytes (a flash sector, the simulator's file) into `out`; returns how many.
pub trait RecordSource {
    /// Reads the stored bytes.
    fn read_record(&mut self, out: &mut [u8]) -> Result<usize, StoreError>;
}

/// Replaces the stored bytes (erase and program a flash sector, write the simulator's file).
pub trait RecordSink {
    /// Replaces the stored bytes with `bytes`.
    fn write_record(&mut self, bytes: &[u8]) -> Result<(), StoreError>;
}

/// When the record is written: a change marks it dirty, and it is written only while
/// disarmed (a change made in flight waits for the disarm).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SavePolicy {
    dirty: bool,
    writes: u32,
    deferred: u32,
    failures: u32,
}

impl SavePolicy {
    /// Something to persist changed (a key, a parameter).
    pub fn note_change(&mut self) {
        self.dirty = true;
    }

    /// Whether to write now: dirty and disarmed. A dirty record while armed counts as deferred
    /// (once per change).
    pub fn due(&mut self, armed: bool) -> bool {
        if !self.dirty {
            return false;
        }
        if armed {
            self.deferred = self.deferred.saturating_add(1);
            return false;
        }
        true
    }

    /// The result of the write [`SavePolicy::due`] asked for: a failed write stays dirty and is
    /// tried again at the next call.
    pub fn written(&mut self, result: Result<(), StoreError>) {
        match result {
            Ok(()) => {
                self.dirty = false;
                self.writes = self.writes.saturating_add(1);
            }
            Err(_) => self.failures = self.failures.saturating_add(1),
        }
    }

    /// True while a change waits to be written.
    pub fn dirty(&self) -> bool {
        self.dirty
    }

    /// Writes done, calls that found the vehicle armed with a change waiting, failed writes.
    pub fn counts(&self) -> (u32, u32, u32) {
        (self.writes, self.deferred, self.failures)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::link::params::ParamError;

    struct Table([f32; 3]);

    impl ParameterTable for Table {
        fn count(&self) -> u16 {
            3
        }
        fn name(&self, index: u16) -> Option<&str> {
            ["KP_XY", "KP_Z", "MAX_TILT"]
                .get(usize::from(index))
                .copied()
        }
        fn get(&self, index: u16) -> Option<f32> {
            self.0.get(usize::from(index)).copied()
        }
        fn index_of(&self, name: &str) -> Option<u16> {
            (0..3).find(|&i| self.name(i) == Some(name))
        }
        fn set(&mut self, index: u16, value: f32) -> Result<f32, ParamError> {
            if !(0.0..100.0).contains(&value) {
                return Err(ParamError::OutOfRange);
            }
            let slot = self
                .0
                .get_mut(usize::from(index))
                .ok_or(ParamError::UnknownIndex)?;
            *slot = value;
            Ok(value)
        }
    }

    /// An origin below sea level and west of Greenwich, every field negative: the Dead Sea's
    /// shore at Ein Gedi is not west, so a made-up one.
    const ORIGIN: GlobalPosition = GlobalPosition {
        lat_e7: -123_456_789,
        lon_e7: -987_654_321,
        alt_mm: -430_500,
    };

    fn record() -> PersistentRecord {
        let key = SecretKey::new(*b"aqwua-storage-test-key-32-bytes!");
        PersistentRecord::capture(&Table([1.5, 2.5, 30.0]), ORIGIN, Some(&key), 123_456_789, 7)
    }

    #[test]
    fn the_origin_reads_back_exactly_and_a_version_1_record_is_still_read() {
        let mut bytes = [0u8; RECORD_CAPACITY];
        let len = record().encode(&mut bytes);
        assert_eq!(
            PersistentRecord::decode(&bytes[..len]).unwrap().origin,
            Some(ORIGIN)
        );
        // Version 1: the same header without the origin, the values at 60.
        let mut v1 = [0u8; RECORD_CAPACITY];
        v1[..ORIGIN_AT].copy_from_slice(&bytes[..ORIGIN_AT]);
        v1[4..6].copy_from_slice(&RECORD_VERSION_1.to_le_bytes());
        let values = len - CHECKSUM_LEN - HEADER_LEN;
        v1[HEADER_LEN_V1..HEADER_LEN_V1 + values]
            .copy_from_slice(&bytes[HEADER_LEN..HEADER_LEN + values]);
        let end = HEADER_LEN_V1 + values;
        let sum = fnv1a32(&v1[..end]);
        v1[end..end + CHECKSUM_LEN].copy_from_slice(&sum.to_le_bytes());
        let old = PersistentRecord::decode(&v1[..end + CHECKSUM_LEN]).unwrap();
        assert_eq!(old.origin, None);
        assert_eq!(old.key, record().key);
        assert_eq!(old.params, record().params);
        assert_eq!(
            PersistentRecord::decode(&{
                let mut v3 = bytes;
                v3[4] = 3;
                v3
            }),
            Err(RecordError::UnsupportedVersion(3))
        );
    }

    #[test]
    fn a_record_reads_back_as_written() {
        let mut bytes = [0u8; RECORD_CAPACITY];
        let len = record().encode(&mut bytes);
        assert_eq!(len, HEADER_LEN + 12 + CHECKSUM_LEN);
        assert_eq!(PersistentRecord::decode(&bytes[..len]), Ok(record()));
        // A store larger than the record (a flash sector) holds it with trailing bytes.
        let mut sector = [0xFFu8; 1024];
        sector[..len].copy_from_slice(&bytes[..len]);
        assert_eq!(PersistentRecord::decode(&sector), Ok(record()));
        let keyless = PersistentRecord {
            key: None,
            ..record()
        };
        keyless.encode(&mut bytes);
        assert_eq!(PersistentRecord::decode(&bytes).unwrap().key, None);
    }

    #[test]
    fn erased_torn_and_foreign_bytes_are_refused_by_reason() {
        assert_eq!(
            PersistentRecord::decode(&[0xFF; 64]),
            Err(RecordError::Erased)
        );
        assert_eq!(PersistentRecord::decode(&[]), Err(RecordError::Erased));
        let mut bytes = [0u8; RECORD_CAPACITY];
        let len = record().encode(&mut bytes);
        for flip in [0, 5, 20, 50, 64, len - 1] {
            let mut torn = bytes;
            torn[flip] ^= 0x10;
            assert!(
                PersistentRecord::decode(&torn[..len]).is_err(),
                "byte {flip}"
            );
        }
        let mut torn = bytes;
        torn[20] ^= 1;
        assert_eq!(
            PersistentRecord::decode(&torn[..len]),
            Err(RecordError::Checksum)
        );
        assert_eq!(
            PersistentRecord::decode(&bytes[..len - 2]),
            Err(RecordError::Truncated)
        );
        let mut other = bytes;
        other[4] = 9;
        assert_eq!(
            PersistentRecord::decode(&other[..len]),
            Err(RecordError::UnsupportedVersion(9))
        );
        let mut many = bytes;
        many[6..8].copy_from_slice(&500u16.to_le_bytes());
        assert_eq!(
            PersistentRecord::decode(&many[..len]),
            Err(RecordError::TooManyParams(500))
        );
        assert_eq!(
            PersistentRecord::decode(b"not a record at all"),
            Err(RecordError::BadMagic)
        );
    }

    #[test]
    fn parameters_come_back_only_into_the_table_they_came_from() {
        let mut table = Table([0.0; 3]);
        assert_eq!(record().apply_params(&mut table), Ok(3));
        assert_eq!(table.0, [1.5, 2.5, 30.0]);
        let mut other = record();
        other.params_hash ^= 1;
        let mut untouched = Table([0.0; 3]);
        assert_eq!(
            other.apply_params(&mut untouched),
            Err(RecordError::ParamsMismatch)
        );
        assert_eq!(untouched.0, [0.0; 3]);
        // A stored value the table refuses keeps the table's value.
        let mut bad = record();
        bad.params[1] = f32::NAN;
        let mut table = Table([0.0; 3]);
        assert_eq!(bad.apply_params(&mut table), Ok(2));
        assert_eq!(table.0, [1.5, 0.0, 30.0]);
    }

    #[test]
    fn the_record_is_written_only_while_disarmed() {
        let mut policy = SavePolicy::default();
        assert!(!policy.due(false), "nothing changed");
        policy.note_change();
        assert!(!policy.due(true), "armed: wait");
        assert!(policy.dirty());
        assert!(policy.due(false));
        policy.written(Err(StoreError::Io));
        assert!(policy.dirty(), "a failed write is tried again");
        assert!(policy.due(false));
        policy.written(Ok(()));
        assert!(!policy.dirty());
        assert!(!policy.due(false));
        assert_eq!(policy.counts(), (1, 1, 1));
    }
}
