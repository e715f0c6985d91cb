//! Why a mission ended: one enum whose `Display` words every caller prints (the mission JSON,
//! the campaign database and report, `tools plan`, the soak, STATUSTEXT), so the words exist
//! once (issue 11, "Outcome reasons").
//!
//! The words are fixed and short enough for one STATUSTEXT (50 bytes). [`Outcome::from_words`]
//! reads them back (the campaign database stores them) by comparing against every outcome's
//! words, so there is no second spelling to keep in step. "no path" is concluded only when the
//! map proves it: the edge case added every sensed free voxel and the roadmap never refused a
//! node or an edge (`crate::mission`); a mission that ends because a container filled reports
//! `capacity` with the container's name.
//!
//! Most outcomes are the flight software's own ([`Outcome::of_mission`],
//! `crate::autopilot::Autopilot::outcome`); a few are judged by the vehicle's world (a
//! simulator or a test bench: [`Outcome::Collision`], [`Outcome::BatteryExhausted`], ...) and
//! live here so that their words, too, exist once.

use core::fmt;

use crate::failsafe::Failsafe;
use crate::flight::CommandError;
use crate::mission::{MissionError, MissionStatus};
use crate::planning::dstar::{DStarError, PathError};
use crate::planning::graph::{CapacityExceeded, InsertError};
use crate::planning::planner::PlannerError;

/// A planner container that ran out of room: the roadmap's own report, named by
/// [`CapacityExceeded::name`].
pub type Container = CapacityExceeded;

/// A planner operation that failed for a reason other than a full container: a defect,
/// reported rather than a panic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerFault {
    /// A voxel to insert lies outside the map.
    OutsideMap,
    /// D* Lite was asked to search before it was initialised.
    SearchNotInitialised,
    /// A node id is not below D* Lite's node capacity.
    NodeBeyondCapacity,
    /// The converged search has no finite path to follow.
    PathNotFinite,
    /// The path is longer than its buffer.
    PathTooLong,
    /// A node on the way has no successor with a finite cost.
    PathStalled,
    /// The vehicle reported a node the roadmap does not have.
    UnknownNode,
    /// The edge case's chain is in the roadmap and still no finite path (an unpriced edge).
    EdgeCaseStalled,
}

impl fmt::Display for PlannerFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl PlannerFault {
    /// Every fault.
    pub const ALL: [PlannerFault; 8] = [
        PlannerFault::OutsideMap,
        PlannerFault::SearchNotInitialised,
        PlannerFault::NodeBeyondCapacity,
        PlannerFault::PathNotFinite,
        PlannerFault::PathTooLong,
        PlannerFault::PathStalled,
        PlannerFault::UnknownNode,
        PlannerFault::EdgeCaseStalled,
    ];

    /// The fault's name.
    pub fn name(self) -> &'static str {
        match self {
            PlannerFault::OutsideMap => "voxel outside the map",
            PlannerFault::SearchNotInitialised => "search not initialised",
            PlannerFault::NodeBeyondCapacity => "node id beyond capacity",
            PlannerFault::PathNotFinite => "path not finite",
            PlannerFault::PathTooLong => "path too long",
            PlannerFault::PathStalled => "path stalled",
            PlannerFault::UnknownNode => "unknown node",
            PlannerFault::EdgeCaseStalled => "edge case stalled",
        }
    }
}

/// Why a mission turned back toward its start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TurnBack {
    /// The map proves that no path to the goal exists.
    NoPath,
    /// A planner container filled up (the [`Failsafe::PlannerFull`] failsafe).
    Capacity(Container),
    /// Another failsafe whose reaction is to return (the energy reserve, a lost ground link).
    Failsafe(Failsafe),
}

impl fmt::Display for TurnBack {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TurnBack::NoPath => f.write_str("no path"),
            TurnBack::Capacity(container) => write!(f, "capacity: {}", container.name()),
            TurnBack::Failsafe(failsafe) => f.write_str(failsafe.name()),
        }
    }
}

/// How a mission ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The vehicle is at the goal.
    GoalReached,
    /// No path to the goal exists (the map proves it); `at_start` tells whether the vehicle
    /// made it back to the start (false: stranded on the way).
    NoPath {
        /// Back at the start.
        at_start: bool,
    },
    /// A planner container filled up; `at_start` as for [`Outcome::NoPath`].
    Capacity {
        /// The full container.
        container: Container,
        /// Back at the start.
        at_start: bool,
    },
    /// A failsafe turned the mission back toward the start (the energy reserve, ...);
    /// `at_start` as for [`Outcome::NoPath`].
    Failsafe {
        /// The failsafe.
        failsafe: Failsafe,
        /// Back at the start.
        at_start: bool,
    },
    /// The planner failed for another reason (a defect, reported).
    Planner(PlannerFault),
    /// The flight stack refused a leg.
    FlightRefused(CommandError),
    /// The vehicle hit the cave wall (judged by the vehicle's world).
    Collision,
    /// The battery is empty (judged by the vehicle's world).
    BatteryExhausted,
    /// The mission outlasted its time limit (judged by the vehicle's world).
    TimeLimit,
    /// The kinematic run outlasted its planning-tick limit (`tools plan`).
    TickLimit,
    /// The simulated state became non-finite (judged by the vehicle's world).
    NonFiniteState,
    /// The link to the flight software failed (judged by the simulator).
    LinkFailed,
    /// The vehicle left its mission without an outcome (e.g. a mission it could not go on
    /// with), as seen from outside.
    Stopped,
}

/// Compares formatted text against a string piece by piece (no buffer).
struct Matches<'a> {
    rest: &'a str,
    equal: bool,
}

impl fmt::Write for Matches<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        match self.rest.strip_prefix(s) {
            Some(rest) if self.equal => self.rest = rest,
            _ => self.equal = false,
        }
        Ok(())
    }
}

impl Outcome {
    /// The outcome of a mission that turned back for `cause` and ended `at_start` or not.
    pub fn returned(cause: TurnBack, at_start: bool) -> Outcome {
        match cause {
            TurnBack::NoPath | TurnBack::Failsafe(Failsafe::PlannerNoPath) => {
                Outcome::NoPath { at_start }
            }
            TurnBack::Capacity(container) => Outcome::Capacity {
                container,
                at_start,
            },
            TurnBack::Failsafe(failsafe) => Outcome::Failsafe { failsafe, at_start },
        }
    }

    /// The outcome of a mission stopped by `error`, `at_start` or not.
    pub fn failed(error: MissionError, at_start: bool) -> Outcome {
        let fault = match error {
            MissionError::Capacity(c)
            | MissionError::Planner(
                PlannerError::Insert(InsertError::Capacity(c)) | PlannerError::Capacity(c),
            ) => {
                return Outcome::returned(TurnBack::Capacity(c), at_start);
            }
            MissionError::Planner(PlannerError::EdgeCaseStalled) => PlannerFault::EdgeCaseStalled,
            MissionError::Planner(PlannerError::Insert(InsertError::OutsideMap)) => {
                PlannerFault::OutsideMap
            }
            MissionError::Planner(PlannerError::DStar(DStarError::NotInitialised)) => {
                PlannerFault::SearchNotInitialised
            }
            MissionError::Planner(PlannerError::DStar(DStarError::NodeOutOfCapacity {
                ..
            })) => PlannerFault::NodeBeyondCapacity,
            MissionError::Path(PathError::NoPath) => PlannerFault::PathNotFinite,
            MissionError::Path(PathError::TooLong) => PlannerFault::PathTooLong,
            MissionError::Path(PathError::Stalled) => PlannerFault::PathStalled,
            MissionError::UnknownNode(_) => PlannerFault::UnknownNode,
        };
        Outcome::Planner(fault)
    }

    /// The outcome of a mission logic that reported `status` (`None` while it is under way);
    /// `at_start` tells whether the vehicle is at the start (for a stop on an error).
    pub fn of_mission(status: MissionStatus, at_start: bool) -> Option<Outcome> {
        match status {
            MissionStatus::Arrived => Some(Outcome::GoalReached),
            MissionStatus::NoPath { at_start } => Some(Outcome::NoPath { at_start }),
            MissionStatus::Failed(e) => Some(Outcome::failed(e, at_start)),
            MissionStatus::Planning
            | MissionStatus::Ready { .. }
            | MissionStatus::Returning { .. } => None,
        }
    }

    /// Whether the mission reached its goal.
    pub fn solved(self) -> bool {
        self == Outcome::GoalReached
    }

    /// Whether the mission concluded that no path exists.
    pub fn is_no_path(self) -> bool {
        matches!(self, Outcome::NoPath { .. })
    }

    /// Whether the mission logic ended the mission by its own decision: the goal, "no path",
    /// a full planner container or the energy reserve (never the wall, a time limit, a stop
    /// or another failsafe).
    pub fn is_planned_end(self) -> bool {
        matches!(
            self,
            Outcome::GoalReached
                | Outcome::NoPath { .. }
                | Outcome::Capacity { .. }
                | Outcome::Failsafe {
                    failsafe: Failsafe::EnergyReserve,
                    ..
                }
        )
    }

    /// Every outcome, in the order reports list them.
    pub fn all() -> impl Iterator<Item = Outcome> {
        let ends = [true, false];
        let returned =
            move |cause: TurnBack| ends.map(move |at_start| Outcome::returned(cause, at_start));
        let causes = [TurnBack::NoPath]
            .into_iter()
            .chain(Container::ALL.map(TurnBack::Capacity))
            .chain(
                Failsafe::ALL
                    .into_iter()
                    .filter(|f| !matches!(f, Failsafe::PlannerNoPath | Failsafe::PlannerFull))
                    .map(TurnBack::Failsafe),
            );
        [Outcome::GoalReached]
            .into_iter()
            .chain(causes.flat_map(returned))
            .chain([Outcome::Collision, Outcome::BatteryExhausted])
            .chain([
                Outcome::TimeLimit,
                Outcome::TickLimit,
                Outcome::NonFiniteState,
            ])
            .chain(PlannerFault::ALL.map(Outcome::Planner))
            .chain(CommandError::ALL.map(Outcome::FlightRefused))
            .chain([Outcome::LinkFailed, Outcome::Stopped])
    }

    /// The outcome whose words are `words`, if any.
    pub fn from_words(words: &str) -> Option<Outcome> {
        Outcome::all().find(|outcome| {
            let mut m = Matches {
                rest: words,
                equal: true,
            };
            fmt::write(&mut m, format_args!("{outcome}")).is_ok() && m.equal && m.rest.is_empty()
        })
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let returned = |f: &mut fmt::Formatter<'_>, cause: TurnBack, at_start: bool| {
            let end = if at_start {
                "returned to start"
            } else {
                "stranded"
            };
            write!(f, "{cause} ({end})")
        };
        let words = match *self {
            Outcome::NoPath { at_start } => return returned(f, TurnBack::NoPath, at_start),
            Outcome::Capacity {
                container,
                at_start,
            } => return returned(f, TurnBack::Capacity(container), at_start),
            Outcome::Failsafe { failsafe, at_start } => {
                return returned(f, TurnBack::Failsafe(failsafe), at_start);
            }
            Outcome::Planner(fault) => return write!(f, "planner error: {}", fault.name()),
            Outcome::FlightRefused(e) => return write!(f, "flight refused a leg: {}", e.name()),
            Outcome::GoalReached => "goal reached",
            Outcome::Collision => "collision",
            Outcome::BatteryExhausted => "battery exhausted",
            Outcome::TimeLimit => "time limit",
            Outcome::TickLimit => "tick limit",
            Outcome::NonFiniteState => "non-finite state",
            Outcome::LinkFailed => "link failed",
            Outcome::Stopped => "mission stopped",
        };
        f.write_str(words)
    }
}

#[cfg(test)]
#[allow(clippy::expect_used, clippy::unwrap_used)]
mod tests {
    extern crate std;
    use super::*;
    use std::string::{String, ToString};
    use std::vec::Vec;

    #[test]
    fn the_words() {
        let words = |o: Outcome| o.to_string();
        assert_eq!(words(Outcome::GoalReached), "goal reached");
        assert_eq!(
            words(Outcome::NoPath { at_start: true }),
            "no path (returned to start)"
        );
        assert_eq!(
            words(Outcome::NoPath { at_start: false }),
            "no path (stranded)"
        );
        let full = Outcome::Capacity {
            container: Container::Nodes,
            at_start: true,
        };
        assert_eq!(words(full), "capacity: roadmap nodes (returned to start)");
        let reserve = Outcome::Failsafe {
            failsafe: Failsafe::EnergyReserve,
            at_start: false,
        };
        assert_eq!(words(reserve), "energy reserve (stranded)");
        assert_eq!(words(Outcome::Collision), "collision");
        assert_eq!(
            words(Outcome::FlightRefused(CommandError::NotArmed)),
            "flight refused a leg: not armed"
        );
        assert_eq!(
            words(Outcome::Planner(PlannerFault::UnknownNode)),
            "planner error: unknown node"
        );
        assert_eq!(
            TurnBack::Capacity(Container::Edges).to_string(),
            "capacity: roadmap edges"
        );
    }

    #[test]
    fn every_outcome_has_its_own_words_that_read_back_and_fit_a_statustext() {
        let all: Vec<Outcome> = Outcome::all().collect();
        let words: Vec<String> = all.iter().map(ToString::to_string).collect();
        for (outcome, text) in all.iter().zip(&words) {
            assert_eq!(Outcome::from_words(text), Some(*outcome), "{text}");
            assert!(
                text.len() <= crate::link::telemetry::STATUS_TEXT_LEN,
                "{text} is longer than a STATUSTEXT"
            );
            assert_eq!(words.iter().filter(|w| *w == text).count(), 1, "{text}");
        }
        for wrong in [
            "",
            "no path",
            "goal reached ",
            "goal",
            "capacity: roadmap nodes",
        ] {
            assert_eq!(Outcome::from_words(wrong), None, "{wrong:?}");
        }
        // Failsafes that have their own outcome are never named as a failsafe.
        assert!(!all.iter().any(|o| matches!(
            o,
            Outcome::Failsafe {
                failsafe: Failsafe::PlannerNoPath | Failsafe::PlannerFull,
                ..
            }
        )));
    }

    #[test]
    fn planned_ends_are_the_mission_logics_own_decisions() {
        let planned: Vec<Outcome> = Outcome::all().filter(|o| o.is_planned_end()).collect();
        assert!(planned.contains(&Outcome::GoalReached));
        assert!(planned.contains(&Outcome::NoPath { at_start: false }));
        assert!(planned.contains(&Outcome::Capacity {
            container: Container::Edges,
            at_start: true
        }));
        for o in [Outcome::Collision, Outcome::TimeLimit, Outcome::Stopped] {
            assert!(!o.is_planned_end(), "{o}");
        }
        assert!(
            planned
                .iter()
                .all(|o| !matches!(o, Outcome::Failsafe { failsafe, .. } if *failsafe != Failsafe::EnergyReserve))
        );
    }

    #[test]
    fn mission_end_states_map_to_outcomes() {
        let full = MissionError::Capacity(CapacityExceeded::Edges);
        assert_eq!(
            Outcome::of_mission(MissionStatus::Failed(full), false),
            Some(Outcome::Capacity {
                container: Container::Edges,
                at_start: false
            })
        );
        assert_eq!(
            Outcome::of_mission(MissionStatus::NoPath { at_start: true }, false),
            Some(Outcome::NoPath { at_start: true })
        );
        assert_eq!(
            Outcome::of_mission(MissionStatus::Arrived, false),
            Some(Outcome::GoalReached)
        );
        assert_eq!(Outcome::of_mission(MissionStatus::Planning, true), None);
        assert_eq!(
            Outcome::failed(MissionError::UnknownNode(7), true),
            Outcome::Planner(PlannerFault::UnknownNode)
        );
        assert_eq!(
            Outcome::returned(TurnBack::Failsafe(Failsafe::PlannerNoPath), true),
            Outcome::NoPath { at_start: true }
        );
        assert!(Outcome::GoalReached.solved());
        assert!(!Outcome::NoPath { at_start: true }.solved());
    }
}
