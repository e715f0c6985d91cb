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
use crate::planning::graph::{CapacityExceeded, EdgeCostModel, InsertError};
use crate::planning::planner::{EdgeCaseStatus, Planner, PlannerError};
use crate::planning::rays::DEFAULT_MAX_RANGE_M;
use crate::planning::voxel::{Occupancy, Voxel, VoxelState};

/// Nodes the complete edge-case procedure adds per planning tick.
pub const EDGE_CASE_NODES_PER_TICK: usize = 8;

/// What the mission does when no finite path to the goal exists (paper Section III-C).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeCaseProcedure {
    /// Add confirmed-free voxels as nodes until a finite path exists or every one is a
    /// node (resolution complete), then conclude "no path" and return to the start.
    Complete,
    /// Conclude "no path" at once and return to the start (the paper's practical choice).
    Practical,
}

/// Settings of a mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionConfig {
    /// Maximum range of the range sensor's rays, m.
    pub sensor_range_m: f32,
    /// The edge-case procedure.
    pub edge_case: EdgeCaseProcedure,
    /// Nodes the complete edge-case procedure adds per tick.
    pub edge_case_nodes_per_tick: usize,
}

impl Default for MissionConfig {
    fn default() -> Self {
        Self {
            sensor_range_m: DEFAULT_MAX_RANGE_M,
            edge_case: EdgeCaseProcedure::Complete,
            edge_case_nodes_per_tick: EDGE_CASE_NODES_PER_TICK,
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

impl From<PlannerError> for MissionError {
    fn from(e: PlannerError) -> Self {
        match e {
            PlannerError::Insert(InsertError::Capacity(c)) => MissionError::Capacity(c),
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
    /// No path to the goal exists; `at_start` tells whether the vehicle made it back.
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

/// One mission from a start to a goal over a [`Planner`].
#[derive(Debug, Clone)]
pub struct Mission<M> {
    planner: Planner<M>,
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

impl<M: EdgeCostModel> Mission<M> {
    /// A mission from `start` to `goal` (made nodes when missing) over `planner`'s map and
    /// roadmap. The first ticks run the initial search.
    pub fn new(
        mut planner: Planner<M>,
        start: Voxel,
        goal: Voxel,
        config: MissionConfig,
    ) -> Result<Self, MissionError> {
        let (s, g) = planner.set_mission(start, goal)?;
        let expansions = planner.dstar().expansions();
        let stats = MissionStats {
            nodes_initial: planner.roadmap().node_count(),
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
    pub fn planner(&self) -> &Planner<M> {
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
            nodes_final: self.planner.roadmap().node_count(),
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
    /// no search progress) and, in the complete edge-case procedure, adds at most
    /// [`MissionConfig::edge_case_nodes_per_tick`] nodes. Repeats the last answer while
    /// nothing changed.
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
        let (update, _) = self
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
        let changed = update.edges_repriced > 0
            || update.nodes_added > 0
            || update.replanned_from_scratch;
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

    fn begin_search(&mut self, kind: SearchKind) {
        self.end_search();
        self.search = Some((kind, self.planner.dstar().expansions()));
        self.phase = Phase::Search;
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
        // edge_case_step searches twice with this budget each.
        let step = self
            .planner
            .edge_case_step(self.config.edge_case_nodes_per_tick, budget.div_ceil(2));
        match step {
            Ok(EdgeCaseStatus::PathFound) => self.converged(),
            Ok(EdgeCaseStatus::Continue) => Ok(MissionStatus::Planning),
            Ok(EdgeCaseStatus::NoPath) => self.turn_back(),
            // The node is in the graph with the edges that fitted; go on with the next voxel.
            Err(PlannerError::Insert(InsertError::Capacity(c @ CapacityExceeded::Degree { .. }))) => {
                self.note_capacity(c);
                Ok(MissionStatus::Planning)
            }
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
            (Leg::Outbound, EdgeCaseProcedure::Practical) => self.turn_back(),
            (Leg::Returning, _) => Ok(self.finish(MissionStatus::NoPath { at_start: false })),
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
