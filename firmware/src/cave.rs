//! The cave application: the cave-mission [`Autopilot`] with its range sensors, as the
//! [`Program`] the commander flies (paper Sections III-C and III-D).
//!
//! [`CaveMission`] flies to the goal its mission was built with (a mission start must name
//! that goal, or none), never in a straight line back through the cave (it returns along its
//! roadmap when no path exists), and rides out a hold failsafe by itself. The range sensors
//! `R` are the simulator's truth when called directly, or the link's (`crate::link::ranges`)
//! behind MAVLink. What it has to tell is typed ([`CaveEvent`]); the link reports it.

use crate::autopilot::{Autopilot, RangeSensors};
use crate::commander::{LegProgress, Program};
use crate::flight::{CommandError, FlightMode, FlightStack};
use crate::hal::{ActuatorFrame, SensorFrame};
use crate::mission::Leg;
use crate::outcome::{Outcome, TurnBack};
use crate::planning::graph::{BOARD_ROADMAP_NODES, EdgeCostModel, dead_words, edge_pool_chunks};
use shared::Medium;

/// What the cave mission has to tell (each once, as it happens).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaveEvent {
    /// The mission re-planned; the count so far.
    Replanned(u32),
    /// The mission turned back toward the start, for the cause given if known.
    TurnedBack(Option<TurnBack>),
}

impl core::fmt::Display for CaveEvent {
    /// The event's words (each fits one STATUSTEXT).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CaveEvent::Replanned(n) => write!(f, "re-plan {n}"),
            CaveEvent::TurnedBack(Some(cause)) => write!(f, "{cause}, returning to start"),
            CaveEvent::TurnedBack(None) => f.write_str("returning to start"),
        }
    }
}

/// What has been told of the mission so far.
#[derive(Debug, Clone, Copy, Default)]
struct Told {
    replans: u32,
    returning: bool,
}

/// The cave-mission autopilot and its range sensors (`N`, `E`, `D`: the roadmap's capacity,
/// the board's by default).
#[derive(Debug)]
pub struct CaveMission<
    M,
    R,
    const N: usize = BOARD_ROADMAP_NODES,
    const E: usize = { edge_pool_chunks(BOARD_ROADMAP_NODES) },
    const D: usize = { dead_words(BOARD_ROADMAP_NODES) },
> {
    autopilot: Autopilot<M, N, E, D>,
    ranges: R,
    told: Told,
}

impl<M: EdgeCostModel, R: RangeSensors, const N: usize, const E: usize, const D: usize>
    CaveMission<M, R, N, E, D>
{
    /// The mission around `autopilot` reading `ranges` (not started; a mission start command
    /// starts it).
    pub fn new(autopilot: Autopilot<M, N, E, D>, ranges: R) -> Self {
        Self {
            autopilot,
            ranges,
            told: Told::default(),
        }
    }

    /// The autopilot.
    pub fn autopilot(&self) -> &Autopilot<M, N, E, D> {
        &self.autopilot
    }

    /// The flight stack.
    pub fn flight(&self) -> &FlightStack {
        self.autopilot.flight()
    }

    /// The flight stack, mutable (parameters).
    pub fn flight_mut(&mut self) -> &mut FlightStack {
        self.autopilot.flight_mut()
    }

    /// The range sensors.
    pub fn ranges(&self) -> &R {
        &self.ranges
    }

    /// The range sensors, mutable (their clock, their link's answers).
    pub fn ranges_mut(&mut self) -> &mut R {
        &mut self.ranges
    }

    /// One base tick.
    pub fn step(&mut self, frame: &SensorFrame) -> ActuatorFrame {
        self.autopilot.step(frame, &mut self.ranges)
    }

    /// The next event not told yet (call until `None`).
    pub fn next_event(&mut self) -> Option<CaveEvent> {
        let mission = self.autopilot.mission();
        let replans = mission.stats().replans;
        if replans > self.told.replans {
            self.told.replans = replans;
            return Some(CaveEvent::Replanned(replans));
        }
        if mission.leg() == Leg::Returning && !self.told.returning {
            self.told.returning = true;
            return Some(CaveEvent::TurnedBack(self.autopilot.turned_back()));
        }
        None
    }

    fn goal_position(&self) -> [f32; 3] {
        let mission = self.autopilot.mission();
        mission.position_m(mission.goal())
    }
}

impl<M: EdgeCostModel, R: RangeSensors, const N: usize, const E: usize, const D: usize> Program
    for CaveMission<M, R, N, E, D>
{
    fn arm(&mut self) -> Result<(), CommandError> {
        self.autopilot.flight_mut().arm()
    }

    fn disarm(&mut self) {
        self.autopilot.flight_mut().disarm();
    }

    fn hold(&mut self, target: [f32; 3]) -> Result<(), CommandError> {
        self.autopilot.flight_mut().hold(target)
    }

    /// Starts the mission toward its goal; another goal is refused (the roadmap and the
    /// goal node are built before take-off), as is a goal more than half a voxel off.
    fn begin_leg(&mut self, goal: [f32; 3]) -> Result<(), CommandError> {
        let own = self.goal_position();
        if !own.iter().zip(goal).all(|(a, b)| (a - b).abs() <= 0.5) {
            return Err(CommandError::InvalidTarget);
        }
        self.autopilot.start(&mut self.ranges);
        Ok(())
    }

    /// The cave vehicle returns only along its roadmap (when no path exists), never in a
    /// straight line through the cave.
    fn return_to_start(&mut self, _start: [f32; 3]) -> Result<(), CommandError> {
        Err(CommandError::InvalidTarget)
    }

    fn leg(&self) -> LegProgress {
        match self.autopilot.outcome() {
            None => LegProgress::Flying,
            // The autopilot holds at the goal node once it has arrived.
            Some(Outcome::GoalReached) => {
                if self.autopilot.flight().mode() == FlightMode::Hold {
                    LegProgress::Reached
                } else {
                    LegProgress::Flying
                }
            }
            Some(outcome) => LegProgress::Ended(outcome),
        }
    }

    fn position(&self) -> [f32; 3] {
        Program::position(self.autopilot.flight())
    }

    fn medium(&self) -> Medium {
        self.autopilot.flight().medium()
    }

    /// The mission's goal: the autopilot drops its leg during a hold failsafe and re-plans
    /// from the hold once it clears (a cave has no ground station to restart the mission).
    fn own_goal(&self) -> Option<[f32; 3]> {
        Some(self.goal_position())
    }
}
