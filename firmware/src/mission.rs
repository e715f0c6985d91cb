//! Mission logic: the online loop of paper Section III (list item 2, Sections III-C and
//! III-D) as a pure, bounded state machine around [`Planner`].
//!
//! The vehicle's flight stack (or a kinematic executor) drives it:
//! 1. [`Mission::tick`] at the planning rate with an expansion budget runs at most that
//!    much D* Lite work and reports [`MissionStatus::Planning`] until a path is known, then
//!    the next two nodes for the receding three-node trajectory generator (Section III-D:
//!    from the current node through `next[0]` to `next[1]`);
//! 2. [`Mission::reached`] when the vehicle arrives at a node, with the range scan taken
//!    there: D* Lite moves its start, the scan updates the map, the edges it touches are
//!    re-priced, PRM on the go adds nodes, and the next ticks re-plan;
//! 3. [`Mission::obstacle_seen`] for an obstacle met between nodes (any map source other
//!    than the node scan).
//!
//! When no finite path exists the edge-case procedure of Section III-C runs (complete
//! version: add sensed voxels as nodes a few per tick until a path appears or none is left;
//! or the practical one: conclude at once), then the mission returns toward its start.
//! Air-water transitions happen only along the vertical edges the roadmap admits. No
//! flight control lives here.

use crate::hal::RangeScan;
use crate::planning::dstar::{NodeId, PathError, SearchStatus};
use crate::planning::graph::{
    BOARD_ROADMAP_NODES, CapacityExceeded, EdgeCostModel, InsertError, dead_words, edge_pool_chunks,
};
use crate::planning::planner::{EdgeCaseStatus, Planner, PlannerError};
use crate::planning::rays::DEFAULT_MAX_RANGE_M;
use crate::planning::voxel::{Occupancy, Voxel, VoxelState};

/// What the mission does when no finite path to the goal exists (paper Section III-C).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeCaseProcedure {
    /// Search the implicit voxel lattice (`planning::lattice`: every voxel a node) for a way
    /// to the goal and put roadmap nodes along it, until a finite path exists or the map
    /// proves that confirmed rock shuts every way (resolution complete), then conclude "no
    /// path" and return to the start.
    Complete,
    /// Conclude "no path" at once and return to the start (the paper's practical choice;
    /// a roadmap that refused a node or an edge stops on the full container, as in
    /// `Complete`).
    Practical,
}

/// Settings of a mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionConfig {
    /// Maximum range of the range sensor's rays, m.
    pub sensor_range_m: f32,
    /// The edge-case procedure.
    pub edge_case: EdgeCaseProcedure,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            sensor_range_m: DEFAULT_MAX_RANGE_M,
            edge_case: EdgeCaseProcedure::Complete,
        }
    }
}

/// A node of the planned path and its voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Waypoint {
    /// Roadmap node.
    pub node: NodeId,
    /// Its voxel.
    pub voxel: Voxel,
}

/// Which way the mission is heading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leg {
    /// Toward the goal.
    Outbound,
    /// Back toward the start after concluding that no path to the goal exists.
    Returning,
}

/// Why a mission stopped without an answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionError {
    /// A roadmap container ran out of room where the procedure needed it.
    Capacity(CapacityExceeded),
    /// The planner refused an operation.
    Planner(PlannerError),
    /// The converged search gave no successor on the way to the goal.
    Path(PathError),
    /// The vehicle reported a node the roadmap does not have.
    UnknownNode(NodeId),
}

impl core::fmt::Display for MissionError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            MissionError::Capacity(container) => write!(f, "capacity: {}", container.name()),
            MissionError::Planner(e) => write!(f, "planner: {e}"),
            MissionError::Path(e) => write!(f, "path: {e}"),
            MissionError::UnknownNode(node) => write!(f, "unknown roadmap node {node}"),
        }
    }
}

impl From<PlannerError> for MissionError {
    fn from(e: PlannerError) -> Self {
        match e {
            PlannerError::Insert(InsertError::Capacity(c)) | PlannerError::Capacity(c) => {
                MissionError::Capacity(c)
            }
            other => MissionError::Planner(other),
        }
    }
}

/// What the mission asks of the vehicle after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionStatus {
    /// Searching; keep the vehicle where it is and tick again.
    Planning,
    /// Fly toward the goal: from the current node through `next[0]` to `next[1]`
    /// (`next[1] == next[0]` when `next[0]` is the goal), and report `next[0]` reached.
    Ready {
        /// The next two nodes of the path.
        next: [Waypoint; 2],
    },
    /// No path to the goal exists: fly back toward the start, as in `Ready`.
    Returning {
        /// The next two nodes of the path back.
        next: [Waypoint; 2],
    },
    /// The vehicle is at the goal.
    Arrived,
    /// The way back is over: no path to the goal exists (proven: the edge case added every
    /// sensed free voxel and the roadmap refused nothing), or [`Mission::return_to_start`]
    /// turned the mission back (its caller knows why); `at_start` tells whether the vehicle
    /// made it back (`crate::outcome::Outcome::of_mission`).
    NoPath {
        /// True when the vehicle is back at the start.
        at_start: bool,
    },
    /// The mission stopped on an error.
    Failed(MissionError),
}

/// What the mission did, for the experiment's statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MissionStats {
    /// Searches run after a map update that changed the graph, and for the way back.
    pub replans: u32,
    /// Re-plans after which the path no longer went where the previous one did (the node
    /// after the current one changed).
    pub path_changes: u32,
    /// D* Lite vertex expansions over the whole mission.
    pub expansions_total: u64,
    /// Expansions of the first search.
    pub expansions_initial: u64,
    /// Expansions of the latest re-plan.
    pub expansions_last_replan: u64,
    /// Expansions of the largest re-plan.
    pub expansions_max_replan: u64,
    /// Roadmap nodes when the mission began (start and goal included).
    pub nodes_initial: usize,
    /// Roadmap nodes now.
    pub nodes_final: usize,
    /// Nodes reached.
    pub nodes_visited: u32,
    /// Air-water transitions along the executed path.
    pub medium_changes: u32,
    /// Obstacles reported between nodes.
    pub obstacles_reported: u32,
    /// Range readings weighed against confirmed voxels (`planning::evidence`).
    pub map_evidence: crate::planning::evidence::EvidenceStats,
    /// Confirmed obstacles the vehicle was found inside, so freed (false echoes).
    pub rock_flown_through: u32,
    /// Ticks spent in the edge-case procedure.
    pub edge_case_ticks: u32,
    /// The first container that ran out of room without stopping the mission (PRM on the
    /// go or the edge case leaving a node with fewer edges, or no new node at all).
    pub capacity_exceeded: Option<CapacityExceeded>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Search,
    EdgeCase,
    Follow([Waypoint; 2]),
    Done(MissionStatus),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SearchKind {
    Initial,
    Replan,
    /// After a scan that changed nothing: D* Lite only confirms the path.
    Unchanged,
}

/// One mission from a start to a goal over a [`Planner`] (of roadmap capacity `N`, `E`, `D`:
/// `planning::graph::Roadmap`; the board's by default).
#[derive(Debug, Clone)]
pub struct Mission<
    M,
    const N: usize = BOARD_ROADMAP_NODES,
    const E: usize = { edge_pool_chunks(BOARD_ROADMAP_NODES) },
    const D: usize = { dead_words(BOARD_ROADMAP_NODES) },
> {
    planner: Planner<M, N, E, D>,
    config: MissionConfig,
    origin: Waypoint,
    goal: Waypoint,
    current: Waypoint,
    leg: Leg,
    phase: Phase,
    stats: MissionStats,
    search: Option<(SearchKind, u64)>,
    last_next: Option<[Waypoint; 2]>,
    expansions_at_begin: u64,
}

impl<M: EdgeCostModel, const N: usize, const E: usize, const D: usize> Mission<M, N, E, D> {
    /// A mission from `start` to `goal` (made nodes when missing) over `planner`'s map and
    /// roadmap. The first ticks run the initial search.
    pub fn new(
        mut planner: Planner<M, N, E, D>,
        start: Voxel,
        goal: Voxel,
        config: MissionConfig,
    ) -> Result<Self, MissionError> {
        let (s, g) = planner.set_mission(start, goal)?;
        let expansions = planner.dstar().expansions();
        let stats = MissionStats {
            nodes_initial: planner.roadmap().live_node_count(),
            ..MissionStats::default()
        };
        let origin = Waypoint {
            node: s,
            voxel: start,
        };
        let goal = Waypoint {
            node: g,
            voxel: goal,
        };
        let mut mission = Self {
            planner,
            config,
            origin,
            goal,
            current: origin,
            leg: Leg::Outbound,
            phase: Phase::Search,
            stats,
            search: Some((SearchKind::Initial, expansions)),
            last_next: None,
            expansions_at_begin: expansions,
        };
        if s == g {
            mission.finish(MissionStatus::Arrived);
        }
        Ok(mission)
    }

    /// The planner (map, roadmap, D* Lite state).
    pub fn planner(&self) -> &Planner<M, N, E, D> {
        &self.planner
    }

    /// The mission's settings.
    pub fn config(&self) -> &MissionConfig {
        &self.config
    }

    /// Start of the mission.
    pub fn origin(&self) -> Waypoint {
        self.origin
    }

    /// Goal of the mission.
    pub fn goal(&self) -> Waypoint {
        self.goal
    }

    /// Where the vehicle is (the last node reached).
    pub fn current(&self) -> Waypoint {
        self.current
    }

    /// Which way the mission is heading.
    pub fn leg(&self) -> Leg {
        self.leg
    }

    /// Statistics so far.
    pub fn stats(&self) -> MissionStats {
        MissionStats {
            expansions_total: self.planner.dstar().expansions() - self.expansions_at_begin,
            nodes_final: self.planner.roadmap().live_node_count(),
            map_evidence: self.planner.map().evidence().stats(),
            ..self.stats
        }
    }

    /// World position of the centre of `waypoint`'s voxel, m (for the trajectory generator).
    pub fn position_m(&self, waypoint: Waypoint) -> [f32; 3] {
        self.planner.map().voxel_centre_m(waypoint.voxel)
    }

    fn leg_goal(&self) -> Waypoint {
        match self.leg {
            Leg::Outbound => self.goal,
            Leg::Returning => self.origin,
        }
    }

    /// One planning tick. Runs at most `budget + 1` D* Lite queue pops (a budget of 0 makes
    /// no search progress) and, in the complete edge-case procedure, at most one bounded step
    /// of the lattice search or of its trace (`planning::lattice`). Repeats the last answer
    /// while nothing changed.
    pub fn tick(&mut self, budget: u32) -> MissionStatus {
        let outcome = match self.phase {
            Phase::Done(status) => return status,
            Phase::Follow(next) => return self.follow(next),
            Phase::Search => self.search_step(budget),
            Phase::EdgeCase => self.edge_case_step(budget),
        };
        outcome.unwrap_or_else(|e| self.finish(MissionStatus::Failed(e)))
    }

    /// The vehicle reached `node` and took `scan` there (paper Section III-C): the node
    /// becomes D* Lite's start, the scan updates the map and the graph (PRM on the go), and
    /// the next ticks re-plan. Ignored once the mission is over.
    pub fn reached(&mut self, node: NodeId, scan: &RangeScan) {
        if matches!(self.phase, Phase::Done(_)) {
            return;
        }
        if let Err(e) = self.reach(node, scan) {
            self.finish(MissionStatus::Failed(e));
        }
    }

    fn reach(&mut self, node: NodeId, scan: &RangeScan) -> Result<(), MissionError> {
        let voxel = self
            .planner
            .roadmap()
            .voxel(node)
            .ok_or(MissionError::UnknownNode(node))?;
        let level = self.planner.map().water_level();
        if level.medium_of(voxel) != level.medium_of(self.current.voxel) {
            self.stats.medium_changes += 1;
        }
        self.stats.nodes_visited += 1;
        self.current = Waypoint { node, voxel };
        self.planner.advance_to(node)?;
        let update = self
            .planner
            .sense(voxel, scan, self.config.sensor_range_m)?;
        if let Some(InsertError::Capacity(c)) = update.insert_error {
            self.note_capacity(c);
        }
        if node == self.leg_goal().node {
            let done = match self.leg {
                Leg::Outbound => MissionStatus::Arrived,
                Leg::Returning => MissionStatus::NoPath { at_start: true },
            };
            self.finish(done);
            return Ok(());
        }
        let changed =
            update.edges_repriced > 0 || update.nodes_added > 0 || update.replanned_from_scratch;
        self.begin_search(if changed {
            SearchKind::Replan
        } else {
            SearchKind::Unchanged
        });
        Ok(())
    }

    /// An obstacle was seen in `voxel` between nodes: the map confirms it and the next
    /// ticks re-plan when an edge changed. Ignored once the mission is over.
    pub fn obstacle_seen(&mut self, voxel: Voxel) {
        if matches!(self.phase, Phase::Done(_)) {
            return;
        }
        self.stats.obstacles_reported += 1;
        match self.planner.set_voxel(voxel, VoxelState::ConfirmedObstacle) {
            Ok(update) if update.edges_repriced > 0 || update.replanned_from_scratch => {
                self.begin_search(SearchKind::Replan);
            }
            Ok(_) => {}
            Err(e) => {
                self.finish(MissionStatus::Failed(e.into()));
            }
        }
    }

    /// The vehicle's centre is inside `voxel`: whatever a range reading claimed, it is free
    /// (the strongest evidence there is against a false echo). Re-plans when edges changed.
    /// Ignored once the mission is over.
    pub fn occupied_by_vehicle(&mut self, voxel: Voxel) {
        if matches!(self.phase, Phase::Done(_))
            || self.planner.map().state(voxel) != Some(VoxelState::ConfirmedObstacle)
        {
            return;
        }
        self.stats.rock_flown_through += 1;
        match self.planner.set_voxel(voxel, VoxelState::ConfirmedFree) {
            Ok(update) if update.edges_repriced > 0 || update.replanned_from_scratch => {
                self.begin_search(SearchKind::Replan);
            }
            Ok(_) => {}
            Err(e) => {
                self.finish(MissionStatus::Failed(e.into()));
            }
        }
    }

    /// Starts booking a search; an update before the initial search finished (e.g. the
    /// scan at the start) stays part of the initial search.
    fn begin_search(&mut self, kind: SearchKind) {
        self.phase = Phase::Search;
        if matches!(self.search, Some((SearchKind::Initial, _))) {
            return;
        }
        self.end_search();
        self.search = Some((kind, self.planner.dstar().expansions()));
    }

    /// Books the expansions of the search that just ended.
    fn end_search(&mut self) {
        let Some((kind, began)) = self.search.take() else {
            return;
        };
        let spent = self.planner.dstar().expansions() - began;
        match kind {
            SearchKind::Initial => self.stats.expansions_initial = spent,
            SearchKind::Replan => {
                self.stats.replans += 1;
                self.stats.expansions_last_replan = spent;
                self.stats.expansions_max_replan = self.stats.expansions_max_replan.max(spent);
            }
            SearchKind::Unchanged => {}
        }
    }

    fn finish(&mut self, status: MissionStatus) -> MissionStatus {
        self.end_search();
        self.phase = Phase::Done(status);
        status
    }

    fn note_capacity(&mut self, c: CapacityExceeded) {
        self.stats.capacity_exceeded.get_or_insert(c);
    }

    fn follow(&self, next: [Waypoint; 2]) -> MissionStatus {
        match self.leg {
            Leg::Outbound => MissionStatus::Ready { next },
            Leg::Returning => MissionStatus::Returning { next },
        }
    }

    fn search_step(&mut self, budget: u32) -> Result<MissionStatus, MissionError> {
        match self.planner.plan(budget)? {
            SearchStatus::BudgetExhausted => Ok(MissionStatus::Planning),
            SearchStatus::Converged => self.converged(),
        }
    }

    fn edge_case_step(&mut self, budget: u32) -> Result<MissionStatus, MissionError> {
        self.stats.edge_case_ticks += 1;
        let step = self.planner.edge_case_step(budget);
        match step {
            Ok(EdgeCaseStatus::PathFound) => self.converged(),
            Ok(EdgeCaseStatus::Continue) => Ok(MissionStatus::Planning),
            // The lattice proved it from the map: confirmed rock shuts every way.
            Ok(EdgeCaseStatus::NoPath) => self.turn_back(),
            Err(e) => Err(e.into()),
        }
    }

    /// The search converged: hand out the path, or handle "no finite path".
    fn converged(&mut self) -> Result<MissionStatus, MissionError> {
        if self.planner.path_cost().is_finite() {
            self.end_search();
            let next = self.next_waypoints()?;
            let expected = self.last_next.map(|[first, second]| {
                if first.node == self.current.node {
                    second.node
                } else {
                    first.node
                }
            });
            if expected.is_some_and(|e| e != next[0].node) {
                self.stats.path_changes += 1;
            }
            self.last_next = Some(next);
            self.phase = Phase::Follow(next);
            return Ok(self.follow(next));
        }
        match (self.leg, self.config.edge_case) {
            (Leg::Outbound, EdgeCaseProcedure::Complete) => {
                self.phase = Phase::EdgeCase;
                Ok(MissionStatus::Planning)
            }
            (Leg::Outbound, EdgeCaseProcedure::Practical) => self.conclude_no_path(),
            (Leg::Returning, _) => Ok(self.finish(MissionStatus::NoPath { at_start: false })),
        }
    }

    /// Turns the mission back toward its start for a failsafe (energy reserve, a full
    /// planner container; `crate::failsafe`), through the same search as "no path". Also
    /// reopens a mission that stopped on an error. Ignored once returning or arrived.
    pub fn return_to_start(&mut self) -> Result<(), MissionError> {
        if self.leg == Leg::Returning || self.phase == Phase::Done(MissionStatus::Arrived) {
            return Ok(());
        }
        self.turn_back().map(|_| ())
    }

    /// No finite path exists on the roadmap. That proves "no path" only on a roadmap that
    /// never refused a node or an edge (`Roadmap::capacity_exceeded`): otherwise the way the
    /// full container kept out may be the one that was missing, so the mission stops on that
    /// container ([`MissionError::Capacity`]) and never reports "no path" for it.
    fn conclude_no_path(&mut self) -> Result<MissionStatus, MissionError> {
        match self.planner.roadmap().capacity_exceeded() {
            Some(c) => {
                self.note_capacity(c);
                Err(MissionError::Capacity(c))
            }
            None => self.turn_back(),
        }
    }

    /// "No path": plan back to the start (a new D* Lite search toward it).
    fn turn_back(&mut self) -> Result<MissionStatus, MissionError> {
        self.leg = Leg::Returning;
        if self.current.node == self.origin.node {
            return Ok(self.finish(MissionStatus::NoPath { at_start: true }));
        }
        self.end_search();
        self.planner
            .set_mission(self.current.voxel, self.origin.voxel)?;
        self.last_next = None;
        self.begin_search(SearchKind::Replan);
        Ok(MissionStatus::Planning)
    }

    /// The two nodes after the current one on the converged path.
    fn next_waypoints(&self) -> Result<[Waypoint; 2], MissionError> {
        let graph = self.planner.graph();
        let dstar = self.planner.dstar();
        let goal = self.leg_goal().node;
        let waypoint = |node: NodeId| -> Result<Waypoint, MissionError> {
            let voxel = self
                .planner
                .roadmap()
                .voxel(node)
                .ok_or(MissionError::UnknownNode(node))?;
            Ok(Waypoint { node, voxel })
        };
        let stalled = MissionError::Path(PathError::Stalled);
        let first = dstar.next_node(&graph, self.current.node).ok_or(stalled)?;
        let second = if first == goal {
            first
        } else {
            dstar.next_node(&graph, first).ok_or(stalled)?
        };
        Ok([waypoint(first)?, waypoint(second)?])
    }
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used)]
mod tests {
    extern crate std;
    use super::*;
    use crate::planning::dstar::{INFINITE_COST, PlanningGraph};
    use crate::planning::graph::{BOARD_ROADMAP_NODES, BoardRoadmap, CostPolicy, VehicleMode};
    use crate::planning::prm::build_roadmap;
    use crate::planning::supercover::Supercover;
    use crate::planning::test_support::{LinearModel, close, dijkstra, map_with, scan_truth};
    use crate::planning::voxel::{Occupancy, VoxelMap};
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg32;
    use std::boxed::Box;
    use std::vec::Vec as StdVec;

    /// A roadmap with a node on every voxel of `map` the mode allows.
    fn full_roadmap(map: &VoxelMap, r: f32, mode: VehicleMode) -> Box<BoardRoadmap> {
        let mut roadmap = Box::new(BoardRoadmap::new(
            map,
            r,
            mode,
            CostPolicy::Modified,
            &LinearModel,
        ));
        for index in 0..map.voxel_count() {
            let v = map.voxel_at_index(index).expect("in map");
            if mode.allows(map.water_level().medium_of(v)) {
                roadmap.insert_node(map, &LinearModel, v).expect("fits");
            }
        }
        roadmap
    }

    fn mission(
        map: VoxelMap,
        roadmap: Box<BoardRoadmap>,
        start: Voxel,
        goal: Voxel,
        config: MissionConfig,
    ) -> Box<Mission<LinearModel>> {
        let planner = Planner::new(map, *roadmap, LinearModel, 1);
        Box::new(Mission::new(planner, start, goal, config).expect("fits"))
    }

    /// What a kinematic run did.
    struct Run {
        status: MissionStatus,
        flown: StdVec<Voxel>,
        ticks: usize,
    }

    /// Flies `mission` through `truth` node to node: scans at every node reached, reports
    /// the first obstacle of an edge that meets one instead of flying it, and calls
    /// `check` after every plan handed out.
    fn fly(
        mission: &mut Mission<LinearModel>,
        truth: &VoxelMap,
        budget: u32,
        mut check: impl FnMut(&Mission<LinearModel>, u64),
    ) -> Run {
        let range = mission.config().sensor_range_m;
        let origin = mission.origin();
        mission.reached(origin.node, &scan_truth(truth, origin.voxel, range));
        let mut flown = std::vec![origin.voxel];
        let mut ticks = 0;
        loop {
            ticks += 1;
            assert!(ticks < 200_000, "mission does not end");
            let before = mission.planner().dstar().expansions();
            let status = mission.tick(budget);
            let spent = mission.planner().dstar().expansions() - before;
            match status {
                MissionStatus::Planning => check(mission, spent),
                MissionStatus::Ready { next } | MissionStatus::Returning { next } => {
                    check(mission, spent);
                    let from = mission.current().voxel;
                    let to = next[0].voxel;
                    match Supercover::new(from, to).find(|c| truth.is_obstacle(c.voxel)) {
                        Some(rock) => mission.obstacle_seen(rock.voxel),
                        None => {
                            flown.push(to);
                            mission.reached(next[0].node, &scan_truth(truth, to, range));
                        }
                    }
                }
                status => {
                    return Run {
                        status,
                        flown,
                        ticks,
                    };
                }
            }
        }
    }

    /// Truth: a wall at `i = wall` over the whole map except the voxels in `gaps`.
    fn walled(dims: [u32; 3], last_air: i32, wall: i32, gaps: &[Voxel]) -> VoxelMap {
        let mut rock = StdVec::new();
        for k in 0..dims[2] as i32 {
            for j in 0..dims[1] as i32 {
                let v = Voxel::new(wall, j, k);
                if !gaps.contains(&v) {
                    rock.push(v);
                }
            }
        }
        map_with(dims, last_air, &rock)
    }

    #[test]
    fn reaches_the_goal_in_open_space() {
        let map = map_with([10, 6, 1], 0, &[]);
        let roadmap = full_roadmap(&map, 2.0, VehicleMode::AirOnly);
        let (start, goal) = (Voxel::new(0, 2, 0), Voxel::new(9, 3, 0));
        let mut m = mission(map.clone(), roadmap, start, goal, MissionConfig::default());
        let run = fly(&mut m, &map, u32::MAX, |_, _| {});
        assert_eq!(run.status, MissionStatus::Arrived);
        assert_eq!(run.flown.first(), Some(&start));
        assert_eq!(run.flown.last(), Some(&goal));
        assert_eq!(m.current().voxel, goal);
        let stats = m.stats();
        assert_eq!(stats.medium_changes, 0);
        assert_eq!(stats.nodes_visited as usize, run.flown.len());
        assert!(stats.expansions_initial > 0);
        assert!(stats.expansions_total >= stats.expansions_initial);
        assert_eq!(stats.nodes_initial, 60);
        // Once arrived the mission keeps saying so.
        assert_eq!(m.tick(10), MissionStatus::Arrived);
    }

    #[test]
    fn replans_around_a_sensed_obstacle() {
        // The prior map is empty; the truth has a wall at i = 6 with one gap at j = 0.
        let dims = [12, 7, 1];
        let truth = walled(dims, 0, 6, &[Voxel::new(6, 0, 0)]);
        let map = map_with(dims, 0, &[]);
        let roadmap = full_roadmap(&map, 1.5, VehicleMode::AirOnly);
        let (start, goal) = (Voxel::new(0, 6, 0), Voxel::new(11, 6, 0));
        let mut m = mission(map, roadmap, start, goal, MissionConfig::default());
        // The initial plan crosses where the wall is.
        let first = loop {
            if let MissionStatus::Ready { next } = m.tick(u32::MAX) {
                break next;
            }
        };
        assert_ne!(first[0].voxel.j, 0);
        let run = fly(&mut m, &truth, u32::MAX, |_, _| {});
        assert_eq!(run.status, MissionStatus::Arrived);
        assert!(run.flown.contains(&Voxel::new(6, 0, 0)), "through the gap");
        assert!(run.flown.iter().all(|&v| !truth.is_obstacle(v)));
        let stats = m.stats();
        assert!(stats.replans > 0 && stats.path_changes > 0, "{stats:?}");
        assert!(stats.expansions_max_replan > 0);
        assert!(stats.nodes_final >= stats.nodes_initial);
    }

    #[test]
    fn no_path_returns_to_the_start() {
        for procedure in [EdgeCaseProcedure::Complete, EdgeCaseProcedure::Practical] {
            let dims = [12, 5, 1];
            let truth = walled(dims, 0, 7, &[]);
            let map = map_with(dims, 0, &[]);
            let roadmap = full_roadmap(&map, 1.5, VehicleMode::AirOnly);
            let (start, goal) = (Voxel::new(1, 2, 0), Voxel::new(11, 2, 0));
            let config = MissionConfig {
                edge_case: procedure,
                ..MissionConfig::default()
            };
            let mut m = mission(map, roadmap, start, goal, config);
            let mut returned = false;
            let run = fly(&mut m, &truth, 50, |m, _| {
                returned |= m.leg() == Leg::Returning;
            });
            assert_eq!(
                run.status,
                MissionStatus::NoPath { at_start: true },
                "{procedure:?}"
            );
            assert!(returned, "{procedure:?}: flew back");
            assert_eq!(run.flown.last(), Some(&start));
            assert!(run.flown.iter().all(|v| v.i < 7));
            let edge_ticks = m.stats().edge_case_ticks;
            match procedure {
                EdgeCaseProcedure::Complete => assert!(edge_ticks > 0),
                EdgeCaseProcedure::Practical => assert_eq!(edge_ticks, 0),
            }
        }
    }

    #[test]
    fn full_roadmap_stops_the_edge_case_with_a_capacity_failure() {
        // Behind a wall at i = 8, every voxel holds a node: the roadmap is full, PRM on the go
        // stays under its limit and adds nothing, and the edge case's chain finds no room and
        // no node to recycle (none has all its edges blocked): "capacity", never "no path".
        let dims = [64, 32, 1];
        let truth = walled(dims, 0, 8, &[]);
        let map = map_with(dims, 0, &[]);
        let mut roadmap = Box::new(BoardRoadmap::new(
            &map,
            1.5,
            VehicleMode::AirOnly,
            CostPolicy::Modified,
            &LinearModel,
        ));
        let mut index = 0;
        while roadmap.node_count() < BOARD_ROADMAP_NODES - 2 {
            let v = map.voxel_at_index(index).expect("in map");
            if v.i > 9 {
                roadmap.insert_node(&map, &LinearModel, v).expect("fits");
            }
            index += 1;
        }
        let (start, goal) = (Voxel::new(1, 16, 0), Voxel::new(60, 16, 0));
        let mut m = mission(map, roadmap, start, goal, MissionConfig::default());
        let run = fly(&mut m, &truth, 1000, |_, _| {});
        assert_eq!(
            run.status,
            MissionStatus::Failed(MissionError::Capacity(CapacityExceeded::Nodes))
        );
        assert_eq!(
            m.stats().capacity_exceeded,
            None,
            "PRM on the go stops at its limit, short of the full roadmap"
        );
        assert_eq!(m.planner().roadmap().node_count(), BOARD_ROADMAP_NODES);
        assert_eq!(m.planner().nodes_recycled(), 0);
    }

    /// "No path" is what the map proves, not what the roadmap ran out of: with the prior
    /// open and the truth walled off, the mission ends "no path" back at the start only
    /// once every voxel of the wall is confirmed rock (the lattice then finds no way).
    #[test]
    fn no_path_is_concluded_only_when_confirmed_rock_shuts_every_way() {
        let dims = [12, 5, 1];
        let truth = walled(dims, 0, 7, &[]);
        let map = map_with(dims, 0, &[]);
        let mut roadmap = Box::new(BoardRoadmap::new(
            &map,
            3.0,
            VehicleMode::AirOnly,
            CostPolicy::Modified,
            &LinearModel,
        ));
        for index in 0..map.voxel_count() {
            let v = map.voxel_at_index(index).expect("in map");
            roadmap.insert_node(&map, &LinearModel, v).expect("fits");
        }
        let (start, goal) = (Voxel::new(1, 2, 0), Voxel::new(11, 2, 0));
        let mut m = mission(map, roadmap, start, goal, MissionConfig::default());
        let run = fly(&mut m, &truth, 50, |_, _| {});
        assert_eq!(run.status, MissionStatus::NoPath { at_start: true });
        for j in 0..5 {
            assert_eq!(
                m.planner().map().state(Voxel::new(7, j, 0)),
                Some(VoxelState::ConfirmedObstacle),
                "wall voxel j = {j} not confirmed"
            );
        }
        let outcome = crate::outcome::Outcome::of_mission(run.status, true);
        assert_eq!(
            outcome,
            Some(crate::outcome::Outcome::NoPath { at_start: true })
        );
    }

    #[test]
    fn each_tick_is_bounded_and_the_result_does_not_depend_on_the_budget() {
        let dims = [14, 9, 1];
        let truth = walled(dims, 0, 7, &[Voxel::new(7, 8, 0)]);
        let map = map_with(dims, 0, &[]);
        let runs: StdVec<(Run, MissionStats)> = [u32::MAX, 3, 1]
            .into_iter()
            .map(|budget| {
                let roadmap = full_roadmap(&map, 2.0, VehicleMode::AirOnly);
                let mut m = mission(
                    map.clone(),
                    roadmap,
                    Voxel::new(0, 0, 0),
                    Voxel::new(13, 0, 0),
                    MissionConfig::default(),
                );
                let run = fly(&mut m, &truth, budget, |_, spent| {
                    assert!(spent <= u64::from(budget) + 1, "{spent} > {budget}");
                });
                (run, m.stats())
            })
            .collect();
        for (run, stats) in &runs {
            assert_eq!(run.status, MissionStatus::Arrived);
            assert_eq!(run.flown, runs[0].0.flown);
            assert_eq!(stats.expansions_total, runs[0].1.expansions_total);
        }
        assert!(
            runs[2].0.ticks > runs[0].0.ticks,
            "small budgets take more ticks"
        );
    }

    /// Truth obstacles, prior obstacles (some of them false) and a hybrid roadmap.
    fn hybrid_world(rock: &[[i32; 3]], false_prior: &[[i32; 3]]) -> (VoxelMap, VoxelMap) {
        let dims = [10, 8, 6];
        let rock: StdVec<Voxel> = rock.iter().map(|&c| Voxel::from_array(c)).collect();
        let truth = map_with(dims, 2, &rock);
        // The prior knows half the rock and imagines some that is not there.
        let mut prior: StdVec<Voxel> = rock.iter().step_by(2).copied().collect();
        prior.extend(false_prior.iter().map(|&c| Voxel::from_array(c)));
        (map_with(dims, 2, &prior), truth)
    }

    /// Flood fill of `truth` by face neighbours (the collision rule's connectivity).
    fn face_connected(truth: &VoxelMap, start: Voxel, goal: Voxel) -> bool {
        let mut seen = std::collections::BTreeSet::from([start]);
        let mut queue = std::collections::VecDeque::from([start]);
        while let Some(v) = queue.pop_front() {
            if v == goal {
                return true;
            }
            for w in v.face_neighbours() {
                if truth.in_bounds(w) && !truth.is_obstacle(w) && seen.insert(w) {
                    queue.push_back(w);
                }
            }
        }
        false
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn every_plan_equals_dijkstra_and_transitions_are_vertical(
            rock in proptest::collection::vec(proptest::array::uniform3(1i32..9), 0..80),
            false_prior in proptest::collection::vec(proptest::array::uniform3(1i32..9), 0..20),
            seed in any::<u64>(),
            budget in prop_oneof![Just(u32::MAX), 5u32..40],
        ) {
            let fit = |c: [i32; 3]| [c[0], c[1] % 8, c[2] % 6];
            let rock: StdVec<[i32; 3]> = rock.into_iter().map(fit).collect();
            let false_prior: StdVec<[i32; 3]> = false_prior.into_iter().map(fit).collect();
            let (map, truth) = hybrid_world(&rock, &false_prior);
            let mut roadmap = Box::new(BoardRoadmap::new(&map, 2.0, VehicleMode::Hybrid, CostPolicy::Modified, &LinearModel));
            let mut rng = Pcg32::seed_from_u64(seed);
            build_roadmap(&mut roadmap, &map, &LinearModel, 150, &mut rng).expect("fits");
            let (start, goal) = (Voxel::new(0, 0, 1), Voxel::new(9, 7, 4));
            prop_assume!(!truth.is_obstacle(start) && !truth.is_obstacle(goal));
            let mut m = mission(map, roadmap, start, goal, MissionConfig::default());
            let mut checked = 0;
            let run = fly(&mut m, &truth, budget, |m, _| {
                let Phase::Follow(_) = m.phase else { return };
                let graph = m.planner().graph();
                let expected = dijkstra(&graph, m.planner().roadmap().node_count(), m.current().node, m.leg_goal().node);
                assert!(close(m.planner().path_cost(), expected), "{} vs {expected}", m.planner().path_cost());
                checked += 1;
            });
            prop_assert!(checked > 0 || run.status != MissionStatus::Arrived);
            let level = truth.water_level();
            let graph = m.planner().graph();
            let roadmap = m.planner().roadmap();
            let mut changes = 0;
            for pair in run.flown.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                let (na, nb) = (roadmap.node_at(a).expect("node"), roadmap.node_at(b).expect("node"));
                let mut cost = INFINITE_COST;
                graph.for_each_successor(na, |v, c| if v == nb { cost = c });
                prop_assert!(cost.is_finite(), "flown along an edge of the roadmap");
                if level.medium_of(a) != level.medium_of(b) {
                    changes += 1;
                    prop_assert!(a.i == b.i && a.j == b.j, "transition {a:?} -> {b:?} not vertical");
                }
            }
            prop_assert_eq!(changes, m.stats().medium_changes);
            // The answer agrees with the flood fill of the truth: "goal reached" only where
            // start and goal connect, "no path" only where they do not.
            let connected = face_connected(&truth, start, goal);
            match run.status {
                MissionStatus::Arrived => prop_assert!(connected, "arrived through rock"),
                MissionStatus::NoPath { .. } => prop_assert!(!connected, "false no path"),
                MissionStatus::Failed(MissionError::Capacity(_)) => {}
                other => prop_assert!(false, "{:?}", other),
            }
        }
    }
}
