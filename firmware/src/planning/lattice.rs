//! The edge case of paper Section III-C as an implicit voxel lattice: "every voxel a node"
//! without storing a node per voxel. When the roadmap holds no finite path, a breadth-first
//! search over the map's voxels (face steps, so every step obeys the collision rule and
//! surface crossings are vertical) looks for a way from the vehicle to the goal, first
//! through voxels believed free, then also through assumed obstacles (the cost
//! modification's unknowns). Found, it hands the voxel chain back so the planner can put
//! roadmap nodes along it; not found, every way is shut by confirmed rock or the map's edge
//! and "no path" is proven by the map.
//!
//! Memory: 2 bits per voxel of [`MAP_CAPACITY_VOXELS`] (the BFS distance mod 3, enough to
//! walk a shortest path back) and a queue of [`LATTICE_QUEUE_CAPACITY`] voxel indices. Work:
//! at most [`LATTICE_VISITS_PER_STEP`] voxels leave the queue per call, and a trace back
//! walks at most as many.

use heapless::Deque;

use super::graph::VehicleMode;
use super::voxel::{MAP_CAPACITY_VOXELS, Occupancy, Voxel, VoxelMap, VoxelState};

/// Voxels the breadth-first search takes from its queue per call (bounded work).
pub const LATTICE_VISITS_PER_STEP: usize = 2048;
/// Capacity of the search queue, voxels.
pub const LATTICE_QUEUE_CAPACITY: usize = 4096;

/// Which voxels a pass may step through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    /// Voxels believed free (the prior's free and the confirmed free).
    BelievedFree,
    /// Every voxel but confirmed obstacles (assumed obstacles may be free).
    ThroughAssumed,
}

/// What one call of [`Lattice::step`] ended with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatticeStatus {
    /// More work to do: call again.
    Searching,
    /// The goal was reached in `pass`: [`Lattice::trace`] walks the chain back.
    Found(Pass),
    /// No pass reaches the goal: every way is shut by confirmed rock or the map's edge.
    Unreachable,
    /// The search queue overflowed ([`LATTICE_QUEUE_CAPACITY`]).
    QueueFull,
}

/// The resumable breadth-first search of the edge case.
#[derive(Debug, Clone)]
pub struct Lattice {
    labels: [u8; MAP_CAPACITY_VOXELS / 4],
    queue: Deque<u16, LATTICE_QUEUE_CAPACITY>,
    source: Voxel,
    target: Voxel,
    mode: VehicleMode,
    pass: Pass,
    status: Option<LatticeStatus>,
}

impl Default for Lattice {
    fn default() -> Self {
        Self::new()
    }
}

impl Lattice {
    /// An idle search.
    pub fn new() -> Self {
        Self {
            labels: [0; MAP_CAPACITY_VOXELS / 4],
            queue: Deque::new(),
            source: Voxel::default(),
            target: Voxel::default(),
            mode: VehicleMode::Hybrid,
            pass: Pass::BelievedFree,
            status: None,
        }
    }

    /// Starts a search from `source` to `target` over `mode`'s media, forgetting any other.
    pub fn begin(&mut self, map: &VoxelMap, source: Voxel, target: Voxel, mode: VehicleMode) {
        self.source = source;
        self.target = target;
        self.mode = mode;
        self.begin_pass(map, Pass::BelievedFree);
    }

    /// True when a search from `source` to `target` is under way or finished.
    pub fn is_for(&self, source: Voxel, target: Voxel) -> bool {
        self.status.is_some() && self.source == source && self.target == target
    }

    /// Forgets the search (the map changed).
    pub fn reset(&mut self) {
        self.status = None;
        self.queue.clear();
    }

    fn begin_pass(&mut self, map: &VoxelMap, pass: Pass) {
        self.pass = pass;
        self.labels = [0; MAP_CAPACITY_VOXELS / 4];
        self.queue.clear();
        self.status = Some(LatticeStatus::Searching);
        // The source is where the vehicle is, whatever the map believes of it.
        match map.index_of(self.source) {
            Some(index) => {
                self.set_label(index, 0);
                if self.queue.push_back(index as u16).is_err() {
                    self.status = Some(LatticeStatus::QueueFull);
                }
            }
            None => self.status = Some(LatticeStatus::Unreachable),
        }
    }

    /// True when the current pass may step into `v`.
    fn enterable(&self, map: &VoxelMap, v: Voxel) -> bool {
        let medium_ok = self.mode.allows(map.water_level().medium_of(v));
        medium_ok
            && matches!(
                (map.state(v), self.pass),
                (Some(VoxelState::Free | VoxelState::ConfirmedFree), _)
                    | (Some(VoxelState::AssumedObstacle), Pass::ThroughAssumed)
            )
    }

    fn label(&self, index: usize) -> Option<u8> {
        let bits = (self.labels.get(index / 4)? >> ((index % 4) * 2)) & 0b11;
        (bits != 0).then(|| bits - 1)
    }

    fn set_label(&mut self, index: usize, distance_mod_3: u8) {
        if let Some(byte) = self.labels.get_mut(index / 4) {
            let shift = (index % 4) * 2;
            *byte = (*byte & !(0b11 << shift)) | (((distance_mod_3 % 3) + 1) << shift);
        }
    }

    /// Runs the search for at most [`LATTICE_VISITS_PER_STEP`] voxels.
    pub fn step(&mut self, map: &VoxelMap) -> LatticeStatus {
        let Some(status) = self.status else {
            return LatticeStatus::Unreachable;
        };
        if status != LatticeStatus::Searching {
            return status;
        }
        for _ in 0..LATTICE_VISITS_PER_STEP {
            let Some(index) = self.queue.pop_front() else {
                return match self.pass {
                    Pass::BelievedFree => {
                        self.begin_pass(map, Pass::ThroughAssumed);
                        LatticeStatus::Searching
                    }
                    Pass::ThroughAssumed => {
                        self.status = Some(LatticeStatus::Unreachable);
                        LatticeStatus::Unreachable
                    }
                };
            };
            let index = usize::from(index);
            let (Some(v), Some(d)) = (map.voxel_at_index(index), self.label(index)) else {
                continue;
            };
            if v == self.target {
                self.status = Some(LatticeStatus::Found(self.pass));
                return LatticeStatus::Found(self.pass);
            }
            for w in v.face_neighbours() {
                let Some(wi) = map.index_of(w) else { continue };
                if self.label(wi).is_some() || !self.enterable(map, w) {
                    continue;
                }
                self.set_label(wi, d + 1);
                if self.queue.push_back(wi as u16).is_err() {
                    self.status = Some(LatticeStatus::QueueFull);
                    return LatticeStatus::QueueFull;
                }
            }
        }
        LatticeStatus::Searching
    }

    /// After [`LatticeStatus::Found`]: the voxel one step nearer the source than `v` on a
    /// shortest chain (`None` at the source or off the chain).
    pub fn toward_source(&self, map: &VoxelMap, v: Voxel) -> Option<Voxel> {
        if v == self.source {
            return None;
        }
        let d = self.label(map.index_of(v)?)?;
        v.face_neighbours().find_map(|w| {
            let wi = map.index_of(w)?;
            (self.label(wi)? == (d + 2) % 3).then_some(w)
        })
    }

    /// The search's target.
    pub fn target(&self) -> Voxel {
        self.target
    }

    /// The search's source.
    pub fn source(&self) -> Voxel {
        self.source
    }
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used)]
mod tests {
    extern crate std;
    use super::*;
    use crate::planning::test_support::map_with;
    use std::boxed::Box;

    fn run(lattice: &mut Lattice, map: &VoxelMap) -> LatticeStatus {
        for _ in 0..1000 {
            let s = lattice.step(map);
            if s != LatticeStatus::Searching {
                return s;
            }
        }
        panic!("no end");
    }

    /// A whole air-only search from (0, 0, 0) to (9, 0, 0).
    fn across(lattice: &mut Lattice, map: &VoxelMap) -> LatticeStatus {
        lattice.begin(
            map,
            Voxel::new(0, 0, 0),
            Voxel::new(9, 0, 0),
            VehicleMode::AirOnly,
        );
        run(lattice, map)
    }

    fn chain(lattice: &Lattice, map: &VoxelMap) -> std::vec::Vec<Voxel> {
        let mut v = lattice.target();
        let mut out = std::vec![v];
        while let Some(w) = lattice.toward_source(map, v) {
            out.push(w);
            v = w;
        }
        out
    }

    #[test]
    fn finds_a_shortest_face_chain_believed_free_first() {
        // A wall at i = 5 with one believed-free gap at j = 4 and an assumed one at j = 0.
        let mut map = map_with([10, 5, 1], 0, &[]);
        for j in 0..5 {
            let state = match j {
                4 => VoxelState::Free,
                0 => VoxelState::AssumedObstacle,
                _ => VoxelState::ConfirmedObstacle,
            };
            map.set_state(Voxel::new(5, j, 0), state);
        }
        let mut lattice = Box::new(Lattice::new());
        assert_eq!(
            across(&mut lattice, &map),
            LatticeStatus::Found(Pass::BelievedFree)
        );
        let c = chain(&lattice, &map);
        assert_eq!(c.last(), Some(&Voxel::new(0, 0, 0)));
        assert!(c.contains(&Voxel::new(5, 4, 0)), "through the free gap");
        assert_eq!(c.len(), 9 + 8 + 1, "shortest: 9 along x, 4 up and 4 down");
        for pair in c.windows(2) {
            assert_eq!(pair[0].distance_squared(pair[1]), 1, "face steps");
        }
        // Close the free gap: the assumed one is the way.
        map.set_state(Voxel::new(5, 4, 0), VoxelState::ConfirmedObstacle);
        assert_eq!(
            across(&mut lattice, &map),
            LatticeStatus::Found(Pass::ThroughAssumed)
        );
        assert_eq!(chain(&lattice, &map).len(), 10);
        // Confirm it too: unreachable, proven by the map.
        map.set_state(Voxel::new(5, 0, 0), VoxelState::ConfirmedObstacle);
        assert_eq!(across(&mut lattice, &map), LatticeStatus::Unreachable);
    }

    #[test]
    fn single_medium_vehicles_stay_in_their_medium() {
        // Water below layer 1: the only way from one air pocket to the other is under water.
        let mut map = map_with([6, 1, 3], 1, &[]);
        for k in 0..2 {
            map.set_state(Voxel::new(3, 0, k), VoxelState::ConfirmedObstacle);
        }
        for (mode, found) in [(VehicleMode::AirOnly, false), (VehicleMode::Hybrid, true)] {
            let mut lattice = Box::new(Lattice::new());
            lattice.begin(&map, Voxel::new(0, 0, 0), Voxel::new(5, 0, 0), mode);
            let status = run(&mut lattice, &map);
            assert_eq!(matches!(status, LatticeStatus::Found(_)), found, "{mode:?}");
        }
    }
}
