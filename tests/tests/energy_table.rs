//! Issue 3 item 5: the checked-in stop-stop energy table against the flight core that built it.

use firmware::flight::{FlightConfig, flight_parameter_hash};
use firmware::params::FlightParams;
use firmware::planning::energy::EnergyTable;
use firmware::planning::graph::EdgeCostModel;
use firmware::planning::voxel::{VOXEL_SIZE_M, Voxel, WaterLevel};
use shared::Medium;
use shared::energy_table::{Crossing, Entry, Layout};
use sitl::maneuver::table_entry_energy;

/// Relative tolerance of a re-flown entry: the maneuvers are deterministic.
const REFLY_TOLERANCE: f64 = 1e-3;

const REBUILD: &str = "rebuild it with `cargo run --release -p tools -- energy-table`";

fn table() -> EnergyTable<'static> {
    EnergyTable::embedded().unwrap_or_else(|e| panic!("embedded energy table: {e}; {REBUILD}"))
}

fn energy(t: &EnergyTable, d: [i32; 3], medium: Medium) -> f32 {
    t.stop_stop_energy(d, medium)
        .unwrap_or_else(|| panic!("{medium:?} {d:?} is unsettled or outside the table"))
}

#[test]
fn parameter_hash_matches_the_current_defaults() {
    let t = table();
    let current = flight_parameter_hash(&FlightParams::default(), &FlightConfig::default());
    assert_eq!(
        t.parameter_hash(),
        current,
        "firmware/data/energy-table.bin was built with other flight parameters or vehicle \
         constants (hash {:#018x}, current {current:#018x}): {REBUILD}",
        t.parameter_hash()
    );
}

/// A deterministic sample: 4 air, 4 water and 2 transition entries (one each way) picked by
/// a fixed linear congruential sequence, plus the far corner in both media.
fn sample(layout: Layout) -> Vec<Entry> {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = |n: usize| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 33) as usize % n
    };
    let per_medium = layout.stop_stop_per_medium();
    let per_direction = layout.transitions_per_direction();
    let mut indices = Vec::new();
    for block in 0..2 {
        for _ in 0..4 {
            indices.push(block * per_medium + next(per_medium));
        }
    }
    for block in 0..2 {
        indices.push(2 * per_medium + block * per_direction + next(per_direction));
    }
    let e = layout.extent();
    let mut entries: Vec<Entry> = indices
        .into_iter()
        .map(|i| layout.entry(i).expect("index in range"))
        .collect();
    for medium in Medium::ALL {
        entries.push(Entry::StopStop {
            medium,
            displacement: [e, e, e],
        });
    }
    entries
}

#[test]
fn re_flown_sample_matches_the_stored_entries() {
    let t = table();
    let layout = t.view().layout();
    let entries = sample(layout);
    assert!(
        entries.iter().any(|e| matches!(
            e,
            Entry::Transition {
                direction: Crossing::Down,
                ..
            }
        )) && entries.iter().any(|e| matches!(
            e,
            Entry::Transition {
                direction: Crossing::Up,
                ..
            }
        ))
    );
    for entry in entries {
        let index = layout.index_of(entry).expect("entry in the table");
        let stored = t.view().raw(index).expect("stored");
        let flown = table_entry_energy(entry, f64::from(VOXEL_SIZE_M)).expect("maneuver");
        if stored.is_nan() {
            assert!(
                flown.is_nan(),
                "{entry:?}: stored unsettled, flown {flown} J"
            );
            continue;
        }
        let relative = (f64::from(flown) - f64::from(stored)).abs() / f64::from(stored).max(1e-9);
        assert!(
            relative <= REFLY_TOLERANCE,
            "{entry:?}: stored {stored} J, flown {flown} J ({:.3} %); {REBUILD}",
            100.0 * relative
        );
    }
}

#[test]
fn mirror_moves_cost_the_same() {
    let t = table();
    let e = t.extent();
    for medium in Medium::ALL {
        for k in -e..=e {
            for j in -e..=e {
                for i in -e..=e {
                    let d = energy(&t, [i, j, k], medium);
                    for mirror in [[-i, j, k], [i, -j, k]] {
                        let m = energy(&t, mirror, medium);
                        assert!(
                            (d - m).abs() <= 0.02 * d.max(m),
                            "{medium:?} {:?}: {d} J vs mirror {mirror:?}: {m} J",
                            [i, j, k]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn water_moves_are_cheaper_than_air_moves() {
    let t = table();
    let e = t.extent();
    for k in -e..=e {
        for j in -e..=e {
            for i in -e..=e {
                if [i, j, k] == [0, 0, 0] {
                    continue;
                }
                let air = energy(&t, [i, j, k], Medium::Air);
                let water = energy(&t, [i, j, k], Medium::Water);
                assert!(water < air, "{:?}: water {water} J, air {air} J", [i, j, k]);
            }
        }
    }
}

/// Shortest move from which the cost grows with every further metre on every axis. Below it
/// the flight core's short moves are not stop-stop optimal: the trajectory lasts
/// distance / v_c, so a 1 m move in air reaches the tilt limit, overshoots by about 25 % and
/// settles after 6 s; its energy exceeds that of a 3 m move (see the report of issue 3).
const MONOTONE_FROM: i32 = 3;

#[test]
fn cost_grows_with_distance_along_each_axis() {
    let t = table();
    for medium in Medium::ALL {
        for axis in 0..3 {
            for sign in [-1, 1] {
                let along = |r: i32| {
                    let mut d = [0; 3];
                    d[axis] = sign * r;
                    energy(&t, d, medium)
                };
                for r in MONOTONE_FROM..t.extent() {
                    assert!(
                        along(r + 1) > along(r),
                        "{medium:?} axis {axis} sign {sign}: {} m costs {} J, {} m {} J",
                        r,
                        along(r),
                        r + 1,
                        along(r + 1)
                    );
                }
            }
        }
    }
}

#[test]
fn transitions_price_every_vertical_edge_within_reach() {
    let t = table();
    let e = t.extent();
    let level = WaterLevel::below_layer(0);
    for a in 1..e {
        for w in 1..=(e - a) {
            let air = Voxel::new(3, -2, 1 - a);
            let water = Voxel::new(3, -2, w);
            let down = t.transition_energy(air, water, level);
            let up = t.transition_energy(water, air, level);
            assert!(down.is_some_and(|x| x > 0.0), "down {a}/{w}: {down:?}");
            assert!(up.is_some_and(|x| x > 0.0), "up {a}/{w}: {up:?}");
        }
        let beyond = Voxel::new(3, -2, e - a + 1);
        assert_eq!(
            t.transition_energy(Voxel::new(3, -2, 1 - a), beyond, level),
            None
        );
    }
    // Every priced edge respects the heuristic's bound: energy >= least J/m * length.
    let layout = t.view().layout();
    for i in 0..layout.entry_count() {
        let entry = layout.entry(i).expect("entry");
        if let Some(energy) = t.view().energy(i) {
            let bound = t.least_energy_per_metre() * entry.length_voxels() as f32 * VOXEL_SIZE_M;
            assert!(
                energy >= bound * (1.0 - 1e-6),
                "{entry:?}: {energy} J < {bound} J"
            );
        }
    }
}
