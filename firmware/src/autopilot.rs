//! The autopilot: the flight stack flying the mission logic's path (paper Sections III-C
//! and III-D, Fig. 2a's top layer).
//!
//! At the planning rate the mission logic runs a bounded amount of D* Lite work. When it
//! hands out the next two nodes, the pointed range sensor checks the edge about to be flown
//! (an obstacle there is reported and the mission re-plans; the probes are repeated and voted,
//! [`ProbeVote`], because a missed echo reads clear), and the flight stack plans the
//! receding three-node trajectory from its current setpoint state. When the trajectory
//! reaches the first node the range array is read there and the mission re-plans, while the
//! vehicle flies on along the second segment: it never stops at intermediate nodes, except
//! around the vertical air-water transition edges, which it flies from rest to rest. A re-plan
//! replaces the third node.
//!
//! Failsafes (`crate::failsafe`): range sweeps are screened (implausible rays are counted and
//! not mapped); while the flight stack holds for a failsafe the leg is dropped and, once the
//! failsafe clears, the mission resumes from the hold (a cave has no link to resume it); the
//! energy reserve and a full planner container turn the mission back toward the start, the
//! same search as "no path", which is itself reported as a failsafe. The mission's
//! [`Outcome`] names why it turned back (`crate::outcome`).
//!
//! A range reading that is not available yet ([`NotReady`]: a sensor behind a link answers a
//! tick later) is asked for again on the next tick: the arrival, the onward check and the
//! plan wait for it while the vehicle flies on, and a direct sensor changes nothing.

use crate::failsafe::Failsafe;
use crate::flight::FlightStack;
use crate::hal::{ActuatorFrame, RangeScan, SensorFrame};
use crate::mission::{Leg as MissionLeg, Mission, MissionError, MissionStatus, Waypoint};
use crate::outcome::{Outcome, TurnBack};
use crate::planning::graph::{
    BOARD_ROADMAP_NODES, EdgeCostModel, EdgeEnds, EndState, dead_words, edge_pool_chunks,
};
use crate::planning::voxel::{Occupancy, VOXEL_SIZE_M, Voxel};

/// D* Lite queue pops per planning tick (bounded work: the 1 kHz loops never wait).
pub const DEFAULT_PLANNING_BUDGET: u32 = 2_000;

/// A range reading is not available yet: it was asked for and the autopilot asks again on
/// the next tick (a sensor behind a link answers a tick later).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotReady;

/// The range sensors the autopilot reads on demand.
pub trait RangeSensors {
    /// A sweep of the 26-ray array taken as the vehicle passes the centre of voxel `at`, the
    /// node it has reached (paper Section III-C: the readings at node n_i).
    fn sweep(&mut self, at: Voxel) -> Result<RangeScan, NotReady>;
    /// The first obstacle voxel a pointed rangefinder sees along the straight line between
    /// the centres of `from` and `to` (a stretch of the planned path ahead, within sensor
    /// range of the vehicle), if any.
    fn probe(&mut self, from: Voxel, to: Voxel) -> Result<Option<Voxel>, NotReady>;
}

/// Clear probes of a stretch needed before it counts as clear (a missed echo reads clear:
/// with a miss probability `p` per reading, rock goes unseen with about `5 p^4`).
pub const PROBE_CLEARS_TO_PASS: u8 = 4;

/// Echoes from one voxel that block a stretch.
pub const PROBE_ECHOES_TO_BLOCK: u8 = 2;

/// How deep inside a voxel (per axis, from its centre) the estimated position must be for the
/// voxel to count as occupied by the vehicle, m (a quarter voxel: an estimate error or a
/// corner cut never reaches that far into rock without a crash).
pub const VEHICLE_INSIDE_M: f32 = 0.25;

/// Readings of one stretch at most; a vote still open then blocks at the nearest echo.
pub const PROBE_READINGS_MAX: u8 = 8;

/// Distinct echo voxels a vote keeps count of.
const PROBE_ECHO_SLOTS: usize = 3;

/// The vote of repeated pointed-rangefinder probes of one stretch (not in the paper, whose
/// sensors never lie). Rock returns its echo from the same voxel, the first rock on the line,
/// every time; false echoes (dust, bubbles) scatter along the stretch. So the stretch is
/// blocked at a voxel once [`PROBE_ECHOES_TO_BLOCK`] echoes came from it, clear after
/// [`PROBE_CLEARS_TO_PASS`] clear readings, whichever comes first, and blocked at the nearest
/// echo if [`PROBE_READINGS_MAX`] readings settle nothing. A sensor that answers at once is
/// asked again within the tick.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ProbeVote {
    stretch: Option<(Voxel, Voxel)>,
    readings: u8,
    clears: u8,
    echoes: heapless::Vec<(Voxel, u8), PROBE_ECHO_SLOTS>,
}

impl ProbeVote {
    /// The verdict on the stretch `from -> to`: the obstacle voxel if blocked, `None` if
    /// clear, [`NotReady`] while readings are still to come. Asking about another stretch
    /// starts a new vote.
    pub fn probe<R: RangeSensors>(
        &mut self,
        ranges: &mut R,
        from: Voxel,
        to: Voxel,
    ) -> Result<Option<Voxel>, NotReady> {
        if self.stretch != Some((from, to)) {
            *self = ProbeVote {
                stretch: Some((from, to)),
                ..ProbeVote::default()
            };
        }
        while self.readings < PROBE_READINGS_MAX {
            let reading = ranges.probe(from, to)?;
            self.readings += 1;
            let verdict = match reading {
                None => {
                    self.clears += 1;
                    (self.clears >= PROBE_CLEARS_TO_PASS).then_some(None)
                }
                Some(rock) => self.count_echo(from, rock).then_some(Some(rock)),
            };
            if let Some(verdict) = verdict {
                *self = ProbeVote::default();
                return Ok(verdict);
            }
        }
        let nearest = self
            .echoes
            .iter()
            .map(|&(v, _)| v)
            .min_by_key(|v| from.distance_squared(*v));
        *self = ProbeVote::default();
        Ok(nearest)
    }

    /// Counts an echo from `rock` (`from` is the stretch's start); true once that voxel has
    /// blocked the stretch. With more distinct echo voxels than it keeps, the vote keeps the
    /// nearest.
    fn count_echo(&mut self, from: Voxel, rock: Voxel) -> bool {
        if let Some((_, n)) = self.echoes.iter_mut().find(|(v, _)| *v == rock) {
            *n += 1;
            return *n >= PROBE_ECHOES_TO_BLOCK;
        }
        if self.echoes.is_full() {
            let farthest = self
                .echoes
                .iter()
                .enumerate()
                .max_by_key(|(_, (v, _))| from.distance_squared(*v))
                .filter(|(_, (v, _))| from.distance_squared(*v) > from.distance_squared(rock))
                .map(|(i, _)| i);
            let Some(i) = farthest else {
                return false;
            };
            self.echoes.swap_remove(i);
        }
        let _ = self.echoes.push((rock, 1));
        PROBE_ECHOES_TO_BLOCK <= 1
    }
}

/// Whether `p` lies within `half` of `centre` on every axis (false for a NaN).
fn within_box(p: [f32; 3], centre: [f32; 3], half: f32) -> bool {
    p.iter().zip(centre).all(|(a, c)| (a - c).abs() < half)
}

/// The leg being flown: toward `target`, whose arrival time is known.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Leg {
    from: Voxel,
    target: Waypoint,
    following: Waypoint,
    arrival: f64,
    ends: EdgeEnds,
}

/// Running totals of the flown path, priced by the stop-stop table (the graph's prediction)
/// and by the model's energies of the edges as flown, knowing where the vehicle stopped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlownPath {
    /// Sum of the stop-stop energies of the edges flown, J.
    pub graph_cost_j: f64,
    /// Sum of the energies of the edges flown with their end states
    /// ([`EdgeCostModel::flown_edge_energy`]), J.
    pub dynamic_cost_j: f64,
    /// Nodes the vehicle stopped at (the start included).
    pub stops: u32,
    /// Sum of the edge lengths, m.
    pub graph_length_m: f64,
    /// Nodes reached.
    pub nodes: u32,
    /// Times the vehicle flew back to the current node because a re-plan outlasted the
    /// onward stretch.
    pub returns_to_node: u32,
}

/// The flight stack and the mission logic, composed; `N`, `E`, `D` are the roadmap's
/// capacity (`planning::graph::Roadmap`; the board's by default).
#[derive(Debug)]
pub struct Autopilot<
    M,
    const N: usize = BOARD_ROADMAP_NODES,
    const E: usize = { edge_pool_chunks(BOARD_ROADMAP_NODES) },
    const D: usize = { dead_words(BOARD_ROADMAP_NODES) },
> {
    flight: FlightStack,
    mission: Mission<M, N, E, D>,
    model: M,
    budget: u32,
    start_requested: bool,
    started: bool,
    plan_due: bool,
    leg: Option<Leg>,
    /// A node reached whose onward stretch is still to be probed (the reading is pending).
    onward_check: Option<Leg>,
    probes: ProbeVote,
    at_rest: bool,
    flown: FlownPath,
    outcome: Option<Outcome>,
    turned_back: Option<TurnBack>,
}

impl<M: EdgeCostModel, const N: usize, const E: usize, const D: usize> Autopilot<M, N, E, D> {
    /// An autopilot flying `mission` with `flight`; `model` prices the flown edges.
    pub fn new(flight: FlightStack, mission: Mission<M, N, E, D>, model: M) -> Self {
        Autopilot {
            flight,
            mission,
            model,
            budget: DEFAULT_PLANNING_BUDGET,
            start_requested: false,
            started: false,
            plan_due: false,
            leg: None,
            onward_check: None,
            probes: ProbeVote::default(),
            at_rest: true,
            flown: FlownPath {
                stops: 1,
                ..FlownPath::default()
            },
            outcome: None,
            turned_back: None,
        }
    }

    /// The flight stack.
    pub fn flight(&self) -> &FlightStack {
        &self.flight
    }

    /// The flight stack, mutable (arming, parameters).
    pub fn flight_mut(&mut self) -> &mut FlightStack {
        &mut self.flight
    }

    /// The mission logic.
    pub fn mission(&self) -> &Mission<M, N, E, D> {
        &self.mission
    }

    /// How the mission ended, once it has.
    pub fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }

    /// Why the mission turned back toward the start, if it did.
    pub fn turned_back(&self) -> Option<TurnBack> {
        self.turned_back
    }

    /// The failsafe that turned the mission back toward the start, if one did ("no path"
    /// and a full container are failsafes too).
    pub fn turned_back_by(&self) -> Option<Failsafe> {
        self.turned_back.map(|cause| match cause {
            TurnBack::NoPath => Failsafe::PlannerNoPath,
            TurnBack::Capacity(_) => Failsafe::PlannerFull,
            TurnBack::Failsafe(failsafe) => failsafe,
        })
    }

    /// The flown path so far.
    pub fn flown(&self) -> FlownPath {
        self.flown
    }

    /// Starts the mission: the start node's scan, then planning (the vehicle must be armed).
    /// A scan not available yet is asked for again on the following ticks.
    pub fn start<R: RangeSensors>(&mut self, ranges: &mut R) {
        self.start_requested = true;
        self.try_start(ranges);
    }

    fn try_start<R: RangeSensors>(&mut self, ranges: &mut R) {
        if self.started {
            return;
        }
        let origin = self.mission.origin();
        if let Ok(scan) = ranges.sweep(origin.voxel) {
            self.started = true;
            let scan = self.flight.failsafe_mut().screen_scan(&scan);
            self.mission.reached(origin.node, &scan);
        }
    }

    /// One base tick.
    pub fn step<R: RangeSensors>(&mut self, frame: &SensorFrame, ranges: &mut R) -> ActuatorFrame {
        let command = self.flight.step(frame);
        if self.start_requested && command.armed {
            self.try_start(ranges);
        }
        if !self.started || self.outcome.is_some() || !command.armed {
            return command;
        }
        if self.flight.failsafe_holding() {
            // Re-planned from the hold position once the failsafe clears.
            self.leg = None;
            return command;
        }
        if self
            .flight
            .failsafe()
            .active()
            .contains(Failsafe::EnergyReserve)
        {
            self.turn_back(TurnBack::Failsafe(Failsafe::EnergyReserve));
        }
        if let Some(leg) = self.leg
            && self.flight.time() >= leg.arrival
        {
            self.arrive(leg, ranges);
        }
        if let Some(leg) = self.onward_check {
            self.check_onward(leg, ranges);
        }
        // The planning tick is the scheduler's (the last tick of each planning period).
        if self.flight.due().planning {
            self.plan_due = true;
            self.free_where_the_vehicle_is();
        }
        // A plan waiting for a reading runs on the next tick, not the next planning tick;
        // a planning tick that finds a leg in flight is skipped.
        if self.plan_due
            && self.leg.is_none()
            && self.onward_check.is_none()
            && self.outcome.is_none()
        {
            self.plan(ranges);
        }
        if self.leg.is_some() {
            self.plan_due = false;
        }
        command
    }

    /// A voxel the vehicle's estimated centre is deep inside cannot be rock: a confirmed
    /// obstacle there came from false echoes and is freed (so the way back stays open).
    fn free_where_the_vehicle_is(&mut self) {
        let p = self.flight.status().estimate.position;
        let map = self.mission.planner().map();
        let Some(voxel) = map.voxel_at_m([p.x, p.y, p.z]) else {
            return;
        };
        if within_box([p.x, p.y, p.z], map.voxel_centre_m(voxel), VEHICLE_INSIDE_M) {
            self.mission.occupied_by_vehicle(voxel);
        }
    }

    fn arrive<R: RangeSensors>(&mut self, leg: Leg, ranges: &mut R) {
        let to = leg.target.voxel;
        let Ok(scan) = ranges.sweep(to) else {
            return;
        };
        self.leg = None;
        let d = leg.from.displacement_to(to);
        let level = self.mission.planner().map().water_level();
        let energy = if level.medium_of(leg.from) == level.medium_of(to) {
            self.model.stop_stop_energy(d, level.medium_of(to))
        } else {
            self.model.transition_energy(leg.from, to, level)
        };
        self.flown.graph_cost_j += energy.map_or(0.0, f64::from);
        let flown = self.model.flown_edge_energy(leg.from, to, level, leg.ends);
        self.flown.dynamic_cost_j += flown.map_or(0.0, f64::from);
        self.at_rest = leg.ends.exit == EndState::Rest;
        self.flown.graph_length_m += f64::from(leg.from.distance_m(to));
        self.flown.nodes += 1;
        let scan = self.flight.failsafe_mut().screen_scan(&scan);
        self.mission.reached(leg.target.node, &scan);
        self.onward_check = Some(leg);
        self.check_onward(leg, ranges);
    }

    /// The vehicle flies on toward the following node while the mission re-plans, unless
    /// that stretch is blocked: then it stops here and the mission learns of the rock (a
    /// second vote on the same stretch could miss what this one found).
    fn check_onward<R: RangeSensors>(&mut self, leg: Leg, ranges: &mut R) {
        let Ok(rock) = self
            .probes
            .probe(ranges, leg.target.voxel, leg.following.voxel)
        else {
            return;
        };
        self.onward_check = None;
        if let Some(rock) = rock {
            let here = self.mission.position_m(leg.target);
            let _ = self.flight.hold(here);
            self.at_rest = true;
            self.mission.obstacle_seen(rock);
        }
        self.flown.stops += u32::from(self.at_rest);
    }

    /// One step of the mission logic, and what the flight stack does with its answer.
    fn plan<R: RangeSensors>(&mut self, ranges: &mut R) {
        let status = self.mission.tick(self.budget);
        match status {
            MissionStatus::Planning => self.plan_due = false,
            MissionStatus::Ready { next } => self.fly_next(next, ranges),
            MissionStatus::Returning { next } => {
                self.note_no_path();
                self.fly_next(next, ranges);
            }
            MissionStatus::Arrived => self.finish(Outcome::GoalReached),
            MissionStatus::NoPath { at_start } => {
                self.note_no_path();
                let cause = self.turned_back.unwrap_or(TurnBack::NoPath);
                self.finish(Outcome::returned(cause, at_start));
            }
            MissionStatus::Failed(MissionError::Capacity(c))
                if self.mission.leg() == MissionLeg::Outbound =>
            {
                self.turn_back(TurnBack::Capacity(c));
            }
            MissionStatus::Failed(e) => self.fail(e),
        }
    }

    /// Flies the plan's next two nodes from the current node: once the vehicle is back in the
    /// node and at rest before a crossing, and once the probe votes the first edge clear.
    fn fly_next<R: RangeSensors>(&mut self, next: [Waypoint; 2], ranges: &mut R) {
        let here = self.mission.current().voxel;
        if self.return_to_node_if_away() {
            return;
        }
        if self.crosses_surface(here, next[0].voxel) && !self.at_rest {
            // Flying on past this node toward a stretch that changed into a crossing:
            // stop here first (a slow crossing started from a turning state would
            // swing metres off its vertical line); it starts from rest next tick.
            self.stop_at_current_node();
            return;
        }
        match self.probes.probe(ranges, here, next[0].voxel) {
            Err(NotReady) => return,
            Ok(Some(rock)) => {
                self.plan_due = false;
                self.mission.obstacle_seen(rock);
                if !self.at_rest {
                    // Still flying on toward the previous plan's following node, which
                    // may lie behind the rock: stop here until the re-plan.
                    self.stop_at_current_node();
                }
                return;
            }
            Ok(None) => self.plan_due = false,
        }
        self.start_leg(next);
    }

    /// Whether the edge from `a` to `b` crosses the water surface.
    fn crosses_surface(&self, a: Voxel, b: Voxel) -> bool {
        let level = self.mission.planner().map().water_level();
        level.medium_of(a) != level.medium_of(b)
    }

    /// When the setpoint has left the current node, flies back to it and returns true.
    ///
    /// The re-plan outlasted the onward stretch: the vehicle flew on along it (voted clear)
    /// out of the node every planned edge starts from. Back to the node first (again after a
    /// failsafe hold dropped the way back); the plan resumes once the setpoint is in the
    /// node's voxel. A NaN setpoint is "away": the plan waits rather than fly from it.
    fn return_to_node_if_away(&mut self) -> bool {
        let here_m = self.mission.position_m(self.mission.current());
        let setpoint = self.flight.status().setpoint.position;
        let away = !within_box(
            [setpoint.x, setpoint.y, setpoint.z],
            here_m,
            0.5 * VOXEL_SIZE_M,
        );
        if away {
            let heading_back = self
                .flight
                .trajectory()
                .is_some_and(|t| within_box(t.goal().map(|c| c as f32), here_m, 1e-3));
            if !heading_back {
                self.flown.returns_to_node += 1;
                let _ = self.flight.fly_to(here_m);
            }
        }
        away
    }

    /// Holds at the current node and counts the stop.
    fn stop_at_current_node(&mut self) {
        let _ = self
            .flight
            .hold(self.mission.position_m(self.mission.current()));
        self.at_rest = true;
        self.flown.stops += 1;
    }

    /// Starts the leg through `next[0]` toward `next[1]`. Surface transitions are flown from
    /// rest to rest: the vehicle stops above (or below) the transition edge and at its end,
    /// so it crosses straight up or down.
    fn start_leg(&mut self, next: [Waypoint; 2]) {
        let here = self.mission.current().voxel;
        let stop_at_next = self.crosses_surface(here, next[0].voxel)
            || self.crosses_surface(next[0].voxel, next[1].voxel);
        let n1 = self.mission.position_m(next[0]);
        let n2 = if stop_at_next {
            n1
        } else {
            self.mission.position_m(next[1])
        };
        let state = |rest: bool| if rest { EndState::Rest } else { EndState::Pass };
        let ends = EdgeEnds {
            entry: state(self.at_rest),
            exit: state(stop_at_next || next[0].voxel == next[1].voxel),
        };
        match self.flight.follow(n1, n2) {
            Ok(node_time) => {
                self.leg = Some(Leg {
                    from: here,
                    target: next[0],
                    following: next[1],
                    arrival: self.flight.time() + node_time,
                    ends,
                });
            }
            Err(e) => self.finish(Outcome::FlightRefused(e)),
        }
    }

    /// The mission logic stopped on `e`: the outcome names it.
    fn fail(&mut self, e: MissionError) {
        let at_start = self.mission.current().node == self.mission.origin().node;
        self.finish(Outcome::failed(e, at_start));
    }

    /// The mission concluded "no path" by itself: report it as the planner failsafe.
    fn note_no_path(&mut self) {
        if self.turned_back.is_none() {
            self.turned_back = Some(TurnBack::NoPath);
            self.flight
                .failsafe_mut()
                .report(Failsafe::PlannerNoPath, true);
        }
    }

    /// Turns the mission back toward the start for `cause` (once), reported as its failsafe;
    /// a mission that cannot plan the way back stops on the error and holds.
    fn turn_back(&mut self, cause: TurnBack) {
        if self.mission.leg() == MissionLeg::Returning {
            return;
        }
        self.turned_back = Some(cause);
        if let Some(failsafe) = self.turned_back_by() {
            self.flight.failsafe_mut().report(failsafe, true);
        }
        if let Err(e) = self.mission.return_to_start() {
            self.fail(e);
        }
    }

    fn finish(&mut self, outcome: Outcome) {
        self.outcome = Some(outcome);
        let here = self.mission.position_m(self.mission.current());
        // Hold where the mission ended; a refused hold leaves the current hold in place.
        let _ = self.flight.hold(here);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rangefinder that answers probes from a script, optionally a call later each time
    /// (as one behind a link does).
    struct Scripted {
        answers: [Option<Voxel>; 8],
        next: usize,
        behind_link: bool,
        pending: bool,
    }

    impl Scripted {
        fn new(answers: &[Option<Voxel>], behind_link: bool) -> Self {
            let mut script = [None; 8];
            script[..answers.len()].copy_from_slice(answers);
            Scripted {
                answers: script,
                next: 0,
                behind_link,
                pending: false,
            }
        }
    }

    impl RangeSensors for Scripted {
        fn sweep(&mut self, _: Voxel) -> Result<RangeScan, NotReady> {
            Err(NotReady)
        }

        fn probe(&mut self, _: Voxel, _: Voxel) -> Result<Option<Voxel>, NotReady> {
            if self.behind_link && !self.pending {
                self.pending = true;
                return Err(NotReady);
            }
            self.pending = false;
            let answer = self.answers[self.next];
            self.next += 1;
            Ok(answer)
        }
    }

    const FROM: Voxel = Voxel::new(0, 0, 0);
    const TO: Voxel = Voxel::new(4, 0, 0);
    const NEAR: Option<Voxel> = Some(Voxel::new(2, 0, 0));
    const FAR: Option<Voxel> = Some(Voxel::new(3, 0, 0));

    #[test]
    fn a_direct_sensor_is_voted_within_one_call() {
        let mut vote = ProbeVote::default();
        let mut clear = Scripted::new(&[None; 4], false);
        assert_eq!(vote.probe(&mut clear, FROM, TO), Ok(None));
        assert_eq!(clear.next, 4);
        // False echoes scatter: two from different voxels cost two more probes.
        let mut scattered = Scripted::new(&[None, FAR, None, NEAR, None, None], false);
        assert_eq!(vote.probe(&mut scattered, FROM, TO), Ok(None));
        assert_eq!(scattered.next, 6);
        // Rock answers from the same voxel: two echoes from it block.
        let mut rock = Scripted::new(&[NEAR, None, NEAR], false);
        assert_eq!(vote.probe(&mut rock, FROM, TO), Ok(NEAR));
        assert_eq!(rock.next, 3);
    }

    #[test]
    fn a_vote_that_settles_nothing_blocks_at_the_nearest_echo() {
        let mut vote = ProbeVote::default();
        let third = Some(Voxel::new(1, 0, 0));
        let fourth = Some(Voxel::new(4, 0, 0));
        let mut noisy = Scripted::new(
            &[
                FAR,
                None,
                NEAR,
                None,
                fourth,
                None,
                third,
                Some(Voxel::new(5, 0, 0)),
            ],
            false,
        );
        assert_eq!(vote.probe(&mut noisy, FROM, TO), Ok(third));
        assert_eq!(noisy.next, usize::from(PROBE_READINGS_MAX));
    }

    #[test]
    fn a_sensor_behind_a_link_is_voted_over_several_ticks() {
        let mut vote = ProbeVote::default();
        let mut link = Scripted::new(&[NEAR, None, FAR, NEAR], true);
        let mut ticks = 1;
        while vote.probe(&mut link, FROM, TO) == Err(NotReady) {
            ticks += 1;
            assert!(ticks < 20);
        }
        assert_eq!(link.next, 4);
        assert_eq!(ticks, 5, "one reading per tick after the first request");
    }

    #[test]
    fn another_stretch_starts_a_new_vote() {
        let mut vote = ProbeVote::default();
        let mut link = Scripted::new(&[FAR, None, None, None, None, None, None], true);
        assert_eq!(vote.probe(&mut link, FROM, TO), Err(NotReady));
        assert_eq!(vote.probe(&mut link, FROM, TO), Err(NotReady)); // FAR counted
        // The echo of the first stretch does not count against the second.
        let other = Voxel::new(0, 4, 0);
        let mut verdict = vote.probe(&mut link, FROM, other);
        while verdict == Err(NotReady) {
            verdict = vote.probe(&mut link, FROM, other);
        }
        assert_eq!(verdict, Ok(None));
        assert_eq!(link.next, 1 + PROBE_CLEARS_TO_PASS as usize);
    }
}
