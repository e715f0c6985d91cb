//! Planning in the default cave (seed 2, air problem, hybrid vehicle, embedded energy
//! table): PRM build, D* Lite re-plan after a sensing update against Dijkstra from scratch
//! on the same graph, and a whole `tools plan` run.
#![allow(clippy::panic)] // a failed set-up aborts the benchmark

use std::hint::black_box;
use std::time::Instant;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use firmware::planning::dstar::{Dijkstra, NodeId, PlanningGraph};
use firmware::planning::energy::EnergyTable;
use firmware::planning::graph::BOARD_ROADMAP_NODES;
use firmware::planning::graph::EdgeCostModel;
use firmware::planning::planner::Planner;
use firmware::planning::rays::DEFAULT_MAX_RANGE_M;
use firmware::planning::supercover::Supercover;
use firmware::planning::voxel::Occupancy;
use shared::Medium;
use sitl::mission::Vehicle;
use sitl::scenario::{ScenarioSettings, build_planner, prepare};
use tools::plan::fly;

/// Dijkstra from scratch (the firmware's bounded search): cost and nodes settled.
fn dijkstra(graph: &impl PlanningGraph, start: NodeId, goal: NodeId) -> (f32, u64) {
    let mut search = Box::new(Dijkstra::<BOARD_ROADMAP_NODES>::new());
    let found = search
        .search(graph, start, goal)
        .unwrap_or_else(|e| panic!("{e:?}"));
    (found.cost, found.settled)
}

/// Median and mean.
fn summary(mut values: Vec<f64>) -> String {
    values.sort_by(f64::total_cmp);
    let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
    format!("median {:.1}, mean {mean:.1}", values[values.len() / 2])
}

/// Planners along the flight, each just after the scan at a node and before the re-plan.
fn sensing_updates<M: EdgeCostModel + Clone>(
    planner: &mut Planner<M>,
    truth: &impl Occupancy,
    count: usize,
) -> Vec<Planner<M>> {
    planner.plan(u32::MAX).unwrap_or_else(|e| panic!("{e:?}"));
    let mut updates = Vec::new();
    while updates.len() < count {
        let graph = planner.graph();
        let Some(next) = planner.dstar().next_node(&graph, planner.dstar().start()) else {
            break;
        };
        let (Some(from), Some(to)) = (
            planner.roadmap().voxel(planner.dstar().start()),
            planner.roadmap().voxel(next),
        ) else {
            break;
        };
        if let Some(rock) = Supercover::new(from, to).find(|c| truth.is_obstacle(c.voxel)) {
            planner
                .set_voxel(
                    rock.voxel,
                    firmware::planning::voxel::VoxelState::ConfirmedObstacle,
                )
                .unwrap_or_else(|e| panic!("{e:?}"));
        } else {
            planner.advance_to(next).unwrap_or_else(|e| panic!("{e:?}"));
            let scan = sitl::range_sensor::scan(truth, to, DEFAULT_MAX_RANGE_M);
            planner
                .sense(to, &scan, DEFAULT_MAX_RANGE_M)
                .unwrap_or_else(|e| panic!("{e:?}"));
            updates.push(planner.clone());
        }
        planner.plan(u32::MAX).unwrap_or_else(|e| panic!("{e:?}"));
    }
    updates
}

fn bench(c: &mut Criterion) {
    let model = EnergyTable::embedded().unwrap_or_else(|e| panic!("{e}"));
    let problem = prepare(2, Medium::Air, Vehicle::Hybrid).unwrap_or_else(|e| panic!("{e}"));
    let settings = ScenarioSettings::default();

    let mut group = c.benchmark_group("default_cave");
    group.sample_size(10);
    group.bench_function("prm_build", |b| {
        b.iter(|| {
            let planner: Result<Box<Planner<_>>, sitl::scenario::ScenarioError> =
                build_planner(&problem, &settings, &model);
            black_box(planner.map(|p| p.roadmap().edge_count()))
        })
    });

    let mut planner = build_planner(&problem, &settings, &model).unwrap_or_else(|e| panic!("{e}"));
    planner
        .set_mission(problem.start, problem.goal)
        .unwrap_or_else(|e| panic!("{e:?}"));
    let updates = sensing_updates(&mut planner, &*problem.truth, 40);
    let (mut dstar_exp, mut dstar_us, mut dij_exp, mut dij_us) = (vec![], vec![], vec![], vec![]);
    for update in &updates {
        let mut p = Box::new(update.clone());
        let before = p.dstar().expansions();
        let t = Instant::now();
        p.plan(u32::MAX).unwrap_or_else(|e| panic!("{e:?}"));
        dstar_us.push(t.elapsed().as_secs_f64() * 1e6);
        dstar_exp.push((p.dstar().expansions() - before) as f64);
        let graph = p.graph();
        let t = Instant::now();
        let (cost, settled) = dijkstra(&graph, p.dstar().start(), p.dstar().goal());
        dij_us.push(t.elapsed().as_secs_f64() * 1e6);
        dij_exp.push(settled as f64);
        let d = p.path_cost();
        assert!(
            d == cost || (d - cost).abs() <= 1e-4 * d.abs().max(cost.abs()),
            "{d} vs {cost}"
        );
    }
    eprintln!(
        "{} sensing updates along the flight: D* Lite re-plan expansions {}, us {}; \
         Dijkstra from scratch settled {}, us {}",
        updates.len(),
        summary(dstar_exp),
        summary(dstar_us),
        summary(dij_exp),
        summary(dij_us)
    );
    let Some(update) = updates.get(updates.len() / 2) else {
        panic!("no sensing update");
    };
    group.bench_function("dstar_replan_after_scan", |b| {
        b.iter_batched(
            || Box::new(update.clone()),
            |mut p| black_box(p.plan(u32::MAX)),
            BatchSize::LargeInput,
        )
    });
    group.bench_function("dijkstra_from_scratch_after_scan", |b| {
        let p = Box::new(update.clone());
        let mut replanned = p.clone();
        replanned.plan(u32::MAX).unwrap_or_else(|e| panic!("{e:?}"));
        b.iter(|| {
            black_box(dijkstra(
                &replanned.graph(),
                replanned.dstar().start(),
                replanned.dstar().goal(),
            ))
        })
    });
    group.bench_function("tools_plan_run", |b| {
        b.iter(|| {
            let planner =
                build_planner(&problem, &settings, &model).unwrap_or_else(|e| panic!("{e}"));
            black_box(fly(&problem, planner, &model, &settings).map(|r| r.solved))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
