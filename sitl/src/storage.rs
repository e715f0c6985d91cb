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
}
