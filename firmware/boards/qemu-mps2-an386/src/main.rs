//! The planner's worst stack use, measured on an emulated Cortex-M4F (QEMU `mps2-an386`,
//! 4 MiB of SRAM: room for the planner and its construction temporaries, which the
//! STM32F405's 128 KiB are not).
//!
//! Two `Mission<EnergyTable>` runs over the measurement cave (`cave.rs`), each driven node to
//! node by a kinematic executor as `tools plan` does: a range scan at every node reached, the
//! first rock met on an edge reported as an obstacle seen. Run `default` has `tools plan`'s
//! roadmap density; run `full-roadmap` starts with the roadmap at its capacity, so the edge
//! case has to recycle nodes. Every call into the mission runs on freshly painted stack
//! (`watermark.rs`); the report gives, per kind of planning step, the deepest stack it reached
//! below its caller and its virtual time (`clock.rs`), and the mission's outcome and counters,
//! over semihosting, one `key=value` line each. QEMU then exits with success, or with failure
//! when a run could not be measured (`docs/qemu.md`, "The measurement board").
#![no_std]
#![no_main]

mod cave;
mod clock;
mod watermark;

use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicBool, Ordering};

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use firmware::mission::{Mission, MissionConfig, MissionStatus, Waypoint};
use firmware::outcome::Outcome;
use firmware::planning::dstar::NodeId;
use firmware::planning::energy::EnergyTable;
use firmware::planning::graph::{BOARD_ROADMAP_NODES, BoardRoadmap, CostPolicy, VehicleMode};
use firmware::planning::planner::{PATH_CAPACITY, Planner};
use firmware::planning::prm::build_roadmap;
use heapless::Vec;
use panic_semihosting as _;
use rand::SeedableRng;
use rand_pcg::Pcg32;
use watermark::{Watermark, WatermarkError};

/// The stop-stop energy table the flight firmware embeds (`firmware/data/energy-table.bin`).
static ENERGY_TABLE: &[u8] = include_bytes!("../../../data/energy-table.bin");

/// r_MaxEdge, m (`sitl::scenario::DEFAULT_R_MAX_EDGE_M`).
const R_MAX_EDGE_M: f32 = 4.0;
/// D* Lite queue pops per planning tick (`sitl::scenario::DEFAULT_TICK_BUDGET`).
const TICK_BUDGET: u32 = 2_000;
/// Seed of the roadmap's sampling and of PRM on the go.
const SEED: u64 = 2;
/// Planning ticks after which a run is abandoned (a bug guard).
const TICK_LIMIT: u32 = 100_000;
/// Iterations of the two-instruction loop that calibrates the virtual clock.
const CALIBRATION_ITERATIONS: u32 = 1_000_000;
/// Painted window for the construction, bytes (it moves the ~110 KB planner by value).
const CONSTRUCTION_WINDOW: usize = 1024 * 1024;
/// Painted window for every mission call, bytes (twice the STM32F405's 64 KiB CCM).
const CALL_WINDOW: usize = 128 * 1024;

/// One mission of the measurement.
#[derive(Debug, Clone, Copy)]
struct RunSpec {
    name: &'static str,
    /// Nodes of the pre-processed roadmap.
    roadmap_nodes: usize,
}

const RUNS: [RunSpec; 2] = [
    // `tools plan`'s density (`sitl::scenario::DEFAULT_HYBRID_NODES`): room for PRM on the go
    // and the edge case's chains.
    RunSpec {
        name: "default",
        roadmap_nodes: 640,
    },
    // With the start and the goal the roadmap holds BOARD_ROADMAP_NODES: PRM on the go adds nothing and
    // every node of an edge-case chain has to recycle one inside confirmed rock.
    RunSpec {
        name: "full-roadmap",
        roadmap_nodes: BOARD_ROADMAP_NODES - 2,
    },
];

/// The mission with its planner (map, roadmap, lattice, D* Lite): a static, off the stack.
#[allow(unsafe_code)]
static mut MISSION: MaybeUninit<Mission<EnergyTable<'static>>> = MaybeUninit::uninit();
static MISSION_TAKEN: AtomicBool = AtomicBool::new(false);

/// The mission's storage, once.
fn mission_storage() -> Option<&'static mut MaybeUninit<Mission<EnergyTable<'static>>>> {
    if MISSION_TAKEN.swap(true, Ordering::AcqRel) {
        return None;
    }
    #[allow(unsafe_code)]
    // SAFETY: the flag hands the storage out at most once, so this is its only reference.
    Some(unsafe { &mut *core::ptr::addr_of_mut!(MISSION) })
}

/// The kinds of planning step, as the report names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Ticks until the first plan: D* Lite's initial search.
    InitialSearch,
    /// `Mission::reached`: D* Lite's start moves, the scan updates the map, the touched edges
    /// are re-priced, PRM on the go adds nodes.
    ScanUpdate,
    /// `Mission::obstacle_seen`: a rock met on an edge confirmed, its edges re-priced.
    ObstacleReport,
    /// Ticks of a D* Lite re-plan after a map update (or toward the start).
    Replan,
    /// Ticks of the edge case: the lattice search and the trace of its chain into nodes
    /// (recycling nodes when the roadmap is full).
    EdgeCase,
    /// `Planner::path`: the whole path extracted (for a ground station).
    PathExtraction,
}

impl Step {
    const ALL: [Step; 6] = [
        Step::InitialSearch,
        Step::ScanUpdate,
        Step::ObstacleReport,
        Step::Replan,
        Step::EdgeCase,
        Step::PathExtraction,
    ];

    fn name(self) -> &'static str {
        match self {
            Step::InitialSearch => "initial-search",
            Step::ScanUpdate => "scan-update",
            Step::ObstacleReport => "obstacle-report",
            Step::Replan => "replan",
            Step::EdgeCase => "edge-case",
            Step::PathExtraction => "path-extraction",
        }
    }

    fn index(self) -> usize {
        Step::ALL.iter().position(|&s| s == self).unwrap_or(0)
    }
}

/// Worst stack use, call count and virtual time of one kind of step.
#[derive(Debug, Clone, Copy, Default)]
struct Mark {
    stack_bytes: usize,
    calls: u32,
    max_ns: u64,
    total_ns: u64,
}

/// Everything one run measured besides the mission's own statistics.
#[derive(Debug, Default)]
struct Report {
    marks: [Mark; Step::ALL.len()],
    construction_bytes: usize,
    ticks: u32,
    edge_case_runs: u32,
    nodes_added_on_the_go: usize,
    nodes_added_by_edge_case: usize,
    paths_extracted: u32,
    longest_path: usize,
}

impl Report {
    fn worst(&self) -> usize {
        self.marks.iter().map(|m| m.stack_bytes).max().unwrap_or(0)
    }
}

/// Why a run could not be measured.
#[derive(Debug)]
enum Failure {
    EnergyTable(firmware::planning::energy::EnergyTableError),
    Map(firmware::planning::voxel::MapError),
    Roadmap(firmware::planning::graph::InsertError),
    Mission(firmware::mission::MissionError),
    Watermark(WatermarkError),
    StorageTaken,
    TickLimit,
}

impl core::fmt::Display for Failure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Failure::EnergyTable(e) => write!(f, "energy table: {e}"),
            Failure::Map(e) => write!(f, "prior map: {e:?}"),
            Failure::Roadmap(e) => write!(f, "roadmap: {e}"),
            Failure::Mission(e) => write!(f, "mission start and goal: {e:?}"),
            Failure::Watermark(WatermarkError::WindowTooLarge) => {
                f.write_str("the painted window reaches into the statics")
            }
            Failure::Watermark(WatermarkError::WindowExhausted) => {
                f.write_str("a step used the whole painted window")
            }
            Failure::StorageTaken => f.write_str("the mission's storage was taken twice"),
            Failure::TickLimit => write!(f, "no end after {TICK_LIMIT} ticks"),
        }
    }
}

impl From<WatermarkError> for Failure {
    fn from(e: WatermarkError) -> Self {
        Failure::Watermark(e)
    }
}

#[entry]
fn main() -> ! {
    let code = match run_all() {
        Ok(()) => debug::EXIT_SUCCESS,
        Err(failure) => {
            hprintln!("planner_stack: FAILED {}", failure);
            debug::EXIT_FAILURE
        }
    };
    debug::exit(code);
    loop {
        cortex_m::asm::wfi();
    }
}

fn run_all() -> Result<(), Failure> {
    hprintln!(
        "planner_stack: board=mps2-an386 cave={}x{}x{} last_air_layer={} r_max_edge_m={} tick_budget={} mission_bytes={} flight_stack_bytes={}",
        cave::DIMS[0],
        cave::DIMS[1],
        cave::DIMS[2],
        cave::LAST_AIR_LAYER,
        R_MAX_EDGE_M,
        TICK_BUDGET,
        core::mem::size_of::<Mission<EnergyTable<'static>>>(),
        core::mem::size_of::<firmware::flight::FlightStack>()
    );
    clock::start();
    // The yardstick: under `-icount shift=0` one virtual ns per instruction.
    let begin = clock::now();
    clock::spin(CALIBRATION_ITERATIONS);
    hprintln!(
        "planner_stack: calibration instructions={} ns={}",
        2 * CALIBRATION_ITERATIONS,
        clock::elapsed_ns(begin, clock::now())
    );
    let model = EnergyTable::parse(ENERGY_TABLE).map_err(Failure::EnergyTable)?;
    let storage = mission_storage().ok_or(Failure::StorageTaken)?;
    let (mut worst, mut construction) = (0, 0);
    for spec in RUNS {
        let report = fly(storage, spec, model)?;
        worst = worst.max(report.worst());
        construction = construction.max(report.construction_bytes);
    }
    hprintln!(
        "planner_stack: overall stack_bytes={} construction_stack_bytes={}",
        worst,
        construction
    );
    Ok(())
}

/// The prior map, the PRM over it and the mission from [`cave::START`] to [`cave::GOAL`].
#[inline(never)]
fn build_mission(
    model: EnergyTable<'static>,
    roadmap_nodes: usize,
) -> Result<Mission<EnergyTable<'static>>, Failure> {
    let map = cave::prior_map().map_err(Failure::Map)?;
    let mut roadmap = BoardRoadmap::new(
        &map,
        R_MAX_EDGE_M,
        VehicleMode::Hybrid,
        CostPolicy::Modified,
        &model,
    );
    let mut rng = Pcg32::seed_from_u64(SEED);
    build_roadmap(&mut roadmap, &map, &model, roadmap_nodes, &mut rng).map_err(Failure::Roadmap)?;
    let planner = Planner::new(map, roadmap, model, SEED);
    Mission::new(planner, cave::START, cave::GOAL, MissionConfig::default())
        .map_err(Failure::Mission)
}

/// Runs `f` (one call into the mission) on painted stack and books it under `step`.
fn measured<R>(
    marks: &Watermark,
    report: &mut Report,
    step: impl FnOnce(&R) -> Step,
    f: impl FnOnce() -> R,
) -> Result<R, Failure> {
    let ((result, ns), bytes) = marks.measure(|| {
        let begin = clock::now();
        let result = f();
        (result, clock::elapsed_ns(begin, clock::now()))
    })?;
    if let Some(mark) = report.marks.get_mut(step(&result).index()) {
        mark.stack_bytes = mark.stack_bytes.max(bytes);
        mark.calls += 1;
        mark.max_ns = mark.max_ns.max(ns);
        mark.total_ns += ns;
    }
    Ok(result)
}

/// Builds the mission of `spec` into `storage` and flies it to its end.
fn fly(
    storage: &mut MaybeUninit<Mission<EnergyTable<'static>>>,
    spec: RunSpec,
    model: EnergyTable<'static>,
) -> Result<Report, Failure> {
    let mut report = Report::default();
    let construction = Watermark::new(CONSTRUCTION_WINDOW)?;
    let (built, bytes) = construction.measure(|| build_mission(model, spec.roadmap_nodes))?;
    report.construction_bytes = bytes;
    // Every field of a mission is plain data: overwriting the previous run's drops nothing.
    let mission = storage.write(built?);

    let marks = Watermark::new(CALL_WINDOW)?;
    let range = mission.config().sensor_range_m;
    let origin = mission.origin();
    let at_origin = cave::scan(origin.voxel, range);
    measured(
        &marks,
        &mut report,
        |_| Step::ScanUpdate,
        || mission.reached(origin.node, &at_origin),
    )?;
    let mut planned = false;
    let mut in_edge_case = false;
    let status = loop {
        report.ticks += 1;
        if report.ticks > TICK_LIMIT {
            return Err(Failure::TickLimit);
        }
        let status = plan_tick(&marks, &mut report, mission, planned, &mut in_edge_case)?;
        let next = match status {
            MissionStatus::Planning => continue,
            MissionStatus::Ready { next } | MissionStatus::Returning { next } => next,
            done => break done,
        };
        planned = true;
        fly_leg(&marks, &mut report, mission, next[0], range)?;
    };
    print_run(spec, mission, status, &report);
    Ok(report)
}

/// One planning tick, measured as the initial search, a re-plan or an edge-case step.
fn plan_tick(
    marks: &Watermark,
    report: &mut Report,
    mission: &mut Mission<EnergyTable<'static>>,
    planned: bool,
    in_edge_case: &mut bool,
) -> Result<MissionStatus, Failure> {
    let edge_ticks = mission.stats().edge_case_ticks;
    let nodes = mission.planner().roadmap().live_node_count();
    let (status, edge_case) = measured(
        marks,
        report,
        |&(_, edge_case)| match (edge_case, planned) {
            (true, _) => Step::EdgeCase,
            (false, false) => Step::InitialSearch,
            (false, true) => Step::Replan,
        },
        || {
            let status = mission.tick(TICK_BUDGET);
            (status, mission.stats().edge_case_ticks > edge_ticks)
        },
    )?;
    if edge_case {
        report.nodes_added_by_edge_case += mission
            .planner()
            .roadmap()
            .live_node_count()
            .saturating_sub(nodes);
        if !*in_edge_case {
            report.edge_case_runs += 1;
        }
    }
    *in_edge_case = edge_case;
    Ok(status)
}

/// Extracts the path, then flies to `next`: an obstacle report when rock lies between, else a
/// scan update at the node reached.
fn fly_leg(
    marks: &Watermark,
    report: &mut Report,
    mission: &mut Mission<EnergyTable<'static>>,
    next: Waypoint,
    range: f32,
) -> Result<(), Failure> {
    let path = measured(
        marks,
        report,
        |_| Step::PathExtraction,
        || {
            let mut path: Vec<NodeId, PATH_CAPACITY> = Vec::new();
            mission.planner().path(&mut path).map(|()| path.len())
        },
    )?;
    if let Ok(len) = path {
        report.paths_extracted += 1;
        report.longest_path = report.longest_path.max(len);
    }
    let (from, to) = (mission.current().voxel, next.voxel);
    match cave::rock_between(from, to) {
        Some(rock) => measured(
            marks,
            report,
            |_| Step::ObstacleReport,
            || mission.obstacle_seen(rock),
        )?,
        None => {
            let at = cave::scan(to, range);
            let nodes = mission.planner().roadmap().live_node_count();
            measured(
                marks,
                report,
                |_| Step::ScanUpdate,
                || mission.reached(next.node, &at),
            )?;
            report.nodes_added_on_the_go += mission
                .planner()
                .roadmap()
                .live_node_count()
                .saturating_sub(nodes);
        }
    }
    Ok(())
}

fn print_run(
    spec: RunSpec,
    mission: &Mission<EnergyTable<'static>>,
    status: MissionStatus,
    report: &Report,
) {
    let name = spec.name;
    let stats = mission.stats();
    hprintln!(
        "planner_stack: run={} roadmap_nodes={} construction_stack_bytes={}",
        name,
        spec.roadmap_nodes,
        report.construction_bytes
    );
    hprintln!(
        "planner_stack: run={} counters ticks={} replans={} path_changes={} nodes_initial={} nodes_final={} nodes_added_on_the_go={} nodes_added_by_edge_case={} nodes_recycled={} nodes_visited={} obstacles_reported={} edge_case_ticks={} edge_case_runs={} paths_extracted={} longest_path={} medium_changes={} expansions_total={} expansions_initial={} expansions_max_replan={}",
        name,
        report.ticks,
        stats.replans,
        stats.path_changes,
        stats.nodes_initial,
        stats.nodes_final,
        report.nodes_added_on_the_go,
        report.nodes_added_by_edge_case,
        mission.planner().nodes_recycled(),
        stats.nodes_visited,
        stats.obstacles_reported,
        stats.edge_case_ticks,
        report.edge_case_runs,
        report.paths_extracted,
        report.longest_path,
        stats.medium_changes,
        stats.expansions_total,
        stats.expansions_initial,
        stats.expansions_max_replan
    );
    for (step, mark) in Step::ALL.iter().zip(report.marks.iter()) {
        hprintln!(
            "planner_stack: run={} step={} stack_bytes={} calls={} max_ns={} total_ns={}",
            name,
            step.name(),
            mark.stack_bytes,
            mark.calls,
            mark.max_ns,
            mark.total_ns
        );
    }
    hprintln!("planner_stack: run={} stack_bytes={}", name, report.worst());
    let at_start = mission.current() == mission.origin();
    let capacity = stats.capacity_exceeded.map_or("none", |c| c.name());
    match Outcome::of_mission(status, at_start) {
        Some(outcome) => hprintln!(
            "planner_stack: run={} capacity_exceeded={} outcome={}",
            name,
            capacity,
            outcome
        ),
        None => hprintln!(
            "planner_stack: run={} capacity_exceeded={} outcome=none ({:?})",
            name,
            capacity,
            status
        ),
    }
}
