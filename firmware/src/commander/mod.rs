//! The commander: the vehicle's state machine, the one place commands are decided.
//!
//! Every way of flying the vehicle (the simulator calling it directly, a ground station over
//! MAVLink, the processor-in-the-loop link, a board) hands the commander typed [`Command`]s
//! and reads typed [`Event`]s back; the link only translates them (MAVLink commands in,
//! COMMAND_ACK, HEARTBEAT, STATUSTEXT and MISSION_ITEM_REACHED out). The commander owns the
//! [`State`], the start position and the mission's progress; the control chain behind it is
//! a [`Program`] (the flight stack alone, or the cave mission of `crate::cave`) that it
//! drives through a handful of calls and never hands the mission to.
//!
//! - Arming rules: arming is the stack's pre-arm check (the estimator runs); the position
//!   where the vehicle was armed becomes the return-to-start goal. Armed is in flight (the
//!   vehicle leaves its stand and has no landing detection), so a disarm without force is
//!   refused while armed, in air as in water ([`Refusal::InFlight`]).
//! - Missions: a start flies each goal of the list in turn ([`State::FlyingGoals`]), or, for
//!   a program with a mission of its own and no list uploaded, that mission
//!   ([`State::FlyingCave`]); a retransmitted start already obeyed is acknowledged without a
//!   restart. [`Commander::follow`] advances through the list after each control tick.
//! - Failsafe reactions ([`Commander::react`]): a hold ends a goal list or a return (the
//!   stack holds by itself in the same control tick; the cave mission rides the hold out and
//!   flies on), the return reaction turns a mission into a return to start.
//!
//! Pure and IO-free: no clock, no link, no allocation; unit-tested alone (`tests.rs`).

#[cfg(test)]
mod tests;

use crate::failsafe::Reaction;
use crate::flight::{CommandError, FlightMode, FlightStack};
use crate::outcome::Outcome;
use shared::Medium;

/// Events one call can produce at most.
pub const EVENTS_CAPACITY: usize = 4;

/// The events of one call, in the order they happened.
pub type Events = heapless::Vec<Event, EVENTS_CAPACITY>;

/// What the vehicle is asked to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Arm (the estimator must run) and hold the estimated position.
    Arm {
        /// Skip the pre-arm checks (ignored: the only check, the estimator, cannot be
        /// skipped).
        force: bool,
    },
    /// Stop the rotors.
    Disarm {
        /// Disarm even in flight.
        force: bool,
    },
    /// Fly the goal list from `first_item` to `last_item` (0 = the last), or the program's
    /// own mission when no list is uploaded.
    StartMission {
        /// First goal flown.
        first_item: u16,
        /// Last goal flown (0 = the last of the list).
        last_item: u16,
        /// A retransmission: the first copy may have been obeyed and only its answer lost.
        resent: bool,
    },
    /// Fly back to the position where the vehicle was armed.
    ReturnToStart,
    /// Hold `target`, m (replacing any mission).
    Hold {
        /// The position held, m.
        target: [f32; 3],
    },
    /// Fly the stop-stop maneuver to `target`, m: a goal list of one, given inline.
    FlyTo {
        /// The goal, m.
        target: [f32; 3],
    },
    /// The Hold mode: a mission or a return stops where the vehicle is and it holds there;
    /// already holding, nothing changes.
    HoldPosition,
    /// The Mission mode: fly the goal list from its current item to its last (from the
    /// first again once it was completed); already flying a mission, nothing changes.
    FlyMission,
    /// Make `item` the current item of the goal list: flown at once while a mission is
    /// flown, otherwise the item the next Mission mode starts from.
    SetCurrentItem {
        /// The item.
        item: u16,
    },
}

impl Command {
    /// One of every kind (targets at the origin), for tables of every command.
    pub const EVERY_KIND: [Command; 11] = [
        Command::Arm { force: false },
        Command::Disarm { force: false },
        Command::Disarm { force: true },
        Command::StartMission {
            first_item: 0,
            last_item: 0,
            resent: false,
        },
        Command::StartMission {
            first_item: 0,
            last_item: 0,
            resent: true,
        },
        Command::ReturnToStart,
        Command::Hold { target: [0.0; 3] },
        Command::FlyTo { target: [0.0; 3] },
        Command::HoldPosition,
        Command::FlyMission,
        Command::SetCurrentItem { item: 0 },
    ];
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The flight stack refused it.
    Flight(CommandError),
    /// A disarm without force while armed (in flight), in the medium given.
    InFlight(Medium),
    /// A return to start while disarmed, or before the vehicle was ever armed.
    NotArmed,
    /// A mission start with no goal: none uploaded and no mission of the program's own.
    NoMission,
    /// A mission start (or a current item) outside the uploaded list.
    ItemRange,
}

impl From<CommandError> for Refusal {
    fn from(error: CommandError) -> Self {
        Refusal::Flight(error)
    }
}

impl core::fmt::Display for Refusal {
    /// The words of the refusal; a disarm in flight's fit one STATUSTEXT (50 characters).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Refusal::Flight(error) => write!(f, "{error}"),
            Refusal::InFlight(Medium::Air) => f.write_str(DISARM_REFUSED_IN_AIR),
            Refusal::InFlight(Medium::Water) => f.write_str(DISARM_REFUSED_IN_WATER),
            Refusal::NotArmed => f.write_str("not armed"),
            Refusal::NoMission => f.write_str("no mission"),
            Refusal::ItemRange => f.write_str("mission items out of range"),
        }
    }
}

/// The words of a refused disarm in air (at most the 50 characters of STATUSTEXT).
pub const DISARM_REFUSED_IN_AIR: &str = "disarm refused: in air (force: param2 21196)";
/// The words of a refused disarm in water.
pub const DISARM_REFUSED_IN_WATER: &str = "disarm refused: in water (force: param2 21196)";

/// Progress through a goal list: the items flown and the one flown now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// First item of the mission.
    pub first: usize,
    /// The item flown now.
    pub current: usize,
    /// Last item of the mission.
    pub last: usize,
}

/// Why an armed vehicle holds with no mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldCause {
    /// Commanded ([`Command::Hold`]).
    Commanded,
    /// A hold failsafe ended the mission or the return.
    Failsafe,
    /// The next goal of the list could not be flown.
    Aborted,
    /// Back at the start position.
    Returned,
}

/// What the vehicle is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Disarmed, on its stand.
    OnStand,
    /// Armed, holding where it was armed, no mission flown since.
    Armed,
    /// Flying a goal list.
    FlyingGoals(Progress),
    /// Flying the program's own (cave) mission.
    FlyingCave(Progress),
    /// Armed and holding, with no mission.
    Holding(HoldCause),
    /// Flying back to the start position.
    Returning,
    /// The mission's last goal reached (landed or surfaced there): holding at it.
    Arrived,
    /// The mission ended without reaching its goal, for the reason given: holding.
    Failed(Outcome),
}

impl State {
    /// True while the rotors may spin (every state but [`State::OnStand`]).
    pub fn armed(self) -> bool {
        self != State::OnStand
    }

    /// The mission's progress while one is flown.
    pub fn progress(self) -> Option<Progress> {
        match self {
            State::FlyingGoals(p) | State::FlyingCave(p) => Some(p),
            _ => None,
        }
    }
}

/// What happened, in order, for the link to report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// The state is now this one (possibly unchanged: ground stations hear of it).
    State(State),
    /// Armed.
    Armed,
    /// Disarmed.
    Disarmed,
    /// A mission started.
    MissionStarted,
    /// A leg reached its goal, the item given.
    ItemReached(usize),
    /// The mission's last goal was reached.
    MissionComplete,
    /// The next goal of the list could not be flown.
    MissionAborted,
    /// The mission ended without reaching its goal.
    MissionEnded(Outcome),
    /// A return to start began.
    Returning,
    /// The return to start arrived.
    Returned,
}

impl core::fmt::Display for Event {
    /// The event's words (every one fits one STATUSTEXT; `State` and `ItemReached` have
    /// their own messages and print their names).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Event::State(state) => write!(f, "state {state:?}"),
            Event::Armed => f.write_str("armed"),
            Event::Disarmed => f.write_str("disarmed"),
            Event::MissionStarted => f.write_str("mission started"),
            Event::ItemReached(item) => write!(f, "item {item} reached"),
            Event::MissionComplete => f.write_str("mission complete"),
            Event::MissionAborted => f.write_str("mission aborted"),
            Event::MissionEnded(outcome) => write!(f, "{outcome}"),
            Event::Returning => f.write_str("returning to start"),
            Event::Returned => f.write_str("returned to start"),
        }
    }
}

/// How the leg a [`Program`] flies is going.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegProgress {
    /// Under way.
    Flying,
    /// At the leg's goal, holding.
    Reached,
    /// Over without reaching the goal, for the reason given (holding).
    Ended(Outcome),
}

/// The goal list a mission start flies (the uploaded mission).
pub trait GoalList {
    /// Goals in the list.
    fn count(&self) -> usize;
    /// The goal of item `index`, m.
    fn goal(&self, index: usize) -> Option<[f32; 3]>;
}

impl GoalList for [[f32; 3]] {
    fn count(&self) -> usize {
        self.len()
    }

    fn goal(&self, index: usize) -> Option<[f32; 3]> {
        self.get(index).copied()
    }
}

/// The control chain the commander drives: the flight stack alone, or a program flying its
/// own mission on it. Each call is the stack's own decision (a refusal is returned as is).
pub trait Program {
    /// Arms (the pre-arm check is the program's).
    fn arm(&mut self) -> Result<(), CommandError>;
    /// Stops the rotors.
    fn disarm(&mut self);
    /// Holds `target`, m.
    fn hold(&mut self, target: [f32; 3]) -> Result<(), CommandError>;
    /// Starts a leg toward `goal`, m.
    fn begin_leg(&mut self, goal: [f32; 3]) -> Result<(), CommandError>;
    /// Flies back to `start`, the position where the vehicle was armed.
    fn return_to_start(&mut self, start: [f32; 3]) -> Result<(), CommandError>;
    /// How the current leg is going.
    fn leg(&self) -> LegProgress;
    /// The estimated position, m.
    fn position(&self) -> [f32; 3];
    /// The medium the vehicle is in.
    fn medium(&self) -> Medium;
    /// The goal of the program's own mission, flown when a start finds no list uploaded
    /// (`Some` for a program with a mission of its own: it rides out a hold failsafe by
    /// itself, holding while the failsafe lasts and flying on once it clears, since a cave
    /// has no ground station to restart it).
    fn own_goal(&self) -> Option<[f32; 3]> {
        None
    }
}

/// The flight stack alone: each leg is the stop-stop maneuver of [`FlightStack::fly_to`].
impl Program for FlightStack {
    fn arm(&mut self) -> Result<(), CommandError> {
        FlightStack::arm(self)
    }

    fn disarm(&mut self) {
        FlightStack::disarm(self);
    }

    fn hold(&mut self, target: [f32; 3]) -> Result<(), CommandError> {
        FlightStack::hold(self, target)
    }

    fn begin_leg(&mut self, goal: [f32; 3]) -> Result<(), CommandError> {
        self.fly_to(goal)
    }

    fn return_to_start(&mut self, start: [f32; 3]) -> Result<(), CommandError> {
        self.fly_to(start)
    }

    fn leg(&self) -> LegProgress {
        if self.trajectory_complete() && self.mode() == FlightMode::Hold {
            LegProgress::Reached
        } else {
            LegProgress::Flying
        }
    }

    fn position(&self) -> [f32; 3] {
        let p = self.status().estimate.position;
        [p.x, p.y, p.z]
    }

    fn medium(&self) -> Medium {
        FlightStack::medium(self)
    }
}

/// The vehicle's state machine (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Commander {
    state: State,
    start_position: Option<[f32; 3]>,
    completed: bool,
    /// The goal list's current item: flown now, or where the next Mission mode starts.
    current_item: usize,
}

impl Default for Commander {
    fn default() -> Self {
        Self::new()
    }
}

impl Commander {
    /// A commander on the stand.
    pub const fn new() -> Self {
        Commander {
            state: State::OnStand,
            start_position: None,
            completed: false,
            current_item: 0,
        }
    }

    /// The state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The position where the vehicle was armed (the return-to-start goal).
    pub fn start_position(&self) -> Option<[f32; 3]> {
        self.start_position
    }

    /// True when the last mission flown was completed (until the next start).
    pub fn mission_completed(&self) -> bool {
        self.completed
    }

    /// The goal list's current item: the one flown now, or the one the next Mission mode
    /// starts from (MISSION_CURRENT).
    pub fn current_item(&self) -> usize {
        self.state
            .progress()
            .map_or(self.current_item, |p| p.current)
    }

    /// A new goal list replaced the old one: its first item is the current one (a mission
    /// flown goes on with the item it flies).
    pub fn mission_replaced(&mut self) {
        if self.state.progress().is_none() {
            self.current_item = 0;
            self.completed = false;
        }
    }

    fn enter(&mut self, state: State, events: &mut Events) {
        self.state = state;
        push(events, Event::State(state));
    }

    /// Decides `command`: carried out on `program` and answered `Ok`, or refused with the
    /// reason; `goals` is the uploaded goal list.
    pub fn command<P: Program + ?Sized, G: GoalList + ?Sized>(
        &mut self,
        command: Command,
        program: &mut P,
        goals: &G,
    ) -> (Result<(), Refusal>, Events) {
        let mut events = Events::new();
        let result = match command {
            Command::Arm { .. } => self.arm(program, &mut events),
            Command::Disarm { force } => self.disarm(force, program, &mut events),
            Command::StartMission {
                first_item,
                last_item,
                resent,
            } => self.start(
                (usize::from(first_item), usize::from(last_item), resent),
                program,
                goals,
                &mut events,
            ),
            Command::ReturnToStart => self.return_to_start(program, &mut events),
            Command::Hold { target } => program.hold(target).map_err(Refusal::from).map(|()| {
                self.enter(State::Holding(HoldCause::Commanded), &mut events);
            }),
            Command::FlyTo { target } => {
                program.begin_leg(target).map_err(Refusal::from).map(|()| {
                    let progress = Progress {
                        first: 0,
                        current: 0,
                        last: 0,
                    };
                    self.completed = false;
                    self.enter(State::FlyingGoals(progress), &mut events);
                })
            }
            Command::HoldPosition => self.hold_position(program, &mut events),
            Command::FlyMission => self.fly_mission(program, goals, &mut events),
            Command::SetCurrentItem { item } => {
                self.set_current_item(usize::from(item), program, goals, &mut events)
            }
        };
        (result, events)
    }

    /// The Hold mode (see [`Command::HoldPosition`]).
    fn hold_position<P: Program + ?Sized>(
        &mut self,
        program: &mut P,
        events: &mut Events,
    ) -> Result<(), Refusal> {
        match self.state {
            State::OnStand => Err(Refusal::NotArmed),
            State::FlyingGoals(_) | State::FlyingCave(_) | State::Returning => {
                program.hold(program.position())?;
                self.enter(State::Holding(HoldCause::Commanded), events);
                Ok(())
            }
            State::Armed | State::Holding(_) | State::Arrived | State::Failed(_) => Ok(()),
        }
    }

    /// The Mission mode (see [`Command::FlyMission`]).
    fn fly_mission<P: Program + ?Sized, G: GoalList + ?Sized>(
        &mut self,
        program: &mut P,
        goals: &G,
        events: &mut Events,
    ) -> Result<(), Refusal> {
        if self.state.progress().is_some() {
            return Ok(());
        }
        if !self.state.armed() {
            return Err(Refusal::NotArmed);
        }
        let first = if self.completed { 0 } else { self.current_item };
        self.start((first, 0, false), program, goals, events)
    }

    /// A new current item (see [`Command::SetCurrentItem`]).
    fn set_current_item<P: Program + ?Sized, G: GoalList + ?Sized>(
        &mut self,
        item: usize,
        program: &mut P,
        goals: &G,
        events: &mut Events,
    ) -> Result<(), Refusal> {
        let Some(goal) = goals.goal(item) else {
            return Err(Refusal::ItemRange);
        };
        if let State::FlyingGoals(progress) = self.state {
            program.begin_leg(goal)?;
            let progress = Progress {
                first: progress.first.min(item),
                current: item,
                last: progress.last.max(item),
            };
            self.enter(State::FlyingGoals(progress), events);
        }
        self.current_item = item;
        self.completed = false;
        Ok(())
    }

    fn arm<P: Program + ?Sized>(
        &mut self,
        program: &mut P,
        events: &mut Events,
    ) -> Result<(), Refusal> {
        program.arm()?;
        if !self.state.armed() {
            self.start_position = Some(program.position());
            self.enter(State::Armed, events);
            push(events, Event::Armed);
        }
        Ok(())
    }

    fn disarm<P: Program + ?Sized>(
        &mut self,
        force: bool,
        program: &mut P,
        events: &mut Events,
    ) -> Result<(), Refusal> {
        // Armed is in flight: the vehicle leaves its stand when armed and never lands (no
        // landing detection), in air as in water.
        if self.state.armed() && !force {
            return Err(Refusal::InFlight(program.medium()));
        }
        program.disarm();
        self.enter(State::OnStand, events);
        push(events, Event::Disarmed);
        Ok(())
    }

    /// A mission start of items `first..=last` (`last` 0: the list's last), `resent` a
    /// retransmission.
    fn start<P: Program + ?Sized, G: GoalList + ?Sized>(
        &mut self,
        (first, last_item, resent): (usize, usize, bool),
        program: &mut P,
        goals: &G,
        events: &mut Events,
    ) -> Result<(), Refusal> {
        let count = goals.count();
        let last = if last_item == 0 {
            count.saturating_sub(1)
        } else {
            last_item
        };
        let already_flying = self
            .state
            .progress()
            .is_some_and(|m| m.first == first && m.last == last);
        if resent && already_flying {
            // The retransmission of a start already obeyed: accepted, not restarted.
            return Ok(());
        }
        // With no mission uploaded, a program with a goal of its own flies there.
        let uploaded = goals.goal(first);
        let own = (count == 0 && first == 0 && last == 0)
            .then(|| program.own_goal())
            .flatten();
        let Some(goal) = uploaded.or(own) else {
            return Err(Refusal::NoMission);
        };
        if uploaded.is_some() && (last < first || last >= count) {
            return Err(Refusal::ItemRange);
        }
        program.begin_leg(goal)?;
        let progress = Progress {
            first,
            current: first,
            last,
        };
        self.completed = false;
        self.current_item = first;
        let state = if program.own_goal().is_some() {
            State::FlyingCave(progress)
        } else {
            State::FlyingGoals(progress)
        };
        self.enter(state, events);
        push(events, Event::MissionStarted);
        Ok(())
    }

    fn return_to_start<P: Program + ?Sized>(
        &mut self,
        program: &mut P,
        events: &mut Events,
    ) -> Result<(), Refusal> {
        let Some(start) = self.start_position.filter(|_| self.state.armed()) else {
            return Err(Refusal::NotArmed);
        };
        program.return_to_start(start)?;
        self.enter(State::Returning, events);
        push(events, Event::Returning);
        Ok(())
    }

    /// The reaction to failsafes just entered (their combined [`Reaction`]), decided after
    /// the control tick that entered them. The stack already holds by itself for a hold
    /// failsafe; here a hold ends a goal list or a return (a program with its own mission
    /// flies on once the failsafe clears), and the return reaction turns a mission into a
    /// return to start (a refusal leaves the state as it is).
    pub fn react<P: Program + ?Sized>(&mut self, reaction: Reaction, program: &mut P) -> Events {
        let mut events = Events::new();
        if !self.state.armed() {
            return events;
        }
        match reaction {
            Reaction::Hold if program.own_goal().is_some() => {}
            Reaction::Hold => match self.state {
                State::FlyingGoals(_) | State::FlyingCave(_) | State::Returning => {
                    self.enter(State::Holding(HoldCause::Failsafe), &mut events);
                }
                _ => {}
            },
            Reaction::ReturnToStart if self.state.progress().is_some() => {
                let _refused = self.return_to_start(program, &mut events);
            }
            Reaction::ReturnToStart | Reaction::Continue => {}
        }
        events
    }

    /// Follows the mission after a control tick: when a leg ends, the next goal of `goals`
    /// is flown, or the mission is over (complete, aborted or ended), or the return arrived.
    pub fn follow<P: Program + ?Sized, G: GoalList + ?Sized>(
        &mut self,
        program: &mut P,
        goals: &G,
    ) -> Events {
        let mut events = Events::new();
        let progress = match self.state {
            State::FlyingGoals(p) | State::FlyingCave(p) => p,
            State::Returning => {
                if program.leg() != LegProgress::Flying {
                    self.enter(State::Holding(HoldCause::Returned), &mut events);
                    push(&mut events, Event::Returned);
                }
                return events;
            }
            _ => return events,
        };
        let leg = program.leg();
        match leg {
            LegProgress::Flying => {}
            LegProgress::Ended(outcome) => {
                self.enter(State::Failed(outcome), &mut events);
                push(&mut events, Event::MissionEnded(outcome));
            }
            LegProgress::Reached => {
                push(&mut events, Event::ItemReached(progress.current));
                self.next_leg(progress, program, goals, &mut events);
            }
        }
        events
    }

    fn next_leg<P: Program + ?Sized, G: GoalList + ?Sized>(
        &mut self,
        progress: Progress,
        program: &mut P,
        goals: &G,
        events: &mut Events,
    ) {
        if progress.current >= progress.last {
            self.completed = true;
            self.enter(State::Arrived, events);
            push(events, Event::MissionComplete);
            return;
        }
        let next = progress.current + 1;
        match goals.goal(next).map(|g| program.begin_leg(g)) {
            Some(Ok(())) => {
                let progress = Progress {
                    current: next,
                    ..progress
                };
                self.current_item = next;
                self.state = match self.state {
                    State::FlyingCave(_) => State::FlyingCave(progress),
                    _ => State::FlyingGoals(progress),
                };
            }
            _ => {
                self.enter(State::Holding(HoldCause::Aborted), events);
                push(events, Event::MissionAborted);
            }
        }
    }
}

/// Adds `event` (the capacity holds the most one call makes).
fn push(events: &mut Events, event: Event) {
    let _full = events.push(event);
}
