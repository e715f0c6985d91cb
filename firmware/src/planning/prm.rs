//! Probabilistic roadmap (paper Section III-B): `N` unique voxels sampled uniformly over
//! the voxels of the vehicle's media that the prior map holds free and the one-voxel shell of
//! its rock, each joined to its nearest nodes within `r_MaxEdge` (transitions only vertical,
//! surface voxels sampled with their partner across the surface), and PRM on the go
//! (Section III-C): new nodes sampled from the voxels a scan just saw.

use heapless::Vec;
use rand::Rng;

use super::dstar::NodeId;
use super::graph::{EdgeCostModel, InsertError, Roadmap, VehicleMode};
use super::voxel::{Occupancy, Voxel, VoxelMap, VoxelState, WaterLevel};

/// Nodes PRM on the go adds per scan.
pub const ON_THE_GO_NODES: usize = 4;
/// PRM on the go adds no node within this squared distance (voxels^2) of an existing node:
/// a scan of ground already covered adds nothing, so revisits do not fill the roadmap.
pub const ON_THE_GO_SPACING_SQ: i64 = 2;
/// PRM on the go stops adding nodes once a roadmap of `capacity` nodes holds this many,
/// keeping the last eighth for the edge case's chains (`planning::lattice`).
pub const fn on_the_go_node_limit(capacity: usize) -> usize {
    capacity - capacity / 8
}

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

/// Tries [`sample_voxel`] makes before it gives up (rejection sampling over the media).
pub const SAMPLE_ATTEMPTS: usize = 256;

/// True when PRM may place a node at `v`: a voxel of `mode`'s media that the map believes
/// free (prior or confirmed), or an assumed obstacle with a face neighbour believed free (the
/// one-voxel shell of the prior's rock, so a phantom wall can still be probed). Confirmed
/// rock and assumed rock deeper than the shell are never sampled.
pub fn is_node_candidate(map: &VoxelMap, mode: VehicleMode, v: Voxel) -> bool {
    let believed_free = |w: Voxel| {
        matches!(
            map.state(w),
            Some(VoxelState::Free | VoxelState::ConfirmedFree)
        )
    };
    if !mode.allows(map.water_level().medium_of(v)) {
        return false;
    }
    match map.state(v) {
        Some(VoxelState::Free | VoxelState::ConfirmedFree) => true,
        Some(VoxelState::AssumedObstacle) => v.face_neighbours().any(believed_free),
        _ => false,
    }
}

/// Voxels of the map where `mode` may place nodes ([`is_node_candidate`]).
pub fn candidate_count(map: &VoxelMap, mode: VehicleMode) -> usize {
    (0..map.voxel_count())
        .filter_map(|n| map.voxel_at_index(n))
        .filter(|&v| is_node_candidate(map, mode, v))
        .count()
}

/// Node count giving `mode` the same node density per candidate voxel of its media as a
/// hybrid roadmap of `hybrid_nodes` nodes over the hybrid's candidates (paper Section IV:
/// equal density).
pub fn equal_density_node_count(map: &VoxelMap, mode: VehicleMode, hybrid_nodes: usize) -> usize {
    let total = candidate_count(map, VehicleMode::Hybrid).max(1) as u64;
    let usable = candidate_count(map, mode) as u64;
    ((hybrid_nodes as u64 * usable + total / 2) / total) as usize
}

/// A voxel drawn uniformly from the node candidates of `mode`'s media (rejection sampling,
/// at most [`SAMPLE_ATTEMPTS`] draws); `None` when none was found.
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
    (0..SAMPLE_ATTEMPTS)
        .filter_map(|_| {
            map.voxel_at_index((first_layer * layer + uniform_below(rng, count)) as usize)
        })
        .find(|&v| is_node_candidate(map, mode, v))
}

/// The voxel across the surface from `v` when `v` lies in the last air or the first water
/// layer: the other end of the vertical transition edge a hybrid vehicle needs there.
pub fn transition_partner(level: WaterLevel, v: Voxel) -> Option<Voxel> {
    let air = level.last_air_layer();
    if v.k == air {
        Some(Voxel::new(v.i, v.j, air + 1))
    } else if v.k == air + 1 {
        Some(Voxel::new(v.i, v.j, air))
    } else {
        None
    }
}

/// Inserts a node at `v` and, for a hybrid roadmap, a node at its [`transition_partner`]
/// when that is a node candidate, so every node at the surface can try the vertical
/// crossing (paper Section III-B allows only vertical transitions; sampled independently,
/// two nodes almost never share a column). Returns the node at `v`.
pub fn insert_with_partner<const N: usize, const E: usize, const D: usize>(
    roadmap: &mut Roadmap<N, E, D>,
    map: &VoxelMap,
    model: &impl EdgeCostModel,
    v: Voxel,
) -> Result<NodeId, InsertError> {
    let node = roadmap.insert_node(map, model, v)?;
    if roadmap.mode() == VehicleMode::Hybrid
        && let Some(w) = transition_partner(map.water_level(), v)
        && is_node_candidate(map, VehicleMode::Hybrid, w)
    {
        let partner = roadmap.insert_node(map, model, w)?;
        roadmap.connect(map, model, node, partner)?;
    }
    Ok(node)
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

/// Samples `node_count` unique node candidates over `mode`'s media into an empty `roadmap`
/// and joins them (pre-processing of paper Section III-B; surface voxels come with their
/// partner across the surface). A full container stops the build with the error, which the
/// roadmap also keeps.
pub fn build_roadmap<const N: usize, const E: usize, const D: usize>(
    roadmap: &mut Roadmap<N, E, D>,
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
            insert_with_partner(roadmap, map, model, v)?;
        }
    }
    Ok(BuildReport {
        nodes: roadmap.node_count(),
        edges: roadmap.edge_count(),
        complete: roadmap.node_count() >= node_count,
    })
}

/// PRM on the go: adds up to `count` nodes drawn from `sensed` (voxels a scan saw free)
/// that lie in the vehicle's media with no node within [`ON_THE_GO_SPACING_SQ`], while the
/// roadmap holds fewer than [`on_the_go_node_limit`] of its capacity. Returns the new nodes.
pub fn add_sensed_nodes<const C: usize, const N: usize, const E: usize, const D: usize>(
    roadmap: &mut Roadmap<N, E, D>,
    map: &VoxelMap,
    model: &impl EdgeCostModel,
    sensed: &[Voxel],
    count: usize,
    rng: &mut impl Rng,
) -> Result<Vec<NodeId, C>, InsertError> {
    let mut added = Vec::new();
    let level = map.water_level();
    let eligible = |r: &Roadmap<N, E, D>, v: &Voxel| {
        let mut near = false;
        r.for_each_node_within(*v, ON_THE_GO_SPACING_SQ, |_| near = true);
        r.mode().allows(level.medium_of(*v)) && !near
    };
    for _ in 0..count.min(C) {
        if roadmap.live_node_count() >= on_the_go_node_limit(N) {
            break;
        }
        let candidates = sensed.iter().filter(|v| eligible(roadmap, v)).count();
        if candidates == 0 {
            break;
        }
        let pick = uniform_below(rng, candidates as u32) as usize;
        let Some(&v) = sensed.iter().filter(|v| eligible(roadmap, v)).nth(pick) else {
            break;
        };
        let node = insert_with_partner(roadmap, map, model, v)?;
        if added.push(node).is_err() {
            break;
        }
    }
    Ok(added)
}
