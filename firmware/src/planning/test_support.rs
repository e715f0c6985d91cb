//! Test doubles and oracles shared by the planning tests: a stand-in energy model, Dijkstra
//! from scratch and a range-scan caster against a truth map.
//! Test code only: the parent declares this module under #[cfg(test)].

extern crate std;

use std::vec;

use shared::Medium;

use super::dstar::{NodeId, PlanningGraph};
use super::graph::EdgeCostModel;
use super::voxel::{Occupancy, Voxel, VoxelMap, VoxelState, WaterLevel};
use crate::hal::RangeScan;

/// Stand-in energy model: a fixed start-stop overhead plus a per-metre energy per
/// medium, transitions dearer; reach of the paper's 16 m table (|d| <= 8 per axis).
#[derive(Debug, Clone, Copy)]
pub struct LinearModel;

impl EdgeCostModel for LinearModel {
    fn stop_stop_energy(&self, d: [i32; 3], medium: Medium) -> Option<f32> {
        let metres = libm::sqrtf(d.iter().map(|x| (x * x) as f32).sum());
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

/// Oracle: cost of the cheapest path `start -> goal` by Dijkstra from scratch (simple
/// O(n^2) version over successors), infinite when there is none.
pub fn dijkstra(graph: &impl PlanningGraph, nodes: usize, start: NodeId, goal: NodeId) -> f32 {
    let mut dist = vec![f32::INFINITY; nodes];
    let mut done = vec![false; nodes];
    dist[usize::from(start)] = 0.0;
    loop {
        let next = (0..nodes)
            .filter(|&n| !done[n] && dist[n].is_finite())
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]));
        let Some(u) = next else { break };
        done[u] = true;
        graph.for_each_successor(u as NodeId, |v, c| {
            let v = usize::from(v);
            dist[v] = dist[v].min(dist[u] + c);
        });
    }
    dist[usize::from(goal)]
}

/// Equal up to float rounding of sums taken in another order.
pub fn close(a: f32, b: f32) -> bool {
    a == b || (a - b).abs() <= 1e-4 * a.abs().max(b.abs())
}

/// An all-free map of `dims` with the surface below layer `last_air` and `assumed` marked
/// as assumed obstacles.
pub fn map_with(dims: [u32; 3], last_air: i32, assumed: &[Voxel]) -> VoxelMap {
    let mut m = VoxelMap::new(dims, [0.0; 3], WaterLevel::below_layer(last_air)).expect("fits");
    for &v in assumed {
        m.set_state(v, VoxelState::AssumedObstacle);
    }
    m
}

/// A scan of `truth` from `sensor`: the ideal caster ([`super::ray_cast::scan`]).
pub fn scan_truth(truth: &impl Occupancy, sensor: Voxel, max_range_m: f32) -> RangeScan {
    super::ray_cast::scan(truth, sensor, max_range_m)
}
