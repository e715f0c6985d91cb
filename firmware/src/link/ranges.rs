//! The range sensors behind the link, and the cave mission flown over it: [`LinkRanges`]
//! reads the vehicle's range sensors over MAVLink, and [`CaveProgram`] is the cave mission
//! (`crate::cave`) with them as the [`FlightProgram`] a [`Vehicle`](super::Vehicle) runs.
//!
//! Range readings are asked for and answered in lockstep: when the mission logic needs the
//! array sweep at a node or the pointed rangefinder along an edge, [`LinkRanges`] queues an
//! AQWUA_RANGE_REQUEST (sent before the tick's HIL_ACTUATOR_CONTROLS) and tells the autopilot
//! [`NotReady`]; the simulator (or a sensor driver) answers before a later HIL_SENSOR, a sweep
//! with AQWUA_RANGE_SCAN (the tick's `SensorFrame::range`), a probe with AQWUA_RANGE_PROBE of
//! the same `seq`, and the autopilot reads it on that tick. An unanswered request is sent
//! again every [`RANGE_RETRY_TICKS`] ticks and reported; the mission waits, it never flies on
//! a reading it does not have.

use super::telemetry::PlannerTelemetry;
use super::vehicle::FlightProgram;
use super::{Endpoint, Inbound};
use crate::autopilot::{NotReady, RangeSensors};
use crate::cave::{CaveEvent, CaveMission};
use crate::flight::{FlightMode, FlightStack};
use crate::hal::{ActuatorFrame, RangeScan, SensorFrame};
use crate::mission::Leg;
use crate::outcome::Outcome;
use crate::planning::dstar::NodeId;
use crate::planning::graph::EdgeCostModel;
use crate::planning::planner::{PATH_CAPACITY, Planner};
use crate::planning::voxel::Voxel;
use core::fmt::Write;
use shared::mavlink::aqwua::{
    AQWUA_RANGE_PROBE_DATA, AQWUA_RANGE_REQUEST_DATA, AqwuaMedium, AqwuaPlannerState,
    AqwuaRangeRequestKind, MavSeverity,
};

/// Ticks a range request waits for its answer before it is sent again (50 ms).
pub const RANGE_RETRY_TICKS: u32 = 50;
/// Longest STATUSTEXT the program formats, bytes.
const EVENT_TEXT_LEN: usize = 50;

/// Counters of the range readings over the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RangeLinkStats {
    /// Requests made (each new reading asked for).
    pub requests: u32,
    /// Requests sent again after [`RANGE_RETRY_TICKS`] without an answer.
    pub resent: u32,
    /// Sweeps received that answered a request.
    pub sweeps: u32,
    /// Probes received that answered a request.
    pub probes: u32,
    /// Readings received that answered no outstanding request (late, repeated or
    /// unsolicited); ignored.
    pub unmatched: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Request {
    kind: AqwuaRangeRequestKind,
    origin: Voxel,
    to: Voxel,
    seq: u16,
    waited: u32,
}

/// The vehicle's range sensors behind the link: [`RangeSensors`] over the latest answers.
#[derive(Debug, Default)]
pub struct LinkRanges {
    request: Option<Request>,
    send_due: bool,
    sweep: Option<(Voxel, RangeScan)>,
    probe: Option<(Voxel, Voxel, Option<Voxel>)>,
    next_seq: u16,
    now_us: u64,
    stats: RangeLinkStats,
}

/// Map voxel indices on the wire. The map grid (`planning::voxel` capacities) is far smaller
/// than `i16`, so saturation never changes a map voxel.
fn wire(v: Voxel) -> [i16; 3] {
    let c = |x: i32| x.clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16;
    [c(v.i), c(v.j), c(v.k)]
}

fn voxel([i, j, k]: [i16; 3]) -> Voxel {
    Voxel::new(i32::from(i), i32::from(j), i32::from(k))
}

impl LinkRanges {
    /// Counters so far.
    pub fn stats(&self) -> RangeLinkStats {
        self.stats
    }

    /// Ticks the outstanding request has waited since it was (re)sent, if one is.
    pub fn waiting(&self) -> Option<u32> {
        self.request.map(|r| r.waited)
    }

    /// Takes the tick's sensor frame: a range scan answers an outstanding sweep request.
    pub fn on_frame(&mut self, frame: &SensorFrame) {
        self.now_us = frame.time_us;
        if let Some(request) = &mut self.request {
            request.waited = request.waited.saturating_add(1);
            if request.waited > RANGE_RETRY_TICKS {
                request.waited = 0;
                self.send_due = true;
                self.stats.resent = self.stats.resent.wrapping_add(1);
            }
        }
        let Some(scan) = frame.range else {
            return;
        };
        match self.request {
            Some(r) if r.kind == AqwuaRangeRequestKind::AQWUA_RANGE_REQUEST_SWEEP => {
                self.sweep = Some((r.origin, scan));
                self.request = None;
                self.stats.sweeps = self.stats.sweeps.wrapping_add(1);
            }
            _ => self.stats.unmatched = self.stats.unmatched.wrapping_add(1),
        }
    }

    /// Takes an AQWUA_RANGE_PROBE: it answers the outstanding probe request of its `seq`.
    pub fn on_probe(&mut self, answer: &AQWUA_RANGE_PROBE_DATA) {
        match self.request {
            Some(r)
                if r.kind == AqwuaRangeRequestKind::AQWUA_RANGE_REQUEST_PROBE
                    && r.seq == answer.seq
                    && wire(r.origin) == answer.origin
                    && wire(r.to) == answer.to =>
            {
                let rock = (answer.hit != 0).then(|| voxel(answer.obstacle));
                self.probe = Some((r.origin, r.to, rock));
                self.request = None;
                self.stats.probes = self.stats.probes.wrapping_add(1);
            }
            _ => self.stats.unmatched = self.stats.unmatched.wrapping_add(1),
        }
    }

    /// The request to transmit now, if one is due (new, or resent after a timeout).
    pub fn take_request(&mut self) -> Option<AQWUA_RANGE_REQUEST_DATA> {
        if !core::mem::take(&mut self.send_due) {
            return None;
        }
        let r = self.request?;
        Some(AQWUA_RANGE_REQUEST_DATA {
            time_usec: self.now_us,
            origin: wire(r.origin),
            to: wire(r.to),
            seq: r.seq,
            kind: r.kind,
        })
    }

    /// Asks for a reading; a request already outstanding for it keeps waiting.
    fn ask(&mut self, kind: AqwuaRangeRequestKind, from: Voxel, to: Voxel) -> NotReady {
        let same = self
            .request
            .is_some_and(|r| r.kind == kind && r.origin == from && r.to == to);
        if !same {
            self.request = Some(Request {
                kind,
                origin: from,
                to,
                seq: self.next_seq,
                waited: 0,
            });
            self.next_seq = self.next_seq.wrapping_add(1);
            self.send_due = true;
            self.stats.requests = self.stats.requests.wrapping_add(1);
        }
        NotReady
    }
}

impl RangeSensors for LinkRanges {
    fn sweep(&mut self, at: Voxel) -> Result<RangeScan, NotReady> {
        match self.sweep {
            Some((from, scan)) if from == at => {
                self.sweep = None;
                Ok(scan)
            }
            _ => Err(self.ask(AqwuaRangeRequestKind::AQWUA_RANGE_REQUEST_SWEEP, at, at)),
        }
    }

    fn probe(&mut self, from: Voxel, to: Voxel) -> Result<Option<Voxel>, NotReady> {
        match self.probe {
            Some((f, t, rock)) if f == from && t == to => {
                self.probe = None;
                Ok(rock)
            }
            _ => Err(self.ask(AqwuaRangeRequestKind::AQWUA_RANGE_REQUEST_PROBE, from, to)),
        }
    }
}

/// The cave mission behind the link: the [`FlightProgram`] a [`Vehicle`](super::Vehicle)
/// runs for a cave mission, its range sensors read over the link (the board's roadmap
/// capacity).
pub type CaveProgram<M> = CaveMission<M, LinkRanges>;

/// The link side of the cave mission: range requests out, probe answers in, its events and
/// overdue readings as STATUSTEXT, its state as AQWUA_PLANNER_STATUS.
impl<M: EdgeCostModel, const N: usize, const E: usize, const D: usize> FlightProgram
    for CaveMission<M, LinkRanges, N, E, D>
{
    fn stack(&self) -> &FlightStack {
        self.flight()
    }

    fn stack_mut(&mut self) -> &mut FlightStack {
        self.flight_mut()
    }

    fn step(&mut self, frame: &SensorFrame, endpoint: &mut Endpoint) -> ActuatorFrame {
        let resent = self.ranges().stats().resent;
        self.ranges_mut().on_frame(frame);
        let command = CaveMission::step(self, frame);
        if let Some(request) = self.ranges_mut().take_request() {
            // A full transmit buffer drops the request (counted); it is sent again after
            // RANGE_RETRY_TICKS.
            let _dropped = endpoint.send(&request);
        }
        let mut text: heapless::String<EVENT_TEXT_LEN> = heapless::String::new();
        // A full queue or a cut text is counted or harmless; the events are informational.
        while let Some(event) = self.next_event() {
            let severity = match event {
                CaveEvent::Replanned(_) => MavSeverity::MAV_SEVERITY_INFO,
                CaveEvent::TurnedBack(_) => MavSeverity::MAV_SEVERITY_WARNING,
            };
            text.clear();
            let _ = write!(text, "{event}");
            let _ = endpoint.report(severity, &text);
        }
        if self.ranges().stats().resent > resent {
            let _ = endpoint.report(
                MavSeverity::MAV_SEVERITY_WARNING,
                "range reading overdue: asked again",
            );
        }
        command
    }

    fn accept(&mut self, message: &Inbound) {
        if let Inbound::RangeProbe(answer) = message {
            self.ranges_mut().on_probe(answer);
        }
    }

    fn planner(&self) -> Option<PlannerTelemetry> {
        let autopilot = self.autopilot();
        let state = match autopilot.outcome() {
            Some(Outcome::GoalReached) => AqwuaPlannerState::AQWUA_PLANNER_STATE_GOAL_REACHED,
            Some(Outcome::NoPath { .. }) => AqwuaPlannerState::AQWUA_PLANNER_STATE_NO_PATH,
            Some(_) => AqwuaPlannerState::AQWUA_PLANNER_STATE_IDLE,
            None if autopilot.mission().leg() == Leg::Returning => {
                AqwuaPlannerState::AQWUA_PLANNER_STATE_NO_PATH
            }
            None if autopilot.flight().mode() == FlightMode::Trajectory => {
                AqwuaPlannerState::AQWUA_PLANNER_STATE_FOLLOWING
            }
            None => AqwuaPlannerState::AQWUA_PLANNER_STATE_PLANNING,
        };
        let wet = autopilot.flight().status().body_water_fraction;
        let medium = if wet <= 0.0 {
            AqwuaMedium::AQWUA_MEDIUM_AIR
        } else if wet >= 1.0 {
            AqwuaMedium::AQWUA_MEDIUM_WATER
        } else {
            AqwuaMedium::AQWUA_MEDIUM_TRANSITION
        };
        let (remaining_energy_j, remaining_length_m) =
            remaining_path(autopilot.mission().planner());
        Some(PlannerTelemetry {
            medium,
            state,
            remaining_energy_j,
            remaining_length_m,
            replans: autopilot.mission().stats().replans,
        })
    }
}

/// The planner's cost of its current best path to the goal, J, and the path's length along
/// its nodes' centres, m; both NaN while no path is known (or the path cannot be read back).
fn remaining_path<M: EdgeCostModel, const N: usize, const E: usize, const D: usize>(
    planner: &Planner<M, N, E, D>,
) -> (f32, f32) {
    let cost = planner.path_cost();
    let mut path: heapless::Vec<NodeId, PATH_CAPACITY> = heapless::Vec::new();
    if !cost.is_finite() || planner.path(&mut path).is_err() {
        return (f32::NAN, f32::NAN);
    }
    let map = planner.map();
    let centre = |node: &NodeId| {
        planner
            .roadmap()
            .voxel(*node)
            .map(|v| map.voxel_centre_m(v))
    };
    let mut length = 0.0f32;
    for pair in path.windows(2) {
        let (Some(a), Some(b)) = (centre(&pair[0]), centre(&pair[1])) else {
            return (cost, f32::NAN);
        };
        let [dx, dy, dz] = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        length += libm::sqrtf(dx * dx + dy * dy + dz * dz);
    }
    (cost, length)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hal::RangeReading;

    fn frame(time_us: u64, range: Option<RangeScan>) -> SensorFrame {
        SensorFrame {
            time_us,
            range,
            ..SensorFrame::default()
        }
    }

    fn scan_of(distance: f32) -> RangeScan {
        RangeScan {
            rays: [RangeReading {
                distance,
                hit: true,
            }; crate::hal::RANGE_RAYS],
        }
    }

    #[test]
    fn a_sweep_is_asked_for_once_and_read_from_the_next_frame() {
        let mut ranges = LinkRanges::default();
        let at = Voxel::new(3, -4, 5);
        ranges.on_frame(&frame(1000, None));
        assert_eq!(ranges.sweep(at), Err(NotReady));
        assert_eq!(ranges.sweep(at), Err(NotReady));
        let request = ranges.take_request().unwrap();
        assert_eq!(
            request.kind,
            AqwuaRangeRequestKind::AQWUA_RANGE_REQUEST_SWEEP
        );
        assert_eq!((request.origin, request.to), ([3, -4, 5], [3, -4, 5]));
        assert_eq!(request.time_usec, 1000);
        assert!(ranges.take_request().is_none(), "asked for once");
        ranges.on_frame(&frame(2000, Some(scan_of(1.5))));
        assert_eq!(ranges.sweep(Voxel::new(3, -4, 6)), Err(NotReady));
        // The answer stays for the node it was taken at.
        let mut fresh = LinkRanges::default();
        assert_eq!(fresh.sweep(at), Err(NotReady));
        fresh.on_frame(&frame(2000, Some(scan_of(1.5))));
        assert_eq!(fresh.sweep(at), Ok(scan_of(1.5)));
        assert_eq!(fresh.sweep(at), Err(NotReady), "each scan is read once");
        assert_eq!(fresh.stats().sweeps, 1);
    }

    #[test]
    fn a_probe_answer_must_match_the_request() {
        let mut ranges = LinkRanges::default();
        let (from, to) = (Voxel::new(1, 1, 1), Voxel::new(4, 1, 1));
        assert_eq!(ranges.probe(from, to), Err(NotReady));
        let request = ranges.take_request().unwrap();
        let mut answer = AQWUA_RANGE_PROBE_DATA {
            time_usec: 0,
            origin: request.origin,
            to: request.to,
            obstacle: [3, 1, 1],
            seq: request.seq.wrapping_add(1),
            hit: 1,
        };
        ranges.on_probe(&answer);
        assert_eq!(ranges.stats().unmatched, 1, "another request's answer");
        answer.seq = request.seq;
        ranges.on_probe(&answer);
        assert_eq!(ranges.probe(from, to), Ok(Some(Voxel::new(3, 1, 1))));
        // An unsolicited scan is counted and ignored.
        ranges.on_frame(&frame(5, Some(scan_of(2.0))));
        assert_eq!(ranges.stats().unmatched, 2);
        assert_eq!(ranges.probe(from, Voxel::new(1, 4, 1)), Err(NotReady));
        let clear = ranges.take_request().unwrap();
        ranges.on_probe(&AQWUA_RANGE_PROBE_DATA {
            hit: 0,
            seq: clear.seq,
            origin: clear.origin,
            to: clear.to,
            ..answer
        });
        assert_eq!(ranges.probe(from, Voxel::new(1, 4, 1)), Ok(None));
    }

    #[test]
    fn an_unanswered_request_is_sent_again_and_counted() {
        let mut ranges = LinkRanges::default();
        let at = Voxel::new(0, 0, 0);
        assert_eq!(ranges.sweep(at), Err(NotReady));
        let first = ranges.take_request().unwrap();
        for tick in 0..RANGE_RETRY_TICKS {
            ranges.on_frame(&frame(u64::from(tick), None));
            assert!(ranges.take_request().is_none());
        }
        ranges.on_frame(&frame(u64::from(RANGE_RETRY_TICKS), None));
        let again = ranges.take_request().unwrap();
        assert_eq!(again.seq, first.seq, "the same request");
        assert_eq!(ranges.stats().resent, 1);
        assert_eq!(ranges.waiting(), Some(0));
    }
}
