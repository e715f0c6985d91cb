//! The one closed loop of a cave mission: alignment on the stand, the start, the flight tick
//! by tick with the simulator's own measurements, and the end at rest, over any firmware end
//! ([`CaveEnd`]: the autopilot called directly, or behind MAVLink).

use super::recorder::{FirmwareSample, Recorder};
use super::{ALIGNMENT_TICKS, MissionOptions, MissionResult, MissionSample, MissionSetupError};
use crate::sim::{Pilot, SimError};
use firmware::outcome::Outcome;

/// Speed below which the vehicle counts as at rest at the end node, m/s.
pub const AT_REST_MPS: f64 = 0.05;

/// How a linked or direct mission starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionStart {
    /// The simulator arms and starts the mission itself (over MAVLink: uploads the scenario's
    /// goal and starts it, the way a ground station would).
    Scripted,
    /// The goal is uploaded; the vehicle stays disarmed on its stand until a ground station
    /// arms it and starts the mission (MAVLink links only).
    WaitForGcs,
}

/// How the mission is going, as the firmware end reports it after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CaveProgress {
    /// Re-plans so far (the mission logic's count, from its status).
    pub replans: u32,
    /// The firmware reports the mission over (it holds at its end node, or gave up).
    pub over: bool,
}

/// What the firmware recorded of the flight, read from it at the end (as from its onboard
/// log): the figures only it knows.
#[derive(Debug, Clone, Copy)]
pub struct CaveRecord {
    /// How the autopilot ended the mission, if it did.
    pub outcome: Option<Outcome>,
    /// The flown path priced by the stop-stop table.
    pub flown: firmware::autopilot::FlownPath,
    /// The mission logic's statistics.
    pub stats: firmware::mission::MissionStats,
    /// Every failsafe entered during the flight (`FailsafeMonitor::entered`).
    pub failsafes: firmware::failsafe::FailsafeSet,
}

/// The firmware end of a cave mission: a [`Pilot`] (ticks, commands, what the firmware
/// reports of itself) that also serves the firmware's range sensors and reports the
/// mission's progress.
pub trait CaveEnd: Pilot {
    /// Arms and starts the mission toward `goal`, m, as `start` says.
    fn start_mission(&mut self, goal: [f64; 3], start: MissionStart) -> Result<(), SimError>;
    /// The mission's progress after the last tick; the nodes (voxels) the vehicle reached
    /// and scanned from since the last call are appended to `nodes`.
    fn poll(&mut self, nodes: &mut Vec<[i32; 3]>) -> CaveProgress;
    /// Ends the flight (stops the firmware, flushes logs) and reads the firmware's records.
    fn finish(&mut self) -> Result<CaveRecord, MissionSetupError>;
}

impl CaveRecord {
    /// The records of `autopilot`.
    pub fn of<
        M: firmware::planning::graph::EdgeCostModel,
        const N: usize,
        const E: usize,
        const D: usize,
    >(
        autopilot: &firmware::autopilot::Autopilot<M, N, E, D>,
    ) -> Self {
        CaveRecord {
            outcome: autopilot.outcome(),
            flown: autopilot.flown(),
            stats: autopilot.mission().stats(),
            failsafes: autopilot.flight().failsafe().entered(),
        }
    }
}

/// A cave mission flown by [`fly`].
#[derive(Debug)]
pub struct Flown {
    /// The figures of the mission.
    pub result: MissionResult,
    /// Trace (empty unless requested).
    pub trace: Vec<MissionSample>,
    /// Node voxels reached, in order.
    pub nodes: Vec<[i32; 3]>,
    /// The firmware's records.
    pub record: CaveRecord,
    /// Why the link failed, when the mission ended on [`Outcome::LinkFailed`].
    pub link_error: Option<String>,
}

/// Flies a cave mission to `goal`, m, over `end` in the cave whose rock is `truth`: aligns on
/// the stand for [`ALIGNMENT_TICKS`], starts, then ticks until the vehicle fails (the
/// recorder's reasons: collision, battery, time limit, non-finite state), the link fails, or
/// the firmware reports the mission over and the vehicle is at rest.
pub fn fly<E: CaveEnd + ?Sized>(
    end: &mut E,
    truth: &firmware::planning::voxel::VoxelMap,
    goal: [f64; 3],
    start: MissionStart,
    options: &MissionOptions,
) -> Result<Flown, MissionSetupError> {
    let setup = |e: SimError| MissionSetupError::Setup(e.to_string());
    let wall = std::time::Instant::now();
    for _ in 0..ALIGNMENT_TICKS {
        end.advance_clamped().map_err(setup)?;
    }
    end.start_mission(goal, start).map_err(setup)?;

    let mut recorder = Recorder::new(end.hardware(), options);
    let mut nodes = Vec::new();
    let mut link_error = None;
    let failure = loop {
        if let Err(e) = end.advance() {
            link_error = Some(e.to_string());
            break Some(Outcome::LinkFailed);
        }
        let progress = end.poll(&mut nodes);
        let sample = || {
            let view = end.view();
            FirmwareSample {
                estimate: view.position,
                setpoint: view.setpoint.map_or([f64::NAN; 3], |s| s[0]),
                replans: progress.replans,
            }
        };
        if let Some(reason) = recorder.after_tick(end.hardware(), truth, sample) {
            break Some(reason);
        }
        if progress.over && end.hardware().physics.state().velocity.norm() < AT_REST_MPS {
            break None;
        }
    };
    let record = end.finish()?;
    let reason = failure.or(record.outcome).unwrap_or(Outcome::Stopped);
    let result = recorder.result(end.hardware(), reason, record.flown, record.stats, wall);
    Ok(Flown {
        result,
        trace: std::mem::take(&mut recorder.trace),
        nodes,
        record,
        link_error,
    })
}
