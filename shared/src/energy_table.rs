//! The stop-stop energy table (paper Sections II-E and III-B): its byte format, defined once.
//!
//! The table holds the electrical energy of a stop-stop maneuver (from rest to rest, complete
//! at the 2 % settling criterion) for every integer displacement of the cube `-E..=E` on each
//! axis (the paper's 16 x 16 x 16 m cube for `E = 8`), in air and in water, plus the vertical
//! air-water transition edges. The tools build it; the firmware reads it in place (from flash)
//! with no copy and no allocation.
//!
//! # Byte layout (all little-endian)
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `b"AQWUAETB"` |
//! | 8 | 2 | format version, `u16` ([`FORMAT_VERSION`]) |
//! | 10 | 2 | extent `E`, `u16`, `1..=`[`MAX_EXTENT`] |
//! | 12 | 4 | voxel size, m, `f32` |
//! | 16 | 8 | parameter hash, `u64` ([`ParameterHasher`] over the flight parameters) |
//! | 24 | 4 | entry count `n`, `u32` |
//! | 28 | 4 n | entries: energy, J, `f32`; NaN = unsettled or unflyable |
//! | 28 + 4 n | 4 | checksum: FNV-1a 32 of bytes `0 .. 28 + 4 n` |
//!
//! Entry order ([`Layout::entry`] and its inverses):
//! 1. Stop-stop block, air then water: `(2E+1)^3` entries each, displacement `(di, dj, dk)`
//!    with `di` fastest, then `dj`, then `dk`, each from `-E` to `E` (voxels; `dk` along h,
//!    down). Displacement `(0, 0, 0)` is stored as 0.
//! 2. Transition block, down (air to water) then up: `E(E-1)/2` entries each, for `a` air
//!    layers and `w` water layers with `a, w >= 1` and `a + w <= E`, `a` outer (1 ..= E-1),
//!    `w` inner (1 ..= E-a). The surface lies half-way between voxel layers: entry `(a, w)`
//!    down is the vertical edge from the air voxel `a - 1/2` voxels above the surface to the
//!    water voxel `w - 1/2` voxels below it; up is the reverse edge.

use crate::Medium;

/// First bytes of every table.
pub const MAGIC: [u8; 8] = *b"AQWUAETB";
/// Version of the layout documented above.
pub const FORMAT_VERSION: u16 = 1;
/// Bytes before the first entry.
pub const HEADER_LEN: usize = 28;
/// Bytes of one entry.
pub const ENTRY_LEN: usize = 4;
/// Bytes of the trailing checksum.
pub const CHECKSUM_LEN: usize = 4;
/// Extent of the paper's table: displacements `-8..=8` m on each axis.
pub const PAPER_EXTENT: u16 = 8;
/// Largest extent the format accepts (keeps every count far inside `u32`).
pub const MAX_EXTENT: u16 = 64;

/// FNV-1a 32-bit offset basis: the hash of no bytes.
pub const FNV1A32_BASIS: u32 = 0x811c_9dc5;

/// FNV-1a 32-bit hash of `bytes` (the table checksum).
pub fn fnv1a32(bytes: &[u8]) -> u32 {
    fnv1a32_extend(FNV1A32_BASIS, bytes)
}

/// Continues an FNV-1a 32-bit hash `hash` over more `bytes` (`fnv1a32(a ‖ b)` is
/// `fnv1a32_extend(fnv1a32(a), b)`).
pub fn fnv1a32_extend(hash: u32, bytes: &[u8]) -> u32 {
    bytes
        .iter()
        .fold(hash, |h, &b| (h ^ u32::from(b)).wrapping_mul(0x0100_0193))
}

/// FNV-1a 64-bit hasher over words: the parameter hash that tells a stale table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParameterHasher {
    state: u64,
}

impl Default for ParameterHasher {
    fn default() -> Self {
        Self::new()
    }
}

impl ParameterHasher {
    /// The FNV-1a 64 offset basis.
    pub const fn new() -> Self {
        Self {
            state: 0xcbf2_9ce4_8422_2325,
        }
    }

    /// Feeds raw bytes.
    pub fn write_bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.state = (self.state ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// Feeds the bits of an `f32`.
    pub fn write_f32(&mut self, value: f32) {
        self.write_bytes(&value.to_bits().to_le_bytes());
    }

    /// Feeds the bits of an `f64`.
    pub fn write_f64(&mut self, value: f64) {
        self.write_bytes(&value.to_bits().to_le_bytes());
    }

    /// Feeds a `u32`.
    pub fn write_u32(&mut self, value: u32) {
        self.write_bytes(&value.to_le_bytes());
    }

    /// Feeds every physical constant of this crate a stop-stop energy depends on: vehicle
    /// (Table 1 and the chosen geometry), media, gravity, motor and battery.
    pub fn write_physical_constants(&mut self) {
        use crate::{medium as md, motor as mo, vehicle as v};
        let scalars = [
            v::MASS,
            v::ARM_LENGTH,
            v::ROTOR_RADIUS,
            v::THRUST_COEFFICIENT,
            v::TORQUE_COEFFICIENT,
            v::MOTOR_TIME_CONSTANT,
            v::ROTOR_PLANE_HEIGHT,
            v::BODY_HEIGHT,
            v::ROTOR_TRANSITION_HEIGHT,
            md::AIR_DENSITY,
            md::WATER_DENSITY,
            md::WATER_BUOYANCY_FACTOR,
            crate::frames::GRAVITY,
            mo::MOTOR_KV_RPM_PER_VOLT,
            mo::MOTOR_WINDING_RESISTANCE,
            mo::MOTOR_NO_LOAD_CURRENT,
            mo::MOTOR_CURRENT_LIMIT,
            mo::BATTERY_VOLTAGE,
        ];
        let vectors = [
            v::INERTIA,
            v::DRAG_AREA,
            v::ATTITUDE_DRAG_AIR,
            v::ATTITUDE_DRAG_WATER,
        ];
        for x in scalars.into_iter().chain(vectors.into_iter().flatten()) {
            self.write_f64(x);
        }
        for rotor in v::ROTORS {
            self.write_f64(rotor.position[0]);
            self.write_f64(rotor.position[1]);
            self.write_f64(rotor.spin.yaw_sign());
        }
    }

    /// The hash so far.
    pub const fn finish(&self) -> u64 {
        self.state
    }
}

/// Direction of a vertical transition edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Crossing {
    /// Air to water (h increasing).
    Down,
    /// Water to air.
    Up,
}

impl Crossing {
    /// Both directions in table order.
    pub const ALL: [Crossing; 2] = [Crossing::Down, Crossing::Up];
}

/// What one table entry prices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Entry {
    /// A stop-stop maneuver by `displacement` voxels `[di, dj, dk]` inside `medium`.
    StopStop {
        /// Medium of both ends.
        medium: Medium,
        /// Target minus start, voxels.
        displacement: [i32; 3],
    },
    /// A vertical edge across the surface.
    Transition {
        /// Layers of air: the air end lies `air_layers - 1/2` voxels above the surface.
        air_layers: i32,
        /// Layers of water: the water end lies `water_layers - 1/2` voxels below it.
        water_layers: i32,
        /// Down (air to water) or up.
        direction: Crossing,
    },
}

impl Entry {
    /// Length of the edge, voxels.
    pub fn length_voxels(&self) -> f64 {
        match *self {
            Entry::StopStop { displacement, .. } => libm::sqrt(
                displacement
                    .iter()
                    .map(|&c| f64::from(c) * f64::from(c))
                    .sum(),
            ),
            Entry::Transition {
                air_layers,
                water_layers,
                ..
            } => f64::from(air_layers) + f64::from(water_layers) - 1.0,
        }
    }
}

/// Why bytes are not a valid table (or a table could not be encoded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormatError {
    /// Fewer bytes than a header and a checksum.
    TooShort {
        /// Bytes given.
        len: usize,
    },
    /// The first 8 bytes are not [`MAGIC`].
    BadMagic,
    /// A format version this reader does not know.
    UnsupportedVersion {
        /// Version in the header.
        found: u16,
    },
    /// The extent is 0 or above [`MAX_EXTENT`].
    BadExtent {
        /// Extent in the header.
        found: u16,
    },
    /// The entry count does not match the extent.
    EntryCount {
        /// Count the extent implies.
        expected: usize,
        /// Count in the header or given.
        found: usize,
    },
    /// The byte length does not match the extent (truncated or trailing bytes).
    Length {
        /// Length the extent implies.
        expected: usize,
        /// Length given.
        found: usize,
    },
    /// The stored checksum differs from that of the bytes (corruption).
    Checksum {
        /// Checksum in the table.
        stored: u32,
        /// Checksum of the bytes.
        computed: u32,
    },
}

impl core::fmt::Display for FormatError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            FormatError::TooShort { len } => write!(
                f,
                "energy table too short: {len} bytes, a header and checksum need {}",
                HEADER_LEN + CHECKSUM_LEN
            ),
            FormatError::BadMagic => write!(f, "not an energy table (bad magic)"),
            FormatError::UnsupportedVersion { found } => write!(
                f,
                "energy table format version {found}, this reader knows {FORMAT_VERSION}"
            ),
            FormatError::BadExtent { found } => {
                write!(f, "energy table extent {found} outside 1..={MAX_EXTENT}")
            }
            FormatError::EntryCount { expected, found } => write!(
                f,
                "energy table has {found} entries, its extent needs {expected}"
            ),
            FormatError::Length { expected, found } => write!(
                f,
                "energy table is {found} bytes, its extent needs {expected} (truncated?)"
            ),
            FormatError::Checksum { stored, computed } => write!(
                f,
                "energy table checksum {stored:#010x} differs from its contents' {computed:#010x} (corrupt)"
            ),
        }
    }
}

/// The entry layout of a table of one extent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    extent: i32,
}

impl Layout {
    /// The layout of extent `extent`; `None` outside `1..=`[`MAX_EXTENT`].
    pub fn new(extent: u16) -> Option<Self> {
        (1..=MAX_EXTENT).contains(&extent).then_some(Self {
            extent: i32::from(extent),
        })
    }

    /// The extent `E`.
    pub const fn extent(&self) -> i32 {
        self.extent
    }

    const fn side(&self) -> usize {
        (2 * self.extent + 1) as usize
    }

    /// Stop-stop entries of one medium, `(2E+1)^3`.
    pub const fn stop_stop_per_medium(&self) -> usize {
        self.side() * self.side() * self.side()
    }

    /// Transition entries of one direction, `E(E-1)/2`.
    pub const fn transitions_per_direction(&self) -> usize {
        let e = self.extent as usize;
        e * (e - 1) / 2
    }

    /// Entries of the whole table.
    pub const fn entry_count(&self) -> usize {
        2 * self.stop_stop_per_medium() + 2 * self.transitions_per_direction()
    }

    /// Bytes of the whole table.
    pub const fn byte_len(&self) -> usize {
        HEADER_LEN + ENTRY_LEN * self.entry_count() + CHECKSUM_LEN
    }

    /// Index of the stop-stop entry of `displacement` in `medium`; `None` beyond the extent.
    pub fn stop_stop_index(&self, displacement: [i32; 3], medium: Medium) -> Option<usize> {
        let e = self.extent;
        if !displacement.iter().all(|c| (-e..=e).contains(c)) {
            return None;
        }
        // Each shifted coordinate lies in 0..side by the check above.
        let [i, j, k] = displacement.map(|c| (c + e) as usize);
        let block = match medium {
            Medium::Air => 0,
            Medium::Water => 1,
        };
        Some(block * self.stop_stop_per_medium() + (k * self.side() + j) * self.side() + i)
    }

    /// Index of the transition entry `(air_layers, water_layers, direction)`; `None` unless
    /// `air_layers, water_layers >= 1` and `air_layers + water_layers <= E`.
    pub fn transition_index(
        &self,
        air_layers: i32,
        water_layers: i32,
        direction: Crossing,
    ) -> Option<usize> {
        let e = self.extent;
        if air_layers < 1 || water_layers < 1 || air_layers > e - water_layers {
            return None;
        }
        // Entries of the rows a' = 1 .. a-1 come first: sum of (E - a') over them.
        let (a, w, e) = (air_layers as usize, water_layers as usize, e as usize);
        let row_start = (a - 1) * e - (a - 1) * a / 2;
        let block = match direction {
            Crossing::Down => 0,
            Crossing::Up => 1,
        };
        Some(
            2 * self.stop_stop_per_medium()
                + block * self.transitions_per_direction()
                + row_start
                + (w - 1),
        )
    }

    /// What entry `index` prices; `None` beyond the table.
    pub fn entry(&self, index: usize) -> Option<Entry> {
        let per_medium = self.stop_stop_per_medium();
        if index < 2 * per_medium {
            let medium = if index < per_medium {
                Medium::Air
            } else {
                Medium::Water
            };
            let r = index % per_medium;
            let side = self.side();
            let coordinate = |x: usize| x as i32 - self.extent;
            return Some(Entry::StopStop {
                medium,
                displacement: [
                    coordinate(r % side),
                    coordinate(r / side % side),
                    coordinate(r / (side * side)),
                ],
            });
        }
        let t = index - 2 * per_medium;
        let per_direction = self.transitions_per_direction();
        if t >= 2 * per_direction {
            return None;
        }
        let direction = if t < per_direction {
            Crossing::Down
        } else {
            Crossing::Up
        };
        let mut r = t % per_direction;
        let e = self.extent as usize;
        for a in 1..e {
            let row = e - a;
            if r < row {
                return Some(Entry::Transition {
                    air_layers: a as i32,
                    water_layers: r as i32 + 1,
                    direction,
                });
            }
            r -= row;
        }
        None
    }

    /// Index of `entry`; `None` beyond the extent.
    pub fn index_of(&self, entry: Entry) -> Option<usize> {
        match entry {
            Entry::StopStop {
                medium,
                displacement,
            } => self.stop_stop_index(displacement, medium),
            Entry::Transition {
                air_layers,
                water_layers,
                direction,
            } => self.transition_index(air_layers, water_layers, direction),
        }
    }
}

/// The header fields a table is built with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableHeader {
    /// Extent `E`.
    pub extent: u16,
    /// Voxel edge, m: a displacement of one voxel is this many metres.
    pub voxel_size_m: f32,
    /// [`ParameterHasher`] hash of the flight parameters the table was flown with.
    pub parameter_hash: u64,
}

fn read_u16(bytes: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(bytes.get(at..at + 2)?.try_into().ok()?))
}

fn read_u32(bytes: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?))
}

fn read_u64(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
}

/// A validated table over borrowed bytes; entries are decoded on demand.
#[derive(Debug, Clone, Copy)]
pub struct TableView<'a> {
    bytes: &'a [u8],
    header: TableHeader,
    layout: Layout,
}

impl<'a> TableView<'a> {
    /// Validates magic, version, extent, entry count, length and checksum, in that order.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, FormatError> {
        if bytes.len() < HEADER_LEN + CHECKSUM_LEN {
            return Err(FormatError::TooShort { len: bytes.len() });
        }
        let too_short = FormatError::TooShort { len: bytes.len() };
        if bytes.get(..MAGIC.len()) != Some(&MAGIC[..]) {
            return Err(FormatError::BadMagic);
        }
        let version = read_u16(bytes, 8).ok_or(too_short)?;
        if version != FORMAT_VERSION {
            return Err(FormatError::UnsupportedVersion { found: version });
        }
        let extent = read_u16(bytes, 10).ok_or(too_short)?;
        let layout = Layout::new(extent).ok_or(FormatError::BadExtent { found: extent })?;
        let voxel_size_m = f32::from_bits(read_u32(bytes, 12).ok_or(too_short)?);
        let parameter_hash = read_u64(bytes, 16).ok_or(too_short)?;
        let count = read_u32(bytes, 24).ok_or(too_short)? as usize;
        if count != layout.entry_count() {
            return Err(FormatError::EntryCount {
                expected: layout.entry_count(),
                found: count,
            });
        }
        if bytes.len() != layout.byte_len() {
            return Err(FormatError::Length {
                expected: layout.byte_len(),
                found: bytes.len(),
            });
        }
        let body = layout.byte_len() - CHECKSUM_LEN;
        let stored = read_u32(bytes, body).ok_or(too_short)?;
        let computed = fnv1a32(bytes.get(..body).ok_or(too_short)?);
        if stored != computed {
            return Err(FormatError::Checksum { stored, computed });
        }
        Ok(Self {
            bytes,
            header: TableHeader {
                extent,
                voxel_size_m,
                parameter_hash,
            },
            layout,
        })
    }

    /// The header.
    pub fn header(&self) -> TableHeader {
        self.header
    }

    /// The entry layout.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The stored value of entry `index`, NaN included; `None` beyond the table.
    pub fn raw(&self, index: usize) -> Option<f32> {
        if index >= self.layout.entry_count() {
            return None;
        }
        let at = HEADER_LEN + ENTRY_LEN * index;
        Some(f32::from_bits(read_u32(self.bytes, at)?))
    }

    /// The energy of entry `index`, J; `None` when unsettled (NaN) or beyond the table.
    pub fn energy(&self, index: usize) -> Option<f32> {
        self.raw(index).filter(|e| !e.is_nan())
    }

    /// Stop-stop energy of `displacement` (voxels) in `medium`, J.
    pub fn stop_stop(&self, displacement: [i32; 3], medium: Medium) -> Option<f32> {
        self.energy(self.layout.stop_stop_index(displacement, medium)?)
    }

    /// Energy of the transition edge `(air_layers, water_layers, direction)`, J.
    pub fn transition(
        &self,
        air_layers: i32,
        water_layers: i32,
        direction: Crossing,
    ) -> Option<f32> {
        self.energy(
            self.layout
                .transition_index(air_layers, water_layers, direction)?,
        )
    }

    /// Every entry with its raw value, in table order.
    pub fn entries(&self) -> impl Iterator<Item = (Entry, f32)> + '_ {
        (0..self.layout.entry_count())
            .filter_map(move |i| Some((self.layout.entry(i)?, self.raw(i)?)))
    }
}

/// Writes a table with `header` and `entries` (in [`Layout::entry`] order) into `out`;
/// returns the bytes written ([`Layout::byte_len`]).
pub fn encode(header: &TableHeader, entries: &[f32], out: &mut [u8]) -> Result<usize, FormatError> {
    let layout = Layout::new(header.extent).ok_or(FormatError::BadExtent {
        found: header.extent,
    })?;
    if entries.len() != layout.entry_count() {
        return Err(FormatError::EntryCount {
            expected: layout.entry_count(),
            found: entries.len(),
        });
    }
    let len = layout.byte_len();
    let given = out.len();
    let out = out.get_mut(..len).ok_or(FormatError::Length {
        expected: len,
        found: given,
    })?;
    let too_small = FormatError::Length {
        expected: len,
        found: len,
    };
    let (body, checksum) = out
        .split_at_mut_checked(len - CHECKSUM_LEN)
        .ok_or(too_small)?;
    let (head, values) = body.split_at_mut_checked(HEADER_LEN).ok_or(too_small)?;
    let count = layout.entry_count() as u32;
    let fields: [&[u8]; 6] = [
        &MAGIC,
        &FORMAT_VERSION.to_le_bytes(),
        &header.extent.to_le_bytes(),
        &header.voxel_size_m.to_bits().to_le_bytes(),
        &header.parameter_hash.to_le_bytes(),
        &count.to_le_bytes(),
    ];
    for (slot, byte) in head.iter_mut().zip(fields.iter().flat_map(|f| f.iter())) {
        *slot = *byte;
    }
    for (chunk, e) in values.chunks_exact_mut(ENTRY_LEN).zip(entries) {
        chunk.copy_from_slice(&e.to_bits().to_le_bytes());
    }
    let sum = fnv1a32(body);
    for (slot, byte) in checksum.iter_mut().zip(sum.to_le_bytes()) {
        *slot = byte;
    }
    Ok(len)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec;
    use std::vec::Vec;

    fn header(extent: u16) -> TableHeader {
        TableHeader {
            extent,
            voxel_size_m: 1.0,
            parameter_hash: 0x0123_4567_89ab_cdef,
        }
    }

    /// A table whose entry `i` holds `i` (NaN for every seventh), encoded.
    fn sample(extent: u16) -> (Vec<f32>, Vec<u8>) {
        let layout = Layout::new(extent).unwrap();
        let entries: Vec<f32> = (0..layout.entry_count())
            .map(|i| if i % 7 == 3 { f32::NAN } else { i as f32 })
            .collect();
        let mut bytes = vec![0u8; layout.byte_len()];
        assert_eq!(
            encode(&header(extent), &entries, &mut bytes),
            Ok(layout.byte_len())
        );
        (entries, bytes)
    }

    #[test]
    fn fnv_matches_published_vectors() {
        // Test vectors of the FNV reference (Fowler, Noll, Vo).
        assert_eq!(fnv1a32(b""), 0x811c_9dc5);
        assert_eq!(fnv1a32(b"a"), 0xe40c_292c);
        assert_eq!(fnv1a32(b"foobar"), 0xbf9c_f968);
        assert_eq!(fnv1a32_extend(fnv1a32(b"foo"), b"bar"), 0xbf9c_f968);
        let mut h = ParameterHasher::new();
        h.write_bytes(b"foobar");
        assert_eq!(h.finish(), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn counts_follow_the_extent() {
        let l = Layout::new(PAPER_EXTENT).unwrap();
        assert_eq!(l.stop_stop_per_medium(), 17 * 17 * 17);
        assert_eq!(l.transitions_per_direction(), 28);
        assert_eq!(l.byte_len(), 28 + 4 * (2 * 4913 + 56) + 4);
        assert!(Layout::new(0).is_none());
        assert!(Layout::new(MAX_EXTENT + 1).is_none());
    }

    #[test]
    fn every_index_maps_to_an_entry_and_back() {
        for extent in [1, 2, 5, PAPER_EXTENT] {
            let l = Layout::new(extent).unwrap();
            let mut transitions = 0;
            for i in 0..l.entry_count() {
                let e = l.entry(i).unwrap();
                assert_eq!(l.index_of(e), Some(i), "{e:?}");
                if let Entry::Transition {
                    air_layers,
                    water_layers,
                    ..
                } = e
                {
                    transitions += 1;
                    assert!(air_layers >= 1 && water_layers >= 1);
                    assert!(air_layers + water_layers <= i32::from(extent));
                }
            }
            assert_eq!(transitions, 2 * l.transitions_per_direction());
            assert!(l.entry(l.entry_count()).is_none());
        }
    }

    #[test]
    fn lookups_beyond_the_extent_are_none() {
        let l = Layout::new(3).unwrap();
        assert!(l.stop_stop_index([4, 0, 0], Medium::Air).is_none());
        assert!(l.stop_stop_index([0, -4, 0], Medium::Water).is_none());
        assert!(l.stop_stop_index([i32::MIN, 0, 0], Medium::Air).is_none());
        assert!(l.transition_index(0, 1, Crossing::Down).is_none());
        assert!(l.transition_index(1, 0, Crossing::Up).is_none());
        assert!(l.transition_index(2, 2, Crossing::Up).is_none());
        assert!(
            l.transition_index(i32::MAX, i32::MAX, Crossing::Up)
                .is_none()
        );
        assert!(l.transition_index(1, 2, Crossing::Up).is_some());
    }

    #[test]
    fn round_trip_keeps_every_value_and_the_header() {
        let (entries, bytes) = sample(3);
        let view = TableView::parse(&bytes).unwrap();
        assert_eq!(view.header(), header(3));
        for (i, want) in entries.iter().enumerate() {
            let got = view.raw(i).unwrap();
            assert_eq!(got.to_bits(), want.to_bits());
            assert_eq!(view.energy(i), (!want.is_nan()).then_some(*want));
        }
        assert_eq!(view.entries().count(), entries.len());
        let corner = view
            .layout()
            .stop_stop_index([3, 3, 3], Medium::Water)
            .unwrap();
        assert_eq!(
            view.stop_stop([3, 3, 3], Medium::Water),
            view.energy(corner)
        );
        assert_eq!(view.stop_stop([4, 3, 3], Medium::Water), None);
        let t = view.layout().transition_index(1, 2, Crossing::Up).unwrap();
        assert_eq!(view.transition(1, 2, Crossing::Up), view.energy(t));
    }

    #[test]
    fn corruption_is_rejected_with_the_cause() {
        let (_, good) = sample(2);
        let mut bad = good.clone();
        bad[0] ^= 1;
        assert_eq!(TableView::parse(&bad).unwrap_err(), FormatError::BadMagic);

        let mut bad = good.clone();
        bad[8] = 9;
        assert_eq!(
            TableView::parse(&bad).unwrap_err(),
            FormatError::UnsupportedVersion { found: 9 }
        );

        let mut bad = good.clone();
        bad[10] = 0;
        assert_eq!(
            TableView::parse(&bad).unwrap_err(),
            FormatError::BadExtent { found: 0 }
        );

        let truncated = &good[..good.len() - 1];
        assert!(matches!(
            TableView::parse(truncated).unwrap_err(),
            FormatError::Length { .. }
        ));
        assert!(matches!(
            TableView::parse(&good[..10]).unwrap_err(),
            FormatError::TooShort { len: 10 }
        ));
        assert!(matches!(
            TableView::parse(&[]).unwrap_err(),
            FormatError::TooShort { len: 0 }
        ));

        let mut bad = good.clone();
        bad[HEADER_LEN + 5] ^= 0x40;
        assert!(matches!(
            TableView::parse(&bad).unwrap_err(),
            FormatError::Checksum { .. }
        ));

        let mut bad = good.clone();
        bad[24] = bad[24].wrapping_add(1);
        assert!(matches!(
            TableView::parse(&bad).unwrap_err(),
            FormatError::EntryCount { .. }
        ));
    }

    #[test]
    fn every_single_bit_flip_is_caught() {
        let (_, good) = sample(1);
        for byte in 0..good.len() {
            for bit in 0..8 {
                let mut bad = good.clone();
                bad[byte] ^= 1 << bit;
                assert!(TableView::parse(&bad).is_err(), "byte {byte} bit {bit}");
            }
        }
    }

    #[test]
    fn encode_rejects_wrong_sizes() {
        let l = Layout::new(1).unwrap();
        let mut out = vec![0u8; l.byte_len()];
        assert!(matches!(
            encode(&header(1), &[0.0; 3], &mut out),
            Err(FormatError::EntryCount { .. })
        ));
        let entries = vec![0.0; l.entry_count()];
        let mut short = vec![0u8; l.byte_len() - 1];
        assert!(matches!(
            encode(&header(1), &entries, &mut short),
            Err(FormatError::Length { .. })
        ));
        assert!(matches!(
            encode(&header(0), &entries, &mut out),
            Err(FormatError::BadExtent { found: 0 })
        ));
    }

    #[test]
    fn entry_lengths() {
        let e = Entry::StopStop {
            medium: Medium::Air,
            displacement: [2, -3, 6],
        };
        assert_eq!(e.length_voxels(), 7.0);
        let t = Entry::Transition {
            air_layers: 1,
            water_layers: 1,
            direction: Crossing::Down,
        };
        assert_eq!(t.length_voxels(), 1.0);
    }
}
