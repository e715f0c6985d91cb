//! The commander alone: every command in every state (the transition table), the mission
//! follower and the failsafe reactions, against a scripted program.

extern crate std;

use super::*;
use crate::failsafe::Failsafe;
use std::vec::Vec;

/// A program that answers like the flight stack: legs need the vehicle armed.
#[derive(Debug)]
struct Scripted {
    armable: bool,
    armed: bool,
    leg: LegProgress,
    own: Option<[f32; 3]>,
    refuse_return: bool,
    medium: Medium,
    legs: Vec<[f32; 3]>,
}

impl Scripted {
    fn goals() -> Self {
        Scripted {
            armable: true,
            armed: false,
            leg: LegProgress::Flying,
            own: None,
            refuse_return: false,
            medium: Medium::Air,
            legs: Vec::new(),
        }
    }

    /// A program with a mission of its own that only flies along its roadmap.
    fn cave() -> Self {
        Scripted {
            own: Some([9.0, 0.0, 0.0]),
            refuse_return: true,
            ..Self::goals()
        }
    }
}

impl Program for Scripted {
    fn arm(&mut self) -> Result<(), CommandError> {
        if !self.armable {
            return Err(CommandError::EstimatorNotReady);
        }
        self.armed = true;
        Ok(())
    }

    fn disarm(&mut self) {
        self.armed = false;
    }

    fn hold(&mut self, target: [f32; 3]) -> Result<(), CommandError> {
        if !target.iter().all(|c| c.is_finite()) {
            return Err(CommandError::InvalidTarget);
        }
        if !self.armed {
            return Err(CommandError::NotArmed);
        }
        Ok(())
    }

    fn begin_leg(&mut self, goal: [f32; 3]) -> Result<(), CommandError> {
        if !self.armed && self.own.is_none() {
            return Err(CommandError::NotArmed);
        }
        self.legs.push(goal);
        Ok(())
    }

    fn return_to_start(&mut self, start: [f32; 3]) -> Result<(), CommandError> {
        if self.refuse_return {
            return Err(CommandError::InvalidTarget);
        }
        self.begin_leg(start)
    }

    fn leg(&self) -> LegProgress {
        self.leg
    }

    fn position(&self) -> [f32; 3] {
        [1.0, 2.0, 3.0]
    }

    fn medium(&self) -> Medium {
        self.medium
    }

    fn own_goal(&self) -> Option<[f32; 3]> {
        self.own
    }
}

const NONE: &[[f32; 3]] = &[];
const GOALS: [[f32; 3]; 2] = [[4.0, 0.0, 0.0], [5.0, 0.0, 0.0]];

const LIST: Progress = Progress {
    first: 0,
    current: 0,
    last: 1,
};
const ONE: Progress = Progress {
    first: 0,
    current: 0,
    last: 0,
};

/// A commander in `state` (armed at the origin unless on the stand).
fn commander_in(state: State) -> Commander {
    Commander {
        state,
        start_position: state.armed().then_some([0.0; 3]),
        completed: false,
        current_item: 0,
    }
}

/// What a command does: refused with a reason, or accepted with the state after it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Then {
    Refused(Refusal),
    Now(State),
    /// Accepted; the state stays as it was.
    Same,
}

use Then::{Now, Refused, Same};

fn check(state: State, mut program: Scripted, expected: [Then; 11]) {
    for (command, then) in Command::EVERY_KIND.into_iter().zip(expected) {
        let mut commander = commander_in(state);
        program.armed = state.armed();
        let (result, _events) = commander.command(command, &mut program, &GOALS[..]);
        let got = match result {
            Err(refusal) => {
                assert_eq!(
                    commander.state(),
                    state,
                    "{command:?} in {state:?}: refused"
                );
                Refused(refusal)
            }
            Ok(()) if commander.state() == state && then == Same => Same,
            Ok(()) => Now(commander.state()),
        };
        assert_eq!(got, then, "{command:?} in {state:?}");
    }
}

/// The columns: arm, disarm, forced disarm, start, start resent, return, hold, fly to, the
/// Hold mode, the Mission mode, current item 0.
#[test]
fn every_command_on_the_stand() {
    let flight = |e| Refused(Refusal::Flight(e));
    let not_armed = flight(CommandError::NotArmed);
    check(
        State::OnStand,
        Scripted::goals(),
        [
            Now(State::Armed),
            Now(State::OnStand),
            Now(State::OnStand),
            not_armed,
            not_armed,
            Refused(Refusal::NotArmed),
            not_armed,
            not_armed,
            Refused(Refusal::NotArmed),
            Refused(Refusal::NotArmed),
            Same,
        ],
    );
    let mut estimator_off = Scripted::goals();
    estimator_off.armable = false;
    let (result, events) =
        Commander::new().command(Command::Arm { force: true }, &mut estimator_off, &GOALS[..]);
    assert_eq!(
        result,
        Err(Refusal::Flight(CommandError::EstimatorNotReady))
    );
    assert!(events.is_empty());
}

/// Every armed state answers the same way, but for a resent start of the list it flies.
#[test]
fn every_command_in_every_armed_state() {
    let in_air = Refused(Refusal::InFlight(Medium::Air));
    let states = [
        State::Armed,
        State::FlyingGoals(LIST),
        State::Holding(HoldCause::Failsafe),
        State::Holding(HoldCause::Commanded),
        State::Returning,
        State::Arrived,
        State::Failed(Outcome::NoPath { at_start: true }),
    ];
    for state in states {
        let flying = state == State::FlyingGoals(LIST);
        let resent = if flying {
            Same
        } else {
            Now(State::FlyingGoals(LIST))
        };
        let hold_mode = if flying || state == State::Returning {
            Now(State::Holding(HoldCause::Commanded))
        } else {
            Same
        };
        check(
            state,
            Scripted::goals(),
            [
                Same,
                in_air,
                Now(State::OnStand),
                Now(State::FlyingGoals(LIST)),
                resent,
                Now(State::Returning),
                Now(State::Holding(HoldCause::Commanded)),
                Now(State::FlyingGoals(ONE)),
                hold_mode,
                resent,
                Same,
            ],
        );
    }
}

/// A program with its own mission flies it when no list is uploaded and refuses a straight
/// return to start.
#[test]
fn every_command_flying_the_cave_mission() {
    let cave = State::FlyingCave(ONE);
    let refused_return = Refused(Refusal::Flight(CommandError::InvalidTarget));
    let mut program = Scripted::cave();
    let (result, _) = commander_in(State::Armed).command(
        Command::StartMission {
            first_item: 0,
            last_item: 0,
            resent: false,
        },
        &mut program,
        NONE,
    );
    assert_eq!(result, Ok(()));
    assert_eq!(program.legs, [[9.0, 0.0, 0.0]], "its own goal");
    check(
        cave,
        Scripted::cave(),
        [
            Same,
            Refused(Refusal::InFlight(Medium::Air)),
            Now(State::OnStand),
            Now(State::FlyingCave(LIST)),
            Now(State::FlyingCave(LIST)),
            refused_return,
            Now(State::Holding(HoldCause::Commanded)),
            Now(State::FlyingGoals(ONE)),
            Now(State::Holding(HoldCause::Commanded)),
            Same,
            Same,
        ],
    );
}

#[test]
fn a_start_needs_a_goal_inside_the_list() {
    let mut program = Scripted::goals();
    program.armed = true;
    let start = |first_item, last_item| Command::StartMission {
        first_item,
        last_item,
        resent: false,
    };
    let mut commander = commander_in(State::Armed);
    let empty: &[[f32; 3]] = &[];
    assert_eq!(
        commander.command(start(0, 0), &mut program, empty).0,
        Err(Refusal::NoMission)
    );
    assert_eq!(
        commander.command(start(2, 0), &mut program, &GOALS[..]).0,
        Err(Refusal::NoMission)
    );
    assert_eq!(
        commander.command(start(1, 5), &mut program, &GOALS[..]).0,
        Err(Refusal::ItemRange)
    );
    assert_eq!(
        commander.command(start(1, 0), &mut program, &GOALS[..]).0,
        Ok(())
    );
    assert_eq!(program.legs, [GOALS[1]]);
    assert_eq!(commander.state().progress().map(|p| p.current), Some(1));
}

#[test]
fn a_disarm_in_water_names_the_water() {
    let mut program = Scripted::goals();
    program.medium = Medium::Water;
    let (result, events) = commander_in(State::Armed).command(
        Command::Disarm { force: false },
        &mut program,
        &GOALS[..],
    );
    let refusal = result.unwrap_err();
    assert_eq!(refusal, Refusal::InFlight(Medium::Water));
    assert_eq!(std::format!("{refusal}"), DISARM_REFUSED_IN_WATER);
    assert!(events.is_empty());
}

#[test]
fn arming_reports_once_and_keeps_the_start_position() {
    let mut program = Scripted::goals();
    let mut commander = Commander::new();
    let (result, events) = commander.command(Command::Arm { force: false }, &mut program, NONE);
    assert_eq!(result, Ok(()));
    assert_eq!(events[..], [Event::State(State::Armed), Event::Armed]);
    assert_eq!(commander.start_position(), Some([1.0, 2.0, 3.0]));
    let (_, again) = commander.command(Command::Arm { force: false }, &mut program, NONE);
    assert!(again.is_empty(), "armed already");
}

#[test]
fn the_follower_flies_the_list_then_completes() {
    let mut program = Scripted::goals();
    let mut commander = Commander::new();
    let _ = commander.command(Command::Arm { force: false }, &mut program, &GOALS[..]);
    let start = Command::StartMission {
        first_item: 0,
        last_item: 0,
        resent: false,
    };
    let (_, events) = commander.command(start, &mut program, &GOALS[..]);
    assert_eq!(
        events[..],
        [
            Event::State(State::FlyingGoals(LIST)),
            Event::MissionStarted
        ]
    );
    assert!(
        commander.follow(&mut program, &GOALS[..]).is_empty(),
        "flying"
    );
    program.leg = LegProgress::Reached;
    let events = commander.follow(&mut program, &GOALS[..]);
    assert_eq!(events[..], [Event::ItemReached(0)]);
    assert_eq!(program.legs, GOALS);
    let events = commander.follow(&mut program, &GOALS[..]);
    assert_eq!(
        events[..],
        [
            Event::ItemReached(1),
            Event::State(State::Arrived),
            Event::MissionComplete
        ]
    );
    assert!(commander.mission_completed());
    assert!(
        commander.follow(&mut program, &GOALS[..]).is_empty(),
        "over"
    );
    // A list shortened in flight aborts the mission at the missing item.
    let _ = commander.command(start, &mut program, &GOALS[..]);
    let events = commander.follow(&mut program, &GOALS[..1]);
    assert_eq!(
        events[..],
        [
            Event::ItemReached(0),
            Event::State(State::Holding(HoldCause::Aborted)),
            Event::MissionAborted
        ]
    );
    assert!(!commander.mission_completed(), "a start clears it");
}

#[test]
fn an_ended_leg_fails_the_mission_and_a_return_arrives() {
    let mut program = Scripted::cave();
    let mut commander = commander_in(State::FlyingCave(ONE));
    let outcome = Outcome::NoPath { at_start: true };
    program.leg = LegProgress::Ended(outcome);
    let events = commander.follow(&mut program, NONE);
    assert_eq!(
        events[..],
        [
            Event::State(State::Failed(outcome)),
            Event::MissionEnded(outcome)
        ]
    );
    let mut program = Scripted::goals();
    let mut commander = commander_in(State::Returning);
    program.leg = LegProgress::Reached;
    let events = commander.follow(&mut program, NONE);
    assert_eq!(
        events[..],
        [
            Event::State(State::Holding(HoldCause::Returned)),
            Event::Returned
        ]
    );
}

#[test]
fn failsafe_reactions() {
    let hold = Failsafe::OdometryLost.reaction(&crate::failsafe::FailsafeParams::default());
    assert_eq!(hold, Reaction::Hold);
    // A hold ends a goal list and a return; an armed vehicle without a mission holds anyway.
    for state in [State::FlyingGoals(LIST), State::Returning] {
        let events = commander_in(state).react(Reaction::Hold, &mut Scripted::goals());
        assert_eq!(
            events[..],
            [Event::State(State::Holding(HoldCause::Failsafe))]
        );
    }
    for state in [State::OnStand, State::Armed, State::Arrived] {
        let mut commander = commander_in(state);
        assert!(
            commander
                .react(Reaction::Hold, &mut Scripted::goals())
                .is_empty()
        );
        assert_eq!(commander.state(), state);
    }
    // The cave mission rides the hold out.
    let mut cave = commander_in(State::FlyingCave(ONE));
    assert!(cave.react(Reaction::Hold, &mut Scripted::cave()).is_empty());
    assert_eq!(cave.state(), State::FlyingCave(ONE));
    // The return reaction turns a mission back, unless the program refuses.
    let mut program = Scripted::goals();
    program.armed = true;
    let mut commander = commander_in(State::FlyingGoals(LIST));
    let events = commander.react(Reaction::ReturnToStart, &mut program);
    assert_eq!(
        events[..],
        [Event::State(State::Returning), Event::Returning]
    );
    assert_eq!(program.legs, [[0.0; 3]]);
    assert!(
        cave.react(Reaction::ReturnToStart, &mut Scripted::cave())
            .is_empty()
    );
    let mut holding = commander_in(State::Armed);
    assert!(
        holding
            .react(Reaction::ReturnToStart, &mut program)
            .is_empty()
    );
    assert!(holding.react(Reaction::Continue, &mut program).is_empty());
}

#[test]
fn every_refusal_and_event_has_words() {
    let refusals = [
        Refusal::Flight(CommandError::TrajectoryFailed),
        Refusal::InFlight(Medium::Air),
        Refusal::NotArmed,
        Refusal::NoMission,
        Refusal::ItemRange,
    ];
    for refusal in refusals {
        let text = std::format!("{refusal}");
        assert!(!text.is_empty() && text.len() <= 50, "{text}");
    }
    assert_eq!(
        std::format!("{}", Refusal::InFlight(Medium::Air)),
        DISARM_REFUSED_IN_AIR
    );
    for event in [Event::Armed, Event::MissionComplete, Event::Returned] {
        assert!(!std::format!("{event}").is_empty());
    }
}

/// The Mission mode flies from the current item, which a new current item moves (at once
/// while flying); after completion it starts over; out of range is refused.
#[test]
fn the_mission_mode_flies_from_the_current_item() {
    let mut program = Scripted::goals();
    let mut commander = Commander::new();
    let run = |commander: &mut Commander, program: &mut Scripted, command| {
        commander.command(command, program, &GOALS[..]).0
    };
    let set = |item| Command::SetCurrentItem { item };
    assert_eq!(
        run(&mut commander, &mut program, set(1)),
        Ok(()),
        "disarmed"
    );
    assert_eq!(commander.current_item(), 1);
    assert_eq!(
        run(&mut commander, &mut program, set(2)),
        Err(Refusal::ItemRange)
    );
    let arm = Command::Arm { force: false };
    assert_eq!(run(&mut commander, &mut program, arm), Ok(()));
    assert_eq!(
        run(&mut commander, &mut program, Command::FlyMission),
        Ok(())
    );
    let second = Progress {
        first: 1,
        current: 1,
        last: 1,
    };
    assert_eq!(commander.state(), State::FlyingGoals(second));
    assert_eq!(program.legs, [GOALS[1]]);
    assert_eq!(run(&mut commander, &mut program, set(0)), Ok(()));
    assert_eq!(commander.state(), State::FlyingGoals(LIST), "jumps back");
    assert_eq!(program.legs, [GOALS[1], GOALS[0]]);
    program.leg = LegProgress::Reached;
    let _ = commander.follow(&mut program, &GOALS[..]);
    assert_eq!(commander.current_item(), 1);
    let _ = commander.follow(&mut program, &GOALS[..]);
    assert_eq!(commander.state(), State::Arrived);
    assert_eq!(commander.current_item(), 1, "the last item flown");
    assert_eq!(
        run(&mut commander, &mut program, Command::HoldPosition),
        Ok(())
    );
    assert_eq!(commander.state(), State::Arrived, "already holding");
    program.leg = LegProgress::Flying;
    assert_eq!(
        run(&mut commander, &mut program, Command::FlyMission),
        Ok(())
    );
    assert_eq!(commander.state(), State::FlyingGoals(LIST), "starts over");
    assert_eq!(
        run(&mut commander, &mut program, Command::HoldPosition),
        Ok(())
    );
    assert_eq!(commander.state(), State::Holding(HoldCause::Commanded));
    commander.mission_replaced();
    assert_eq!(commander.current_item(), 0);
    assert_eq!(
        Commander::new()
            .command(Command::FlyMission, &mut Scripted::goals(), NONE)
            .0,
        Err(Refusal::NotArmed)
    );
}
