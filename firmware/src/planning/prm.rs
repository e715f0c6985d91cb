//! Probabilistic roadmap (paper Section III-B): `N` unique voxels sampled uniformly over
//! the vehicle's media, each joined to every node within `r_MaxEdge` (transitions only
//! vertical), and PRM on the go (Section III-C): new nodes sampled from the voxels a scan
//! just saw.

use heapless::Vec;
use rand::Rng;
use shared::Medium;

use super::dstar::NodeId;
use super::graph::{EdgeCostModel, InsertError, Roadmap, VehicleMode};
use super::voxel::{Occupancy, Voxel, VoxelMap};

/// Nodes PRM on the go adds per scan.
pub const ON_THE_GO_NODES: usize = 4;

/// Uniform integer in `0..bound` (rejection sampling, exact); 0 when `bound` is 0.
pub fn uniform_below(rng: &mut impl Rng, bound: u32) -> u32 {
    if bound == 0 {
        return 0;
    }
    let zone = u32::MAX - (u32::MAX - bound + 1) % bound;
    loop {
        let x = rng.next_u32();
        if x <= zone {
            return x % bound;
        }
    }
}

/// Node count giving `mode` the same node density per voxel of its media as a hybrid
/// roadmap of `hybrid_nodes` nodes over the whole map (paper Section IV).
pub fn equal_density_node_count(map: &VoxelMap, mode: VehicleMode, hybrid_nodes: usize) -> usize {
    let total = map.voxel_count().max(1) as u64;
    let usable = match mode {
        VehicleMode::Hybrid => map.voxel_count(),
        VehicleMode::AirOnly => map.medium_voxel_count(Medium::Air),
        VehicleMode::WaterOnly => map.medium_voxel_count(Medium::Water),
    } as u64;
    ((hybrid_nodes as u64 * usable + total / 2) / total) as usize
}

/// A voxel drawn uniformly from the voxels of `mode`'s media; `None` when there are none.
pub fn sample_voxel(map: &VoxelMap, mode: VehicleMode, rng: &mut impl Rng) -> Option<Voxel> {
    let dims = map.dims();
    let layer = dims[0] * dims[1];
    let air_layers =
        (i64::from(map.water_level().last_air_layer()) + 1).clamp(0, i64::from(dims[2])) as u32;
    let (first_layer, layers) = match mode {
        VehicleMode::Hybrid => (0, dims[2]),
        VehicleMode::AirOnly => (0, air_layers),
        VehicleMode::WaterOnly => (air_layers, dims[2] - air_layers),
    };
    let count = layer.checked_mul(layers)?;
    if count == 0 {
        return None;
    }
    map.voxel_at_index((first_layer * layer + uniform_below(rng, count)) as usize)
}

/// Outcome of building a roadmap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BuildReport {
    /// Nodes placed.
    pub nodes: usize,
    /// Edges created.
    pub edges: usize,
    /// False when the sampling gave up before `node_count` unique voxels (the media hold
    /// too few free of nodes).
    pub complete: bool,
}

/// Samples `node_count` unique voxels over `mode`'s media into an empty `roadmap` and
/// joins them (pre-processing of paper Section III-B). A full container stops the build
/// with the error, which the roadmap also keeps.
pub fn build_roadmap(
    roadmap: &mut Roadmap,
    map: &VoxelMap,
    model: &impl EdgeCostModel,
    node_count: usize,
    rng: &mut impl Rng,
) -> Result<BuildReport, InsertError> {
    let mut attempts = 16 * node_count + 64;
    while roadmap.node_count() < node_count && attempts > 0 {
        attempts -= 1;
        let Some(v) = sample_voxel(map, roadmap.mode(), rng) else {
            break;
        };
        if roadmap.node_at(v).is_none() {
            roadmap.insert_node(map, model, v)?;
        }
    }
    Ok(BuildReport {
        nodes: roadmap.node_count(),
        edges: roadmap.edge_count(),
        complete: roadmap.node_count() >= node_count,
    })
}

/// PRM on the go: adds up to `count` nodes drawn from `sensed` (voxels a scan saw free)
/// that are not nodes yet and lie in the vehicle's media. Returns the new nodes.
pub fn add_sensed_nodes<const C: usize>(
    roadmap: &mut Roadmap,
    map: &VoxelMap,
    model: &impl EdgeCostModel,
    sensed: &[Voxel],
    count: usize,
    rng: &mut impl Rng,
) -> Result<Vec<NodeId, C>, InsertError> {
    let mut added = Vec::new();
    let level = map.water_level();
    let eligible =
        |r: &Roadmap, v: &Voxel| r.mode().allows(level.medium_of(*v)) && r.node_at(*v).is_none();
    for _ in 0..count.min(C) {
        let candidates = sensed.iter().filter(|v| eligible(roadmap, v)).count();
        if candidates == 0 {
            break;
        }
        let pick = uniform_below(rng, candidates as u32) as usize;
        let Some(&v) = sensed.iter().filter(|v| eligible(roadmap, v)).nth(pick) else {
            break;
        };
        let node = roadmap.insert_node(map, model, v)?;
        if added.push(node).is_err() {
            break;
        }
    }
    Ok(added)
}
