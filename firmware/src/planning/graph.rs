//! The roadmap graph `G` (paper Section III-B): fixed-capacity node and edge storage, a
//! bucket grid over integer voxels for the radius search, the edge classes of the cost
//! modification and the edge costs D* Lite sees.

use heapless::Vec;
use shared::Medium;

use super::dstar::{INFINITE_COST, NodeId, PlanningGraph};
use super::supercover::visit_supercover;
use super::voxel::{Occupancy, Voxel, VoxelMap, VoxelState, WaterLevel};

/// Node capacity of the roadmap: 1024 on the flight controller (the planner then takes
/// 127 KiB of the STM32F405's 128 KiB SRAM, docs/performance.md).
#[cfg(not(feature = "large-roadmap"))]
pub const MAX_NODES: usize = 1024;
/// Node capacity of the roadmap with the `large-roadmap` feature: twice the board's, for the
/// campaign on a PC, where RAM does not bound the paper's planner (docs/reproduction.md).
#[cfg(feature = "large-roadmap")]
pub const MAX_NODES: usize = 2048;
/// Most edges one node can have.
pub const MAX_DEGREE: usize = 16;
/// Edge capacity of the roadmap (undirected edges, each with a cost per direction).
pub const MAX_EDGES: usize = MAX_NODES * MAX_DEGREE / 2;
/// Cells of the neighbour-search bucket grid.
pub const MAX_BUCKETS: usize = 1024;

const NO_NODE: u16 = u16::MAX;

/// How the vehicle is moving at one end of an edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EndState {
    /// At rest (the mission's start and goal, both ends of a surface transition, a hold).
    Rest,
    /// Passing the node at the speed the receding 3-node trajectory reaches there.
    Pass,
}

/// The motion states at the two ends of a flown edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EdgeEnds {
    /// State at the edge's first node.
    pub entry: EndState,
    /// State at the edge's last node.
    pub exit: EndState,
}

impl EdgeEnds {
    /// From rest to rest: the stop-stop maneuver of paper Section II-E.
    pub const STOP_STOP: EdgeEnds = EdgeEnds {
        entry: EndState::Rest,
        exit: EndState::Rest,
    };
}

/// Energy of edges (paper Sections II-F, III-B): the stop-stop maneuvers, and what the planner
/// and the prediction of a flown path use. The real energy table plugs in here. Planning
/// costs must be at least [`Self::least_energy_per_metre`] times the edge length so the
/// D* Lite heuristic stays consistent.
pub trait EdgeCostModel {
    /// Energy, J, of a stop-stop manoeuvre by `displacement` voxels inside `medium`;
    /// `None` outside the table's reach.
    fn stop_stop_energy(&self, displacement: [i32; 3], medium: Medium) -> Option<f32>;
    /// Energy, J, of the vertical transition from `from` to `to` across the surface at
    /// `level` (same `i`, `j`); `None` outside the table's reach.
    fn transition_energy(&self, from: Voxel, to: Voxel, level: WaterLevel) -> Option<f32>;
    /// Least planning cost per metre over every edge the model prices, J/m.
    fn least_energy_per_metre(&self) -> f32;
    /// Greatest planning cost per metre over every edge the model prices, J/m.
    fn greatest_energy_per_metre(&self) -> f32;

    /// Energy, J, of the edge `from -> to` flown with the end states `ends`: the prediction
    /// of a flown edge. A model that knows only stop-stop maneuvers prices every edge from
    /// rest to rest.
    fn flown_edge_energy(
        &self,
        from: Voxel,
        to: Voxel,
        level: WaterLevel,
        ends: EdgeEnds,
    ) -> Option<f32> {
        let _ = ends;
        stop_stop_edge_energy(self, from, to, level)
    }

    /// The cost D* Lite sees for the edge `from -> to`, J (before the cost modification).
    /// By default the stop-stop energy.
    fn planning_energy(&self, from: Voxel, to: Voxel, level: WaterLevel) -> Option<f32> {
        stop_stop_edge_energy(self, from, to, level)
    }
}

/// Stop-stop energy of the edge `from -> to` by `model`: inside one medium, or the vertical
/// transition across the surface at `level`.
pub fn stop_stop_edge_energy<M: EdgeCostModel + ?Sized>(
    model: &M,
    from: Voxel,
    to: Voxel,
    level: WaterLevel,
) -> Option<f32> {
    let (ma, mb) = (level.medium_of(from), level.medium_of(to));
    if ma == mb {
        model.stop_stop_energy(from.displacement_to(to), ma)
    } else {
        model.transition_energy(from, to, level)
    }
}

/// Which voxels the vehicle may use (paper Section IV: hybrid, air-only, water-only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VehicleMode {
    /// Air and water, with vertical transitions.
    Hybrid,
    /// Air voxels only.
    AirOnly,
    /// Water voxels only.
    WaterOnly,
}

impl VehicleMode {
    /// True when the vehicle may occupy a voxel of `medium`.
    pub fn allows(self, medium: Medium) -> bool {
        match self {
            VehicleMode::Hybrid => true,
            VehicleMode::AirOnly => medium == Medium::Air,
            VehicleMode::WaterOnly => medium == Medium::Water,
        }
    }
}

/// How assumed obstacles are priced (paper Section III-B).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CostPolicy {
    /// The cost modification: an edge through an assumed obstacle costs `C_large`.
    Modified,
    /// Plain D* Lite on a PRM: an edge through any obstacle is infinite.
    Plain,
}

/// What an edge's supercover touches in the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum EdgeClass {
    /// Only free (prior or confirmed) voxels.
    #[default]
    Free,
    /// An assumed obstacle, no confirmed one.
    ThroughAssumedObstacle,
    /// A confirmed obstacle or a voxel outside the map.
    Blocked,
}

/// Classifies the segment between two voxel centres against `map`.
pub fn classify_segment(map: &VoxelMap, a: Voxel, b: Voxel) -> EdgeClass {
    let mut class = EdgeClass::Free;
    visit_supercover(a, b, |v| match map.state(v) {
        None | Some(VoxelState::ConfirmedObstacle) => {
            class = EdgeClass::Blocked;
            false
        }
        Some(VoxelState::AssumedObstacle) => {
            class = EdgeClass::ThroughAssumedObstacle;
            true
        }
        Some(_) => true,
    });
    class
}

/// A roadmap container that ran out of room; the roadmap stays usable without the item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapacityExceeded {
    /// [`MAX_NODES`] nodes already.
    Nodes,
    /// [`MAX_EDGES`] edges already.
    Edges,
    /// A node already has [`MAX_DEGREE`] edges.
    Degree {
        /// The full node.
        node: NodeId,
    },
}

/// Why a node could not be inserted (fully).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InsertError {
    /// The voxel lies outside the map.
    OutsideMap,
    /// A container is full (also kept in [`Roadmap::capacity_exceeded`]).
    Capacity(CapacityExceeded),
}

/// The roadmap: nodes (one voxel each), undirected edges each priced per direction, and
/// the bucket grid. Edges are stored once with their [`EdgeClass`]; costs are looked up
/// from the cost model when D* Lite asks.
#[derive(Debug, Clone)]
pub struct Roadmap {
    nodes: Vec<Voxel, MAX_NODES>,
    degree: [u8; MAX_NODES],
    adjacency: [[u16; MAX_DEGREE]; MAX_NODES],
    edge_ends: Vec<[NodeId; 2], MAX_EDGES>,
    edge_class: [EdgeClass; MAX_EDGES],
    bucket_head: [u16; MAX_BUCKETS],
    next_in_bucket: [u16; MAX_NODES],
    bucket_edge: i32,
    bucket_dims: [i32; 3],
    r_max_edge_sq: i64,
    r_max_edge_m: f32,
    level: WaterLevel,
    mode: VehicleMode,
    policy: CostPolicy,
    c_large: f32,
    capacity_exceeded: Option<CapacityExceeded>,
}

impl Roadmap {
    /// An empty roadmap over `map` whose nodes connect within `r_max_edge_m` (m); `C_large`
    /// is 1.5 times twice the largest map dimension at the model's greatest energy per metre.
    pub fn new(
        map: &VoxelMap,
        r_max_edge_m: f32,
        mode: VehicleMode,
        policy: CostPolicy,
        model: &impl EdgeCostModel,
    ) -> Self {
        let dims = map.dims();
        let r = if r_max_edge_m.is_finite() {
            r_max_edge_m.max(0.0)
        } else {
            0.0
        };
        let mut bucket_edge = (libm::ceilf(r) as i32).max(1);
        let bucket_dims = |edge: i32| -> [i32; 3] {
            core::array::from_fn(|x| (dims[x] as i32 + edge - 1) / edge)
        };
        while bucket_dims(bucket_edge)
            .iter()
            .map(|&d| d as usize)
            .product::<usize>()
            > MAX_BUCKETS
        {
            bucket_edge += 1;
        }
        let largest_m = dims.iter().copied().max().unwrap_or(1) as f32;
        let mut roadmap = Self {
            nodes: Vec::new(),
            degree: [0; MAX_NODES],
            adjacency: [[0; MAX_DEGREE]; MAX_NODES],
            edge_ends: Vec::new(),
            edge_class: [EdgeClass::Free; MAX_EDGES],
            bucket_head: [NO_NODE; MAX_BUCKETS],
            next_in_bucket: [NO_NODE; MAX_NODES],
            bucket_edge,
            bucket_dims: bucket_dims(bucket_edge),
            r_max_edge_sq: libm::floorf(r * r) as i64,
            r_max_edge_m: r,
            level: map.water_level(),
            mode,
            policy,
            c_large: 1.5 * 2.0 * largest_m * model.greatest_energy_per_metre(),
            capacity_exceeded: None,
        };
        roadmap.r_max_edge_sq = roadmap.r_max_edge_sq.max(0);
        roadmap
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.edge_ends.len()
    }

    /// The voxel of `node`.
    pub fn voxel(&self, node: NodeId) -> Option<Voxel> {
        self.nodes.get(usize::from(node)).copied()
    }

    /// The vehicle mode the roadmap was sampled for.
    pub fn mode(&self) -> VehicleMode {
        self.mode
    }

    /// Connection radius, m.
    pub fn r_max_edge_m(&self) -> f32 {
        self.r_max_edge_m
    }

    /// `C_large` of the cost modification, J.
    pub fn c_large(&self) -> f32 {
        self.c_large
    }

    /// The first container that ran out of room, if any (reported, never a panic).
    pub fn capacity_exceeded(&self) -> Option<CapacityExceeded> {
        self.capacity_exceeded
    }

    /// The two nodes of edge `edge`.
    pub fn edge_ends(&self, edge: u16) -> Option<[NodeId; 2]> {
        self.edge_ends.get(usize::from(edge)).copied()
    }

    /// The class of edge `edge`.
    pub fn edge_class(&self, edge: u16) -> Option<EdgeClass> {
        self.edge_class.get(usize::from(edge)).copied()
    }

    /// Edge ids incident to `node`.
    pub fn incident_edges(&self, node: NodeId) -> &[u16] {
        let degree = usize::from(self.degree.get(usize::from(node)).copied().unwrap_or(0));
        self.adjacency
            .get(usize::from(node))
            .and_then(|row| row.get(..degree))
            .unwrap_or(&[])
    }

    fn bucket_of(&self, v: Voxel) -> Option<usize> {
        let c = v.to_array();
        let mut index = 0usize;
        for axis in (0..3).rev() {
            let b = c[axis].div_euclid(self.bucket_edge);
            if b < 0 || b >= self.bucket_dims[axis] {
                return None;
            }
            index = index * self.bucket_dims[axis] as usize + b as usize;
        }
        Some(index)
    }

    /// Calls `visit(node)` for every node within `radius_sq` (voxels^2) of `centre`.
    pub fn for_each_node_within(
        &self,
        centre: Voxel,
        radius_sq: i64,
        mut visit: impl FnMut(NodeId),
    ) {
        let reach = libm::ceil(libm::sqrt(radius_sq.max(0) as f64)) as i32;
        let c = centre.to_array();
        let lo: [i32; 3] = core::array::from_fn(|x| {
            (c[x].saturating_sub(reach))
                .div_euclid(self.bucket_edge)
                .max(0)
        });
        let hi: [i32; 3] = core::array::from_fn(|x| {
            (c[x].saturating_add(reach))
                .div_euclid(self.bucket_edge)
                .min(self.bucket_dims[x] - 1)
        });
        for bk in lo[2]..=hi[2] {
            for bj in lo[1]..=hi[1] {
                for bi in lo[0]..=hi[0] {
                    let bucket =
                        ((bk * self.bucket_dims[1] + bj) * self.bucket_dims[0] + bi) as usize;
                    let mut node = self.bucket_head.get(bucket).copied().unwrap_or(NO_NODE);
                    while node != NO_NODE {
                        if self
                            .voxel(node)
                            .is_some_and(|v| v.distance_squared(centre) <= radius_sq)
                        {
                            visit(node);
                        }
                        node = self
                            .next_in_bucket
                            .get(usize::from(node))
                            .copied()
                            .unwrap_or(NO_NODE);
                    }
                }
            }
        }
    }

    /// The node at voxel `v`, if any.
    pub fn node_at(&self, v: Voxel) -> Option<NodeId> {
        let mut found = None;
        self.for_each_node_within(v, 0, |n| found = Some(n));
        found
    }

    /// True when `a` and `b` may be joined: within the radius, in the vehicle's media,
    /// vertical when they lie in different media (paper Section III-B).
    pub fn may_connect(&self, a: Voxel, b: Voxel) -> bool {
        let (ma, mb) = (self.level.medium_of(a), self.level.medium_of(b));
        a != b
            && a.distance_squared(b) <= self.r_max_edge_sq
            && self.mode.allows(ma)
            && self.mode.allows(mb)
            && (ma == mb || (a.i == b.i && a.j == b.j))
    }

    /// Planning energy from `a` to `b` by the model, before the cost modification.
    pub fn base_cost(&self, model: &impl EdgeCostModel, a: Voxel, b: Voxel) -> Option<f32> {
        model.planning_energy(a, b, self.level)
    }

    /// Cost of traversing an edge of `class` whose planning energy is `base`.
    pub fn modified_cost(&self, class: EdgeClass, base: f32) -> f32 {
        match (class, self.policy) {
            (EdgeClass::Free, _) => base,
            (EdgeClass::ThroughAssumedObstacle, CostPolicy::Modified) => self.c_large,
            _ => INFINITE_COST,
        }
    }

    /// Adds a node at `v` and joins it to every node it may connect to whose edge the model
    /// prices in both directions; returns the node. An existing node at `v` is returned as
    /// it is. On a full container the state is recorded and returned; a node added before
    /// its edges filled up keeps the edges it got.
    pub fn insert_node(
        &mut self,
        map: &VoxelMap,
        model: &impl EdgeCostModel,
        v: Voxel,
    ) -> Result<NodeId, InsertError> {
        if let Some(existing) = self.node_at(v) {
            return Ok(existing);
        }
        let Some(bucket) = self.bucket_of(v).filter(|_| map.in_bounds(v)) else {
            return Err(InsertError::OutsideMap);
        };
        let node = self.nodes.len() as NodeId;
        if self.nodes.push(v).is_err() {
            return self.fail(CapacityExceeded::Nodes);
        }
        let mut neighbours: Vec<NodeId, MAX_DEGREE> = Vec::new();
        let mut overflow = None;
        self.for_each_node_within(v, self.r_max_edge_sq, |other| {
            let Some(w) = self.voxel(other) else { return };
            if other == node || !self.may_connect(v, w) {
                return;
            }
            if self.base_cost(model, v, w).is_none() || self.base_cost(model, w, v).is_none() {
                return;
            }
            if neighbours.push(other).is_err() && overflow.is_none() {
                overflow = Some(CapacityExceeded::Degree { node });
            }
        });
        // Link into the bucket only now so the search above never meets the node itself.
        if let (Some(next), Some(head)) = (
            self.next_in_bucket.get_mut(usize::from(node)),
            self.bucket_head.get_mut(bucket),
        ) {
            *next = *head;
            *head = node;
        }
        for other in neighbours {
            if let Err(e) = self.add_edge(map, node, other) {
                overflow.get_or_insert(e);
            }
        }
        match overflow {
            Some(e) => self.fail(e),
            None => Ok(node),
        }
    }

    fn fail<T>(&mut self, e: CapacityExceeded) -> Result<T, InsertError> {
        self.capacity_exceeded.get_or_insert(e);
        Err(InsertError::Capacity(e))
    }

    fn add_edge(&mut self, map: &VoxelMap, a: NodeId, b: NodeId) -> Result<(), CapacityExceeded> {
        let edge = self.edge_ends.len();
        let (Some(va), Some(vb)) = (self.voxel(a), self.voxel(b)) else {
            return Ok(());
        };
        for n in [a, b] {
            if usize::from(self.degree.get(usize::from(n)).copied().unwrap_or(u8::MAX))
                >= MAX_DEGREE
            {
                return Err(CapacityExceeded::Degree { node: n });
            }
        }
        self.edge_ends
            .push([a, b])
            .map_err(|_| CapacityExceeded::Edges)?;
        if let Some(class) = self.edge_class.get_mut(edge) {
            *class = classify_segment(map, va, vb);
        }
        for n in [a, b] {
            let i = usize::from(n);
            if let (Some(d), Some(row)) = (self.degree.get_mut(i), self.adjacency.get_mut(i))
                && let Some(slot) = row.get_mut(usize::from(*d))
            {
                *slot = edge as u16;
                *d += 1;
            }
        }
        Ok(())
    }

    /// Re-classifies edge `edge` against `map`; returns the old class when it changed.
    pub fn reclassify_edge(&mut self, map: &VoxelMap, edge: u16) -> Option<EdgeClass> {
        let [a, b] = self.edge_ends(edge)?;
        let class = classify_segment(map, self.voxel(a)?, self.voxel(b)?);
        let slot = self.edge_class.get_mut(usize::from(edge))?;
        let old = *slot;
        *slot = class;
        (old != class).then_some(old)
    }

    /// The directed cost `from -> to` along `edge` with the given class.
    pub fn directed_cost(
        &self,
        model: &impl EdgeCostModel,
        edge: u16,
        from: NodeId,
        class: EdgeClass,
    ) -> f32 {
        let Some([a, b]) = self.edge_ends(edge) else {
            return INFINITE_COST;
        };
        let to = if from == a { b } else { a };
        match (self.voxel(from), self.voxel(to)) {
            (Some(u), Some(v)) => self
                .base_cost(model, u, v)
                .map_or(INFINITE_COST, |base| self.modified_cost(class, base)),
            _ => INFINITE_COST,
        }
    }

    fn for_each_neighbour(
        &self,
        model: &impl EdgeCostModel,
        u: NodeId,
        mut visit: impl FnMut(NodeId, f32, f32),
    ) {
        for &edge in self.incident_edges(u) {
            let (Some([a, b]), Some(class)) = (self.edge_ends(edge), self.edge_class(edge)) else {
                continue;
            };
            let other = if a == u { b } else { a };
            visit(
                other,
                self.directed_cost(model, edge, u, class),
                self.directed_cost(model, edge, other, class),
            );
        }
    }
}

/// The roadmap with its cost model: the graph D* Lite searches.
#[derive(Debug, Clone, Copy)]
pub struct CostedRoadmap<'a, M> {
    /// The roadmap.
    pub roadmap: &'a Roadmap,
    /// The energy model.
    pub model: &'a M,
}

impl<M: EdgeCostModel> PlanningGraph for CostedRoadmap<'_, M> {
    fn for_each_successor(&self, u: NodeId, mut visit: impl FnMut(NodeId, f32)) {
        self.roadmap
            .for_each_neighbour(self.model, u, |v, out, _| visit(v, out));
    }

    fn for_each_predecessor(&self, u: NodeId, mut visit: impl FnMut(NodeId, f32)) {
        self.roadmap
            .for_each_neighbour(self.model, u, |s, _, into| visit(s, into));
    }

    /// Least energy per metre times the straight-line distance (consistent by the
    /// [`EdgeCostModel`] contract).
    fn heuristic(&self, from: NodeId, to: NodeId) -> f32 {
        match (self.roadmap.voxel(from), self.roadmap.voxel(to)) {
            (Some(a), Some(b)) => self.model.least_energy_per_metre() * a.distance_m(b),
            _ => 0.0,
        }
    }
}
