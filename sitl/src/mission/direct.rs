//! The cave mission with the firmware called directly: the cave autopilot as a
//! [`DirectProgram`] in a [`Simulation`], its range sensors cast against the cave's truth.
//! No MAVLink, no tlog: the campaign's runner.

use super::harness::{self, CaveEnd, CaveProgress, CaveRecord, MissionStart};
use super::setup::{Prepared, TruthSensors, prepare};
use super::{MissionOptions, MissionRun, MissionSetupError, MissionSpec, RoadmapCapacity};
use crate::sim::{DirectProgram, FirmwareView, Pilot, SimError, SimulatedHardware, Simulation};
use firmware::cave::CaveMission;
use firmware::commander::Command;
use firmware::flight::{FlightMode, FlightStack};
use firmware::hal::{MotorOutputs, SensorBus};
use firmware::planning::energy::EdgeEnergy;
use firmware::planning::graph::{
    BOARD_ROADMAP_NODES, LARGE_ROADMAP_NODES, dead_words, edge_pool_chunks,
};

/// The cave application over the truth's range sensors, with a roadmap of capacity `N`,
/// `E`, `D` (`firmware::planning::graph::Roadmap`).
type DirectCaveMission<'a, const N: usize, const E: usize, const D: usize> =
    CaveMission<EdgeEnergy<'static>, TruthSensors<'a>, N, E, D>;

/// Boxed: the autopilot (planner, map, roadmap) is too large to move around on the stack.
impl<'a, const N: usize, const E: usize, const D: usize> DirectProgram
    for Box<DirectCaveMission<'a, N, E, D>>
{
    type Program = DirectCaveMission<'a, N, E, D>;

    fn program(&mut self) -> &mut DirectCaveMission<'a, N, E, D> {
        self
    }

    fn tick(&mut self, hardware: &mut SimulatedHardware) {
        let frame = hardware.read();
        self.ranges_mut().time_us = frame.time_us;
        let command = self.step(&frame);
        hardware.write(&command);
    }

    fn flight(&self) -> &FlightStack {
        CaveMission::flight(self)
    }
}

/// The direct firmware end of a cave mission.
struct DirectCave<'a, const N: usize, const E: usize, const D: usize> {
    sim: Simulation<Box<DirectCaveMission<'a, N, E, D>>>,
    /// Nodes the autopilot reported flown so far.
    reached: u32,
    /// The start node, reported at the first poll.
    start: Option<[i32; 3]>,
}

impl<const N: usize, const E: usize, const D: usize> Pilot for DirectCave<'_, N, E, D> {
    fn hardware(&self) -> &SimulatedHardware {
        &self.sim.hardware
    }

    fn advance(&mut self) -> Result<(), SimError> {
        self.sim.advance()
    }

    fn advance_clamped(&mut self) -> Result<(), SimError> {
        self.sim.advance_clamped()
    }

    fn command(&mut self, command: Command) -> Result<(), SimError> {
        self.sim.command(command)
    }

    fn view(&self) -> FirmwareView {
        self.sim.view()
    }
}

impl<const N: usize, const E: usize, const D: usize> CaveEnd for DirectCave<'_, N, E, D> {
    /// Arms and starts the autopilot's own mission (its goal was built in before take-off);
    /// there is no ground station to wait for.
    fn start_mission(&mut self, _goal: [f64; 3], start: MissionStart) -> Result<(), SimError> {
        if start == MissionStart::WaitForGcs {
            return Err(SimError::Refused(
                "waiting for a ground station needs a MAVLink link".into(),
            ));
        }
        self.command(Command::Arm { force: false })?;
        self.command(Command::StartMission {
            first_item: 0,
            last_item: 0,
            resent: false,
        })
    }

    fn poll(&mut self, nodes: &mut Vec<[i32; 3]>) -> CaveProgress {
        nodes.extend(self.start.take());
        let autopilot = self.sim.firmware.autopilot();
        let flown = autopilot.flown();
        if flown.nodes > self.reached {
            self.reached = flown.nodes;
            nodes.push(autopilot.mission().current().voxel.to_array());
        }
        CaveProgress {
            replans: autopilot.mission().stats().replans,
            over: autopilot.outcome().is_some() && autopilot.flight().mode() == FlightMode::Hold,
        }
    }

    fn finish(&mut self) -> Result<CaveRecord, MissionSetupError> {
        Ok(CaveRecord::of(self.sim.firmware.autopilot()))
    }
}

/// Flies one cave mission in closed loop: the firmware's autopilot (mission logic, D* Lite,
/// trajectory, control) called directly against the simulated vehicle in the cave (the
/// campaign's runner; [`super::run_linked`] flies the same mission behind MAVLink), with the
/// roadmap capacity of `options.roadmap`.
pub fn run(spec: &MissionSpec, options: &MissionOptions) -> Result<MissionRun, MissionSetupError> {
    const BOARD: usize = BOARD_ROADMAP_NODES;
    const LARGE: usize = LARGE_ROADMAP_NODES;
    match options.roadmap {
        RoadmapCapacity::Board => {
            fly_direct::<BOARD, { edge_pool_chunks(BOARD) }, { dead_words(BOARD) }>(spec, options)
        }
        RoadmapCapacity::Large => {
            fly_direct::<LARGE, { edge_pool_chunks(LARGE) }, { dead_words(LARGE) }>(spec, options)
        }
    }
}

/// [`run`] at the roadmap capacity `N`, `E`, `D`.
fn fly_direct<const N: usize, const E: usize, const D: usize>(
    spec: &MissionSpec,
    options: &MissionOptions,
) -> Result<MissionRun, MissionSetupError> {
    let Prepared {
        scenario,
        autopilot,
        config,
        initial,
    } = prepare::<N, E, D>(spec, options)?;
    if options.faults.has(crate::faults::FaultLayer::Link) {
        return Err(MissionSetupError::Setup(
            "link faults need a MAVLink link (--link inproc|udp|tcp), not --link direct".into(),
        ));
    }
    let mut hardware = SimulatedHardware::new(&config, initial)
        .map_err(|e| MissionSetupError::Setup(e.to_string()))?;
    hardware.inject_faults(&options.faults, spec.seed);
    let ranges = TruthSensors {
        truth: &scenario.truth,
        range_m: options.scenario.mission.sensor_range_m,
        faults: options.faults.range_faults(spec.seed),
        time_us: 0,
    };
    let mut end = DirectCave {
        sim: Simulation::with_program(Box::new(CaveMission::new(*autopilot, ranges)), hardware),
        reached: 0,
        start: Some(scenario.start.to_array()),
    };
    let goal = scenario.prior.voxel_centre_m(scenario.goal).map(f64::from);
    let flown = harness::fly(
        &mut end,
        &scenario.truth,
        goal,
        MissionStart::Scripted,
        options,
    )?;
    drop(end);
    Ok(MissionRun {
        result: flown.result,
        trace: flown.trace,
        scenario,
        nodes: flown.nodes,
        failsafes: flown.record.failsafes,
        stats: flown.record.stats,
    })
}
