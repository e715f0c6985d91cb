//! The dynamic edge cost (beyond the paper): edge energies that know the vehicle's speed at
//! each end of an edge.
//!
//! The vehicle flies the receding 3-node trajectory (paper Section III-D): it passes
//! intermediate nodes at speed and stops only at the start, at the goal and at both ends of
//! a surface transition. The stop-stop table (paper Section II-E) prices every edge from rest
//! to rest, which over-predicts a smooth flight. Three more tables, in the format of
//! [`shared::energy_table`] (transition entries NaN: transitions are always flown from rest to
//! rest), price an edge flown from rest to passing, passing to passing and passing to rest.
//! They are built by `cargo run --release -p tools -- energy-table --dynamic`, which flies
//! each displacement `d` as the straight chain `0 -> d -> 2d -> 3d` with the firmware's
//! receding trajectory in the simulator and meters each edge between the node passages; the
//! last edge ends when the vehicle is at rest at the goal, the way a mission ends. A
//! displacement beyond their extent, or an entry that did not settle, falls back to stop-stop.
//!
//! A cave mission flies its pass-through edges slower than the straight chain: its path turns
//! at the nodes (the trajectory's acceleration limit slows the whole 3-node leg down) and the
//! next leg starts only when the mission logic has re-planned at the planning rate. The model
//! multiplies the pass-through entries by a per-medium factor fitted on flown missions
//! ([`mission_factor`]).

use shared::Medium;

use super::table::{EnergyTable, EnergyTableError};
use crate::planning::graph::{EdgeCostModel, EdgeEnds, EndState, stop_stop_edge_energy};
use crate::planning::voxel::{Voxel, WaterLevel};

/// Extent of the embedded pass-through tables, voxels: the default connection radius
/// `r_MaxEdge` of 4 m, beyond which no edge of a default roadmap reaches.
pub const DYNAMIC_EXTENT: u16 = 4;

/// The pass-through tables checked in at `firmware/data/`, built by
/// `cargo run --release -p tools -- energy-table --dynamic`.
pub static EMBEDDED_REST_PASS: &[u8] = include_bytes!("../../../data/energy-table-rest-pass.bin");
/// See [`EMBEDDED_REST_PASS`].
pub static EMBEDDED_PASS_PASS: &[u8] = include_bytes!("../../../data/energy-table-pass-pass.bin");
/// See [`EMBEDDED_REST_PASS`].
pub static EMBEDDED_PASS_REST: &[u8] = include_bytes!("../../../data/energy-table-pass-rest.bin");

/// The end states each pass-through table prices, in the order of
/// [`PassThroughTables::parse`].
pub const PASS_THROUGH_ENDS: [EdgeEnds; 3] = [
    EdgeEnds {
        entry: EndState::Rest,
        exit: EndState::Pass,
    },
    EdgeEnds {
        entry: EndState::Pass,
        exit: EndState::Pass,
    },
    EdgeEnds {
        entry: EndState::Pass,
        exit: EndState::Rest,
    },
];

/// Ratio of the executed energy to the dynamic prediction of unscaled pass-through entries,
/// fitted on flown missions of caves outside the campaign's default seeds 1-200. First on the
/// hybrid missions of caves 1001-1004 (both problems, factors 1): sum of executed over sum of
/// predicted energy 1.166 on air problems, 1.152 on water problems. Then checked on the solved
/// runs of `tools campaign --first-seed 1001 --caves 16 --edge-cost dynamic` with 1.17 and
/// 1.15: median executed / dynamic 1.00 on air problems (9 runs), 0.90 on water problems
/// (7 runs; the solved water paths are short and straight, where water edges cost only a few
/// per cent more than the straight chain), so water became 1.15 x 0.905.
pub fn mission_factor(medium: Medium) -> f32 {
    match medium {
        Medium::Air => 1.17,
        Medium::Water => 1.04,
    }
}

/// Largest [`mission_factor`].
const GREATEST_MISSION_FACTOR: f32 = 1.17;

/// Which edge cost the planner uses (`--edge-cost stop-stop|dynamic`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum EdgeCost {
    /// Every edge from rest to rest (the paper's).
    #[default]
    StopStop,
    /// Intermediate nodes passed at speed: pass-through edges inside a medium, transitions
    /// from rest to rest.
    Dynamic,
}

impl EdgeCost {
    /// Both, in command-line order.
    pub const ALL: [EdgeCost; 2] = [EdgeCost::StopStop, EdgeCost::Dynamic];

    /// Name on the command line and in the database.
    pub fn name(self) -> &'static str {
        match self {
            EdgeCost::StopStop => "stop-stop",
            EdgeCost::Dynamic => "dynamic",
        }
    }

    /// Parses [`EdgeCost::name`].
    pub fn from_name(name: &str) -> Option<EdgeCost> {
        EdgeCost::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// A pass-through table that cannot be used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassThroughError {
    /// The end states of the table.
    pub ends: EdgeEnds,
    /// What is wrong with it.
    pub error: EnergyTableError,
}

impl core::fmt::Display for PassThroughError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} table: {}",
            ends_name(self.ends).unwrap_or("stop-stop"),
            self.error
        )
    }
}

/// File-name stem of the table of `ends` (`rest-pass`, `pass-pass`, `pass-rest`).
pub fn ends_name(ends: EdgeEnds) -> Option<&'static str> {
    match (ends.entry, ends.exit) {
        (EndState::Rest, EndState::Pass) => Some("rest-pass"),
        (EndState::Pass, EndState::Pass) => Some("pass-pass"),
        (EndState::Pass, EndState::Rest) => Some("pass-rest"),
        (EndState::Rest, EndState::Rest) => None,
    }
}

/// The three pass-through tables over borrowed bytes.
#[derive(Debug, Clone, Copy)]
pub struct PassThroughTables<'a> {
    tables: [EnergyTable<'a>; 3],
}

impl<'a> PassThroughTables<'a> {
    /// Validates the tables of [`PASS_THROUGH_ENDS`], in that order.
    pub fn parse(bytes: [&'a [u8]; 3]) -> Result<Self, PassThroughError> {
        let [rest_pass, pass_pass, pass_rest] = bytes;
        let [e0, e1, e2] = PASS_THROUGH_ENDS;
        let parse = |b: &'a [u8], ends: EdgeEnds| {
            EnergyTable::parse(b).map_err(|error| PassThroughError { ends, error })
        };
        Ok(Self {
            tables: [
                parse(rest_pass, e0)?,
                parse(pass_pass, e1)?,
                parse(pass_rest, e2)?,
            ],
        })
    }

    /// The tables embedded in the firmware image.
    pub fn embedded() -> Result<PassThroughTables<'static>, PassThroughError> {
        PassThroughTables::parse([EMBEDDED_REST_PASS, EMBEDDED_PASS_PASS, EMBEDDED_PASS_REST])
    }

    /// The table of `ends`; `None` for rest to rest (the stop-stop table's).
    pub fn table(&self, ends: EdgeEnds) -> Option<&EnergyTable<'a>> {
        let [rest_pass, pass_pass, pass_rest] = &self.tables;
        match (ends.entry, ends.exit) {
            (EndState::Rest, EndState::Pass) => Some(rest_pass),
            (EndState::Pass, EndState::Pass) => Some(pass_pass),
            (EndState::Pass, EndState::Rest) => Some(pass_rest),
            (EndState::Rest, EndState::Rest) => None,
        }
    }

    /// Energy, J, of the edge by `displacement` inside `medium` flown with `ends`; `None`
    /// for rest to rest, beyond the tables' extent or when the entry did not settle.
    pub fn energy(&self, displacement: [i32; 3], medium: Medium, ends: EdgeEnds) -> Option<f32> {
        self.table(ends)?.stop_stop_energy(displacement, medium)
    }

    /// True when all three tables were flown with the flight parameters whose hash is
    /// `parameter_hash` ([`EnergyTable::is_built_for`]).
    pub fn is_built_for(&self, parameter_hash: u64) -> bool {
        self.tables.iter().all(|t| t.is_built_for(parameter_hash))
    }

    /// Bytes of the three tables (what they take in flash).
    pub fn byte_len(&self) -> usize {
        self.tables
            .iter()
            .map(|t| t.view().layout().byte_len())
            .sum()
    }
}

/// The edge-energy model of a mission: the stop-stop table, the pass-through tables and the
/// cost the planner uses. Both predictions of a flown path come from it whatever the
/// planner uses.
#[derive(Debug, Clone, Copy)]
pub struct EdgeEnergy<'a> {
    stop_stop: EnergyTable<'a>,
    pass_through: PassThroughTables<'a>,
    cost: EdgeCost,
    least_energy_per_metre: f32,
    greatest_energy_per_metre: f32,
}

impl<'a> EdgeEnergy<'a> {
    /// The model over the given tables; the planner prices with `cost`.
    pub fn new(
        stop_stop: EnergyTable<'a>,
        pass_through: PassThroughTables<'a>,
        cost: EdgeCost,
    ) -> Self {
        let (mut least, mut greatest) = (
            stop_stop.least_energy_per_metre(),
            stop_stop.greatest_energy_per_metre(),
        );
        if cost == EdgeCost::Dynamic {
            // Dynamic planning costs are pass-through entries or stop-stop ones (transitions,
            // fallbacks): the bounds of the union.
            // The factors are above 1: the unscaled least stays a lower bound.
            if let Some(t) = pass_through.table(PASS_THROUGH_ENDS[1]) {
                least = least.min(t.least_energy_per_metre());
                greatest = greatest.max(GREATEST_MISSION_FACTOR * t.greatest_energy_per_metre());
            }
        }
        Self {
            stop_stop,
            pass_through,
            cost,
            least_energy_per_metre: least,
            greatest_energy_per_metre: greatest,
        }
    }

    /// The embedded tables, the planner pricing with `cost`.
    pub fn embedded(cost: EdgeCost) -> Result<EdgeEnergy<'static>, PassThroughError> {
        let stop_stop = EnergyTable::embedded().map_err(|error| PassThroughError {
            ends: EdgeEnds::STOP_STOP,
            error,
        })?;
        Ok(EdgeEnergy::new(
            stop_stop,
            PassThroughTables::embedded()?,
            cost,
        ))
    }

    /// The cost the planner uses.
    pub fn cost(&self) -> EdgeCost {
        self.cost
    }

    /// The stop-stop table.
    pub fn stop_stop(&self) -> &EnergyTable<'a> {
        &self.stop_stop
    }

    /// The pass-through tables.
    pub fn pass_through(&self) -> &PassThroughTables<'a> {
        &self.pass_through
    }
}

impl EdgeCostModel for EdgeEnergy<'_> {
    fn stop_stop_energy(&self, displacement: [i32; 3], medium: Medium) -> Option<f32> {
        self.stop_stop.stop_stop_energy(displacement, medium)
    }

    fn transition_energy(&self, from: Voxel, to: Voxel, level: WaterLevel) -> Option<f32> {
        self.stop_stop.transition_energy(from, to, level)
    }

    fn least_energy_per_metre(&self) -> f32 {
        self.least_energy_per_metre
    }

    fn greatest_energy_per_metre(&self) -> f32 {
        self.greatest_energy_per_metre
    }

    /// Inside one medium the pass-through entry of `ends` times the medium's
    /// [`mission_factor`] (stop-stop when there is none); transitions are flown from rest to
    /// rest.
    fn flown_edge_energy(
        &self,
        from: Voxel,
        to: Voxel,
        level: WaterLevel,
        ends: EdgeEnds,
    ) -> Option<f32> {
        let medium = level.medium_of(from);
        let pass_through = if medium == level.medium_of(to) {
            self.pass_through
                .energy(from.displacement_to(to), medium, ends)
                .map(|e| e * mission_factor(medium))
        } else {
            None
        };
        pass_through.or_else(|| stop_stop_edge_energy(self, from, to, level))
    }

    /// Stop-stop, or with [`EdgeCost::Dynamic`] the edge passed through at both ends (an
    /// intermediate node of the smooth trajectory, the common case).
    fn planning_energy(&self, from: Voxel, to: Voxel, level: WaterLevel) -> Option<f32> {
        match self.cost {
            EdgeCost::StopStop => stop_stop_edge_energy(self, from, to, level),
            EdgeCost::Dynamic => self.flown_edge_energy(from, to, level, PASS_THROUGH_ENDS[1]),
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use shared::energy_table::{Entry, Layout, TableHeader, encode};
    use std::vec;
    use std::vec::Vec;

    fn table_bytes(extent: u16, value: impl Fn(Entry) -> f32) -> Vec<u8> {
        let layout = Layout::new(extent).unwrap();
        let entries: Vec<f32> = (0..layout.entry_count())
            .map(|i| value(layout.entry(i).unwrap()))
            .collect();
        let mut bytes = vec![0u8; layout.byte_len()];
        let header = TableHeader {
            extent,
            voxel_size_m: 1.0,
            parameter_hash: 0x0123_4567_89ab_cdef,
        };
        encode(&header, &entries, &mut bytes).unwrap();
        bytes
    }

    /// Synthetic energies: `base + 10 J/m`, the base 100 J stop-stop, 60 J entering or
    /// leaving at rest, 20 J passing through; transitions 500 J (stop-stop only).
    fn synthetic(base: f32) -> impl Fn(Entry) -> f32 {
        move |e: Entry| match e {
            Entry::StopStop { displacement, .. } if displacement == [0; 3] => 0.0,
            Entry::StopStop { .. } => base + 10.0 * e.length_voxels() as f32,
            Entry::Transition { .. } if base == 100.0 => 500.0,
            Entry::Transition { .. } => f32::NAN,
        }
    }

    struct Bytes {
        stop_stop: Vec<u8>,
        pass: [Vec<u8>; 3],
    }

    fn bytes() -> Bytes {
        Bytes {
            stop_stop: table_bytes(3, synthetic(100.0)),
            pass: [
                table_bytes(2, synthetic(60.0)),
                table_bytes(2, synthetic(20.0)),
                table_bytes(2, synthetic(60.0)),
            ],
        }
    }

    fn model(b: &Bytes, cost: EdgeCost) -> EdgeEnergy<'_> {
        let [rp, pp, pr] = &b.pass;
        EdgeEnergy::new(
            EnergyTable::parse(&b.stop_stop).unwrap(),
            PassThroughTables::parse([rp, pp, pr]).unwrap(),
            cost,
        )
    }

    const LEVEL: WaterLevel = WaterLevel::below_layer(2);
    const PASS_PASS: EdgeEnds = PASS_THROUGH_ENDS[1];

    #[test]
    fn flown_edges_are_priced_by_their_end_states() {
        let b = bytes();
        let m = model(&b, EdgeCost::StopStop);
        let (from, to) = (Voxel::new(0, 0, 0), Voxel::new(2, 0, 0));
        let flown = |ends| m.flown_edge_energy(from, to, LEVEL, ends).unwrap();
        let k = mission_factor(Medium::Air);
        assert_eq!(flown(EdgeEnds::STOP_STOP), 120.0);
        assert_eq!(flown(PASS_THROUGH_ENDS[0]), 80.0 * k);
        assert_eq!(flown(PASS_PASS), 40.0 * k);
        assert_eq!(flown(PASS_THROUGH_ENDS[2]), 80.0 * k);
        let (wet, wetter) = (Voxel::new(0, 0, 3), Voxel::new(0, 1, 4));
        let water = m.flown_edge_energy(wet, wetter, LEVEL, PASS_PASS).unwrap();
        let expected = (20.0 + 10.0 * libm::sqrtf(2.0)) * mission_factor(Medium::Water);
        assert!((water - expected).abs() < 1e-3, "{water} {expected}");
        // Beyond the pass-through extent (2): stop-stop.
        let far = Voxel::new(3, 0, 0);
        assert_eq!(
            m.flown_edge_energy(from, far, LEVEL, PASS_PASS),
            Some(130.0)
        );
        // A transition is flown from rest to rest whatever the ends say.
        let (air, water) = (Voxel::new(0, 0, 2), Voxel::new(0, 0, 3));
        assert_eq!(
            m.flown_edge_energy(air, water, LEVEL, PASS_PASS),
            Some(500.0)
        );
    }

    #[test]
    fn the_planner_sees_the_selected_cost() {
        let b = bytes();
        let (from, to) = (Voxel::new(0, 0, 0), Voxel::new(0, 1, 0));
        let stop = model(&b, EdgeCost::StopStop);
        let dynamic = model(&b, EdgeCost::Dynamic);
        assert_eq!(stop.planning_energy(from, to, LEVEL), Some(110.0));
        assert_eq!(
            dynamic.planning_energy(from, to, LEVEL),
            Some(30.0 * mission_factor(Medium::Air))
        );
        // The stop-stop lookups stay stop-stop in both.
        for m in [stop, dynamic] {
            assert_eq!(m.stop_stop_energy([0, 1, 0], Medium::Air), Some(110.0));
        }
        // Heuristic bound: every planning cost at least the least energy per metre.
        for m in [stop, dynamic] {
            for d in [[1, 0, 0], [2, 2, 2], [3, 3, 2], [0, -1, 1]] {
                let to = Voxel::new(d[0], d[1], d[2]);
                let from = Voxel::new(0, 0, 0);
                let cost = m.planning_energy(from, to, LEVEL).unwrap();
                assert!(cost >= m.least_energy_per_metre() * from.distance_m(to));
                assert!(cost <= m.greatest_energy_per_metre() * from.distance_m(to));
            }
        }
        assert!(dynamic.least_energy_per_metre() < stop.least_energy_per_metre());
    }

    #[test]
    fn mission_factors_keep_the_bounds() {
        for medium in [Medium::Air, Medium::Water] {
            let k = mission_factor(medium);
            assert!((1.0..=GREATEST_MISSION_FACTOR).contains(&k), "{k}");
        }
    }

    #[test]
    fn edge_cost_names_round_trip() {
        for c in EdgeCost::ALL {
            assert_eq!(EdgeCost::from_name(c.name()), Some(c));
        }
        assert_eq!(EdgeCost::from_name("fast"), None);
        assert_eq!(EdgeCost::default(), EdgeCost::StopStop);
    }

    #[test]
    fn a_bad_pass_through_table_is_named() {
        let b = bytes();
        let [rp, _, pr] = &b.pass;
        let err = PassThroughTables::parse([rp, &b.pass[1][..10], pr]).unwrap_err();
        assert_eq!(err.ends, PASS_PASS);
        assert!(std::format!("{err}").starts_with("pass-pass table"));
    }

    fn embedded() -> EdgeEnergy<'static> {
        EdgeEnergy::embedded(EdgeCost::Dynamic).unwrap()
    }

    #[test]
    fn embedded_pass_through_tables_span_the_dynamic_extent() {
        let m = embedded();
        assert!(
            m.pass_through()
                .is_built_for(m.stop_stop().parameter_hash())
        );
        for ends in PASS_THROUGH_ENDS {
            let t = m.pass_through().table(ends).unwrap();
            assert_eq!(t.extent(), i32::from(DYNAMIC_EXTENT));
        }
    }

    #[test]
    fn embedded_pass_through_costs_less_than_stop_stop_and_keeps_mirror_symmetry() {
        let m = embedded();
        let e = i32::from(DYNAMIC_EXTENT);
        let mut checked = 0;
        for medium in [Medium::Air, Medium::Water] {
            for k in -e..=e {
                for j in -e..=e {
                    for i in -e..=e {
                        let d = [i, j, k];
                        if d == [0; 3] || i * i + j * j + k * k > e * e {
                            continue;
                        }
                        let stop = m.stop_stop_energy(d, medium).unwrap();
                        let pass = m.pass_through().energy(d, medium, PASS_PASS).unwrap();
                        assert!(pass > 0.0, "{medium:?} {d:?}: {pass}");
                        // In air the energy is mostly hover power times time, and passing
                        // through saves the acceleration and the settling. In water the drag
                        // grows with the speed: a long edge held at cruise speed costs more
                        // than the slower stop-stop maneuver; up to 3 m passing is cheaper.
                        if medium == Medium::Air || i * i + j * j + k * k <= 9 {
                            assert!(pass < stop, "{medium:?} {d:?}: {pass} {stop}");
                        }
                        // The vehicle and its controller are mirror-symmetric in x and in y
                        // (up to the rotors' spin), so an edge and its mirror image cost the
                        // same within a few per cent.
                        for mirror in [[-i, j, k], [i, -j, k]] {
                            let other = m.pass_through().energy(mirror, medium, PASS_PASS).unwrap();
                            assert!(
                                (other - pass).abs() <= 0.05 * pass,
                                "{medium:?} {d:?} {pass} vs {mirror:?} {other}"
                            );
                        }
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 400, "{checked}");
    }
}
