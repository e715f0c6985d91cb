//! The cave mission with the firmware behind MAVLink: the firmware [`CaveVehicle`] (the cave
//! autopilot as its flight program) in this process or in a thread at the far end of a socket,
//! the simulator answering its range requests from the cave's truth and starting the mission
//! as a ground station would (or waiting for one).

use super::harness::{self, CaveEnd, CaveProgress, CaveRecord, MissionStart};
use super::setup::{Prepared, TruthSensors, prepare};
use super::{MissionOptions, MissionRun, MissionSetupError, MissionSpec, unsupported_link};
use crate::linked::LinkedSimulation;
use crate::sim::{FirmwareView, Pilot, SimError, SimulatedHardware};
use firmware::commander::Command;
use firmware::link::FlightState;
use shared::mavlink::aqwua::{AQWUA_RANGE_PROBE_DATA, AqwuaRangeRequestKind};

/// The firmware vehicle of a cave mission.
pub type CaveVehicle = firmware::link::Vehicle<
    firmware::link::CaveProgram<firmware::planning::energy::EdgeEnergy<'static>>,
>;

/// What the firmware recorded of a linked mission, read from it after the flight (as from
/// its onboard log): the mission's records and the link's counters.
#[derive(Debug, Clone, Copy)]
pub struct FirmwareRecord {
    /// The mission's records (outcome, flown path, statistics, failsafes).
    pub mission: CaveRecord,
    /// Range readings over the link.
    pub ranges: firmware::link::RangeLinkStats,
    /// Lockstep counters of the firmware side.
    pub lockstep: firmware::link::vehicle::LockstepStats,
    /// The firmware endpoint's counters.
    pub link: firmware::link::LinkStats,
}

impl FirmwareRecord {
    fn of(vehicle: &CaveVehicle) -> Self {
        let program = vehicle.program();
        FirmwareRecord {
            mission: CaveRecord::of(program.autopilot()),
            ranges: program.ranges().stats(),
            lockstep: vehicle.lockstep_stats(),
            link: vehicle.link_stats(),
        }
    }
}

/// A mission flown over MAVLink.
#[derive(Debug)]
pub struct LinkedMissionRun {
    /// The mission, as [`run`] reports it.
    pub run: MissionRun,
    /// The simulator's lockstep counters.
    pub lockstep: crate::link::LockstepCounters,
    /// The firmware's records.
    pub firmware: FirmwareRecord,
    /// What the injected link faults did (none without link faults).
    pub link_faults: Option<crate::link::FaultCounters>,
    /// What the scripted ground station had to repeat.
    pub script: crate::linked::ScriptCounters,
    /// Why the link failed, when the mission ended on [`Outcome::LinkFailed`].
    pub link_error: Option<String>,
}

/// Where the firmware of a linked mission runs.
enum FirmwareEnd {
    /// In this process, called by the transport.
    InProcess(std::sync::Arc<std::sync::Mutex<CaveVehicle>>),
    /// In a thread at the far end of a socket.
    Thread {
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
        handle: std::thread::JoinHandle<Result<FirmwareRecord, String>>,
    },
}

/// Stack of the firmware thread: the vehicle is built on the heap, but the autopilot's
/// planning works on large stack frames in debug builds.
const FIRMWARE_THREAD_STACK: usize = 64 << 20;

impl FirmwareEnd {
    /// Starts the firmware for `link` and returns the simulator's end of the transport. For
    /// UDP and TCP the firmware runs in a thread that connects to the simulator's socket, so
    /// every byte crosses the operating system's network stack.
    fn start(
        link: &crate::link::LinkSpec,
        vehicle: Box<CaveVehicle>,
        store: Option<crate::storage::FileStore>,
    ) -> Result<(Box<dyn crate::link::Transport>, FirmwareEnd), MissionSetupError> {
        use crate::link::{InProcess, LinkSpec, Tcp, Transport, TransportError, Udp};
        use crate::linked::CONNECT_TIMEOUT;
        let setup = |e: TransportError| MissionSetupError::Setup(e.to_string());
        type Connect = Box<dyn FnOnce() -> Result<Box<dyn Transport>, TransportError> + Send>;
        let thread = |connect: Connect,
                      mut vehicle: Box<CaveVehicle>,
                      mut store: Option<crate::storage::FileStore>| {
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let flag = stop.clone();
            let handle = std::thread::Builder::new()
                .name("firmware".into())
                .stack_size(FIRMWARE_THREAD_STACK)
                .spawn(move || {
                    let mut transport = connect().map_err(|e| e.to_string())?;
                    crate::link::serve_vehicle(
                        &mut *vehicle,
                        transport.as_mut(),
                        &flag,
                        store.as_mut(),
                    )
                    .map_err(|e| e.to_string())?;
                    Ok(FirmwareRecord::of(&vehicle))
                })
                .map_err(|e| MissionSetupError::Setup(format!("firmware thread: {e}")))?;
            Ok::<_, MissionSetupError>(FirmwareEnd::Thread { stop, handle })
        };
        match link {
            LinkSpec::InProcess => {
                let shared = std::sync::Arc::new(std::sync::Mutex::new(*vehicle));
                Ok((
                    Box::new(InProcess::shared(shared.clone()).with_store(store)),
                    FirmwareEnd::InProcess(shared),
                ))
            }
            LinkSpec::Udp(addr) => {
                let mut udp = Udp::bind(addr).map_err(setup)?;
                let local = udp.local_addr().map_err(setup)?.to_string();
                let end = thread(
                    Box::new(move || Ok(Box::new(Udp::connect(&local)?) as Box<dyn Transport>)),
                    vehicle,
                    store,
                )?;
                udp.wait_for_peer(CONNECT_TIMEOUT).map_err(setup)?;
                Ok((Box::new(udp), end))
            }
            LinkSpec::Tcp(addr) => {
                let listener = std::net::TcpListener::bind(addr)
                    .map_err(|e| MissionSetupError::Setup(format!("listening on {addr}: {e}")))?;
                let local = listener
                    .local_addr()
                    .map_err(|e| MissionSetupError::Setup(e.to_string()))?
                    .to_string();
                let end = thread(
                    Box::new(move || Ok(Box::new(Tcp::connect(&local)?) as Box<dyn Transport>)),
                    vehicle,
                    store,
                )?;
                let tcp = Tcp::accept(&listener, CONNECT_TIMEOUT).map_err(setup)?;
                Ok((Box::new(tcp), end))
            }
            other => Err(MissionSetupError::Unsupported(
                unsupported_link(other).unwrap_or_default().to_string(),
            )),
        }
    }

    /// Stops the firmware (the simulator's end is closed) and reads its records.
    fn finish(self) -> Result<FirmwareRecord, String> {
        match self {
            FirmwareEnd::InProcess(vehicle) => vehicle
                .lock()
                .map(|v| FirmwareRecord::of(&v))
                .map_err(|_| "the in-process firmware panicked".to_string()),
            FirmwareEnd::Thread { stop, handle } => {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                handle
                    .join()
                    .map_err(|_| "the firmware thread panicked".to_string())?
            }
        }
    }
}

/// The voxel of a range request's wire coordinates.
fn wire_voxel([i, j, k]: [i16; 3]) -> firmware::planning::voxel::Voxel {
    firmware::planning::voxel::Voxel::new(i32::from(i), i32::from(j), i32::from(k))
}

/// The linked firmware end of a cave mission: the simulator's side of the link, the range
/// sensors it answers the firmware's requests from, and the firmware's end.
struct LinkedCave<'a> {
    sim: LinkedSimulation,
    sensors: TruthSensors<'a>,
    firmware: Option<FirmwareEnd>,
    /// The firmware's records, once finished.
    record: Option<FirmwareRecord>,
    /// The last sweep answered (a resent request has the same seq).
    last_sweep: Option<u16>,
    /// Nodes swept from since the last poll.
    swept: Vec<[i32; 3]>,
    /// The HEARTBEAT said "Mission" since the start.
    mission_seen: bool,
}

impl LinkedCave<'_> {
    /// Answers the firmware's range requests from the cave's truth: a sweep with
    /// AQWUA_RANGE_SCAN (sent with the next tick), a probe with AQWUA_RANGE_PROBE.
    fn serve_ranges(&mut self) -> Result<(), SimError> {
        self.sensors.time_us = self.sim.hardware.time_us;
        for request in self.sim.take_range_requests() {
            let from = wire_voxel(request.origin);
            if request.kind == AqwuaRangeRequestKind::AQWUA_RANGE_REQUEST_SWEEP {
                if self.last_sweep != Some(request.seq) {
                    self.last_sweep = Some(request.seq);
                    self.swept.push(from.to_array());
                }
                self.sim.deliver_range_scan(self.sensors.scan(from));
            } else {
                let rock = self.sensors.first_rock(from, wire_voxel(request.to));
                let answer = AQWUA_RANGE_PROBE_DATA {
                    time_usec: self.sim.hardware.time_us,
                    origin: request.origin,
                    to: request.to,
                    obstacle: rock.map_or([0; 3], |v| {
                        [v.i, v.j, v.k].map(|c| c.clamp(-32768, 32767) as i16)
                    }),
                    seq: request.seq,
                    hit: u8::from(rock.is_some()),
                };
                self.sim.deliver_sensor_message(&answer)?;
            }
        }
        Ok(())
    }
}

impl Pilot for LinkedCave<'_> {
    fn hardware(&self) -> &SimulatedHardware {
        &self.sim.hardware
    }

    /// Answers the range requests of the last tick, then ticks.
    fn advance(&mut self) -> Result<(), SimError> {
        self.serve_ranges()?;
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

impl CaveEnd for LinkedCave<'_> {
    fn start_mission(&mut self, goal: [f64; 3], start: MissionStart) -> Result<(), SimError> {
        match start {
            MissionStart::Scripted => {
                self.sim.arm()?;
                self.sim.fly_to(goal)
            }
            MissionStart::WaitForGcs => {
                self.sim.upload_mission(&[goal])?;
                self.sim
                    .wait_for_mission_start(goal, crate::maneuver::GCS_WAIT_LIMIT)
                    .map(|_| ())
            }
        }
    }

    /// The re-plans from AQWUA_PLANNER_STATUS; the mission is over when the HEARTBEAT leaves
    /// the mission state for Hold. Over a slow or lossy link the HEARTBEAT that says
    /// "Mission" can come after the start's ack: a Hold before it is the state from before
    /// the start.
    fn poll(&mut self, nodes: &mut Vec<[i32; 3]>) -> CaveProgress {
        nodes.append(&mut self.swept);
        let state = self.sim.flight_state();
        if state == Some(FlightState::Mission as u32) {
            self.mission_seen = true;
        }
        CaveProgress {
            replans: self.sim.planner_replans(),
            over: self.mission_seen && state == Some(FlightState::Hold as u32),
        }
    }

    fn finish(&mut self) -> Result<CaveRecord, MissionSetupError> {
        self.sim
            .finish()
            .map_err(|e| MissionSetupError::Setup(e.to_string()))?;
        let firmware = self
            .firmware
            .take()
            .ok_or_else(|| MissionSetupError::Setup("the firmware was already stopped".into()))?;
        let record = firmware.finish().map_err(MissionSetupError::Setup)?;
        self.record = Some(record);
        Ok(record.mission)
    }
}

/// Flies one cave mission with the firmware behind MAVLink: the [`CaveVehicle`] (the
/// autopilot as its flight program) over `link.link` in lockstep. The simulator answers the
/// firmware's range requests from the cave's truth (AQWUA_RANGE_SCAN, AQWUA_RANGE_PROBE),
/// starts the mission as a ground station would (or waits for one), and stops when the
/// vehicle reports the mission over and is at rest.
pub fn run_linked(
    spec: &MissionSpec,
    options: &MissionOptions,
    link: &crate::linked::LinkOptions,
    start: MissionStart,
) -> Result<LinkedMissionRun, MissionSetupError> {
    use firmware::cave::CaveMission;
    use firmware::link::{LinkRanges, Vehicle};

    if let Some(why) = unsupported_link(&link.link) {
        return Err(MissionSetupError::Unsupported(why.to_string()));
    }
    if options.roadmap != super::RoadmapCapacity::Board {
        return Err(MissionSetupError::Unsupported(format!(
            "a mission over MAVLink flies the board's roadmap capacity ({} nodes); use --link direct",
            firmware::planning::graph::BOARD_ROADMAP_NODES
        )));
    }
    let Prepared {
        scenario,
        autopilot,
        config,
        initial,
    } = prepare(spec, options)?;
    let mut vehicle: Box<CaveVehicle> = Box::new(Vehicle::new(CaveMission::new(
        *autopilot,
        LinkRanges::default(),
    )));
    let store = crate::linked::configure_firmware(&mut *vehicle, link)
        .map_err(|e| MissionSetupError::Setup(e.to_string()))?;
    let (transport, firmware) = FirmwareEnd::start(&link.link, vehicle, store)?;
    let (sim, link_faults) =
        LinkedSimulation::new_with_faults(&config, initial, transport, link, &options.faults)
            .map_err(|e| MissionSetupError::Setup(e.to_string()))?;
    let mut end = LinkedCave {
        sim,
        sensors: TruthSensors {
            truth: &scenario.truth,
            range_m: options.scenario.mission.sensor_range_m,
            faults: options.faults.range_faults(spec.seed),
            time_us: 0,
        },
        firmware: Some(firmware),
        record: None,
        last_sweep: None,
        swept: Vec::new(),
        mission_seen: false,
    };
    let goal = scenario.prior.voxel_centre_m(scenario.goal).map(f64::from);
    let flown = harness::fly(&mut end, &scenario.truth, goal, start, options)?;
    let lockstep = end.sim.link().counters();
    let script = end.sim.script_counters();
    let record = end
        .record
        .ok_or_else(|| MissionSetupError::Setup("the firmware left no record".into()))?;
    drop(end);
    Ok(LinkedMissionRun {
        run: MissionRun {
            result: flown.result,
            trace: flown.trace,
            scenario,
            nodes: flown.nodes,
            failsafes: record.mission.failsafes,
            stats: record.mission.stats,
        },
        lockstep,
        firmware: record,
        link_faults: link_faults.and_then(|c| c.lock().ok().map(|c| *c)),
        script,
        link_error: flown.link_error,
    })
}
