//! The stop-stop energy table as the planner's edge cost (paper Sections II-E and III-B).
//!
//! The table's bytes (format: [`shared::energy_table`]) stay where they are, in flash for the
//! embedded table; entries are decoded on demand. Parsing validates the bytes once and
//! computes the least and greatest energy per metre over every finite entry: the D* Lite
//! heuristic and `C_large` of the cost modification.

use shared::Medium;
use shared::energy_table::{Crossing, Entry, FormatError, TableView};

use crate::planning::graph::EdgeCostModel;
use crate::planning::voxel::{VOXEL_SIZE_M, Voxel, WaterLevel};

/// Why a table cannot price the planner's edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EnergyTableError {
    /// The bytes are not a valid table.
    Format(FormatError),
    /// The table was built for another voxel size than [`VOXEL_SIZE_M`].
    VoxelSize {
        /// Voxel size in the table, m.
        table_m: f32,
    },
    /// An entry is negative or infinite (energies are finite and positive, or NaN).
    InvalidEntry {
        /// Index of the entry.
        index: usize,
    },
    /// No edge of non-zero length has a finite energy.
    NoFiniteEntry,
}

impl From<FormatError> for EnergyTableError {
    fn from(e: FormatError) -> Self {
        EnergyTableError::Format(e)
    }
}

impl core::fmt::Display for EnergyTableError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EnergyTableError::Format(e) => write!(f, "{e}"),
            EnergyTableError::VoxelSize { table_m } => write!(
                f,
                "energy table voxel size {table_m} m, the planner uses {VOXEL_SIZE_M} m"
            ),
            EnergyTableError::InvalidEntry { index } => {
                write!(f, "energy table entry {index} is negative or infinite")
            }
            EnergyTableError::NoFiniteEntry => write!(f, "energy table has no finite entry"),
        }
    }
}

/// The table checked in at `firmware/data/energy-table.bin`, built by
/// `cargo run --release -p tools -- energy-table`.
pub static EMBEDDED_TABLE: &[u8] = include_bytes!("../../../data/energy-table.bin");

/// The stop-stop energy table over borrowed bytes: the planner's [`EdgeCostModel`].
#[derive(Debug, Clone, Copy)]
pub struct EnergyTable<'a> {
    view: TableView<'a>,
    least_energy_per_metre: f32,
    greatest_energy_per_metre: f32,
}

impl<'a> EnergyTable<'a> {
    /// Validates `bytes` and scans the entries once for the energy-per-metre bounds.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, EnergyTableError> {
        let view = TableView::parse(bytes)?;
        let table_m = view.header().voxel_size_m;
        if table_m != VOXEL_SIZE_M {
            return Err(EnergyTableError::VoxelSize { table_m });
        }
        let mut bounds: Option<(f32, f32)> = None;
        for (index, (entry, energy)) in view.entries().enumerate() {
            if energy.is_nan() {
                continue;
            }
            if energy < 0.0 || energy.is_infinite() {
                return Err(EnergyTableError::InvalidEntry { index });
            }
            let length_m = entry.length_voxels() as f32 * table_m;
            if length_m <= 0.0 {
                continue;
            }
            let per_metre = energy / length_m;
            bounds = Some(match bounds {
                None => (per_metre, per_metre),
                Some((lo, hi)) => (lo.min(per_metre), hi.max(per_metre)),
            });
        }
        let (least, greatest) = bounds.ok_or(EnergyTableError::NoFiniteEntry)?;
        Ok(Self {
            view,
            least_energy_per_metre: least,
            greatest_energy_per_metre: greatest,
        })
    }

    /// The table embedded in the firmware image ([`EMBEDDED_TABLE`]).
    pub fn embedded() -> Result<EnergyTable<'static>, EnergyTableError> {
        EnergyTable::parse(EMBEDDED_TABLE)
    }

    /// The validated bytes.
    pub fn view(&self) -> &TableView<'a> {
        &self.view
    }

    /// Largest displacement per axis the table prices, voxels.
    pub fn extent(&self) -> i32 {
        self.view.layout().extent()
    }

    /// The parameter hash the table was built with.
    pub fn parameter_hash(&self) -> u64 {
        self.view.header().parameter_hash
    }

    /// True when the table was flown with the flight parameters whose hash is
    /// `parameter_hash` (not stale). The caller computes it from its flight stack
    /// (`crate::flight::flight_parameter_hash`).
    pub fn is_built_for(&self, parameter_hash: u64) -> bool {
        self.parameter_hash() == parameter_hash
    }

    /// The transition entry of the vertical edge `from -> to` across the surface at `level`.
    fn transition_entry(from: Voxel, to: Voxel, level: WaterLevel) -> Option<Entry> {
        if from.i != to.i || from.j != to.j {
            return None;
        }
        let last_air = level.last_air_layer();
        let layers = |air: Voxel, water: Voxel| -> Option<(i32, i32)> {
            let a = last_air.checked_sub(air.k)?.checked_add(1)?;
            let w = water.k.checked_sub(last_air)?;
            Some((a, w))
        };
        let (air_layers, water_layers, direction) =
            match (level.medium_of(from), level.medium_of(to)) {
                (Medium::Air, Medium::Water) => {
                    let (a, w) = layers(from, to)?;
                    (a, w, Crossing::Down)
                }
                (Medium::Water, Medium::Air) => {
                    let (a, w) = layers(to, from)?;
                    (a, w, Crossing::Up)
                }
                _ => return None,
            };
        Some(Entry::Transition {
            air_layers,
            water_layers,
            direction,
        })
    }
}

impl EdgeCostModel for EnergyTable<'_> {
    fn stop_stop_energy(&self, displacement: [i32; 3], medium: Medium) -> Option<f32> {
        self.view.stop_stop(displacement, medium)
    }

    fn transition_energy(&self, from: Voxel, to: Voxel, level: WaterLevel) -> Option<f32> {
        let entry = Self::transition_entry(from, to, level)?;
        self.view.energy(self.view.layout().index_of(entry)?)
    }

    fn least_energy_per_metre(&self) -> f32 {
        self.least_energy_per_metre
    }

    fn greatest_energy_per_metre(&self) -> f32 {
        self.greatest_energy_per_metre
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use shared::energy_table::{Layout, TableHeader, encode};
    use std::vec;
    use std::vec::Vec;

    /// The parameter hash the synthetic test tables carry.
    const TEST_PARAMETER_HASH: u64 = 0x0123_4567_89ab_cdef;

    /// Energy of the synthetic test table: 100 J + 50 J/m in air, 20 J + 10 J/m in water,
    /// 200 J + 30 J/m across the surface down, 300 J + 30 J/m up; NaN for entries `unsettled`.
    fn synthetic_energy(entry: Entry) -> f32 {
        let length = entry.length_voxels() as f32;
        match entry {
            Entry::StopStop { displacement, .. } if displacement == [0; 3] => 0.0,
            Entry::StopStop {
                medium: Medium::Air,
                ..
            } => 100.0 + 50.0 * length,
            Entry::StopStop { .. } => 20.0 + 10.0 * length,
            Entry::Transition {
                direction: Crossing::Down,
                ..
            } => 200.0 + 30.0 * length,
            Entry::Transition { .. } => 300.0 + 30.0 * length,
        }
    }

    fn table_bytes(extent: u16, voxel_size_m: f32, value: impl Fn(Entry) -> f32) -> Vec<u8> {
        let layout = Layout::new(extent).unwrap();
        let entries: Vec<f32> = (0..layout.entry_count())
            .map(|i| value(layout.entry(i).unwrap()))
            .collect();
        let mut bytes = vec![0u8; layout.byte_len()];
        let header = TableHeader {
            extent,
            voxel_size_m,
            parameter_hash: TEST_PARAMETER_HASH,
        };
        encode(&header, &entries, &mut bytes).unwrap();
        bytes
    }

    #[test]
    fn stop_stop_lookups_at_the_corners_and_outside() {
        let bytes = table_bytes(4, 1.0, synthetic_energy);
        let t = EnergyTable::parse(&bytes).unwrap();
        assert_eq!(t.extent(), 4);
        assert_eq!(t.stop_stop_energy([0, 0, 0], Medium::Air), Some(0.0));
        let corner_m = libm::sqrtf(48.0);
        for corner in [[4, 4, 4], [-4, -4, -4], [4, -4, 4], [-4, 4, -4]] {
            let air = t.stop_stop_energy(corner, Medium::Air).unwrap();
            let water = t.stop_stop_energy(corner, Medium::Water).unwrap();
            assert!((air - (100.0 + 50.0 * corner_m)).abs() < 1e-3, "{air}");
            assert!((water - (20.0 + 10.0 * corner_m)).abs() < 1e-3, "{water}");
        }
        for outside in [
            [5, 0, 0],
            [0, -5, 0],
            [0, 0, 5],
            [i32::MAX, 0, 0],
            [0, i32::MIN, 0],
        ] {
            assert_eq!(t.stop_stop_energy(outside, Medium::Air), None);
            assert_eq!(t.stop_stop_energy(outside, Medium::Water), None);
        }
    }

    #[test]
    fn transitions_are_indexed_by_layers_from_the_surface() {
        let bytes = table_bytes(4, 1.0, synthetic_energy);
        let t = EnergyTable::parse(&bytes).unwrap();
        // Surface between layers 2 (air) and 3 (water).
        let level = WaterLevel::below_layer(2);
        let air = Voxel::new(1, 1, 2);
        let water = Voxel::new(1, 1, 3);
        assert_eq!(t.transition_energy(air, water, level), Some(200.0 + 30.0));
        assert_eq!(t.transition_energy(water, air, level), Some(300.0 + 30.0));
        // Two air layers and two water layers: 3 m.
        let (high, deep) = (Voxel::new(1, 1, 1), Voxel::new(1, 1, 4));
        assert_eq!(t.transition_energy(high, deep, level), Some(200.0 + 90.0));
        assert_eq!(t.transition_energy(deep, high, level), Some(300.0 + 90.0));
        // Beyond reach: a + w > E.
        assert_eq!(t.transition_energy(Voxel::new(1, 1, 0), deep, level), None);
        // Not vertical, or not across the surface.
        assert_eq!(t.transition_energy(Voxel::new(0, 1, 2), water, level), None);
        assert_eq!(t.transition_energy(Voxel::new(1, 1, 1), air, level), None);
        assert_eq!(t.transition_energy(water, deep, level), None);
        // Extreme coordinates never overflow.
        let far = Voxel::new(1, 1, i32::MIN);
        assert_eq!(
            t.transition_energy(far, Voxel::new(1, 1, i32::MAX), level),
            None
        );
    }

    #[test]
    fn energy_per_metre_bounds_cover_every_finite_entry() {
        let bytes = table_bytes(3, 1.0, |e| {
            if matches!(
                e,
                Entry::StopStop {
                    displacement: [3, 0, 0],
                    medium: Medium::Air
                }
            ) {
                f32::NAN
            } else {
                synthetic_energy(e)
            }
        });
        let t = EnergyTable::parse(&bytes).unwrap();
        assert_eq!(t.stop_stop_energy([3, 0, 0], Medium::Air), None);
        // Oracle: brute force over every stored finite entry of non-zero length.
        let layout = t.view().layout();
        let mut lo = f32::INFINITY;
        let mut hi = 0.0f32;
        for i in 0..layout.entry_count() {
            let entry = layout.entry(i).unwrap();
            if let Some(e) = t.view().energy(i).filter(|_| entry.length_voxels() > 0.0) {
                let per_metre = e / entry.length_voxels() as f32;
                lo = lo.min(per_metre);
                hi = hi.max(per_metre);
            }
        }
        assert_eq!(t.least_energy_per_metre(), lo);
        assert_eq!(t.greatest_energy_per_metre(), hi);
        // Least: the longest water move (10 + 20 / sqrt 27); greatest: 1 m up (330).
        assert!(
            (lo - (10.0 + 20.0 / libm::sqrtf(27.0))).abs() < 1e-4,
            "{lo}"
        );
        assert_eq!(hi, 330.0);
    }

    #[test]
    fn tables_that_cannot_price_edges_are_rejected() {
        let other_voxel = table_bytes(1, 0.5, synthetic_energy);
        assert_eq!(
            EnergyTable::parse(&other_voxel).unwrap_err(),
            EnergyTableError::VoxelSize { table_m: 0.5 }
        );
        let all_nan = table_bytes(1, 1.0, |_| f32::NAN);
        assert_eq!(
            EnergyTable::parse(&all_nan).unwrap_err(),
            EnergyTableError::NoFiniteEntry
        );
        let negative = table_bytes(1, 1.0, |e| -synthetic_energy(e) - 1.0);
        assert_eq!(
            EnergyTable::parse(&negative).unwrap_err(),
            EnergyTableError::InvalidEntry { index: 0 }
        );
        let mut corrupt = table_bytes(1, 1.0, synthetic_energy);
        corrupt[40] ^= 4;
        assert!(matches!(
            EnergyTable::parse(&corrupt).unwrap_err(),
            EnergyTableError::Format(FormatError::Checksum { .. })
        ));
    }

    #[test]
    fn embedded_table_parses_and_spans_the_paper_cube() {
        let t = EnergyTable::embedded().unwrap();
        assert_eq!(t.extent(), i32::from(shared::energy_table::PAPER_EXTENT));
        assert!(t.least_energy_per_metre() > 0.0);
        assert!(t.greatest_energy_per_metre() >= t.least_energy_per_metre());
        assert_eq!(t.stop_stop_energy([0, 0, 0], Medium::Water), Some(0.0));
    }

    #[test]
    fn a_table_is_built_for_the_hash_in_its_header() {
        let bytes = table_bytes(1, 1.0, synthetic_energy);
        let t = EnergyTable::parse(&bytes).unwrap();
        assert_eq!(t.parameter_hash(), TEST_PARAMETER_HASH);
        assert!(t.is_built_for(TEST_PARAMETER_HASH));
        assert!(!t.is_built_for(TEST_PARAMETER_HASH ^ 1));
    }
}
