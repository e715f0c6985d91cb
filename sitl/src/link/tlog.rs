//! MAVProxy-style `.tlog` files, written and read: per record, 8 bytes big-endian
//! microseconds since the Unix epoch, then one whole MAVLink frame.
//!
//! [`TlogWriter`] records a run's frames; [`TlogReader`] reads them back, checking each
//! record whole and each frame's checksum (the soak's log check and the tests read logs
//! with it).

use super::splitter::is_whole_frame;
use firmware::link::frame::{LAYOUT_PREFIX_LEN, frame_len};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Epoch of `.tlog` timestamps of runs not paced at real time: 2024-01-01T00:00:00Z,
/// microseconds since the Unix epoch. Frames are stamped with this plus the simulated time,
/// so identical runs give identical logs. At `--speed 1` the epoch is the wall clock at the
/// start instead ([`tlog_epoch_us`]).
pub const TLOG_EPOCH_US: u64 = 1_704_067_200_000_000;

/// Bytes of a record's timestamp.
pub const STAMP_LEN: usize = 8;

/// The epoch of a run's `.tlog` stamps (stamp = epoch + simulated time): at `--speed 1` the
/// wall clock at `start_unix_us`, so that the stamps are wall-clock time; otherwise
/// [`TLOG_EPOCH_US`], where the stamps follow simulated time (identical runs, identical logs).
pub fn tlog_epoch_us(speed: Option<f64>, start_unix_us: u64) -> u64 {
    if speed == Some(1.0) {
        start_unix_us
    } else {
        TLOG_EPOCH_US
    }
}

/// Why a `.tlog` could not be written or read. The message of each names its cause.
#[derive(Debug, thiserror::Error)]
pub enum TlogError {
    /// The log or its folder could not be created.
    #[error("creating {}: {cause}", .path.display())]
    Create {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        cause: std::io::Error,
    },
    /// Writing or flushing the log failed.
    #[error(transparent)]
    Write(#[from] std::io::Error),
    /// The log could not be opened for reading.
    #[error("{}: {cause}", .path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        cause: std::io::Error,
    },
    /// A record does not read back whole.
    #[error("record {record} at byte {offset}: {problem}")]
    Record {
        /// Index of the record, from 0.
        record: u64,
        /// Byte offset of the record in the log.
        offset: u64,
        /// What is wrong with it.
        problem: RecordProblem,
    },
}

/// What is wrong with a record of a `.tlog`.
#[derive(Debug, thiserror::Error)]
pub enum RecordProblem {
    /// Reading failed.
    #[error("read error: {0}")]
    Read(std::io::Error),
    /// The log ends inside the timestamp (this many of its 8 bytes).
    #[error("truncated timestamp ({0} of 8 bytes)")]
    TruncatedTimestamp(usize),
    /// The log ends before the frame's length is known.
    #[error("truncated frame header")]
    TruncatedHeader,
    /// No MAVLink frame starts after the timestamp.
    #[error("no MAVLink magic byte after the timestamp")]
    NoMagic,
    /// The log ends inside the frame.
    #[error("truncated frame ({got} of {len} bytes)")]
    TruncatedFrame {
        /// Bytes of the frame in the log.
        got: usize,
        /// Bytes of the whole frame.
        len: usize,
    },
    /// The frame's checksum does not match the dialect.
    #[error("frame checksum does not match")]
    Checksum,
}

/// Writes a MAVProxy-style `.tlog`: per frame, 8 bytes big-endian microseconds since the
/// Unix epoch, then the raw frame.
#[derive(Debug)]
pub struct TlogWriter {
    out: std::io::BufWriter<std::fs::File>,
    epoch_us: u64,
}

impl TlogWriter {
    /// Creates (truncates) `path`, making its folder; stamps are [`TLOG_EPOCH_US`] plus the
    /// simulated time.
    pub fn create(path: &Path) -> Result<Self, TlogError> {
        Self::create_with_epoch(path, TLOG_EPOCH_US)
    }

    /// [`Self::create`] with stamps `epoch_us` plus the simulated time (see [`tlog_epoch_us`]).
    pub fn create_with_epoch(path: &Path, epoch_us: u64) -> Result<Self, TlogError> {
        let create = |path: &Path| {
            let path = path.to_path_buf();
            |cause| TlogError::Create { path, cause }
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(create(dir))?;
        }
        let file = std::fs::File::create(path).map_err(create(path))?;
        Ok(Self {
            out: std::io::BufWriter::new(file),
            epoch_us,
        })
    }

    /// Records one frame at simulated time `sim_us`.
    pub fn record(&mut self, sim_us: u64, frame: &[u8]) -> Result<(), TlogError> {
        self.out
            .write_all(&self.epoch_us.saturating_add(sim_us).to_be_bytes())?;
        self.out.write_all(frame)?;
        Ok(())
    }

    /// Flushes to disk.
    pub fn flush(&mut self) -> Result<(), TlogError> {
        Ok(self.out.flush()?)
    }
}

/// One record of a `.tlog`, as [`TlogReader::next_record`] returns it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TlogRecord<'a> {
    /// Index of the record, from 0.
    pub index: u64,
    /// Byte offset of the record in the log.
    pub offset: u64,
    /// The timestamp, microseconds since the Unix epoch.
    pub stamp_us: u64,
    /// The whole frame, magic byte through checksum and signature; its checksum matched.
    pub frame: &'a [u8],
}

/// Reads a `.tlog` record by record. Each record must be whole (a timestamp, then a frame
/// of the length its header gives) and its frame's checksum must match the dialect (the
/// check of [`super::splitter::FrameSplitter`]); the first record that is not ends the
/// reading with its error.
#[derive(Debug)]
pub struct TlogReader<R> {
    reader: std::io::BufReader<R>,
    frame: Vec<u8>,
    /// Records read whole.
    records: u64,
    /// Bytes of the records read whole.
    offset: u64,
    /// A record failed: nothing more is read.
    failed: bool,
}

impl TlogReader<std::fs::File> {
    /// Opens the log at `path`.
    pub fn open(path: &Path) -> Result<Self, TlogError> {
        let file = std::fs::File::open(path).map_err(|cause| TlogError::Open {
            path: path.to_path_buf(),
            cause,
        })?;
        Ok(Self::new(file))
    }
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_up_to(reader: &mut impl Read, buf: &mut [u8]) -> Result<usize, RecordProblem> {
    let mut filled = 0;
    while filled < buf.len() {
        match reader.read(buf.get_mut(filled..).unwrap_or(&mut [])) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(RecordProblem::Read(e)),
        }
    }
    Ok(filled)
}

impl<R: Read> TlogReader<R> {
    /// A reader of the log `reader` holds.
    pub fn new(reader: R) -> Self {
        Self {
            reader: std::io::BufReader::new(reader),
            frame: Vec::new(),
            records: 0,
            offset: 0,
            failed: false,
        }
    }

    /// Bytes of the records read whole so far.
    pub fn bytes_read(&self) -> u64 {
        self.offset
    }

    /// The next record; `None` at the end of the log (and after an error).
    pub fn next_record(&mut self) -> Result<Option<TlogRecord<'_>>, TlogError> {
        if self.failed {
            return Ok(None);
        }
        let (index, offset) = (self.records, self.offset);
        match self.read_record() {
            Ok(Some(stamp_us)) => {
                self.records += 1;
                self.offset += (STAMP_LEN + self.frame.len()) as u64;
                Ok(Some(TlogRecord {
                    index,
                    offset,
                    stamp_us,
                    frame: &self.frame,
                }))
            }
            Ok(None) => Ok(None),
            Err(problem) => {
                self.failed = true;
                Err(TlogError::Record {
                    record: index,
                    offset,
                    problem,
                })
            }
        }
    }

    /// Reads one record into `self.frame` and returns its stamp; `None` at the end.
    fn read_record(&mut self) -> Result<Option<u64>, RecordProblem> {
        let mut stamp = [0u8; STAMP_LEN];
        match read_up_to(&mut self.reader, &mut stamp)? {
            0 => return Ok(None),
            STAMP_LEN => {}
            n => return Err(RecordProblem::TruncatedTimestamp(n)),
        }
        let mut start = [0u8; LAYOUT_PREFIX_LEN];
        if read_up_to(&mut self.reader, &mut start)? < LAYOUT_PREFIX_LEN {
            return Err(RecordProblem::TruncatedHeader);
        }
        let len = frame_len(&start).ok_or(RecordProblem::NoMagic)?;
        self.frame.clear();
        self.frame.extend_from_slice(&start);
        self.frame.resize(len, 0);
        let rest = self.frame.get_mut(LAYOUT_PREFIX_LEN..).unwrap_or(&mut []);
        let got = LAYOUT_PREFIX_LEN + read_up_to(&mut self.reader, rest)?;
        if got < len {
            return Err(RecordProblem::TruncatedFrame { got, len });
        }
        if !is_whole_frame(&self.frame) {
            return Err(RecordProblem::Checksum);
        }
        Ok(Some(u64::from_be_bytes(stamp)))
    }
}

#[cfg(test)]
#[allow(clippy::panic)]
mod tests {
    use super::*;
    use firmware::link::FrameEncoder;
    use shared::mavlink::aqwua::HEARTBEAT_DATA;

    /// A log of `frames` HEARTBEAT records, 1 ms apart, written by [`TlogWriter`].
    fn heartbeat_log(frames: u64) -> Vec<u8> {
        let path = std::env::temp_dir().join(format!("tlog-unit-{}.tlog", std::process::id()));
        let mut writer = TlogWriter::create(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut encoder = FrameEncoder::new(1, 1);
        for k in 0..frames {
            encoder
                .send(&HEARTBEAT_DATA::default())
                .unwrap_or_else(|_| panic!("room"));
            let bytes = encoder.pending().to_vec();
            encoder.consume(bytes.len());
            writer
                .record(k * 1000, &bytes)
                .unwrap_or_else(|e| panic!("{e}"));
        }
        writer.flush().unwrap_or_else(|e| panic!("{e}"));
        drop(writer);
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
        let _removed = std::fs::remove_file(&path);
        bytes
    }

    #[test]
    fn what_the_writer_writes_the_reader_reads_back() {
        let log = heartbeat_log(4);
        let mut reader = TlogReader::new(log.as_slice());
        let mut stamps = Vec::new();
        while let Some(record) = reader.next_record().unwrap_or_else(|e| panic!("{e}")) {
            assert_eq!(record.index, stamps.len() as u64);
            assert_eq!(record.offset, (log.len() / 4 * stamps.len()) as u64);
            assert_eq!(frame_len(record.frame), Some(record.frame.len()));
            stamps.push(record.stamp_us - TLOG_EPOCH_US);
        }
        assert_eq!(stamps, [0, 1000, 2000, 3000]);
        assert_eq!(reader.bytes_read(), log.len() as u64);
    }

    #[test]
    fn a_damaged_record_is_named_and_ends_the_reading() {
        let log = heartbeat_log(3);
        let record = log.len() / 3;
        let mut corrupt = log.clone();
        corrupt[record + STAMP_LEN + 11] ^= 0x40;
        let mut reader = TlogReader::new(corrupt.as_slice());
        assert!(matches!(reader.next_record(), Ok(Some(_))));
        let error = reader.next_record().err().map(|e| e.to_string());
        assert_eq!(
            error.as_deref(),
            Some(format!("record 1 at byte {record}: frame checksum does not match").as_str())
        );
        assert!(matches!(reader.next_record(), Ok(None)));
    }
}
