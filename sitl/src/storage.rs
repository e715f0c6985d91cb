//! The simulator's stand-in for the flight controller's storage sector: the firmware's
//! persistent record (`firmware::storage`: signing key, signing clock, parameters) in a file
//! readable by its owner only (mode 0600), replaced atomically.

use firmware::storage::{RecordSink, RecordSource, StoreError};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The record in a file. A missing file reads as an erased sector (no bytes).
#[derive(Debug, Clone)]
pub struct FileStore {
    path: PathBuf,
}

impl FileStore {
    /// A store in `path` (created at the first write, with its folder).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self { path: path.into() }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the file can be read by anyone but its owner (it holds the signing key).
    pub fn readable_by_others(&self) -> bool {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::metadata(&self.path).is_ok_and(|m| m.permissions().mode() & 0o077 != 0)
        }
        #[cfg(not(unix))]
        {
            false
        }
    }
}

impl RecordSource for FileStore {
    fn read_record(&mut self, out: &mut [u8]) -> Result<usize, StoreError> {
        match std::fs::read(&self.path) {
            Ok(bytes) if bytes.len() > out.len() => Err(StoreError::TooLarge),
            Ok(bytes) => {
                out[..bytes.len()].copy_from_slice(&bytes);
                Ok(bytes.len())
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
            Err(_) => Err(StoreError::Io),
        }
    }
}

impl RecordSink for FileStore {
    /// Writes a sibling file created with mode 0600, then renames it over the record, so a
    /// crash leaves the old record or the new one, never half of one.
    fn write_record(&mut self, bytes: &[u8]) -> Result<(), StoreError> {
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|_| StoreError::Io)?;
        }
        let mut name = self.path.file_name().unwrap_or_default().to_os_string();
        name.push(".new");
        let temporary = self.path.with_file_name(name);
        let mut options = std::fs::OpenOptions::new();
        options.write(true).create(true).truncate(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::OpenOptionsExt;
            options.mode(0o600);
        }
        let mut file = options.open(&temporary).map_err(|_| StoreError::Io)?;
        file.write_all(bytes).map_err(|_| StoreError::Io)?;
        file.sync_all().map_err(|_| StoreError::Io)?;
        drop(file);
        std::fs::rename(&temporary, &self.path).map_err(|_| StoreError::Io)
    }
}

/// Why the firmware's record could not be restored (the run does not start).
#[derive(Debug, thiserror::Error)]
pub enum StorageError {
    /// The record holds the signing key: like ssh with a private key, a file others can read
    /// is refused.
    #[error("storage {0}: readable by other users (it holds the signing key); chmod 600 it")]
    ReadableByOthers(PathBuf),
    /// The file is there but is not a record this firmware reads.
    #[error("storage {0}: {1}")]
    Unreadable(PathBuf, firmware::link::vehicle::RestoreError),
}

/// Restores the firmware's persistent record from `path` into `vehicle` (a missing file is
/// a first run: nothing to restore) and returns the store the vehicle persists to.
pub fn restore_into<P: firmware::link::FlightProgram>(
    vehicle: &mut firmware::link::Vehicle<P>,
    path: &Path,
) -> Result<FileStore, StorageError> {
    use firmware::link::vehicle::RestoreError;
    use firmware::storage::RecordError;
    let mut store = FileStore::new(path);
    if store.readable_by_others() {
        return Err(StorageError::ReadableByOthers(path.to_path_buf()));
    }
    match vehicle.restore(&mut store) {
        Ok(_) | Err(RestoreError::Record(RecordError::Erased)) => Ok(store),
        Err(e) => Err(StorageError::Unreadable(path.to_path_buf(), e)),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use firmware::storage::{PersistentRecord, RECORD_CAPACITY, RecordError};

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("aqwua-storage-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn a_missing_file_reads_as_erased_and_a_written_one_as_the_record() {
        let dir = scratch("roundtrip");
        let mut store = FileStore::new(dir.join("sub/vehicle.record"));
        let mut buffer = [0u8; RECORD_CAPACITY];
        let len = store.read_record(&mut buffer).unwrap();
        assert_eq!(
            PersistentRecord::decode(&buffer[..len]),
            Err(RecordError::Erased)
        );
        let record = PersistentRecord {
            key: Some(firmware::link::signing::SecretKey::new([7; 32])),
            signing_timestamp: 42,
            params_hash: 9,
            params: [1.5f32, 2.5].into_iter().collect(),
            sequence: 1,
            origin: Some(firmware::geo::GeoOrigin::DEFAULT.position()),
        };
        let mut bytes = [0u8; RECORD_CAPACITY];
        let n = record.encode(&mut bytes);
        store.write_record(&bytes[..n]).unwrap();
        let len = store.read_record(&mut buffer).unwrap();
        assert_eq!(PersistentRecord::decode(&buffer[..len]), Ok(record));
        assert!(!dir.join("sub/vehicle.record.new").exists());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(store.path())
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600, "{mode:o}");
        }
        assert!(!store.readable_by_others());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_oversized_or_unreadable_file_is_an_error_not_a_panic() {
        let dir = scratch("bad");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("big.record");
        std::fs::write(&path, vec![0u8; RECORD_CAPACITY + 1]).unwrap();
        let mut buffer = [0u8; RECORD_CAPACITY];
        assert_eq!(
            FileStore::new(&path).read_record(&mut buffer),
            Err(StoreError::TooLarge)
        );
        // A folder where the file should be.
        assert_eq!(
            FileStore::new(&dir).read_record(&mut buffer),
            Err(StoreError::Io)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A PARAM_SET from a ground station, as bytes.
    fn param_set(value: f32) -> Vec<u8> {
        use shared::mavlink::aqwua::{MavParamType, PARAM_SET_DATA};
        let mut encoder = firmware::link::frame::FrameEncoder::new(255, 190);
        encoder
            .send(&PARAM_SET_DATA {
                param_value: value,
                target_system: firmware::link::VEHICLE_SYSTEM_ID,
                target_component: firmware::link::AUTOPILOT_COMPONENT_ID,
                param_id: "AIR_POS_KP_Z".into(),
                param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
            })
            .unwrap();
        encoder.pending().to_vec()
    }

    fn vehicle() -> firmware::link::Vehicle {
        let stack = firmware::flight::FlightStack::new(
            firmware::flight::FlightConfig::default(),
            firmware::params::FlightParams::default(),
        )
        .unwrap();
        firmware::link::Vehicle::new(stack)
    }

    #[test]
    fn a_parameter_set_over_the_link_survives_a_restart_of_the_simulator() {
        use crate::link::{InProcess, Transport};
        let dir = scratch("restart");
        let path = dir.join("vehicle.record");
        let mut first = vehicle();
        let store = restore_into(&mut first, &path).unwrap();
        let mut link = InProcess::new(first).with_store(Some(store));
        link.send(&param_set(2.25)).unwrap();
        assert!(path.exists(), "written at once: the vehicle is disarmed");
        drop(link);
        let mut second = vehicle();
        restore_into(&mut second, &path).unwrap();
        assert_eq!(second.stack().params().air.position.kp[2], 2.25);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_record_others_can_read_or_a_corrupt_one_is_refused_with_its_path() {
        let dir = scratch("refused");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("vehicle.record");
        std::fs::write(&path, b"not a record").unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
            let e = restore_into(&mut vehicle(), &path).unwrap_err();
            assert!(matches!(e, StorageError::ReadableByOthers(_)), "{e}");
            assert!(e.to_string().contains("vehicle.record"), "{e}");
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        }
        let e = restore_into(&mut vehicle(), &path).unwrap_err();
        assert!(matches!(e, StorageError::Unreadable(..)), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
