//! Planning chain timings: supercover per segment, PRM build on a synthetic 32 x 32 x 16
//! map, one node insertion, D* Lite re-planning after a local cost change against Dijkstra
//! from scratch, and the edge case's lattice search (one bounded step and a whole search).
#![allow(clippy::panic)] // a failed set-up aborts the benchmark

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use firmware::planning::dstar::{Dijkstra, NodeId, PlanningGraph};
use firmware::planning::graph::{
    BOARD_ROADMAP_NODES, BoardRoadmap, CostPolicy, EdgeCostModel, VehicleMode,
};
use firmware::planning::lattice::{Lattice, LatticeStatus};
use firmware::planning::planner::Planner;
use firmware::planning::prm::build_roadmap;
use firmware::planning::supercover::Supercover;
use firmware::planning::voxel::{Voxel, VoxelMap, VoxelState, WaterLevel};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg32;
use shared::Medium;

/// Stand-in energy model (overhead plus energy per metre per medium) until the table lands.
struct LinearModel;

impl EdgeCostModel for LinearModel {
    fn stop_stop_energy(&self, d: [i32; 3], medium: Medium) -> Option<f32> {
        let metres = d.iter().map(|x| (x * x) as f32).sum::<f32>().sqrt();
        let per_metre = if medium == Medium::Air { 10.0 } else { 6.0 };
        d.iter()
            .all(|x| x.abs() <= 8)
            .then_some(2.0 + per_metre * metres)
    }
    fn transition_energy(&self, from: Voxel, to: Voxel, _level: WaterLevel) -> Option<f32> {
        Some(30.0 + 8.0 * from.distance_m(to))
    }
    fn least_energy_per_metre(&self) -> f32 {
        6.0
    }
    fn greatest_energy_per_metre(&self) -> f32 {
        38.0
    }
}

const R_MAX_EDGE_M: f32 = 3.2;
const PRM_NODES: usize = 800;

fn synthetic_map() -> VoxelMap {
    let mut map = VoxelMap::new([32, 32, 16], [0.0; 3], WaterLevel::below_layer(7))
        .unwrap_or_else(|e| panic!("{e:?}"));
    let mut rng = Pcg32::seed_from_u64(11);
    for _ in 0..1500 {
        let v = Voxel::new(
            (rng.next_u32() % 32) as i32,
            (rng.next_u32() % 32) as i32,
            (rng.next_u32() % 16) as i32,
        );
        map.set_state(v, VoxelState::AssumedObstacle);
    }
    map
}

fn roadmap(map: &VoxelMap) -> Box<BoardRoadmap> {
    let mut roadmap = Box::new(BoardRoadmap::new(
        map,
        R_MAX_EDGE_M,
        VehicleMode::Hybrid,
        CostPolicy::Modified,
        &LinearModel,
    ));
    let mut rng = Pcg32::seed_from_u64(5);
    build_roadmap(&mut roadmap, map, &LinearModel, PRM_NODES, &mut rng)
        .unwrap_or_else(|e| panic!("{e:?}"));
    roadmap
}

/// Dijkstra from scratch (the firmware's bounded search): cost and nodes settled.
fn dijkstra(graph: &impl PlanningGraph, start: NodeId, goal: NodeId) -> (f32, u64) {
    let mut search = Box::new(Dijkstra::<BOARD_ROADMAP_NODES>::new());
    let found = search
        .search(graph, start, goal)
        .unwrap_or_else(|e| panic!("{e:?}"));
    (found.cost, found.settled)
}

fn bench(c: &mut Criterion) {
    let mut rng = Pcg32::seed_from_u64(3);
    let segments: Vec<(Voxel, Voxel)> = (0..1024)
        .map(|_| {
            let mut v = || {
                Voxel::new(
                    (rng.next_u32() % 21) as i32 - 10,
                    (rng.next_u32() % 21) as i32 - 10,
                    (rng.next_u32() % 21) as i32 - 10,
                )
            };
            (v(), v())
        })
        .collect();
    let touched: usize = segments
        .iter()
        .map(|&(a, b)| Supercover::new(a, b).count())
        .sum();
    eprintln!(
        "supercover: {:.1} voxels per segment on average",
        touched as f64 / segments.len() as f64
    );
    let mut n = 0;
    c.bench_function("supercover_per_segment", |b| {
        b.iter(|| {
            n = (n + 1) % segments.len();
            let (from, to) = segments[n];
            black_box(Supercover::new(black_box(from), black_box(to)).count())
        })
    });

    let map = synthetic_map();
    let built = roadmap(&map);
    eprintln!(
        "PRM: {} nodes, {} edges, capacity exceeded: {:?}",
        built.node_count(),
        built.edge_count(),
        built.capacity_exceeded()
    );
    c.bench_function("prm_build_800_nodes_32x32x16", |b| {
        b.iter(|| black_box(roadmap(&map).edge_count()))
    });

    // One insertion into the built roadmap: the radius search, the nearest ten, the edges.
    let mut spare = built.clone();
    let free: Vec<Voxel> = (0..map.voxel_count())
        .filter_map(|n| map.voxel_at_index(n))
        .filter(|&v| map.state(v) == Some(VoxelState::Free) && built.node_at(v).is_none())
        .take(64)
        .collect();
    let mut k = 0;
    c.bench_function("roadmap_insert_node_800", |b| {
        b.iter_batched(
            || {
                k = (k + 1) % free.len();
                free[k]
            },
            |v| {
                let r = spare.insert_node(&map, &LinearModel, v);
                if let Ok(node) = r {
                    spare.remove_node(node);
                }
                black_box(r)
            },
            criterion::BatchSize::SmallInput,
        )
    });

    // The lattice: one bounded step (LATTICE_VISITS_PER_STEP voxels) and a whole search
    // corner to corner of the 16,384-voxel map (both passes when the first fails).
    let mut lattice = Box::new(Lattice::new());
    let (from, to) = (Voxel::new(1, 1, 2), Voxel::new(30, 30, 5));
    c.bench_function("lattice_one_step", |b| {
        b.iter(|| {
            lattice.begin(&map, from, to, VehicleMode::Hybrid);
            black_box(lattice.step(&map))
        })
    });
    let mut steps = 0;
    c.bench_function("lattice_whole_search_32x32x16", |b| {
        b.iter(|| {
            lattice.begin(&map, from, to, VehicleMode::Hybrid);
            steps = 0;
            while lattice.step(&map) == LatticeStatus::Searching {
                steps += 1;
            }
            black_box(steps)
        })
    });
    eprintln!("lattice: whole search in {} bounded steps", steps + 1);

    let mut planner = Box::new(Planner::new(map, *built, LinearModel, 9));
    planner
        .set_mission(Voxel::new(1, 1, 2), Voxel::new(30, 30, 5))
        .unwrap_or_else(|e| panic!("{e:?}"));
    planner.plan(u32::MAX).unwrap_or_else(|e| panic!("{e:?}"));
    let initial_expansions = planner.dstar().expansions();
    let mut path = heapless::Vec::new();
    planner.path(&mut path).unwrap_or_else(|e| panic!("{e:?}"));
    // A voxel in the middle of the first edge of the path: blocking it forces a re-plan.
    let (a, b) = (
        planner.roadmap().voxel(path[0]).unwrap_or_default(),
        planner.roadmap().voxel(path[1]).unwrap_or_default(),
    );
    let blocker = Supercover::new(a, b).nth(1).map(|c| c.voxel).unwrap_or(b);
    let before = planner.dstar().expansions();
    let toggle = |p: &mut Planner<LinearModel>, state| {
        p.set_voxel(blocker, state)
            .unwrap_or_else(|e| panic!("{e:?}"));
        p.plan(u32::MAX).unwrap_or_else(|e| panic!("{e:?}"));
    };
    toggle(&mut planner, VoxelState::ConfirmedObstacle);
    let block_expansions = planner.dstar().expansions() - before;
    let blocked_cost = planner.path_cost();
    toggle(&mut planner, VoxelState::ConfirmedFree);
    let (d_cost, d_settled) = dijkstra(
        &planner.graph(),
        planner.dstar().start(),
        planner.dstar().goal(),
    );
    eprintln!(
        "D* Lite: initial search {initial_expansions} expansions, re-plan after blocking {blocker:?}: {block_expansions} expansions \
         (cost {blocked_cost}); Dijkstra from scratch: {d_settled} nodes settled (cost {d_cost}, D* {})",
        planner.path_cost()
    );
    c.bench_function("dstar_replan_block_and_unblock", |b| {
        b.iter(|| {
            toggle(&mut planner, VoxelState::ConfirmedObstacle);
            toggle(&mut planner, VoxelState::ConfirmedFree);
        })
    });
    c.bench_function("dijkstra_from_scratch", |b| {
        b.iter(|| {
            black_box(dijkstra(
                &planner.graph(),
                planner.dstar().start(),
                planner.dstar().goal(),
            ))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
