//! The online planning loop of paper Section III-C around D* Lite: sensing updates the map,
//! edges whose supercover meets a changed voxel are re-priced, PRM on the go adds nodes,
//! and the edge-case procedure adds sensed voxels until a finite path exists or none is left.

use heapless::Vec;
use rand::SeedableRng;
use rand_pcg::Pcg32;

use super::dstar::{DStarError, DStarLite, INFINITE_COST, NodeId, PathError, SearchStatus};
use super::graph::{
    BOARD_ROADMAP_NODES, CapacityExceeded, CostedRoadmap, EdgeClass, EdgeCostModel, InsertError,
    Roadmap, classify_segment, dead_words, edge_pool_chunks,
};
use super::lattice::{Lattice, LatticeStatus, Pass};
use super::prm::{ON_THE_GO_NODES, add_sensed_nodes, insert_with_partner};
use super::rays::apply_scan;
use super::voxel::{Voxel, VoxelMap, VoxelState};
use crate::hal::RangeScan;

/// Capacity of the list of edges re-priced by one map update.
pub const CHANGED_EDGES_CAPACITY: usize = 512;
/// Longest path (in nodes) the planner hands out.
pub const PATH_CAPACITY: usize = 256;

/// Why a planner operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerError {
    /// A roadmap insertion failed.
    Insert(InsertError),
    /// D* Lite refused an operation.
    DStar(DStarError),
    /// A planner container is full.
    Capacity(CapacityExceeded),
    /// The edge case's chain is in the roadmap and D* Lite still finds no finite path (an
    /// edge the cost model does not price).
    EdgeCaseStalled,
}

impl core::fmt::Display for PlannerError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PlannerError::Insert(e) => write!(f, "{e}"),
            PlannerError::DStar(e) => write!(f, "D* Lite: {e:?}"),
            PlannerError::Capacity(c) => write!(f, "capacity: {c}"),
            PlannerError::EdgeCaseStalled => write!(f, "edge case stalled on an unpriced edge"),
        }
    }
}

impl From<InsertError> for PlannerError {
    fn from(e: InsertError) -> Self {
        PlannerError::Insert(e)
    }
}

impl From<DStarError> for PlannerError {
    fn from(e: DStarError) -> Self {
        PlannerError::DStar(e)
    }
}

/// What one map update did to the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GraphUpdate {
    /// Edges whose class changed.
    pub edges_repriced: usize,
    /// True when more edges changed than [`CHANGED_EDGES_CAPACITY`] (or the scan's change
    /// list overflowed): D* Lite was re-initialised instead of updated incrementally.
    pub replanned_from_scratch: bool,
    /// Nodes added by PRM on the go.
    pub nodes_added: usize,
    /// Set when PRM on the go hit a full container (the roadmap keeps the state too).
    pub insert_error: Option<InsertError>,
}

/// Progress of the edge-case procedure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeCaseStatus {
    /// A finite path exists.
    PathFound,
    /// Nodes were added but no finite path yet; call again.
    Continue,
    /// Every sensed voxel is a node and no finite path exists: conclude "no path".
    NoPath,
}

/// Map, roadmap, D* Lite and cost model of one mission. `N`, `E` and `D` are the roadmap's
/// capacity ([`Roadmap`]; the board's by default); D* Lite holds as many nodes.
#[derive(Debug, Clone)]
pub struct Planner<
    M,
    const N: usize = BOARD_ROADMAP_NODES,
    const E: usize = { edge_pool_chunks(BOARD_ROADMAP_NODES) },
    const D: usize = { dead_words(BOARD_ROADMAP_NODES) },
> {
    map: VoxelMap,
    roadmap: Roadmap<N, E, D>,
    dstar: DStarLite<N>,
    model: M,
    rng: Pcg32,
    lattice: Lattice,
    trace: Option<Trace>,
    /// The first mission's start and goal: never recycled.
    pinned: [Option<NodeId>; 2],
    recycle_cursor: usize,
    stats_recycled: u32,
}

impl<M: EdgeCostModel, const N: usize, const E: usize, const D: usize> Planner<M, N, E, D> {
    /// A planner over `map` and the pre-processed `roadmap`; `seed` drives PRM on the go.
    pub fn new(map: VoxelMap, roadmap: Roadmap<N, E, D>, model: M, seed: u64) -> Self {
        Self {
            map,
            roadmap,
            dstar: DStarLite::new(),
            model,
            rng: Pcg32::seed_from_u64(seed),
            lattice: Lattice::new(),
            trace: None,
            pinned: [None; 2],
            recycle_cursor: 0,
            stats_recycled: 0,
        }
    }

    /// The map.
    pub fn map(&self) -> &VoxelMap {
        &self.map
    }

    /// The roadmap.
    pub fn roadmap(&self) -> &Roadmap<N, E, D> {
        &self.roadmap
    }

    /// The D* Lite state.
    pub fn dstar(&self) -> &DStarLite<N> {
        &self.dstar
    }

    /// The graph D* Lite searches.
    pub fn graph(&self) -> CostedRoadmap<'_, M, N, E, D> {
        CostedRoadmap {
            roadmap: &self.roadmap,
            model: &self.model,
        }
    }

    /// Makes `start` and `goal` nodes (inserted when missing) and initialises D* Lite.
    pub fn set_mission(
        &mut self,
        start: Voxel,
        goal: Voxel,
    ) -> Result<(NodeId, NodeId), PlannerError> {
        let s = self.insert_endpoint(start)?;
        let g = self.insert_endpoint(goal)?;
        let graph = CostedRoadmap {
            roadmap: &self.roadmap,
            model: &self.model,
        };
        self.dstar.initialise(&graph, s, g)?;
        self.lattice.reset();
        self.trace = None;
        if self.pinned == [None; 2] {
            self.pinned = [Some(s), Some(g)];
        }
        // Initialise saw every node: nothing is left to announce.
        let _ = self.roadmap.take_fresh();
        Ok((s, g))
    }

    /// The node at `v`, inserted (with its surface partner, `prm::insert_with_partner`) when
    /// missing; a node whose edges did not all fit (a full edge pool) is kept with the edges
    /// it got.
    fn insert_endpoint(&mut self, v: Voxel) -> Result<NodeId, PlannerError> {
        // D* Lite is initialised after the endpoints are in: no announcement needed.
        match self.insert_recycling(v) {
            Err(InsertError::Capacity(CapacityExceeded::Edges)) => self
                .roadmap
                .node_at(v)
                .ok_or(PlannerError::Insert(InsertError::OutsideMap)),
            inserted => Ok(inserted?),
        }
    }

    /// One bounded D* Lite search (at most `max_expansions` queue pops).
    pub fn plan(&mut self, max_expansions: u32) -> Result<SearchStatus, PlannerError> {
        let graph = CostedRoadmap {
            roadmap: &self.roadmap,
            model: &self.model,
        };
        Ok(self.dstar.compute_shortest_path(&graph, max_expansions)?)
    }

    /// Cost of the current best path ([`INFINITE_COST`] when none is known).
    pub fn path_cost(&self) -> f32 {
        self.dstar.start_cost()
    }

    /// The current best path as nodes, start first.
    pub fn path(&self, out: &mut Vec<NodeId, PATH_CAPACITY>) -> Result<(), PathError> {
        self.dstar.extract_path(&self.graph(), out)
    }

    /// The vehicle reached `node`: it becomes the start.
    pub fn advance_to(&mut self, node: NodeId) -> Result<(), PlannerError> {
        let graph = CostedRoadmap {
            roadmap: &self.roadmap,
            model: &self.model,
        };
        Ok(self.dstar.move_start(&graph, node)?)
    }

    /// Applies one range scan taken at `sensor` and updates the graph; PRM on the go then
    /// adds [`ON_THE_GO_NODES`] nodes from the voxels seen free.
    pub fn sense(
        &mut self,
        sensor: Voxel,
        scan: &RangeScan,
        max_range_m: f32,
    ) -> Result<GraphUpdate, PlannerError> {
        // The scan's update (about 6 KB) stays in this frame: returning it doubled the
        // planner's worst stack use (docs/performance.md, "Stack").
        let scan_update = apply_scan(&mut self.map, sensor, scan, max_range_m);
        self.lattice.reset();
        let mut update = if scan_update.changes_overflowed {
            self.reprice_all_edges()?
        } else {
            self.voxels_changed(&scan_update.changed)?
        };
        let added = add_sensed_nodes::<ON_THE_GO_NODES, N, E, D>(
            &mut self.roadmap,
            &self.map,
            &self.model,
            &scan_update.sensed_free,
            ON_THE_GO_NODES,
            &mut self.rng,
        );
        update.insert_error = added.err();
        // A node whose edges hit a full container is announced with the edges it got.
        update.nodes_added = self.announce_fresh()?;
        Ok(update)
    }

    /// Sets `voxel` to `state` in the map and re-prices the edges it affects (for map
    /// sources other than the range sensor).
    pub fn set_voxel(
        &mut self,
        voxel: Voxel,
        state: VoxelState,
    ) -> Result<GraphUpdate, PlannerError> {
        match self.map.set_state(voxel, state) {
            Some(previous) if previous != state => {
                self.lattice.reset();
                self.trace = None;
                self.voxels_changed(&[voxel])
            }
            _ => Ok(GraphUpdate::default()),
        }
    }

    /// Re-prices every edge whose supercover may touch one of `changed` (both ends within
    /// `r_MaxEdge + 1` of it, so the end with the lower id finds it) and tells D* Lite about
    /// each directed cost that changed.
    pub fn voxels_changed(&mut self, changed: &[Voxel]) -> Result<GraphUpdate, PlannerError> {
        let reach = libm::ceilf(self.roadmap.r_max_edge_m()) as i64 + 1;
        let mut repriced: Vec<([NodeId; 2], EdgeClass), CHANGED_EDGES_CAPACITY> = Vec::new();
        let mut overflow = false;
        for &voxel in changed {
            let mut near: Vec<NodeId, N> = Vec::new();
            self.roadmap
                .for_each_node_within(voxel, reach * reach, |n| {
                    let _ = near.push(n); // at most N nodes exist
                });
            for node in near {
                let mut i = 0;
                while let Some((other, _)) = self.roadmap.neighbours(node).nth(i) {
                    i += 1;
                    if other < node {
                        continue;
                    }
                    if let Some(old) = self.roadmap.reclassify_edge(&self.map, node, other) {
                        overflow |= repriced.push(([node, other], old)).is_err();
                    }
                }
            }
        }
        if overflow {
            self.restart_search()?;
            return Ok(GraphUpdate {
                edges_repriced: CHANGED_EDGES_CAPACITY,
                replanned_from_scratch: true,
                ..Default::default()
            });
        }
        for &([a, b], old) in &repriced {
            self.announce_edge(a, b, old)?;
        }
        Ok(GraphUpdate {
            edges_repriced: repriced.len(),
            ..Default::default()
        })
    }

    fn reprice_all_edges(&mut self) -> Result<GraphUpdate, PlannerError> {
        let mut count = 0;
        for node in 0..self.roadmap.node_count() as NodeId {
            let mut i = 0;
            while let Some((other, _)) = self.roadmap.neighbours(node).nth(i) {
                i += 1;
                if other > node {
                    count += usize::from(
                        self.roadmap
                            .reclassify_edge(&self.map, node, other)
                            .is_some(),
                    );
                }
            }
        }
        self.restart_search()?;
        Ok(GraphUpdate {
            edges_repriced: count,
            replanned_from_scratch: true,
            ..Default::default()
        })
    }

    fn restart_search(&mut self) -> Result<(), PlannerError> {
        let _ = self.roadmap.take_fresh(); // initialise sees every node
        let (start, goal) = (self.dstar.start(), self.dstar.goal());
        let graph = CostedRoadmap {
            roadmap: &self.roadmap,
            model: &self.model,
        };
        Ok(self.dstar.initialise(&graph, start, goal)?)
    }

    /// Tells D* Lite both directed costs of the edge `a - b` changed from class `old`.
    fn announce_edge(&mut self, a: NodeId, b: NodeId, old: EdgeClass) -> Result<(), PlannerError> {
        let Some(class) = self.roadmap.edge_class(a, b) else {
            return Ok(());
        };
        let graph = CostedRoadmap {
            roadmap: &self.roadmap,
            model: &self.model,
        };
        for (u, v) in [(a, b), (b, a)] {
            let old_cost = self.roadmap.directed_cost(&self.model, u, v, old);
            let new_cost = self.roadmap.directed_cost(&self.model, u, v, class);
            if old_cost != new_cost {
                self.dstar
                    .edge_cost_changed(&graph, u, v, old_cost, new_cost)?;
            }
        }
        Ok(())
    }

    /// Announces every node inserted since the last announcement (a reused id is first
    /// reset in D* Lite); returns how many there were. Too many to remember: the search
    /// restarts from scratch instead.
    fn announce_fresh(&mut self) -> Result<usize, PlannerError> {
        let Some(fresh) = self.roadmap.take_fresh() else {
            self.restart_search()?;
            return Ok(super::graph::FRESH_CAPACITY + 1);
        };
        for &node in &fresh {
            self.dstar.reset_vertex(node);
            self.announce_new_node(node)?;
        }
        Ok(fresh.len())
    }

    /// Makes room for one node when the roadmap is full: removes a recyclable node
    /// (`Roadmap::is_recyclable`: every edge blocked, as inside confirmed rock) that is none
    /// of the search's or the mission's endpoints. Scans at most `N` ids from where
    /// the last scan stopped. Returns true when a node was removed.
    fn recycle_one(&mut self) -> bool {
        let count = self.roadmap.node_count();
        if count == 0 {
            return false;
        }
        let protected = [
            Some(self.dstar.start()),
            Some(self.dstar.goal()),
            self.pinned[0],
            self.pinned[1],
        ];
        for _ in 0..count.min(N) {
            let node = (self.recycle_cursor % count) as NodeId;
            self.recycle_cursor = self.recycle_cursor.wrapping_add(1);
            if !protected.contains(&Some(node)) && self.roadmap.is_recyclable(node) {
                self.roadmap.remove_node(node);
                self.dstar.reset_vertex(node);
                self.stats_recycled += 1;
                return true;
            }
        }
        false
    }

    /// Nodes recycled to make room so far.
    pub fn nodes_recycled(&self) -> u32 {
        self.stats_recycled
    }

    /// Inserts a node at `v` (with its surface partner), recycling a node first when the
    /// roadmap is full.
    fn insert_recycling(&mut self, v: Voxel) -> Result<NodeId, InsertError> {
        let full = InsertError::Capacity(CapacityExceeded::Nodes);
        match insert_with_partner(&mut self.roadmap, &self.map, &self.model, v) {
            Err(e) if e == full && self.recycle_one() => {
                if self.roadmap.mode() == super::graph::VehicleMode::Hybrid {
                    self.recycle_one(); // room for the partner too, if one can go
                }
                insert_with_partner(&mut self.roadmap, &self.map, &self.model, v)
            }
            other => other,
        }
    }

    /// Tells D* Lite about every edge of a node just inserted (each was infinite before).
    fn announce_new_node(&mut self, node: NodeId) -> Result<(), PlannerError> {
        let graph = CostedRoadmap {
            roadmap: &self.roadmap,
            model: &self.model,
        };
        for (other, class) in self.roadmap.neighbours(node) {
            for (u, v) in [(node, other), (other, node)] {
                let cost = self.roadmap.directed_cost(&self.model, u, v, class);
                self.dstar
                    .edge_cost_changed(&graph, u, v, INFINITE_COST, cost)?;
            }
        }
        Ok(())
    }

    /// One step of the edge-case procedure (paper Section III-C) while no finite path exists:
    /// the implicit voxel lattice ([`Lattice`]) searches from the vehicle's node to the goal,
    /// a bounded amount per call; a chain it finds becomes roadmap nodes
    /// ([`Self::trace_chain`]), so D* Lite then has a finite path; none found means every
    /// way is shut by confirmed rock: "no path". `max_expansions` bounds the D* Lite work.
    pub fn edge_case_step(&mut self, max_expansions: u32) -> Result<EdgeCaseStatus, PlannerError> {
        match self.plan(max_expansions)? {
            SearchStatus::BudgetExhausted => return Ok(EdgeCaseStatus::Continue),
            SearchStatus::Converged if self.path_cost().is_finite() => {
                self.trace = None;
                return Ok(EdgeCaseStatus::PathFound);
            }
            SearchStatus::Converged => {}
        }
        if let Some(trace) = self.trace {
            return self.trace_chain(trace);
        }
        let (Some(source), Some(target)) = (
            self.roadmap.voxel(self.dstar.start()),
            self.roadmap.voxel(self.dstar.goal()),
        ) else {
            return Ok(EdgeCaseStatus::NoPath);
        };
        if !self.lattice.is_for(source, target) {
            self.lattice
                .begin(&self.map, source, target, self.roadmap.mode());
        }
        match self.lattice.step(&self.map) {
            LatticeStatus::Searching => Ok(EdgeCaseStatus::Continue),
            LatticeStatus::Unreachable => Ok(EdgeCaseStatus::NoPath),
            LatticeStatus::QueueFull => Err(PlannerError::Capacity(CapacityExceeded::LatticeQueue)),
            LatticeStatus::Found(pass) => {
                let trace = Trace {
                    pass,
                    anchor: self.dstar.goal(),
                    cursor: target,
                    last_ok: None,
                    changed: false,
                };
                self.trace = Some(trace);
                self.trace_chain(trace)
            }
        }
    }

    /// Puts roadmap nodes along the lattice's chain from the goal back to the vehicle, at most
    /// [`LATTICE_TRACE_STEPS_PER_STEP`] chain voxels per call: each node as far along the
    /// chain from the previous one as a straight edge stays acceptable to the pass (free, or
    /// not blocked), within `r_MaxEdge` and vertical across the surface. Face neighbours
    /// always qualify, so the walk always advances.
    fn trace_chain(&mut self, mut trace: Trace) -> Result<EdgeCaseStatus, PlannerError> {
        let source = self.lattice.source();
        for _ in 0..LATTICE_TRACE_STEPS_PER_STEP {
            let Some(anchor) = self.roadmap.voxel(trace.anchor) else {
                break;
            };
            let next = if trace.cursor == source {
                None
            } else {
                self.lattice.toward_source(&self.map, trace.cursor)
            };
            let Some(next) = next else {
                // At the vehicle: join the last node to the vehicle's.
                let node = self.dstar.start();
                if let Some(v) = trace.last_ok.filter(|&v| v != source) {
                    let made = self.chain_node(v, trace.anchor)?;
                    trace.anchor = made;
                }
                trace.changed |=
                    self.roadmap
                        .connect(&self.map, &self.model, trace.anchor, node)?;
                return self.finish_trace(trace);
            };
            if self.acceptable(trace.pass, anchor, next) {
                trace.last_ok = Some(next);
                trace.cursor = next;
                continue;
            }
            // `next` is too far or not clear from the anchor: a node at the last good voxel.
            let Some(v) = trace.last_ok else {
                return Err(PlannerError::EdgeCaseStalled);
            };
            trace.anchor = self.chain_node(v, trace.anchor)?;
            trace.changed = true;
            trace.last_ok = None;
        }
        self.trace = Some(trace);
        Ok(EdgeCaseStatus::Continue)
    }

    fn finish_trace(&mut self, trace: Trace) -> Result<EdgeCaseStatus, PlannerError> {
        self.trace = None;
        self.lattice.reset();
        if !trace.changed {
            // The roadmap already holds the whole chain and still no finite path: a chain edge
            // the model does not price. Report it rather than loop.
            return Err(PlannerError::EdgeCaseStalled);
        }
        self.restart_search()?;
        Ok(EdgeCaseStatus::Continue)
    }

    /// The node at `v` (inserted with its surface partner when missing), joined to `anchor`.
    fn chain_node(&mut self, v: Voxel, anchor: NodeId) -> Result<NodeId, PlannerError> {
        let node = match self.insert_recycling(v) {
            Err(InsertError::Capacity(CapacityExceeded::Edges)) => self.roadmap.node_at(v),
            other => Some(other?),
        }
        .ok_or(PlannerError::Insert(InsertError::OutsideMap))?;
        self.roadmap.connect(&self.map, &self.model, anchor, node)?;
        Ok(node)
    }

    /// True when a straight edge `a - b` suits a chain of `pass`.
    fn acceptable(&self, pass: Pass, a: Voxel, b: Voxel) -> bool {
        if !self.roadmap.may_connect(a, b)
            || self.roadmap.base_cost(&self.model, a, b).is_none()
            || self.roadmap.base_cost(&self.model, b, a).is_none()
        {
            return false;
        }
        matches!(
            (classify_segment(&self.map, a, b), pass),
            (EdgeClass::Free, _)
                | (
                    EdgeClass::ThroughAssumedObstacle { .. },
                    Pass::ThroughAssumed
                )
        )
    }
}

/// Chain voxels the edge case's trace walks per call (bounded work).
pub const LATTICE_TRACE_STEPS_PER_STEP: usize = 256;

/// Where the trace of a lattice chain stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Trace {
    pass: Pass,
    /// The node the next one joins.
    anchor: NodeId,
    /// The chain voxel reached.
    cursor: Voxel,
    /// The farthest chain voxel a straight edge from the anchor reaches so far.
    last_ok: Option<Voxel>,
    /// True once a node or edge was added.
    changed: bool,
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used, clippy::needless_range_loop)]
mod tests {
    extern crate std;
    use super::*;
    use crate::planning::graph::{BoardRoadmap, CostPolicy, VehicleMode};
    use crate::planning::prm::{build_roadmap, equal_density_node_count};
    use crate::planning::test_support::{LinearModel, close, dijkstra, map_with};
    use crate::planning::voxel::Occupancy;
    use proptest::prelude::*;
    use std::boxed::Box;
    use std::vec;

    fn mode_of(n: u8) -> VehicleMode {
        [
            VehicleMode::Hybrid,
            VehicleMode::AirOnly,
            VehicleMode::WaterOnly,
        ][usize::from(n % 3)]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(60))]
        /// Every node is joined to its `MAX_NEW_EDGES` nearest admissible earlier nodes (within
        /// the radius, in the vehicle's media, vertical across the surface; ties by id) and
        /// to nothing else; surface nodes of a hybrid roadmap come with their partner.
        #[test]
        fn prm_joins_each_node_to_its_nearest_admissible_predecessors(
            nodes in 2usize..60, r in 1.0f32..3.0, mode in 0u8..3, last_air in 0i32..7, seed in any::<u64>(),
        ) {
            let map = map_with([12, 12, 8], last_air, &[]);
            let mode = mode_of(mode);
            let mut roadmap = Box::new(BoardRoadmap::new(&map, r, mode, CostPolicy::Modified, &LinearModel));
            let mut rng = Pcg32::seed_from_u64(seed);
            build_roadmap(&mut roadmap, &map, &LinearModel, nodes, &mut rng).expect("fits");
            prop_assume!(roadmap.capacity_exceeded().is_none());
            let level = map.water_level();
            let n = roadmap.node_count();
            let mut joined = vec![vec![false; n]; n];
            let mut edges = 0;
            for a in 0..n {
                for (b, _) in roadmap.neighbours(a as NodeId) {
                    prop_assert!(!joined[a][usize::from(b)], "edge twice");
                    joined[a][usize::from(b)] = true;
                    edges += 1;
                }
            }
            prop_assert_eq!(edges, 2 * roadmap.edge_count());
            let admissible = |va: Voxel, vb: Voxel| {
                let d = va.displacement_to(vb);
                let within = ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as f64) <= f64::from(r) * f64::from(r);
                let same_medium = level.medium_of(va) == level.medium_of(vb);
                within && (same_medium || (d[0] == 0 && d[1] == 0))
            };
            let mut expected = vec![vec![false; n]; n];
            for a in 0..n {
                let va = roadmap.voxel(a as NodeId).expect("node");
                prop_assert!(mode.allows(level.medium_of(va)));
                let mut earlier: std::vec::Vec<(i64, usize)> = (0..a)
                    .map(|b| (roadmap.voxel(b as NodeId).expect("node"), b))
                    .filter(|&(vb, _)| vb != va && admissible(va, vb))
                    .map(|(vb, b)| (va.distance_squared(vb), b))
                    .collect();
                earlier.sort_unstable();
                for &(_, b) in earlier.iter().take(crate::planning::graph::MAX_NEW_EDGES) {
                    expected[a][b] = true;
                    expected[b][a] = true;
                }
                if mode == VehicleMode::Hybrid && let Some(w) = crate::planning::prm::transition_partner(level, va) {
                    prop_assert!(roadmap.node_at(w).is_some(), "{:?} has no partner", va);
                }
            }
            prop_assert_eq!(joined, expected);
        }

        #[test]
        fn planner_equals_dijkstra_after_map_changes(
            assumed in proptest::collection::vec(proptest::array::uniform3(0i32..10), 0..60),
            seed in any::<u64>(),
            changes in proptest::collection::vec((proptest::array::uniform3(0i32..10), 0u8..3, any::<bool>()), 1..15),
            plain in any::<bool>(),
        ) {
            let assumed: std::vec::Vec<Voxel> = assumed.into_iter().map(|c| Voxel::new(c[0], c[1], c[2] % 4)).collect();
            let map = map_with([10, 10, 4], 1, &assumed);
            let policy = if plain { CostPolicy::Plain } else { CostPolicy::Modified };
            let mut roadmap = Box::new(BoardRoadmap::new(&map, 2.0, VehicleMode::Hybrid, policy, &LinearModel));
            let mut rng = Pcg32::seed_from_u64(seed);
            build_roadmap(&mut roadmap, &map, &LinearModel, 40, &mut rng).expect("fits");
            let mut planner = Box::new(Planner::new(map, *roadmap, LinearModel, seed));
            planner.set_mission(Voxel::new(0, 0, 0), Voxel::new(9, 9, 3)).expect("fits");
            for (c, state, moves) in changes {
                planner.plan(u32::MAX).expect("plans");
                let graph = planner.graph();
                let d = planner.dstar();
                let expected = dijkstra(&graph, planner.roadmap().node_count(), d.start(), d.goal());
                prop_assert!(close(planner.path_cost(), expected), "{} vs {}", planner.path_cost(), expected);
                if moves
                    && let Some(next) = d.next_node(&graph, d.start()) {
                        planner.advance_to(next).expect("moves");
                    }
                let state = [VoxelState::ConfirmedFree, VoxelState::ConfirmedObstacle, VoxelState::AssumedObstacle][usize::from(state)];
                planner.set_voxel(Voxel::new(c[0], c[1], c[2] % 4), state).expect("updates");
            }
        }
        /// Range scans as a faulty sensor may deliver them (negative, NaN, infinite or huge
        /// distances, hits anywhere), taken anywhere (outside the map too): sensing returns a
        /// result or a reported error, never panics, and afterwards the planner still finds
        /// exactly the cheapest path of its own graph (the Dijkstra oracle).
        #[test]
        fn hostile_range_scans_leave_a_consistent_planner(
            seed in any::<u64>(),
            scans in proptest::collection::vec(
                (proptest::array::uniform3(-2i32..12), proptest::collection::vec((prop_oneof![
                    Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(-1.0f32),
                    Just(1.0e30f32), 0.0f32..8.0,
                ], any::<bool>()), crate::hal::RANGE_RAYS)),
                1..6),
        ) {
            let map = map_with([10, 10, 4], 1, &[]);
            let mut roadmap = Box::new(BoardRoadmap::new(&map, 2.0, VehicleMode::Hybrid, CostPolicy::Modified, &LinearModel));
            let mut rng = Pcg32::seed_from_u64(seed);
            build_roadmap(&mut roadmap, &map, &LinearModel, 40, &mut rng).expect("fits");
            let mut planner = Box::new(Planner::new(map, *roadmap, LinearModel, seed));
            planner.set_mission(Voxel::new(0, 0, 0), Voxel::new(9, 9, 3)).expect("fits");
            for (at, rays) in scans {
                let mut scan = RangeScan::default();
                for (reading, (distance, hit)) in scan.rays.iter_mut().zip(rays) {
                    *reading = crate::hal::RangeReading { distance, hit };
                }
                let _ = planner.sense(Voxel::new(at[0], at[1], at[2]), &scan, 6.0);
                prop_assert!(planner.roadmap().node_count() <= BOARD_ROADMAP_NODES);
                planner.plan(u32::MAX).expect("plans");
                prop_assert!(!planner.path_cost().is_nan());
                let graph = planner.graph();
                let d = planner.dstar();
                let expected = dijkstra(&graph, planner.roadmap().node_count(), d.start(), d.goal());
                prop_assert!(close(planner.path_cost(), expected), "{} vs {}", planner.path_cost(), expected);
            }
        }
    }

    /// Paper Fig. 5 in 2D: the prior map's only passage through a wall is in truth blocked,
    /// while an assumed-obstacle voxel of the wall is in truth free.
    fn fig5(policy: CostPolicy) -> Box<Planner<LinearModel>> {
        let wall: std::vec::Vec<Voxel> = (1..5).map(|j| Voxel::new(5, j, 0)).collect();
        let map = map_with([10, 5, 1], 0, &wall);
        let mut roadmap = Box::new(BoardRoadmap::new(
            &map,
            1.5,
            VehicleMode::AirOnly,
            policy,
            &LinearModel,
        ));
        for index in 0..map.voxel_count() {
            roadmap
                .insert_node(
                    &map,
                    &LinearModel,
                    map.voxel_at_index(index).expect("in map"),
                )
                .expect("fits");
        }
        let mut planner = Box::new(Planner::new(map, *roadmap, LinearModel, 7));
        planner
            .set_mission(Voxel::new(0, 2, 0), Voxel::new(9, 2, 0))
            .expect("fits");
        planner.plan(u32::MAX).expect("plans");
        assert!(
            planner.path_cost() < planner.roadmap().c_large(),
            "prior path through the gap"
        );
        // Sensing finds the gap blocked.
        planner
            .set_voxel(Voxel::new(5, 0, 0), VoxelState::ConfirmedObstacle)
            .expect("updates");
        planner.plan(u32::MAX).expect("plans");
        planner
    }

    #[test]
    fn fig5_plain_dstar_finds_no_path_cost_modified_does() {
        let plain = fig5(CostPolicy::Plain);
        assert!(
            plain.path_cost().is_infinite(),
            "plain D* Lite concludes no path"
        );
        let mut path = Vec::new();
        assert_eq!(plain.path(&mut path), Err(PathError::NoPath));

        let mut modified = fig5(CostPolicy::Modified);
        let c_large = modified.roadmap().c_large();
        assert!(modified.path_cost().is_finite() && modified.path_cost() >= c_large);
        // Exploring the wall: voxel (5,3) turns out free, the rest of the wall is confirmed.
        for j in [1, 2, 4] {
            modified
                .set_voxel(Voxel::new(5, j, 0), VoxelState::ConfirmedObstacle)
                .expect("updates");
        }
        modified
            .set_voxel(Voxel::new(5, 3, 0), VoxelState::ConfirmedFree)
            .expect("updates");
        modified.plan(u32::MAX).expect("plans");
        assert!(modified.path_cost() < c_large);
        modified.path(&mut path).expect("path");
        let through: std::vec::Vec<Voxel> = path
            .iter()
            .filter_map(|&n| modified.roadmap().voxel(n))
            .filter(|v| v.i == 5)
            .collect();
        assert_eq!(through, [Voxel::new(5, 3, 0)]);
        let expected = dijkstra(
            &modified.graph(),
            modified.roadmap().node_count(),
            modified.dstar().start(),
            modified.dstar().goal(),
        );
        assert!(close(modified.path_cost(), expected));
    }

    /// Fills `roadmap` (node radius 0: no edges) with as many nodes as it holds; the next one
    /// is refused as a full container.
    fn fill_to_capacity<const N: usize, const E: usize, const D: usize>(
        roadmap: &mut Roadmap<N, E, D>,
        map: &VoxelMap,
    ) {
        assert_eq!(Roadmap::<N, E, D>::NODES, N);
        assert_eq!(roadmap.free_edge_chunks(), edge_pool_chunks(N));
        for index in 0..N {
            let v = map.voxel_at_index(index).expect("in map");
            roadmap.insert_node(map, &LinearModel, v).expect("fits");
        }
        assert_eq!(roadmap.capacity_exceeded(), None);
        let extra = map.voxel_at_index(N).expect("in map");
        assert_eq!(
            roadmap.insert_node(map, &LinearModel, extra),
            Err(InsertError::Capacity(CapacityExceeded::Nodes))
        );
        assert_eq!(roadmap.node_count(), N);
    }

    /// The capacity is the roadmap's const parameter: the large roadmap holds twice the
    /// board's nodes and edge chunks, the board's keeps its size.
    #[test]
    fn the_large_roadmap_holds_twice_the_boards_nodes() {
        use crate::planning::graph::{LARGE_ROADMAP_NODES, LargeRoadmap};
        let map = map_with([64, 64, 16], 7, &[]);
        let (mode, policy) = (VehicleMode::Hybrid, CostPolicy::Modified);
        let mut board = Box::new(BoardRoadmap::new(&map, 0.0, mode, policy, &LinearModel));
        fill_to_capacity(&mut board, &map);
        let mut large = Box::new(LargeRoadmap::new(&map, 0.0, mode, policy, &LinearModel));
        fill_to_capacity(&mut large, &map);
        assert_eq!(LARGE_ROADMAP_NODES, 2 * BOARD_ROADMAP_NODES);
        // Everything but the bucket grid (2 KiB) and the fixed fields doubles.
        let (b, l) = (
            core::mem::size_of::<BoardRoadmap>(),
            core::mem::size_of::<LargeRoadmap>(),
        );
        assert!(l > 2 * b - 4096 && l < 2 * b, "{b} B, {l} B");
    }

    #[test]
    fn capacity_overflow_is_reported() {
        let map = map_with([64, 64, 16], 7, &[]);
        let mut roadmap = Box::new(BoardRoadmap::new(
            &map,
            0.0,
            VehicleMode::Hybrid,
            CostPolicy::Modified,
            &LinearModel,
        ));
        for index in 0..BOARD_ROADMAP_NODES {
            roadmap
                .insert_node(
                    &map,
                    &LinearModel,
                    map.voxel_at_index(index).expect("in map"),
                )
                .expect("fits");
        }
        assert_eq!(roadmap.capacity_exceeded(), None);
        let extra = map.voxel_at_index(BOARD_ROADMAP_NODES).expect("in map");
        assert_eq!(
            roadmap.insert_node(&map, &LinearModel, extra),
            Err(InsertError::Capacity(CapacityExceeded::Nodes))
        );
        assert_eq!(roadmap.capacity_exceeded(), Some(CapacityExceeded::Nodes));
        assert_eq!(roadmap.node_count(), BOARD_ROADMAP_NODES);

        // Every voxel of a dense block joined to its nearest within 3 m: the shared edge pool
        // fills; the node that met the full pool is kept with the edges it got, reported.
        let mut dense = Box::new(BoardRoadmap::new(
            &map,
            3.0,
            VehicleMode::AirOnly,
            CostPolicy::Modified,
            &LinearModel,
        ));
        let mut last = Ok(0);
        for index in 0..BOARD_ROADMAP_NODES {
            last = dense.insert_node(
                &map,
                &LinearModel,
                map.voxel_at_index(index).expect("in map"),
            );
            if last.is_err() {
                break;
            }
        }
        assert_eq!(last, Err(InsertError::Capacity(CapacityExceeded::Edges)));
        assert_eq!(dense.capacity_exceeded(), Some(CapacityExceeded::Edges));
        assert!(
            dense.free_edge_chunks() <= 1,
            "an edge needs at most 2 chunks"
        );
        assert_eq!(
            roadmap.insert_node(&map, &LinearModel, Voxel::new(64, 0, 0)),
            Err(InsertError::OutsideMap)
        );
    }

    /// The corridor: a 3 x 3 corridor 48 voxels long with every voxel a node. With a
    /// per-node degree cap and edges refused at a full end, 118 of its 432 nodes were stranded;
    /// with the shared pool every node has edges and all form one component.
    #[test]
    fn corridor_with_every_voxel_a_node_strands_none() {
        let map = map_with([48, 3, 3], 2, &[]);
        let mut roadmap = Box::new(BoardRoadmap::new(
            &map,
            4.0,
            VehicleMode::AirOnly,
            CostPolicy::Modified,
            &LinearModel,
        ));
        for index in 0..map.voxel_count() {
            let v = map.voxel_at_index(index).expect("in map");
            roadmap.insert_node(&map, &LinearModel, v).expect("fits");
        }
        let n = roadmap.node_count();
        assert_eq!(n, 432);
        let mut seen = vec![false; n];
        let mut stack = vec![0u16];
        seen[0] = true;
        while let Some(u) = stack.pop() {
            for (v, class) in roadmap.neighbours(u) {
                assert_eq!(class, EdgeClass::Free);
                if !seen[usize::from(v)] {
                    seen[usize::from(v)] = true;
                    stack.push(v);
                }
            }
        }
        assert!(seen.iter().all(|&s| s), "stranded nodes");
        assert!(
            (0..n).all(|u| roadmap.degree(u as NodeId) >= crate::planning::graph::MAX_NEW_EDGES)
        );
    }

    /// A 12 x 3 x 1 air corridor with an empty roadmap, mission from one end to the other.
    fn corridor_planner() -> Box<Planner<LinearModel>> {
        let map = map_with([12, 3, 1], 0, &[]);
        let roadmap = Box::new(BoardRoadmap::new(
            &map,
            1.5,
            VehicleMode::AirOnly,
            CostPolicy::Modified,
            &LinearModel,
        ));
        let mut planner = Box::new(Planner::new(map, *roadmap, LinearModel, 3));
        planner
            .set_mission(Voxel::new(0, 1, 0), Voxel::new(11, 1, 0))
            .expect("fits");
        planner
    }

    #[test]
    fn edge_case_procedure_adds_sensed_voxels_until_a_path_or_none() {
        for blocked in [false, true] {
            let mut planner = corridor_planner();
            for index in 0..planner.map().voxel_count() {
                let v = planner.map().voxel_at_index(index).expect("in map");
                let state = if blocked && v.i == 6 {
                    VoxelState::ConfirmedObstacle
                } else {
                    VoxelState::ConfirmedFree
                };
                planner.set_voxel(v, state).expect("updates");
            }
            let mut status = EdgeCaseStatus::Continue;
            let mut steps = 0;
            while status == EdgeCaseStatus::Continue {
                status = planner.edge_case_step(u32::MAX).expect("fits");
                steps += 1;
                assert!(steps < 100);
            }
            assert_eq!(
                status,
                if blocked {
                    EdgeCaseStatus::NoPath
                } else {
                    EdgeCaseStatus::PathFound
                }
            );
        }
    }

    /// The voxels of the planner's current path, start first.
    fn path_voxels(planner: &Planner<LinearModel>) -> std::vec::Vec<Voxel> {
        let mut path = Vec::new();
        planner.path(&mut path).expect("path");
        path.iter()
            .filter_map(|&n| planner.roadmap().voxel(n))
            .collect()
    }

    fn run_edge_case(planner: &mut Planner<LinearModel>) -> EdgeCaseStatus {
        for _ in 0..1000 {
            let status = planner.edge_case_step(u32::MAX).expect("fits");
            if status != EdgeCaseStatus::Continue {
                return status;
            }
        }
        panic!("the edge case did not end");
    }

    /// Sensed: i <= 5 free, the wall i = 6 confirmed except its unsensed gap at j = 1; beyond,
    /// nothing sensed and no node. The lattice goes on past the sensed set through the gap
    /// (S_all grows as the vehicle moves), and the chain it leaves in the roadmap is the path.
    #[test]
    fn edge_case_finds_the_way_through_an_unsensed_gap() {
        let mut planner = corridor_planner();
        for index in 0..planner.map().voxel_count() {
            let v = planner.map().voxel_at_index(index).expect("in map");
            let state = match (v.i, v.j) {
                (0..=5, _) => VoxelState::ConfirmedFree,
                (6, 0 | 2) => VoxelState::ConfirmedObstacle,
                _ => continue,
            };
            planner.set_voxel(v, state).expect("updates");
        }
        assert_eq!(run_edge_case(&mut planner), EdgeCaseStatus::PathFound);
        let voxels = path_voxels(&planner);
        assert!(voxels.contains(&Voxel::new(6, 1, 0)), "{voxels:?}");
        assert!(planner.path_cost() < planner.roadmap().c_large());
        let expected = dijkstra(
            &planner.graph(),
            planner.roadmap().node_count(),
            planner.dstar().start(),
            planner.dstar().goal(),
        );
        assert!(close(planner.path_cost(), expected));
        // Confirm the gap as rock too: now the map proves that no way exists.
        planner
            .set_voxel(Voxel::new(6, 1, 0), VoxelState::ConfirmedObstacle)
            .expect("updates");
        assert_eq!(run_edge_case(&mut planner), EdgeCaseStatus::NoPath);
    }

    /// The sealed shallow start: the vehicle starts two voxels under water in a
    /// pocket of confirmed rock whose only way out is straight up through the surface. No
    /// roadmap node is near; the lattice finds the way up and the path crosses vertically.
    #[test]
    fn sealed_shallow_start_finds_the_way_up() {
        let mut map = map_with([8, 1, 4], 1, &[]);
        for v in [Voxel::new(1, 0, 2), Voxel::new(1, 0, 3)] {
            map.set_state(v, VoxelState::ConfirmedObstacle);
        }
        for i in 2..8 {
            for k in 2..4 {
                map.set_state(Voxel::new(i, 0, k), VoxelState::ConfirmedObstacle);
            }
        }
        let roadmap = Box::new(BoardRoadmap::new(
            &map,
            1.5,
            VehicleMode::Hybrid,
            CostPolicy::Modified,
            &LinearModel,
        ));
        let mut planner = Box::new(Planner::new(map, *roadmap, LinearModel, 5));
        planner
            .set_mission(Voxel::new(0, 0, 3), Voxel::new(7, 0, 0))
            .expect("fits");
        assert_eq!(run_edge_case(&mut planner), EdgeCaseStatus::PathFound);
        let voxels = path_voxels(&planner);
        let level = planner.map().water_level();
        let crossings: std::vec::Vec<_> = voxels
            .windows(2)
            .filter(|w| level.medium_of(w[0]) != level.medium_of(w[1]))
            .collect();
        assert_eq!(crossings.len(), 1, "{voxels:?}");
        assert_eq!(
            (crossings[0][0].i, crossings[0][1].i),
            (0, 0),
            "vertical at i = 0"
        );
    }

    #[test]
    fn equal_density_restricts_to_the_medium() {
        let map = map_with([10, 10, 8], 5, &[]);
        assert_eq!(
            equal_density_node_count(&map, VehicleMode::Hybrid, 400),
            400
        );
        assert_eq!(
            equal_density_node_count(&map, VehicleMode::AirOnly, 400),
            300
        );
        assert_eq!(
            equal_density_node_count(&map, VehicleMode::WaterOnly, 400),
            100
        );
    }
}

#[cfg(test)]
mod ram_budget {
    extern crate std;
    use super::*;
    use crate::planning::energy::EnergyTable;
    use crate::planning::graph::BoardRoadmap;

    /// The planner's static RAM budget on the STM32F405: 112 KiB of its 128 KiB SRAM, the
    /// other 16 KiB left for DMA buffers (the flight stack and the stacks live in CCM).
    pub const PLANNER_RAM_BUDGET_BYTES: usize = 112 * 1024;

    /// Static RAM of the planner's structures at the default capacities.
    #[test]
    fn map_graph_lattice_and_dstar_fit_the_planner_budget() {
        let map = core::mem::size_of::<VoxelMap>();
        let roadmap = core::mem::size_of::<BoardRoadmap>();
        let dstar = core::mem::size_of::<DStarLite<BOARD_ROADMAP_NODES>>();
        let lattice = core::mem::size_of::<Lattice>();
        let planner = core::mem::size_of::<Planner<EnergyTable<'static>>>();
        let mission = core::mem::size_of::<crate::mission::Mission<EnergyTable<'static>>>();
        std::println!(
            "RAM: map {map} B, roadmap {roadmap} B, D* Lite {dstar} B, lattice {lattice} B, \
             planner {planner} B, mission {mission} B"
        );
        assert!(map + roadmap + dstar + lattice <= planner);
        assert!(mission <= PLANNER_RAM_BUDGET_BYTES, "{mission} B");
    }
}
