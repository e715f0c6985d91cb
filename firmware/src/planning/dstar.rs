//! D* Lite, optimized version (Koenig and Likhachev, IEEE T-RO 2005, Fig. 4), the planner
//! of paper Section III-C: keys with the `k_m` offset, the three-case `UpdateVertex`, lazy
//! re-keying of outdated keys, directed (asymmetric) edge costs and an indexed binary heap
//! of fixed capacity. Searches run backwards from the goal, so `g(s)` is the cost from `s`
//! to the goal.

use heapless::Vec;

/// Index of a graph node.
pub type NodeId = u16;

/// Cost of an edge that cannot be traversed.
pub const INFINITE_COST: f32 = f32::INFINITY;

/// The directed graph the planner searches. Successor and predecessor lists must agree
/// (`v` is a successor of `u` with cost `c` exactly when `u` is a predecessor of `v` with
/// cost `c`); costs are positive, possibly [`INFINITE_COST`] (D* Lite's assumption: with
/// zero-cost edges keys tie and the path read from `g` may stall).
pub trait PlanningGraph {
    /// Calls `visit(v, c(u, v))` for every edge `u -> v`.
    fn for_each_successor(&self, u: NodeId, visit: impl FnMut(NodeId, f32));
    /// Calls `visit(s, c(s, u))` for every edge `s -> u`.
    fn for_each_predecessor(&self, u: NodeId, visit: impl FnMut(NodeId, f32));
    /// A consistent lower bound on the cost from `from` to `to`: `h(a, a) = 0` and
    /// `h(a, c) <= c(a, b) + h(b, c)` for every edge `a -> b`.
    fn heuristic(&self, from: NodeId, to: NodeId) -> f32;
}

/// Priority of a queued node: `[min(g, rhs) + h(start, s) + k_m, min(g, rhs)]`, compared
/// lexicographically.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Key(pub f32, pub f32);

impl Key {
    fn less_than(self, other: Key) -> bool {
        self.0 < other.0 || (self.0 == other.0 && self.1 < other.1)
    }
}

/// Why an operation of the planner failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DStarError {
    /// A node id is not below the planner's node capacity.
    NodeOutOfCapacity {
        /// The offending node.
        node: NodeId,
    },
    /// `initialise` has not been called.
    NotInitialised,
}

impl core::fmt::Display for DStarError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DStarError::NodeOutOfCapacity { node } => {
                write!(f, "node {node} is beyond the search's node capacity")
            }
            DStarError::NotInitialised => f.write_str("the search is not initialised"),
        }
    }
}

/// Outcome of one bounded call to [`DStarLite::compute_shortest_path`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchStatus {
    /// The start's cost is final: a path exists when it is finite.
    Converged,
    /// The expansion budget ran out first; call again to continue.
    BudgetExhausted,
}

/// Why no path could be extracted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathError {
    /// The start's cost is infinite: there is no known path.
    NoPath,
    /// The path has more nodes than the output buffer holds.
    TooLong,
    /// A node on the way has no successor with a finite cost (search not converged).
    Stalled,
}

impl core::fmt::Display for PathError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            PathError::NoPath => "no known path (the start's cost is infinite)",
            PathError::TooLong => "the path is longer than its buffer",
            PathError::Stalled => "a node on the way has no successor of finite cost",
        })
    }
}

const NOT_QUEUED: u16 = u16::MAX;

#[derive(Debug, Clone, Copy, Default)]
struct HeapEntry {
    key: Key,
    node: NodeId,
}

/// Binary min-heap of nodes keyed by [`Key`], with each node's position so keys can be
/// changed and nodes removed in `O(log n)`. Holds each node below `N` at most once, so it
/// never overflows.
#[derive(Debug, Clone)]
struct IndexedHeap<const N: usize> {
    entries: [HeapEntry; N],
    len: usize,
    position: [u16; N],
}

impl<const N: usize> IndexedHeap<N> {
    fn new() -> Self {
        Self {
            entries: [HeapEntry::default(); N],
            len: 0,
            position: [NOT_QUEUED; N],
        }
    }

    fn clear(&mut self) {
        self.len = 0;
        self.position = [NOT_QUEUED; N];
    }

    fn top(&self) -> Option<HeapEntry> {
        self.entries
            .get(..self.len)
            .and_then(<[HeapEntry]>::first)
            .copied()
    }

    fn key_at(&self, slot: usize) -> Option<Key> {
        self.entries.get(slot).map(|e| e.key)
    }

    fn swap(&mut self, a: usize, b: usize) {
        if a >= self.len || b >= self.len {
            return;
        }
        self.entries.swap(a, b); // both below len <= N, checked above
        for slot in [a, b] {
            if let Some(entry) = self.entries.get(slot)
                && let Some(p) = self.position.get_mut(usize::from(entry.node))
            {
                *p = slot as u16;
            }
        }
    }

    fn sift_up(&mut self, mut slot: usize) {
        while slot > 0 {
            let parent = (slot - 1) / 2;
            match (self.key_at(slot), self.key_at(parent)) {
                (Some(k), Some(kp)) if k.less_than(kp) => {
                    self.swap(slot, parent);
                    slot = parent;
                }
                _ => break,
            }
        }
    }

    fn sift_down(&mut self, mut slot: usize) {
        loop {
            let mut smallest = slot;
            for child in [2 * slot + 1, 2 * slot + 2] {
                if child < self.len
                    && let (Some(kc), Some(ks)) = (self.key_at(child), self.key_at(smallest))
                    && kc.less_than(ks)
                {
                    smallest = child;
                }
            }
            if smallest == slot {
                break;
            }
            self.swap(slot, smallest);
            slot = smallest;
        }
    }

    /// Inserts `node` or changes its key when already queued.
    fn upsert(&mut self, node: NodeId, key: Key) -> Result<(), DStarError> {
        let position = *self
            .position
            .get(usize::from(node))
            .ok_or(DStarError::NodeOutOfCapacity { node })?;
        if position != NOT_QUEUED {
            let slot = usize::from(position);
            if let Some(entry) = self.entries.get_mut(slot) {
                entry.key = key;
            }
            self.sift_up(slot);
            self.sift_down(slot);
            return Ok(());
        }
        // Each node is queued at most once and node < N, so len < N here.
        let slot = self.len;
        let entry = self
            .entries
            .get_mut(slot)
            .ok_or(DStarError::NodeOutOfCapacity { node })?;
        *entry = HeapEntry { key, node };
        if let Some(p) = self.position.get_mut(usize::from(node)) {
            *p = slot as u16;
        }
        self.len += 1;
        self.sift_up(slot);
        Ok(())
    }

    fn remove(&mut self, node: NodeId) {
        let Some(&position) = self.position.get(usize::from(node)) else {
            return;
        };
        if position == NOT_QUEUED {
            return;
        }
        let slot = usize::from(position);
        let last = self.len - 1; // len >= 1: node is queued
        self.swap(slot, last);
        self.len = last;
        if let Some(p) = self.position.get_mut(usize::from(node)) {
            *p = NOT_QUEUED;
        }
        if slot < self.len {
            self.sift_up(slot);
            self.sift_down(slot);
        }
    }
}

/// Dijkstra from scratch over node ids below `N`, in bounded memory: the baseline D* Lite's
/// incremental re-plans are measured against, and a planner a board can fall back on.
#[derive(Debug, Clone)]
pub struct Dijkstra<const N: usize> {
    distance: [f32; N],
    queue: IndexedHeap<N>,
}

/// What one [`Dijkstra::search`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DijkstraResult {
    /// Cost of the cheapest path, [`INFINITE_COST`] when there is none.
    pub cost: f32,
    /// Nodes settled before the goal was (its expansions).
    pub settled: u64,
}

impl<const N: usize> Default for Dijkstra<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Dijkstra<N> {
    /// Empty storage for graphs of up to `N` nodes.
    pub fn new() -> Self {
        Self {
            distance: [INFINITE_COST; N],
            queue: IndexedHeap::new(),
        }
    }

    /// The cheapest path cost from `start` to `goal` over successors, stopping when the goal
    /// is settled.
    pub fn search<G: PlanningGraph>(
        &mut self,
        graph: &G,
        start: NodeId,
        goal: NodeId,
    ) -> Result<DijkstraResult, DStarError> {
        self.distance = [INFINITE_COST; N];
        self.queue.clear();
        *self
            .distance
            .get_mut(usize::from(start))
            .ok_or(DStarError::NodeOutOfCapacity { node: start })? = 0.0;
        self.queue.upsert(start, Key(0.0, 0.0))?;
        let mut settled = 0u64;
        let mut overflow = None;
        while let Some(top) = self.queue.top() {
            self.queue.remove(top.node);
            settled += 1;
            if top.node == goal {
                break;
            }
            let d = top.key.0;
            let (distance, queue) = (&mut self.distance, &mut self.queue);
            graph.for_each_successor(top.node, |v, c| {
                let through = d + c;
                match distance.get_mut(usize::from(v)) {
                    Some(dv) if through < *dv => {
                        *dv = through;
                        if let Err(e) = queue.upsert(v, Key(through, 0.0)) {
                            overflow = Some(e);
                        }
                    }
                    Some(_) => {}
                    None => overflow = Some(DStarError::NodeOutOfCapacity { node: v }),
                }
            });
            if let Some(e) = overflow {
                return Err(e);
            }
        }
        let cost = self
            .distance
            .get(usize::from(goal))
            .copied()
            .unwrap_or(INFINITE_COST);
        Ok(DijkstraResult { cost, settled })
    }
}

/// D* Lite over node ids below `N`, in bounded memory.
#[derive(Debug, Clone)]
pub struct DStarLite<const N: usize> {
    g: [f32; N],
    rhs: [f32; N],
    queue: IndexedHeap<N>,
    k_m: f32,
    start: NodeId,
    last_start: NodeId,
    goal: NodeId,
    initialised: bool,
    expansions: u64,
}

impl<const N: usize> Default for DStarLite<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> DStarLite<N> {
    /// Node capacity (`N`, at most `u16::MAX`).
    pub const CAPACITY: usize = if N < NOT_QUEUED as usize {
        N
    } else {
        NOT_QUEUED as usize
    };

    /// An uninitialised planner.
    pub fn new() -> Self {
        Self {
            g: [INFINITE_COST; N],
            rhs: [INFINITE_COST; N],
            queue: IndexedHeap::new(),
            k_m: 0.0,
            start: 0,
            last_start: 0,
            goal: 0,
            initialised: false,
            expansions: 0,
        }
    }

    fn check(node: NodeId) -> Result<usize, DStarError> {
        let index = usize::from(node);
        if index < Self::CAPACITY {
            Ok(index)
        } else {
            Err(DStarError::NodeOutOfCapacity { node })
        }
    }

    /// `g(s)`: the cost to the goal as last expanded ([`INFINITE_COST`] out of capacity).
    pub fn g(&self, s: NodeId) -> f32 {
        self.g.get(usize::from(s)).copied().unwrap_or(INFINITE_COST)
    }

    /// `rhs(s)`: the one-step lookahead cost to the goal.
    pub fn rhs(&self, s: NodeId) -> f32 {
        self.rhs
            .get(usize::from(s))
            .copied()
            .unwrap_or(INFINITE_COST)
    }

    fn set_g(&mut self, s: NodeId, value: f32) {
        if let Some(g) = self.g.get_mut(usize::from(s)) {
            *g = value;
        }
    }

    fn set_rhs(&mut self, s: NodeId, value: f32) {
        if let Some(rhs) = self.rhs.get_mut(usize::from(s)) {
            *rhs = value;
        }
    }

    /// The current start node.
    pub fn start(&self) -> NodeId {
        self.start
    }

    /// The goal node.
    pub fn goal(&self) -> NodeId {
        self.goal
    }

    /// Vertex expansions (g changes) since construction.
    pub fn expansions(&self) -> u64 {
        self.expansions
    }

    /// Cost of the best path from the start to the goal, `rhs(s_start)` (the optimized
    /// version stops with the start possibly overconsistent); final once
    /// [`Self::compute_shortest_path`] returned [`SearchStatus::Converged`].
    pub fn start_cost(&self) -> f32 {
        self.rhs(self.start)
    }

    fn calculate_key<G: PlanningGraph>(&self, graph: &G, s: NodeId) -> Key {
        let m = self.g(s).min(self.rhs(s));
        Key(m + graph.heuristic(self.start, s) + self.k_m, m)
    }

    /// Forgets vertex `s` (g and rhs infinite, out of the queue) so its id can name a new
    /// node. Sound only when every edge to and from `s` costs [`INFINITE_COST`], so no other
    /// vertex's rhs depends on it (a recycled roadmap node: all its edges were blocked).
    pub fn reset_vertex(&mut self, s: NodeId) {
        self.set_g(s, INFINITE_COST);
        self.set_rhs(s, INFINITE_COST);
        self.queue.remove(s);
    }

    /// `Initialize()`: forgets every cost and searches from `goal` towards `start`.
    pub fn initialise<G: PlanningGraph>(
        &mut self,
        graph: &G,
        start: NodeId,
        goal: NodeId,
    ) -> Result<(), DStarError> {
        Self::check(start)?;
        Self::check(goal)?;
        self.g = [INFINITE_COST; N];
        self.rhs = [INFINITE_COST; N];
        self.queue.clear();
        self.k_m = 0.0;
        self.start = start;
        self.last_start = start;
        self.goal = goal;
        self.set_rhs(goal, 0.0);
        self.queue
            .upsert(goal, Key(graph.heuristic(start, goal), 0.0))?;
        self.initialised = true;
        Ok(())
    }

    /// `UpdateVertex(u)`, the three cases of Fig. 4.
    fn update_vertex<G: PlanningGraph>(&mut self, graph: &G, u: NodeId) -> Result<(), DStarError> {
        Self::check(u)?;
        let consistent = self.g(u) == self.rhs(u);
        if !consistent {
            let key = self.calculate_key(graph, u);
            self.queue.upsert(u, key)
        } else {
            self.queue.remove(u);
            Ok(())
        }
    }

    /// `min over s' in Succ(u) of c(u, s') + g(s')`.
    fn best_successor_cost<G: PlanningGraph>(&self, graph: &G, u: NodeId) -> f32 {
        let mut best = INFINITE_COST;
        graph.for_each_successor(u, |s, c| best = best.min(c + self.g(s)));
        best
    }

    /// Tells the planner that the cost of edge `u -> v` changed from `old_cost` to
    /// `new_cost` (the graph already holds the new cost). A new edge has `old_cost`
    /// [`INFINITE_COST`]; a deleted one `new_cost` [`INFINITE_COST`]. A node inserted with
    /// its edges is announced edge by edge.
    pub fn edge_cost_changed<G: PlanningGraph>(
        &mut self,
        graph: &G,
        u: NodeId,
        v: NodeId,
        old_cost: f32,
        new_cost: f32,
    ) -> Result<(), DStarError> {
        if !self.initialised {
            return Err(DStarError::NotInitialised);
        }
        Self::check(u)?;
        Self::check(v)?;
        if u != self.goal {
            if old_cost > new_cost {
                self.set_rhs(u, self.rhs(u).min(new_cost + self.g(v)));
            } else if self.rhs(u) == old_cost + self.g(v) {
                self.set_rhs(u, self.best_successor_cost(graph, u));
            }
        }
        self.update_vertex(graph, u)
    }

    /// The vehicle moved: `new_start` becomes the start and `k_m` grows by
    /// `h(s_last, s_start)` so queued keys stay lower bounds.
    pub fn move_start<G: PlanningGraph>(
        &mut self,
        graph: &G,
        new_start: NodeId,
    ) -> Result<(), DStarError> {
        if !self.initialised {
            return Err(DStarError::NotInitialised);
        }
        Self::check(new_start)?;
        self.k_m += graph.heuristic(self.last_start, new_start);
        self.last_start = new_start;
        self.start = new_start;
        Ok(())
    }

    /// `ComputeShortestPath()` with at most `max_expansions` queue pops (each pop, lazy
    /// re-keying included, costs one), so one planning tick stays bounded.
    pub fn compute_shortest_path<G: PlanningGraph>(
        &mut self,
        graph: &G,
        max_expansions: u32,
    ) -> Result<SearchStatus, DStarError> {
        if !self.initialised {
            return Err(DStarError::NotInitialised);
        }
        let mut budget = max_expansions;
        while let Some(top) = self.queue.top() {
            let start_key = self.calculate_key(graph, self.start);
            let start_inconsistent = self.rhs(self.start) > self.g(self.start);
            if !(top.key.less_than(start_key) || start_inconsistent) {
                break;
            }
            if budget == 0 {
                return Ok(SearchStatus::BudgetExhausted);
            }
            budget -= 1;
            let u = top.node;
            let k_new = self.calculate_key(graph, u);
            if top.key.less_than(k_new) {
                self.queue.upsert(u, k_new)?;
            } else if self.g(u) > self.rhs(u) {
                self.expansions += 1;
                let g_u = self.rhs(u);
                self.set_g(u, g_u);
                self.queue.remove(u);
                let mut result = Ok(());
                graph.for_each_predecessor(u, |s, c| {
                    if s != self.goal {
                        self.set_rhs(s, self.rhs(s).min(c + g_u));
                    }
                    if result.is_ok() {
                        result = self.update_vertex(graph, s);
                    }
                });
                result?;
            } else {
                self.expansions += 1;
                let g_old = self.g(u);
                self.set_g(u, INFINITE_COST);
                let mut result = Ok(());
                graph.for_each_predecessor(u, |s, c| {
                    if s != self.goal && self.rhs(s) == c + g_old {
                        let best = self.best_successor_cost(graph, s);
                        self.set_rhs(s, best);
                    }
                    if result.is_ok() {
                        result = self.update_vertex(graph, s);
                    }
                });
                result?;
                // u itself: g_old < rhs(u) here, so only its queue entry changes.
                self.update_vertex(graph, u)?;
            }
        }
        Ok(SearchStatus::Converged)
    }

    /// The successor of `from` on the best path: `argmin c(from, s') + g(s')` over finite
    /// values, ties to the smaller node id.
    pub fn next_node<G: PlanningGraph>(&self, graph: &G, from: NodeId) -> Option<NodeId> {
        let mut best: Option<(f32, NodeId)> = None;
        graph.for_each_successor(from, |s, c| {
            let total = c + self.g(s);
            if total.is_finite() && best.is_none_or(|(b, n)| total < b || (total == b && s < n)) {
                best = Some((total, s));
            }
        });
        best.map(|(_, s)| s)
    }

    /// Writes the best path from the start to the goal (both included) into `path`.
    pub fn extract_path<G: PlanningGraph, const P: usize>(
        &self,
        graph: &G,
        path: &mut Vec<NodeId, P>,
    ) -> Result<(), PathError> {
        path.clear();
        if !self.start_cost().is_finite() {
            return Err(PathError::NoPath);
        }
        let mut node = self.start;
        path.push(node).map_err(|_| PathError::TooLong)?;
        while node != self.goal {
            node = self.next_node(graph, node).ok_or(PathError::Stalled)?;
            path.push(node).map_err(|_| PathError::TooLong)?;
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used, clippy::needless_range_loop)]
mod tests {
    extern crate std;
    use super::*;
    use proptest::prelude::*;
    use std::collections::BinaryHeap;
    use std::vec;
    use std::vec::Vec as StdVec;

    /// A directed graph on a grid of positions, with costs never below the Chebyshev
    /// distance so that the Chebyshev heuristic is consistent. Integer costs keep sums exact.
    #[derive(Debug, Clone)]
    struct TestGraph {
        position: StdVec<(i32, i32)>,
        cost: StdVec<StdVec<f32>>,
        active: usize,
    }

    impl TestGraph {
        fn chebyshev(&self, a: usize, b: usize) -> f32 {
            let (pa, pb) = (self.position[a], self.position[b]);
            (pa.0 - pb.0).abs().max((pa.1 - pb.1).abs()) as f32
        }
    }

    impl PlanningGraph for TestGraph {
        fn for_each_successor(&self, u: NodeId, mut visit: impl FnMut(NodeId, f32)) {
            for (v, &c) in self.cost[usize::from(u)].iter().enumerate() {
                if c.is_finite() {
                    visit(v as NodeId, c);
                }
            }
        }
        fn for_each_predecessor(&self, u: NodeId, mut visit: impl FnMut(NodeId, f32)) {
            for (s, row) in self.cost.iter().enumerate() {
                let c = row[usize::from(u)];
                if c.is_finite() {
                    visit(s as NodeId, c);
                }
            }
        }
        fn heuristic(&self, from: NodeId, to: NodeId) -> f32 {
            self.chebyshev(usize::from(from), usize::from(to))
        }
    }

    /// Oracle: Dijkstra from scratch from `start` over successors.
    fn dijkstra(graph: &TestGraph, start: usize, goal: usize) -> f32 {
        #[derive(PartialEq)]
        struct Item(f32, usize);
        impl Eq for Item {}
        impl PartialOrd for Item {
            fn partial_cmp(&self, o: &Self) -> Option<core::cmp::Ordering> {
                Some(self.cmp(o))
            }
        }
        impl Ord for Item {
            fn cmp(&self, o: &Self) -> core::cmp::Ordering {
                o.0.total_cmp(&self.0)
            }
        }
        let n = graph.position.len();
        let mut dist = vec![f32::INFINITY; n];
        dist[start] = 0.0;
        let mut heap = BinaryHeap::from([Item(0.0, start)]);
        while let Some(Item(d, u)) = heap.pop() {
            if d > dist[u] {
                continue;
            }
            for v in 0..n {
                let nd = d + graph.cost[u][v];
                if nd < dist[v] {
                    dist[v] = nd;
                    heap.push(Item(nd, v));
                }
            }
        }
        dist[goal]
    }

    const MAX_TEST_NODES: usize = 20;

    fn random_cost(graph: &TestGraph, u: usize, v: usize, extra: u8) -> f32 {
        graph.chebyshev(u, v) + 1.0 + f32::from(extra % 20)
    }

    fn check_against_oracle(
        planner: &mut DStarLite<32>,
        graph: &TestGraph,
        budget: u32,
    ) -> Result<(), TestCaseError> {
        // Resume the bounded search until it converges.
        let mut calls = 0;
        while planner
            .compute_shortest_path(graph, budget)
            .expect("in capacity")
            == SearchStatus::BudgetExhausted
        {
            calls += 1;
            prop_assert!(calls < 100_000, "search does not converge");
        }
        let expected = dijkstra(
            graph,
            usize::from(planner.start()),
            usize::from(planner.goal()),
        );
        prop_assert_eq!(planner.start_cost(), expected);
        let mut path: Vec<NodeId, 64> = Vec::new();
        match planner.extract_path(graph, &mut path) {
            Ok(()) => {
                let cost: f32 = path
                    .windows(2)
                    .map(|w| graph.cost[usize::from(w[0])][usize::from(w[1])])
                    .sum();
                prop_assert_eq!(cost, expected);
                prop_assert_eq!(path.first().copied(), Some(planner.start()));
                prop_assert_eq!(path.last().copied(), Some(planner.goal()));
            }
            Err(e) => {
                prop_assert_eq!(e, PathError::NoPath);
                prop_assert!(expected.is_infinite());
            }
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(500))]
        /// The bounded [`Dijkstra`] agrees with the test oracle on random graphs and never
        /// settles more nodes than there are.
        #[test]
        fn bounded_dijkstra_equals_the_oracle(
            positions in proptest::collection::vec((0i32..8, 0i32..8), MAX_TEST_NODES),
            density in 1u8..6,
            edges_seed in proptest::collection::vec(any::<u8>(), MAX_TEST_NODES * MAX_TEST_NODES),
            start in 0usize..MAX_TEST_NODES,
            goal in 0usize..MAX_TEST_NODES,
        ) {
            let n = MAX_TEST_NODES;
            let mut graph = TestGraph { position: positions, cost: vec![vec![f32::INFINITY; n]; n], active: n };
            for u in 0..n {
                for v in 0..n {
                    let r = edges_seed[u * n + v];
                    if u != v && r % 8 < density {
                        graph.cost[u][v] = random_cost(&graph, u, v, r);
                    }
                }
            }
            let mut search: Dijkstra<32> = Dijkstra::new();
            let found = search.search(&graph, start as NodeId, goal as NodeId).expect("in capacity");
            prop_assert_eq!(found.cost, dijkstra(&graph, start, goal));
            prop_assert!(found.settled >= 1 && found.settled <= n as u64);
        }
    }

    #[test]
    fn bounded_dijkstra_reports_a_graph_beyond_its_capacity() {
        let n = 8;
        let mut graph = TestGraph {
            position: vec![(0, 0); n],
            cost: vec![vec![f32::INFINITY; n]; n],
            active: n,
        };
        graph.cost[0][7] = 1.0;
        let mut search: Dijkstra<4> = Dijkstra::new();
        assert_eq!(
            search.search(&graph, 0, 7),
            Err(DStarError::NodeOutOfCapacity { node: 7 })
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]
        #[test]
        fn equals_dijkstra_after_every_change(
            positions in proptest::collection::vec((0i32..8, 0i32..8), MAX_TEST_NODES),
            initial_nodes in 1usize..12,
            density in 1u8..6,
            edges_seed in proptest::collection::vec(any::<u8>(), MAX_TEST_NODES * MAX_TEST_NODES),
            start in any::<u16>(),
            goal in any::<u16>(),
            budget in prop_oneof![Just(u32::MAX), 1u32..5],
            operations in proptest::collection::vec((0u8..6, any::<u16>(), any::<u16>(), any::<u8>()), 0..30),
        ) {
            let n = MAX_TEST_NODES;
            let mut graph = TestGraph { position: positions, cost: vec![vec![f32::INFINITY; n]; n], active: initial_nodes };
            for u in 0..initial_nodes {
                for v in 0..initial_nodes {
                    let r = edges_seed[u * n + v];
                    if u != v && r % 8 < density {
                        graph.cost[u][v] = random_cost(&graph, u, v, r);
                    }
                }
            }
            let start = (usize::from(start) % initial_nodes) as NodeId;
            let goal = (usize::from(goal) % initial_nodes) as NodeId;
            let mut planner: DStarLite<32> = DStarLite::new();
            planner.initialise(&graph, start, goal).expect("in capacity");
            check_against_oracle(&mut planner, &graph, budget)?;
            for (kind, a, b, value) in operations {
                let active = graph.active;
                let u = usize::from(a) % active;
                let v = usize::from(b) % active;
                match kind {
                    // Cost increase, decrease or deletion of an edge u -> v (created when absent).
                    0..=2 if u != v => {
                        let old = graph.cost[u][v];
                        let new = match kind {
                            0 => if old.is_finite() { old + f32::from(value % 30 + 1) } else { random_cost(&graph, u, v, value) },
                            1 => random_cost(&graph, u, v, value).min(if old.is_finite() { old } else { f32::INFINITY }),
                            _ => f32::INFINITY,
                        };
                        graph.cost[u][v] = new;
                        planner.edge_cost_changed(&graph, u as NodeId, v as NodeId, old, new).expect("in capacity");
                    }
                    // Node insertion with edges to and from existing nodes.
                    3 if active < n => {
                        let w = active;
                        graph.active += 1;
                        for other in 0..active {
                            let bits = value.rotate_left(other as u32);
                            for (from, to, bit) in [(w, other, 1u8), (other, w, 2u8)] {
                                if bits & bit != 0 {
                                    graph.cost[from][to] = random_cost(&graph, from, to, bits);
                                    planner.edge_cost_changed(&graph, from as NodeId, to as NodeId, f32::INFINITY, graph.cost[from][to]).expect("in capacity");
                                }
                            }
                        }
                    }
                    // The start moves, to a successor when it has one, else anywhere.
                    4 => {
                        let next = planner.next_node(&graph, planner.start()).map(usize::from).unwrap_or(u);
                        planner.move_start(&graph, next as NodeId).expect("in capacity");
                    }
                    5 => planner.move_start(&graph, u as NodeId).expect("in capacity"),
                    _ => continue,
                }
                check_against_oracle(&mut planner, &graph, budget)?;
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        /// The autopilot's case: costs change (and a node is recycled) while a budgeted search
        /// is still unfinished; each change is followed by one bounded step only, and the
        /// search that finally converges equals Dijkstra from scratch.
        #[test]
        fn changes_during_an_unfinished_search_still_converge_to_the_oracle(
            positions in proptest::collection::vec((0i32..8, 0i32..8), MAX_TEST_NODES),
            density in 1u8..6,
            edges_seed in proptest::collection::vec(any::<u8>(), MAX_TEST_NODES * MAX_TEST_NODES),
            start in any::<u16>(),
            goal in any::<u16>(),
            budget in 1u32..4,
            operations in proptest::collection::vec((0u8..4, any::<u16>(), any::<u16>(), any::<u8>()), 1..30),
        ) {
            let n = MAX_TEST_NODES;
            let mut graph = TestGraph { position: positions, cost: vec![vec![f32::INFINITY; n]; n], active: n };
            for u in 0..n {
                for v in 0..n {
                    let r = edges_seed[u * n + v];
                    if u != v && r % 8 < density {
                        graph.cost[u][v] = random_cost(&graph, u, v, r);
                    }
                }
            }
            let (start, goal) = ((usize::from(start) % n) as NodeId, (usize::from(goal) % n) as NodeId);
            let mut planner: DStarLite<32> = DStarLite::new();
            planner.initialise(&graph, start, goal).expect("in capacity");
            planner.compute_shortest_path(&graph, budget).expect("in capacity");
            for (kind, a, b, value) in operations {
                let (u, v) = (usize::from(a) % n, usize::from(b) % n);
                match kind {
                    0 | 1 if u != v => {
                        let old = graph.cost[u][v];
                        let new = if kind == 0 { f32::INFINITY } else { random_cost(&graph, u, v, value) };
                        graph.cost[u][v] = new;
                        planner.edge_cost_changed(&graph, u as NodeId, v as NodeId, old, new).expect("in capacity");
                    }
                    // Recycle u: every edge at it becomes infinite, then its vertex is reset and
                    // it comes back as a new node with fresh edges.
                    2 if u != usize::from(start) && u != usize::from(goal) => {
                        for w in 0..n {
                            for (from, to) in [(u, w), (w, u)] {
                                let old = graph.cost[from][to];
                                if old.is_finite() {
                                    graph.cost[from][to] = f32::INFINITY;
                                    planner.edge_cost_changed(&graph, from as NodeId, to as NodeId, old, f32::INFINITY).expect("in capacity");
                                }
                            }
                        }
                        planner.reset_vertex(u as NodeId);
                        for w in 0..n {
                            let bits = value.rotate_left(w as u32);
                            for (from, to, bit) in [(u, w, 1u8), (w, u, 2u8)] {
                                if from != to && bits & bit != 0 {
                                    graph.cost[from][to] = random_cost(&graph, from, to, bits);
                                    planner.edge_cost_changed(&graph, from as NodeId, to as NodeId, f32::INFINITY, graph.cost[from][to]).expect("in capacity");
                                }
                            }
                        }
                    }
                    _ => {}
                }
                planner.compute_shortest_path(&graph, budget).expect("in capacity");
            }
            check_against_oracle(&mut planner, &graph, budget)?;
        }
    }

    #[test]
    fn start_equal_to_goal_costs_nothing() {
        let graph = TestGraph {
            position: vec![(0, 0), (3, 1)],
            cost: vec![vec![f32::INFINITY, 3.0], vec![4.0, f32::INFINITY]],
            active: 2,
        };
        let mut planner: DStarLite<4> = DStarLite::new();
        planner.initialise(&graph, 1, 1).expect("in capacity");
        assert_eq!(
            planner.compute_shortest_path(&graph, u32::MAX),
            Ok(SearchStatus::Converged)
        );
        assert_eq!(planner.start_cost(), 0.0);
        let mut path: Vec<NodeId, 4> = Vec::new();
        assert_eq!(planner.extract_path(&graph, &mut path), Ok(()));
        assert_eq!(path.as_slice(), &[1]);
    }

    #[test]
    fn nodes_beyond_capacity_are_an_error() {
        let graph = TestGraph {
            position: vec![(0, 0); 6],
            cost: vec![vec![f32::INFINITY; 6]; 6],
            active: 6,
        };
        let mut planner: DStarLite<4> = DStarLite::new();
        assert_eq!(
            planner.initialise(&graph, 0, 5),
            Err(DStarError::NodeOutOfCapacity { node: 5 })
        );
        assert_eq!(
            planner.compute_shortest_path(&graph, 10),
            Err(DStarError::NotInitialised)
        );
        planner.initialise(&graph, 0, 3).expect("in capacity");
        assert_eq!(
            planner.edge_cost_changed(&graph, 4, 3, f32::INFINITY, 1.0),
            Err(DStarError::NodeOutOfCapacity { node: 4 })
        );
        let mut short: Vec<NodeId, 1> = Vec::new();
        let mut chain = TestGraph {
            position: vec![(0, 0), (1, 0), (2, 0)],
            cost: vec![vec![f32::INFINITY; 3]; 3],
            active: 3,
        };
        chain.cost[0][1] = 1.0;
        chain.cost[1][2] = 1.0;
        let mut planner: DStarLite<4> = DStarLite::new();
        planner.initialise(&chain, 0, 2).expect("in capacity");
        planner
            .compute_shortest_path(&chain, u32::MAX)
            .expect("in capacity");
        assert_eq!(
            planner.extract_path(&chain, &mut short),
            Err(PathError::TooLong)
        );
    }
}
