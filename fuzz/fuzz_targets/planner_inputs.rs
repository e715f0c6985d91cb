//! Feeds the onboard planner the inputs it gets in flight, in an order and with values taken
//! from the fuzzer's bytes: map updates (voxel states from any source), range scans with
//! arbitrary distances (negative, NaN, infinite) and hit flags, bounded D* Lite searches,
//! moves of the start along the current path, and the edge-case procedure that inserts nodes
//! (paper Section III-D). The planner must never panic, keep its containers within their
//! capacities and report costs that are never NaN; a full container is a returned error.
#![no_main]

use firmware::hal::{RangeReading, RangeScan};
use firmware::planning::energy::EnergyTable;
use firmware::planning::graph::{BOARD_ROADMAP_NODES, BoardRoadmap, CostPolicy, VehicleMode};
use firmware::planning::planner::{PATH_CAPACITY, Planner};
use firmware::planning::voxel::{Voxel, VoxelMap, VoxelState, WaterLevel};
use heapless::Vec;
use libfuzzer_sys::fuzz_target;

/// A small cave-sized map: 16 x 16 x 10 voxels, water below layer 4.
const DIMS: [u32; 3] = [16, 16, 10];
/// Edge reach of the roadmap, m (the mission's default).
const R_MAX_EDGE_M: f32 = 4.0;
/// Range of the simulated sensor, m.
const SENSOR_RANGE_M: f32 = 6.0;

fn voxel(bytes: &[u8]) -> Voxel {
    let at = |i: usize, dim: u32| {
        // One step beyond each face too: out-of-map voxels must be handled.
        i32::from(bytes.get(i).copied().unwrap_or(0)) % (dim as i32 + 2) - 1
    };
    Voxel::new(at(0, DIMS[0]), at(1, DIMS[1]), at(2, DIMS[2]))
}

fn state(byte: u8) -> VoxelState {
    match byte % 4 {
        0 => VoxelState::Free,
        1 => VoxelState::AssumedObstacle,
        2 => VoxelState::ConfirmedFree,
        _ => VoxelState::ConfirmedObstacle,
    }
}

fn scan(bytes: &[u8]) -> RangeScan {
    let mut scan = RangeScan::default();
    for (i, ray) in scan.rays.iter_mut().enumerate() {
        let word: [u8; 4] = core::array::from_fn(|b| bytes.get(4 * i + b).copied().unwrap_or(0));
        *ray = RangeReading {
            distance: f32::from_le_bytes(word),
            hit: word[0] & 1 == 1,
        };
    }
    scan
}

fuzz_target!(|data: &[u8]| {
    let Ok(model) = EnergyTable::embedded() else {
        return;
    };
    let Some((&mode, mut input)) = data.split_first() else {
        return;
    };
    let mode = match mode % 3 {
        0 => VehicleMode::Hybrid,
        1 => VehicleMode::AirOnly,
        _ => VehicleMode::WaterOnly,
    };
    let Ok(mut map) = VoxelMap::new(DIMS, [0.0; 3], WaterLevel::below_layer(3)) else {
        return;
    };
    // The prior: a few assumed rock voxels from the first bytes.
    let (prior, rest) = input.split_at(input.len().min(24));
    input = rest;
    for bytes in prior.chunks(3) {
        map.set_state(voxel(bytes), VoxelState::AssumedObstacle);
    }
    let roadmap = BoardRoadmap::new(&map, R_MAX_EDGE_M, mode, CostPolicy::Modified, &model);
    let mut planner = Box::new(Planner::new(map, roadmap, model, 7));
    let (start, goal) = match mode {
        VehicleMode::WaterOnly => (Voxel::new(1, 1, 8), Voxel::new(14, 14, 8)),
        _ => (Voxel::new(1, 1, 1), Voxel::new(14, 14, 1)),
    };
    if planner.set_mission(start, goal).is_err() {
        return;
    }
    let mut path: Vec<u16, PATH_CAPACITY> = Vec::new();
    // Each operation: kind, argument length, arguments.
    while let [op, len, rest @ ..] = input {
        let (args, after) = rest.split_at(rest.len().min(usize::from(*len)));
        input = after;
        // Errors are the planner's reported states (full containers, unknown nodes).
        match op % 8 {
            0 => {
                let _ = planner.set_voxel(voxel(args), state(args.get(3).copied().unwrap_or(0)));
            }
            1 => {
                let _ = planner.sense(
                    voxel(args),
                    &scan(args.get(3..).unwrap_or(&[])),
                    SENSOR_RANGE_M,
                );
            }
            2 | 3 => {
                let budget = 16 * u32::from(args.first().copied().unwrap_or(1));
                let _ = planner.plan(budget);
            }
            4 => {
                if planner.path(&mut path).is_ok()
                    && let Some(&next) = path.get(1)
                {
                    let _ = planner.advance_to(next);
                }
            }
            5 => {
                let changed: Vec<Voxel, 8> = args.chunks(3).take(8).map(voxel).collect();
                let _ = planner.voxels_changed(&changed);
            }
            _ => {
                let budget = 16 * u32::from(args.first().copied().unwrap_or(1));
                let _ = planner.edge_case_step(budget);
            }
        }
        assert!(planner.roadmap().node_count() <= BOARD_ROADMAP_NODES);
        assert!(!planner.path_cost().is_nan());
        if planner.path(&mut path).is_ok() && !path.is_empty() {
            assert!(path.len() <= PATH_CAPACITY);
            assert_eq!(path.first().copied(), Some(planner.dstar().start()));
        }
    }
});
