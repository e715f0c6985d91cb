//! The roadmap graph `G` (paper Section III-B): fixed-capacity node storage, a shared pool
//! of compact half-edges, a bucket grid over integer voxels for the radius search, the edge
//! classes of the cost modification and the edge costs D* Lite sees.

use heapless::Vec;
use shared::Medium;

use super::dstar::{INFINITE_COST, NodeId, PlanningGraph};
pub use super::edge_pool::EdgeClass;
use super::edge_pool::{EdgePool, HalfEdge, HalfEdges};
use super::supercover::visit_supercover;
use super::voxel::{Occupancy, Voxel, VoxelMap, VoxelState, WaterLevel};

/// Node capacity of the flight controller's roadmap (docs/performance.md has the planner's
/// RAM on the STM32F405): [`BoardRoadmap`], the default of every capacity parameter.
pub const BOARD_ROADMAP_NODES: usize = 1024;
/// Twice the board's node capacity: [`LargeRoadmap`], for campaigns on a PC, where RAM does
/// not bound the paper's planner (`tools campaign --roadmap-nodes 2048`, docs/reproduction.md).
pub const LARGE_ROADMAP_NODES: usize = 2048;

/// Chunks of the shared half-edge pool of a roadmap of `nodes` nodes (16 bytes each, 7
/// half-edges): 2.25 per node, room for about 7,900 undirected edges at 1024 nodes.
pub const fn edge_pool_chunks(nodes: usize) -> usize {
    nodes * 9 / 4
}

/// Words of the recycled-id bit set of a roadmap of `nodes` nodes (one bit per node id).
pub const fn dead_words(nodes: usize) -> usize {
    nodes.div_ceil(32)
}

/// The flight controller's roadmap: [`BOARD_ROADMAP_NODES`] nodes.
pub type BoardRoadmap = Roadmap<
    BOARD_ROADMAP_NODES,
    { edge_pool_chunks(BOARD_ROADMAP_NODES) },
    { dead_words(BOARD_ROADMAP_NODES) },
>;
/// The host campaigns' large roadmap: [`LARGE_ROADMAP_NODES`] nodes.
pub type LargeRoadmap = Roadmap<
    LARGE_ROADMAP_NODES,
    { edge_pool_chunks(LARGE_ROADMAP_NODES) },
    { dead_words(LARGE_ROADMAP_NODES) },
>;

/// Edges one node insertion makes at most: its nearest neighbours first (bounded work per
/// insertion; later nodes join it too, so degrees are not capped).
pub const MAX_NEW_EDGES: usize = 10;
/// Cells of the neighbour-search bucket grid.
pub const MAX_BUCKETS: usize = 1024;
/// Node ids a roadmap remembers as inserted until the planner takes them.
pub const FRESH_CAPACITY: usize = 32;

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

/// Classifies the segment between two voxel centres against `map`: blocked by a confirmed
/// obstacle or the map's edge, else through as many assumed obstacles as it touches.
pub fn classify_segment(map: &VoxelMap, a: Voxel, b: Voxel) -> EdgeClass {
    let mut assumed: u8 = 0;
    let mut blocked = false;
    visit_supercover(a, b, |v| match map.state(v) {
        None | Some(VoxelState::ConfirmedObstacle) => {
            blocked = true;
            false
        }
        Some(VoxelState::AssumedObstacle) => {
            assumed = assumed.saturating_add(1);
            true
        }
        Some(_) => true,
    });
    match (blocked, assumed) {
        (true, _) => EdgeClass::Blocked,
        (false, 0) => EdgeClass::Free,
        (false, voxels) => EdgeClass::ThroughAssumedObstacle { voxels },
    }
}

/// A roadmap container that ran out of room; the roadmap stays usable without the item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapacityExceeded {
    /// The roadmap's node capacity (`N` of [`Roadmap`]) is reached.
    Nodes,
    /// The shared half-edge pool (`E` chunks, [`edge_pool_chunks`]) is full.
    Edges,
    /// The edge case's lattice search queue is full
    /// ([`super::lattice::LATTICE_QUEUE_CAPACITY`]).
    LatticeQueue,
}

impl CapacityExceeded {
    /// Every container.
    pub const ALL: [CapacityExceeded; 3] = [
        CapacityExceeded::Nodes,
        CapacityExceeded::Edges,
        CapacityExceeded::LatticeQueue,
    ];

    /// The container's name, the words every report prints.
    pub fn name(self) -> &'static str {
        match self {
            CapacityExceeded::Nodes => "roadmap nodes",
            CapacityExceeded::Edges => "roadmap edges",
            CapacityExceeded::LatticeQueue => "lattice queue",
        }
    }
}

impl core::fmt::Display for CapacityExceeded {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a node could not be inserted (fully).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InsertError {
    /// The voxel lies outside the map.
    OutsideMap,
    /// A container is full (also kept in [`Roadmap::capacity_exceeded`]).
    Capacity(CapacityExceeded),
}

impl core::fmt::Display for InsertError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            InsertError::OutsideMap => write!(f, "voxel outside the map"),
            InsertError::Capacity(c) => write!(f, "capacity: {c}"),
        }
    }
}

/// The roadmap: nodes (one voxel each, kept as the map index), undirected edges stored as a
/// half-edge per direction with their [`EdgeClass`] in the shared pool, and the bucket grid.
/// Costs are looked up from the cost model when D* Lite asks.
///
/// Its capacity is a const parameter, like [`super::dstar::DStarLite`]'s: `N` nodes, with
/// the edge pool and the recycled-id set sized to match, `E` = [`edge_pool_chunks`]`(N)`
/// chunks and `D` = [`dead_words`]`(N)` words (stable Rust cannot compute an array length
/// from a type's const parameter, so they are parameters too, checked when a roadmap is
/// made). The defaults are the board's; [`BoardRoadmap`] and [`LargeRoadmap`] name both
/// capacities in use.
#[derive(Debug, Clone)]
pub struct Roadmap<
    const N: usize = BOARD_ROADMAP_NODES,
    const E: usize = { edge_pool_chunks(BOARD_ROADMAP_NODES) },
    const D: usize = { dead_words(BOARD_ROADMAP_NODES) },
> {
    node_index: Vec<u16, N>,
    /// One bit per node id: set while the id names no node (recycled, free for reuse).
    dead: [u32; D],
    dead_count: usize,
    /// Ids inserted since the planner last took them ([`Self::take_fresh`]).
    fresh: Vec<NodeId, FRESH_CAPACITY>,
    fresh_overflowed: bool,
    edges: EdgePool<N, E>,
    edge_count: usize,
    bucket_head: [u16; MAX_BUCKETS],
    next_in_bucket: [u16; N],
    bucket_edge: i32,
    bucket_dims: [i32; 3],
    dims: [u32; 3],
    r_max_edge_sq: i64,
    r_max_edge_m: f32,
    level: WaterLevel,
    mode: VehicleMode,
    policy: CostPolicy,
    c_large: f32,
    capacity_exceeded: Option<CapacityExceeded>,
}

impl<const N: usize, const E: usize, const D: usize> Roadmap<N, E, D> {
    /// Node capacity.
    pub const NODES: usize = N;

    /// The edge pool and the recycled-id set are sized for `N` nodes.
    const SIZED_TO_MATCH: () = assert!(E == edge_pool_chunks(N) && D == dead_words(N));

    /// An empty roadmap over `map` whose nodes connect within `r_max_edge_m` (m); `C_large`
    /// is 1.5 times twice the largest map dimension at the model's greatest energy per metre.
    pub fn new(
        map: &VoxelMap,
        r_max_edge_m: f32,
        mode: VehicleMode,
        policy: CostPolicy,
        model: &impl EdgeCostModel,
    ) -> Self {
        let () = Self::SIZED_TO_MATCH;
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
        Self {
            node_index: Vec::new(),
            dead: [0; D],
            dead_count: 0,
            fresh: Vec::new(),
            fresh_overflowed: false,
            edges: EdgePool::new(),
            edge_count: 0,
            bucket_head: [NO_NODE; MAX_BUCKETS],
            next_in_bucket: [NO_NODE; N],
            bucket_edge,
            bucket_dims: bucket_dims(bucket_edge),
            dims,
            r_max_edge_sq: (libm::floorf(r * r) as i64).max(0),
            r_max_edge_m: r,
            level: map.water_level(),
            mode,
            policy,
            c_large: 1.5 * 2.0 * largest_m * model.greatest_energy_per_metre(),
            capacity_exceeded: None,
        }
    }

    /// Node ids handed out (live nodes and recycled ids): every node id is below it.
    pub fn node_count(&self) -> usize {
        self.node_index.len()
    }

    /// Nodes in the roadmap (ids handed out less the recycled ones).
    pub fn live_node_count(&self) -> usize {
        self.node_index.len() - self.dead_count
    }

    fn is_dead(&self, node: NodeId) -> bool {
        let n = usize::from(node);
        self.dead
            .get(n / 32)
            .is_some_and(|w| w & (1 << (n % 32)) != 0)
    }

    fn set_dead(&mut self, node: NodeId, dead: bool) {
        let n = usize::from(node);
        if let Some(w) = self.dead.get_mut(n / 32) {
            if dead {
                *w |= 1 << (n % 32);
            } else {
                *w &= !(1 << (n % 32));
            }
        }
    }

    /// The node ids inserted since the last call (new or reused); `None` when more than
    /// [`FRESH_CAPACITY`] were, so the caller must treat the whole graph as new.
    pub fn take_fresh(&mut self) -> Option<Vec<NodeId, FRESH_CAPACITY>> {
        let fresh = core::mem::take(&mut self.fresh);
        let overflowed = core::mem::replace(&mut self.fresh_overflowed, false);
        (!overflowed).then_some(fresh)
    }

    /// True when `node` may be recycled: it is live and has no edge that is not blocked
    /// (so D* Lite sees every edge at it as infinite; a node inside confirmed rock is one).
    pub fn is_recyclable(&self, node: NodeId) -> bool {
        usize::from(node) < self.node_count()
            && !self.is_dead(node)
            && self.neighbours(node).all(|(_, c)| c == EdgeClass::Blocked)
    }

    /// Removes `node` and its edges; its id is reused by a later insertion. The caller
    /// makes sure nothing refers to it any more (`Planner` recycles only
    /// [`Self::is_recyclable`] nodes and resets D* Lite's vertex).
    pub fn remove_node(&mut self, node: NodeId) {
        let Some(v) = self.voxel(node) else { return };
        let mut i = 0;
        while let Some(h) = self.edges.iter(node).nth(i) {
            i += 1;
            self.edges.remove(h.to(), node);
        }
        self.edge_count -= self.edges.degree(node);
        self.edges.clear(node);
        if let Some(bucket) = self.bucket_of(v) {
            self.unlink_from_bucket(bucket, node);
        }
        self.set_dead(node, true);
        self.dead_count += 1;
    }

    fn unlink_from_bucket(&mut self, bucket: usize, node: NodeId) {
        let next = self
            .next_in_bucket
            .get(usize::from(node))
            .copied()
            .unwrap_or(NO_NODE);
        if self.bucket_head.get(bucket) == Some(&node) {
            if let Some(h) = self.bucket_head.get_mut(bucket) {
                *h = next;
            }
            return;
        }
        let mut at = self.bucket_head.get(bucket).copied().unwrap_or(NO_NODE);
        while at != NO_NODE {
            let after = self
                .next_in_bucket
                .get(usize::from(at))
                .copied()
                .unwrap_or(NO_NODE);
            if after == node {
                if let Some(slot) = self.next_in_bucket.get_mut(usize::from(at)) {
                    *slot = next;
                }
                return;
            }
            at = after;
        }
    }

    /// A fresh id for a node at map index `index`: a recycled one if any, else the next.
    fn allocate(&mut self, index: u16) -> Option<NodeId> {
        if self.dead_count > 0 {
            let word = self.dead.iter().position(|&w| w != 0)?;
            let bit = self.dead.get(word)?.trailing_zeros() as usize;
            let node = (word * 32 + bit) as NodeId;
            self.set_dead(node, false);
            self.dead_count -= 1;
            *self.node_index.get_mut(usize::from(node))? = index;
            return Some(node);
        }
        let node = self.node_index.len() as NodeId;
        self.node_index.push(index).ok()?;
        Some(node)
    }

    /// Number of undirected edges.
    pub fn edge_count(&self) -> usize {
        self.edge_count
    }

    /// Chunks of the half-edge pool still free.
    pub fn free_edge_chunks(&self) -> usize {
        self.edges.free_chunks()
    }

    /// The voxel of `node` (`None` for an id that names no node).
    pub fn voxel(&self, node: NodeId) -> Option<Voxel> {
        if self.is_dead(node) {
            return None;
        }
        let index = usize::from(*self.node_index.get(usize::from(node))?);
        let [nx, ny, _] = self.dims.map(|d| d as usize);
        Some(Voxel::new(
            (index % nx) as i32,
            ((index / nx) % ny) as i32,
            (index / (nx * ny)) as i32,
        ))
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

    /// The water level the roadmap was built for.
    pub fn water_level(&self) -> WaterLevel {
        self.level
    }

    /// The first container that ran out of room, if any (reported, never a panic).
    pub fn capacity_exceeded(&self) -> Option<CapacityExceeded> {
        self.capacity_exceeded
    }

    /// The neighbours of `node` with the class of the edge to each.
    pub fn neighbours(&self, node: NodeId) -> Neighbours<'_> {
        Neighbours {
            inner: self.edges.iter(node),
        }
    }

    /// The class of the edge between `a` and `b`, `None` when they are not joined.
    pub fn edge_class(&self, a: NodeId, b: NodeId) -> Option<EdgeClass> {
        self.edges.class_of(a, b)
    }

    /// Edges at `node`.
    pub fn degree(&self, node: NodeId) -> usize {
        self.edges.degree(node)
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

    /// Cost of traversing an edge of `class` whose planning energy is `base`: the cost
    /// modification charges `C_large` per assumed-obstacle voxel the edge crosses.
    pub fn modified_cost(&self, class: EdgeClass, base: f32) -> f32 {
        match (class, self.policy) {
            (EdgeClass::Free, _) => base,
            (EdgeClass::ThroughAssumedObstacle { voxels }, CostPolicy::Modified) => {
                self.c_large * f32::from(voxels.max(1))
            }
            _ => INFINITE_COST,
        }
    }

    /// True when `model` prices the edge `a - b` in both directions.
    fn priced(&self, model: &impl EdgeCostModel, a: Voxel, b: Voxel) -> bool {
        self.base_cost(model, a, b).is_some() && self.base_cost(model, b, a).is_some()
    }

    /// Adds a node at `v` and joins it to its nearest [`MAX_NEW_EDGES`] nodes it may connect
    /// to whose edge the model prices in both directions; returns the node. An existing node
    /// at `v` is returned as it is. On a full container the state is recorded and returned;
    /// a node added before the edge pool filled up keeps the edges it got.
    pub fn insert_node(
        &mut self,
        map: &VoxelMap,
        model: &impl EdgeCostModel,
        v: Voxel,
    ) -> Result<NodeId, InsertError> {
        if let Some(existing) = self.node_at(v) {
            return Ok(existing);
        }
        let (Some(bucket), Some(index)) = (self.bucket_of(v), map.index_of(v)) else {
            return Err(InsertError::OutsideMap);
        };
        let Some(node) = u16::try_from(index).ok().and_then(|i| self.allocate(i)) else {
            return self.fail(CapacityExceeded::Nodes);
        };
        if self.fresh.push(node).is_err() {
            self.fresh_overflowed = true;
        }
        // The nearest candidates, (distance^2, node) ascending; ties by node id.
        let mut nearest: Vec<(i64, NodeId), MAX_NEW_EDGES> = Vec::new();
        self.for_each_node_within(v, self.r_max_edge_sq, |other| {
            let Some(w) = self.voxel(other) else { return };
            let candidate = (v.distance_squared(w), other);
            let at = nearest.partition_point(|&c| c < candidate);
            // The table lookups only for a candidate that would be kept.
            if at < MAX_NEW_EDGES && self.may_connect(v, w) && self.priced(model, v, w) {
                if nearest.is_full() {
                    nearest.pop();
                }
                let _ = nearest.insert(at, candidate); // room was made above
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
        for (_, other) in nearest {
            if let Err(e) = self.add_edge(map, node, other) {
                return self.fail(e);
            }
        }
        Ok(node)
    }

    /// Joins the existing nodes `a` and `b` (when they may connect, the model prices the edge
    /// and they are not joined yet); returns true when a new edge was made.
    pub fn connect(
        &mut self,
        map: &VoxelMap,
        model: &impl EdgeCostModel,
        a: NodeId,
        b: NodeId,
    ) -> Result<bool, InsertError> {
        let (Some(va), Some(vb)) = (self.voxel(a), self.voxel(b)) else {
            return Ok(false);
        };
        if !self.may_connect(va, vb)
            || !self.priced(model, va, vb)
            || self.edge_class(a, b).is_some()
        {
            return Ok(false);
        }
        match self.add_edge(map, a, b) {
            Ok(()) => Ok(true),
            Err(e) => self.fail(e),
        }
    }

    fn fail<T>(&mut self, e: CapacityExceeded) -> Result<T, InsertError> {
        self.capacity_exceeded.get_or_insert(e);
        Err(InsertError::Capacity(e))
    }

    fn add_edge(&mut self, map: &VoxelMap, a: NodeId, b: NodeId) -> Result<(), CapacityExceeded> {
        let (Some(va), Some(vb)) = (self.voxel(a), self.voxel(b)) else {
            return Ok(());
        };
        if !self.edges.has_room_for_edge(a, b) {
            return Err(CapacityExceeded::Edges);
        }
        let class = classify_segment(map, va, vb);
        for (from, to) in [(a, b), (b, a)] {
            self.edges
                .push(from, HalfEdge::new(to, class))
                .map_err(|_| CapacityExceeded::Edges)?;
        }
        self.edge_count += 1;
        Ok(())
    }

    /// Re-classifies the edge `a - b` against `map`; returns the old class when it changed.
    pub fn reclassify_edge(&mut self, map: &VoxelMap, a: NodeId, b: NodeId) -> Option<EdgeClass> {
        let class = classify_segment(map, self.voxel(a)?, self.voxel(b)?);
        let old = self.edges.set_class(a, b, class)?;
        self.edges.set_class(b, a, class);
        (old != class).then_some(old)
    }

    /// The directed cost `from -> to` of an edge with the given class.
    pub fn directed_cost(
        &self,
        model: &impl EdgeCostModel,
        from: NodeId,
        to: NodeId,
        class: EdgeClass,
    ) -> f32 {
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
        for (other, class) in self.neighbours(u) {
            visit(
                other,
                self.directed_cost(model, u, other, class),
                self.directed_cost(model, other, u, class),
            );
        }
    }
}

/// Iterator over a node's neighbours and the classes of the edges to them.
#[derive(Debug, Clone)]
pub struct Neighbours<'a> {
    inner: HalfEdges<'a>,
}

impl Iterator for Neighbours<'_> {
    type Item = (NodeId, EdgeClass);

    fn next(&mut self) -> Option<(NodeId, EdgeClass)> {
        self.inner.next().map(|h| (h.to(), h.class()))
    }
}

/// The roadmap with its cost model: the graph D* Lite searches.
#[derive(Debug, Clone, Copy)]
pub struct CostedRoadmap<'a, M, const N: usize, const E: usize, const D: usize> {
    /// The roadmap.
    pub roadmap: &'a Roadmap<N, E, D>,
    /// The energy model.
    pub model: &'a M,
}

impl<M: EdgeCostModel, const N: usize, const E: usize, const D: usize> PlanningGraph
    for CostedRoadmap<'_, M, N, E, D>
{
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
