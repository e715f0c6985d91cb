//! The vehicle's persistent record at run time: restored at boot, written while disarmed
//! after a change (`crate::storage` has the layout and the save policy), and the link's
//! trust, which decides whether a key may be installed over it.

use super::{FlightProgram, Vehicle};
use crate::geo::GeoOrigin;
use crate::storage::{
    PersistentRecord, RECORD_CAPACITY, RecordError, RecordSink, RecordSource, StoreError,
};

/// Why the persistent record was not restored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestoreError {
    /// The store could not be read.
    Store(StoreError),
    /// The bytes are not a record (erased flash included: [`RecordError::Erased`]).
    Record(RecordError),
}

impl core::fmt::Display for RestoreError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RestoreError::Store(e) => write!(f, "{e}"),
            RestoreError::Record(e) => write!(f, "{e}"),
        }
    }
}

/// What a restore took from the record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Restored {
    /// A signing key was installed.
    pub key: bool,
    /// Parameters taken (`None`: the record's parameters belong to another table and the
    /// defaults stay).
    pub params: Option<u16>,
}

/// Counters of the persistent record: writes done, calls that found the vehicle armed with
/// a change waiting, failed writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PersistStats {
    /// Records written.
    pub writes: u32,
    /// Ticks a change waited because the vehicle was armed.
    pub deferred: u32,
    /// Writes that failed (tried again at the next call).
    pub failures: u32,
}

impl<P: FlightProgram> Vehicle<P> {
    /// Marks the link trusted or not: only over a trusted link (a cable on the bench) may a
    /// ground station install or remove the signing key with SETUP_SIGNING, and only while
    /// disarmed. A vehicle's link is not trusted unless its owner says so; the key can also be
    /// given at start ([`Vehicle::set_signing_key`]) or restored ([`Vehicle::restore`]).
    pub fn set_link_trusted(&mut self, trusted: bool) {
        self.endpoint.set_link_trusted(trusted);
    }

    /// Reads the persistent record from `source` at boot: the parameters (when the record's
    /// table is this firmware's) and the signing key with its clock.
    pub fn restore(&mut self, source: &mut impl RecordSource) -> Result<Restored, RestoreError> {
        let mut bytes = [0u8; RECORD_CAPACITY];
        let n = source
            .read_record(&mut bytes)
            .map_err(RestoreError::Store)?;
        let record = PersistentRecord::decode(bytes.get(..n).unwrap_or(&[]))
            .map_err(RestoreError::Record)?;
        let params = record
            .apply_params(self.program.stack_mut().params_mut())
            .ok();
        // The parameters carry the origin to an f32 degree; the record has it exactly.
        if let Some(origin) = record.origin
            && GeoOrigin::new(origin).is_ok()
        {
            self.program.stack_mut().params_mut().origin = origin;
        }
        self.refresh_origin();
        let key = record.key.clone();
        if let Some(key) = key.clone() {
            self.endpoint
                .restore_signing_key(key, record.signing_timestamp);
        }
        self.record_sequence = record.sequence;
        Ok(Restored {
            key: key.is_some(),
            params,
        })
    }

    /// Writes the persistent record to `sink` when something it holds changed (a key, a
    /// parameter) and the vehicle is disarmed: a flash erase stalls the single-bank F405's
    /// instruction fetch for hundreds of milliseconds, which the 1 kHz loop cannot afford in
    /// flight, so a change made while armed is written at the first call after the disarm.
    /// Call it after every tick's link work.
    pub fn persist(&mut self, sink: &mut impl RecordSink) {
        if self.endpoint.take_persistent_change() {
            self.save.note_change();
        }
        let armed = self.program.stack().mode() != crate::flight::FlightMode::Disarmed;
        if !self.save.due(armed) {
            return;
        }
        let (key, timestamp) = self.endpoint.signing_state();
        let sequence = self.record_sequence.wrapping_add(1);
        let params = self.program.stack().params();
        let record = PersistentRecord::capture(params, params.origin, key, timestamp, sequence);
        let mut bytes = [0u8; RECORD_CAPACITY];
        let n = record.encode(&mut bytes);
        let result = sink.write_record(bytes.get(..n).unwrap_or(&[]));
        if result.is_ok() {
            self.record_sequence = sequence;
        }
        self.save.written(result);
    }

    /// The persistent record's counters.
    pub fn persist_stats(&self) -> PersistStats {
        let (writes, deferred, failures) = self.save.counts();
        PersistStats {
            writes,
            deferred,
            failures,
        }
    }
}
