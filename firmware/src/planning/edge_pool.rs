//! The roadmap's adjacency in bounded memory: one shared pool of compact half-edges (a node
//! id and the edge's class in 2 bytes), chained per node in chunks, so no node has a degree
//! cap of its own and no edge is refused because one end is "full".
//!
//! Each undirected edge `{a, b}` is stored twice, as `a -> b` in `a`'s list and `b -> a` in
//! `b`'s, both with the same [`EdgeClass`]. A node's list is a chain of chunks of
//! [`CHUNK_SLOTS`] half-edges: the head chunk holds the newest, partly filled, the rest are
//! full. A full pool is the reported state [`PoolFull`]; nothing is half inserted.

use super::dstar::NodeId;

/// Half-edges per chunk (a chunk is 16 bytes: 7 half-edges and the link to the next).
pub const CHUNK_SLOTS: usize = 7;
/// Largest node count a half-edge can name (12 bits of node id).
pub const HALF_EDGE_NODE_LIMIT: usize = 1 << 12;

const NO_CHUNK: u16 = u16::MAX;
const NODE_MASK: u16 = (HALF_EDGE_NODE_LIMIT - 1) as u16;
const CLASS_SHIFT: u16 = 12;
/// Class code of a blocked edge; codes 1..=14 count assumed-obstacle voxels.
const BLOCKED_CODE: u16 = 15;

/// What an edge's supercover touches in the map (paper Section III-B's cost modification).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EdgeClass {
    /// Only free (prior or confirmed) voxels.
    #[default]
    Free,
    /// Assumed obstacles and no confirmed one: `voxels` of them (1 to
    /// [`Self::MAX_ASSUMED_COUNTED`], saturating), so thin unknowns are tried first.
    ThroughAssumedObstacle {
        /// Assumed-obstacle voxels on the segment's supercover (saturating).
        voxels: u8,
    },
    /// A confirmed obstacle or a voxel outside the map.
    Blocked,
}

impl EdgeClass {
    /// The most assumed-obstacle voxels an edge's class counts.
    pub const MAX_ASSUMED_COUNTED: u8 = (BLOCKED_CODE - 1) as u8;

    const fn code(self) -> u16 {
        match self {
            EdgeClass::Free => 0,
            EdgeClass::ThroughAssumedObstacle { voxels } => {
                let v = if voxels == 0 {
                    1
                } else if voxels > Self::MAX_ASSUMED_COUNTED {
                    Self::MAX_ASSUMED_COUNTED
                } else {
                    voxels
                };
                v as u16
            }
            EdgeClass::Blocked => BLOCKED_CODE,
        }
    }

    const fn from_code(code: u16) -> Self {
        match code {
            0 => EdgeClass::Free,
            BLOCKED_CODE.. => EdgeClass::Blocked,
            n => EdgeClass::ThroughAssumedObstacle { voxels: n as u8 },
        }
    }
}

/// One direction of an edge: the node it leads to and the edge's class, in 2 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HalfEdge(u16);

impl HalfEdge {
    /// The half-edge to `to` (below [`HALF_EDGE_NODE_LIMIT`]) of class `class`.
    pub const fn new(to: NodeId, class: EdgeClass) -> Self {
        HalfEdge((to & NODE_MASK) | (class.code() << CLASS_SHIFT))
    }

    /// The node the half-edge leads to.
    pub const fn to(self) -> NodeId {
        self.0 & NODE_MASK
    }

    /// The edge's class.
    pub const fn class(self) -> EdgeClass {
        EdgeClass::from_code(self.0 >> CLASS_SHIFT)
    }
}

/// The pool has no chunk left for the half-edges asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolFull;

#[derive(Debug, Clone, Copy)]
struct Chunk {
    slots: [HalfEdge; CHUNK_SLOTS],
    next: u16,
}

/// Adjacency lists of up to `N` nodes in one pool of `C` chunks (`C * CHUNK_SLOTS` half-edges).
#[derive(Debug, Clone)]
pub struct EdgePool<const N: usize, const C: usize> {
    chunks: [Chunk; C],
    free_head: u16,
    free_chunks: u16,
    head: [u16; N],
    degree: [u16; N],
}

impl<const N: usize, const C: usize> Default for EdgePool<N, C> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize, const C: usize> EdgePool<N, C> {
    const FITS: () = assert!(N <= HALF_EDGE_NODE_LIMIT && C < NO_CHUNK as usize);

    /// Half-edges the pool holds (two per undirected edge).
    pub const HALF_EDGE_CAPACITY: usize = C * CHUNK_SLOTS;

    /// An empty pool: every chunk free, every list empty.
    pub fn new() -> Self {
        let () = Self::FITS;
        let mut chunks = [Chunk {
            slots: [HalfEdge::default(); CHUNK_SLOTS],
            next: NO_CHUNK,
        }; C];
        for (n, chunk) in chunks.iter_mut().enumerate() {
            chunk.next = if n + 1 < C { (n + 1) as u16 } else { NO_CHUNK };
        }
        Self {
            chunks,
            free_head: 0,
            free_chunks: C as u16,
            head: [NO_CHUNK; N],
            degree: [0; N],
        }
    }

    /// Half-edges leaving `node`.
    pub fn degree(&self, node: NodeId) -> usize {
        usize::from(self.degree.get(usize::from(node)).copied().unwrap_or(0))
    }

    /// Chunks not in use.
    pub fn free_chunks(&self) -> usize {
        usize::from(self.free_chunks)
    }

    /// Chunks `node` needs for one more half-edge (0 or 1).
    fn chunks_needed(&self, node: NodeId) -> usize {
        usize::from(self.degree(node).is_multiple_of(CHUNK_SLOTS))
    }

    /// True when one half-edge more fits into each of `a`'s and `b`'s lists.
    pub fn has_room_for_edge(&self, a: NodeId, b: NodeId) -> bool {
        self.chunks_needed(a) + self.chunks_needed(b) <= self.free_chunks()
    }

    /// Appends `edge` to `node`'s list.
    pub fn push(&mut self, node: NodeId, edge: HalfEdge) -> Result<(), PoolFull> {
        let n = usize::from(node);
        let degree = usize::from(*self.degree.get(n).ok_or(PoolFull)?);
        if degree >= usize::from(u16::MAX) {
            return Err(PoolFull);
        }
        if degree % CHUNK_SLOTS == 0 {
            let chunk = self.free_head;
            let next_free = self.chunks.get(usize::from(chunk)).ok_or(PoolFull)?.next;
            let old_head = self.head.get(n).copied().unwrap_or(NO_CHUNK);
            if let (Some(c), Some(h)) = (
                self.chunks.get_mut(usize::from(chunk)),
                self.head.get_mut(n),
            ) {
                c.next = old_head;
                *h = chunk;
            }
            self.free_head = next_free;
            self.free_chunks -= 1;
        }
        let head = self.head.get(n).copied().unwrap_or(NO_CHUNK);
        if let Some(slot) = self
            .chunks
            .get_mut(usize::from(head))
            .and_then(|c| c.slots.get_mut(degree % CHUNK_SLOTS))
        {
            *slot = edge;
        }
        if let Some(d) = self.degree.get_mut(n) {
            *d += 1;
        }
        Ok(())
    }

    /// The half-edges leaving `node`, newest first.
    pub fn iter(&self, node: NodeId) -> HalfEdges<'_> {
        let degree = self.degree(node);
        HalfEdges {
            chunks: &self.chunks,
            chunk: self
                .head
                .get(usize::from(node))
                .copied()
                .unwrap_or(NO_CHUNK),
            slot: 0,
            in_chunk: if degree == 0 {
                0
            } else {
                (degree - 1) % CHUNK_SLOTS + 1
            },
        }
    }

    fn slot_of(&self, node: NodeId, to: NodeId) -> Option<(u16, usize)> {
        let degree = self.degree(node);
        let mut chunk = self.head.get(usize::from(node)).copied()?;
        let mut in_chunk = (degree.checked_sub(1)?) % CHUNK_SLOTS + 1;
        while let Some(c) = self.chunks.get(usize::from(chunk)) {
            if let Some(slot) = c.slots.iter().take(in_chunk).position(|h| h.to() == to) {
                return Some((chunk, slot));
            }
            chunk = c.next;
            in_chunk = CHUNK_SLOTS;
        }
        None
    }

    /// The class of `node -> to`, `None` when there is no such half-edge.
    pub fn class_of(&self, node: NodeId, to: NodeId) -> Option<EdgeClass> {
        let (chunk, slot) = self.slot_of(node, to)?;
        Some(
            self.chunks
                .get(usize::from(chunk))?
                .slots
                .get(slot)?
                .class(),
        )
    }

    /// Sets the class of `node -> to`; returns the old class, `None` without the half-edge.
    pub fn set_class(&mut self, node: NodeId, to: NodeId, class: EdgeClass) -> Option<EdgeClass> {
        let (chunk, slot) = self.slot_of(node, to)?;
        let half = self
            .chunks
            .get_mut(usize::from(chunk))?
            .slots
            .get_mut(slot)?;
        let old = half.class();
        *half = HalfEdge::new(to, class);
        Some(old)
    }

    /// Removes `node -> to` (the newest half-edge takes its slot); false without it.
    pub fn remove(&mut self, node: NodeId, to: NodeId) -> bool {
        let Some((chunk, slot)) = self.slot_of(node, to) else {
            return false;
        };
        let n = usize::from(node);
        let degree = self.degree(node);
        let head = self.head.get(n).copied().unwrap_or(NO_CHUNK);
        let last_slot = (degree - 1) % CHUNK_SLOTS;
        let newest = self
            .chunks
            .get(usize::from(head))
            .and_then(|c| c.slots.get(last_slot))
            .copied()
            .unwrap_or_default();
        if let Some(s) = self
            .chunks
            .get_mut(usize::from(chunk))
            .and_then(|c| c.slots.get_mut(slot))
        {
            *s = newest;
        }
        if let Some(d) = self.degree.get_mut(n) {
            *d -= 1;
        }
        if last_slot == 0 {
            self.release_head(node);
        }
        true
    }

    /// Empties `node`'s list, returning its chunks to the pool.
    pub fn clear(&mut self, node: NodeId) {
        while self.degree(node) > 0 {
            let n = usize::from(node);
            let in_head = (self.degree(node) - 1) % CHUNK_SLOTS + 1;
            if let Some(d) = self.degree.get_mut(n) {
                *d -= in_head as u16;
            }
            self.release_head(node);
        }
    }

    fn release_head(&mut self, node: NodeId) {
        let n = usize::from(node);
        let Some(&head) = self.head.get(n) else {
            return;
        };
        let Some(c) = self.chunks.get_mut(usize::from(head)) else {
            return;
        };
        let next = c.next;
        c.next = self.free_head;
        self.free_head = head;
        self.free_chunks += 1;
        if let Some(h) = self.head.get_mut(n) {
            *h = next;
        }
    }
}

/// Iterator over one node's half-edges.
#[derive(Debug, Clone)]
pub struct HalfEdges<'a> {
    chunks: &'a [Chunk],
    chunk: u16,
    slot: usize,
    in_chunk: usize,
}

impl Iterator for HalfEdges<'_> {
    type Item = HalfEdge;

    fn next(&mut self) -> Option<HalfEdge> {
        loop {
            let c = self.chunks.get(usize::from(self.chunk))?;
            if self.slot < self.in_chunk {
                self.slot += 1;
                return c.slots.get(self.slot - 1).copied();
            }
            self.chunk = c.next;
            self.slot = 0;
            self.in_chunk = CHUNK_SLOTS;
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    extern crate std;
    use super::*;
    use proptest::prelude::*;
    use std::boxed::Box;
    use std::collections::BTreeMap;
    use std::vec::Vec as StdVec;

    #[test]
    fn half_edges_pack_node_and_class() {
        for class in [
            EdgeClass::Free,
            EdgeClass::ThroughAssumedObstacle { voxels: 1 },
            EdgeClass::ThroughAssumedObstacle { voxels: 14 },
            EdgeClass::Blocked,
        ] {
            let h = HalfEdge::new(4095, class);
            assert_eq!((h.to(), h.class()), (4095, class));
        }
        assert_eq!(
            HalfEdge::new(3, EdgeClass::ThroughAssumedObstacle { voxels: 200 }).class(),
            EdgeClass::ThroughAssumedObstacle { voxels: 14 }
        );
        assert_eq!(core::mem::size_of::<HalfEdge>(), 2);
    }

    #[test]
    fn a_full_pool_refuses_and_keeps_every_list_whole() {
        let mut pool = Box::new(EdgePool::<8, 64>::new());
        let mut pushed = 0usize;
        while pool.push(0, HalfEdge::new(1, EdgeClass::Free)).is_ok() {
            pushed += 1;
        }
        assert_eq!(pushed, 64 * CHUNK_SLOTS);
        assert_eq!(pool.iter(0).count(), 64 * CHUNK_SLOTS);
        assert!(!pool.has_room_for_edge(1, 2));
        pool.clear(0);
        assert_eq!(pool.free_chunks(), 64);
        assert_eq!(pool.iter(0).count(), 0);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// Random pushes, removals, re-classifications and clears agree with a map of lists.
        #[test]
        fn pool_agrees_with_a_model(ops in proptest::collection::vec((0u8..4, 0u16..6, 0u16..40, 0u8..16), 1..400)) {
            let mut pool = Box::new(EdgePool::<6, 256>::new());
            let mut model: BTreeMap<u16, StdVec<(u16, EdgeClass)>> = BTreeMap::new();
            for (op, node, to, code) in ops {
                let class = EdgeClass::from_code(u16::from(code));
                let list = model.entry(node).or_default();
                match op {
                    0 => {
                        pool.push(node, HalfEdge::new(to, class)).unwrap();
                        list.push((to, class));
                    }
                    1 => {
                        let removed = pool.remove(node, to);
                        let position = list.iter().position(|&(t, _)| t == to);
                        prop_assert_eq!(removed, position.is_some());
                        if let Some(p) = position { list.remove(p); }
                    }
                    2 => {
                        let old = pool.set_class(node, to, class);
                        let entry = list.iter_mut().find(|(t, _)| *t == to);
                        prop_assert_eq!(old, entry.as_ref().map(|(_, c)| *c));
                        if let Some(e) = entry { e.1 = class; }
                    }
                    _ => {
                        pool.clear(node);
                        list.clear();
                    }
                }
                for (&n, list) in &model {
                    let mut got: StdVec<(u16, u8)> = pool.iter(n).map(|h| (h.to(), h.class().code() as u8)).collect();
                    let mut want: StdVec<(u16, u8)> = list.iter().map(|&(t, c)| (t, c.code() as u8)).collect();
                    got.sort_unstable();
                    want.sort_unstable();
                    prop_assert_eq!(got, want);
                    prop_assert_eq!(pool.degree(n), list.len());
                }
                let used: usize = model.values().map(|l| l.len().div_ceil(CHUNK_SLOTS)).sum();
                prop_assert_eq!(pool.free_chunks(), 256 - used);
            }
        }
    }
}
