//! `sitl`: fly the AQWUA firmware in the simulated world.

use clap::{Parser, Subcommand};
use firmware::link::SecretKey;
use firmware::planning::energy::EdgeCost;
use serde_json::json;
use shared::Medium;
use sitl::cli::{exit_bad_input, exit_failure, parse_or_exit, parse_vec3};
use sitl::crossing::{CrossingReport, fly_crossing_with_faults};
use sitl::faults::{FAULT_HELP, FaultPlan};
use sitl::figures::{appendix_figure, write_trace_csv};
use sitl::link::{LinkSpec, ground_station, parse_gcs_address, parse_signing_key};
use sitl::linked::LinkOptions;
use sitl::maneuver::{
    ManeuverError, ManeuverResult, ManeuverSpec, ManeuverStart, fly, fly_linked_report,
};
use sitl::mission::{MissionOptions, MissionSetupError, MissionSpec, MissionStart, Vehicle};
use sitl::qemu::{QemuConfig, QemuError, fly_qemu};
use sitl::report::{
    leg_json, link_json, maneuver_json, print_link_report, print_maneuver, print_mission_link,
};
use sitl::sensors::SensorConfig;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Parser)]
#[command(
    name = "sitl",
    version,
    about = "AQWUA software-in-the-loop: the firmware flies the simulated vehicle"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, clap::Args)]
struct Common {
    /// Turn sensor noise and bias off.
    #[arg(long)]
    ideal_sensors: bool,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
    /// Write the figure(s) as PNG into this directory.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// Write the trace as CSV to this file.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Where the firmware runs: direct (plain function calls, no MAVLink), inproc (the
    /// firmware Vehicle in this process behind full MAVLink encode/decode; the default:
    /// fastest while exercising the link), qemu (the board ELF on an emulated STM32F405),
    /// udp:ADDR, tcp:ADDR or serial:PATH[:BAUD].
    #[arg(long, value_parser = LinkSpec::parse, default_value = "inproc")]
    link: LinkSpec,
    /// Ground station UDP address (IP:PORT) the telemetry goes to; `listen:IP:PORT` to bind
    /// that address and answer the first ground station that sends to it (port 0: the
    /// system picks one, printed as `gcs: listening on IP:PORT`); or `none`. Without it,
    /// telemetry goes to 127.0.0.1:14550 only at `--speed 1` or slower or with
    /// `--wait-for-gcs` (docs/architecture.md).
    #[arg(long, value_parser = parse_gcs_address, value_name = "IP:PORT|listen:IP:PORT|none")]
    gcs: Option<String>,
    /// Simulated seconds per wall-clock second (0.01 to 1000), or `max`.
    #[arg(long, value_parser = parse_speed, default_value = "max", value_name = "FACTOR|max")]
    speed: Speed,
    /// MAVLink 2 signing key, 64 hexadecimal digits (e.g. sha256 of a passphrase): the
    /// in-process firmware requires signed frames from the start, the simulator signs its
    /// own, and a ground station must sign with the same key.
    #[arg(long, value_parser = parse_signing_key, value_name = "HEX")]
    signing_key: Option<SecretKey>,
    /// MAVLink log of the run (both directions); default `run.tlog` in the run's output
    /// folder `out/<run>/`.
    #[arg(long, value_name = "FILE")]
    tlog: Option<PathBuf>,
    /// Inject a fault, KIND[:PARAMS][@START[+DURATION]] (repeatable); `--fault help` lists
    /// the kinds (docs/reliability.md).
    #[arg(long = "fault", value_name = "FAULT")]
    faults: Vec<String>,
    #[command(flatten)]
    firmware: FirmwareArgs,
}

/// The in-process firmware's storage and the link's trust (MAVLink links only).
#[derive(Debug, Clone, Default, clap::Args)]
struct FirmwareArgs {
    /// The firmware's persistent record (signing key, signing clock, parameters) in FILE,
    /// created with mode 0600: restored at start, written while disarmed after a change, as
    /// a flight controller keeps them in a flash sector (docs/reliability.md).
    #[arg(long, value_name = "FILE")]
    storage: Option<PathBuf>,
    /// Mark the link trusted: a ground station may then install or remove the signing key
    /// with SETUP_SIGNING while the vehicle is disarmed (refused and counted otherwise).
    #[arg(long)]
    trusted_link: bool,
}

impl FirmwareArgs {
    /// Exits 2 when a flag is given but the firmware this process runs behind MAVLink is not
    /// on `link` (`direct` has no MAVLink; a remote firmware keeps its own storage).
    fn check_link(&self, link: &LinkSpec, firmware_here: bool) {
        let why = if *link == LinkSpec::Direct {
            "a MAVLink link, not direct"
        } else if !firmware_here {
            "the firmware in this process (inproc), not one at the far end of the link"
        } else {
            return;
        };
        if self.storage.is_some() {
            exit_bad_input(&format!("--storage needs {why}"));
        }
        if self.trusted_link {
            exit_bad_input(&format!("--trusted-link needs {why}"));
        }
    }
}

/// Pacing of a linked run.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Speed(Option<f64>);

fn parse_speed(text: &str) -> Result<Speed, String> {
    sitl::linked::parse_speed(text).map(Speed)
}

/// The link options of a run whose output folder is `out/<run>`.
fn link_options(common: &Common, run: &str, wait_for_gcs: bool) -> Option<LinkOptions> {
    common
        .firmware
        .check_link(&common.link, common.link == LinkSpec::InProcess);
    if common.link == LinkSpec::Direct {
        if common.signing_key.is_some() {
            exit_bad_input("--signing-key needs a MAVLink link, not direct");
        }
        return None;
    }
    let folder = Path::new("out").join(run);
    let tlog = common
        .tlog
        .clone()
        .unwrap_or_else(|| folder.join("run.tlog"));
    ensure_dir(&folder);
    if let Some(dir) = tlog.parent().filter(|d| !d.as_os_str().is_empty()) {
        ensure_dir(dir);
    }
    Some(LinkOptions {
        link: common.link.clone(),
        gcs: ground_station(common.gcs.as_deref(), common.speed.0, wait_for_gcs),
        state_csv: Some(folder.join("state.csv")),
        tlog: Some(tlog),
        speed: common.speed.0,
        signing_key: common.signing_key.clone(),
        storage: common.firmware.storage.clone(),
        trusted_link: common.firmware.trusted_link,
    })
}

#[derive(Debug, Subcommand)]
enum Command {
    /// A stop-stop maneuver from rest in open air or open water (paper appendix).
    Maneuver {
        /// Medium: air or water.
        #[arg(long)]
        medium: Medium,
        /// Start position X,Y,Z in m (h down).
        #[arg(long, value_parser = parse_vec3, default_value = "0,0,0", allow_hyphen_values = true)]
        from: [f64; 3],
        /// Target position X,Y,Z in m (h down).
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        to: [f64; 3],
        /// Stay disarmed on the stand until a ground station arms the vehicle and starts the
        /// mission (its uploaded goal, else --to). Needs a MAVLink link.
        #[arg(long)]
        wait_for_gcs: bool,
        /// Settings of `--link qemu` (processor in the loop on an emulated STM32F405).
        #[command(flatten)]
        qemu: QemuConfig,
        #[command(flatten)]
        common: Common,
    },
    /// A cave mission (paper Sections III-IV): the firmware plans and flies from start to goal
    /// through a cave it only partly knows. `sitl` without a command flies seed 3, air problem,
    /// hybrid vehicle (it dives under a rock wall and surfaces again on the way).
    Mission(MissionArgs),
    /// From 2 m above the surface to 2 m below and back up.
    Crossing {
        #[command(flatten)]
        common: Common,
    },
}

/// The default mission's cave: its air problem is solved by the hybrid vehicle with two
/// surface crossings in a few seconds (README, "Quick start").
const DEFAULT_MISSION_SEED: u64 = 3;

/// Arguments of `sitl mission`.
#[derive(Debug, Clone, clap::Args)]
struct MissionArgs {
    /// Cave seed (the default, 3, shows the hybrid vehicle crossing the surface).
    #[arg(long, default_value_t = DEFAULT_MISSION_SEED)]
    seed: u64,
    /// Endpoints: the air or the water problem of the cave.
    #[arg(long, default_value = "air")]
    problem: Medium,
    /// Vehicle: hybrid, air (air-only) or water (water-only).
    #[arg(long, default_value = "hybrid")]
    vehicle: Vehicle,
    /// Turn sensor noise and bias off.
    #[arg(long)]
    ideal_sensors: bool,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
    /// Output folder (MAVLink log, state CSV, trajectory picture, cave PLY); default
    /// out/mission-<seed>-<problem>-<vehicle>/.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Inject a fault, KIND[:PARAMS][@START[+DURATION]] (repeatable); `--fault help` lists
    /// the kinds (docs/reliability.md).
    #[arg(long = "fault", value_name = "FAULT")]
    faults: Vec<String>,
    /// Stay disarmed on the stand until a ground station arms the vehicle and starts the
    /// mission (the scenario's goal is uploaded beforehand). Needs a MAVLink link.
    #[arg(long)]
    wait_for_gcs: bool,
    #[command(flatten)]
    link: MissionLinkArgs,
    /// Edge cost of the planner: stop-stop (the paper's) or dynamic (the speed at each end
    /// of an edge). Both predictions of the flown path are reported.
    #[arg(long, default_value = "stop-stop")]
    edge_cost: EdgeCost,
}

/// How `sitl mission` reaches the firmware.
#[derive(Debug, Clone, clap::Args)]
struct MissionLinkArgs {
    /// Where the firmware runs: inproc (the firmware Vehicle with the cave autopilot in this
    /// process behind full MAVLink encode/decode; the default), udp:ADDR or tcp:ADDR (the
    /// firmware in a thread at the far end of a socket), or direct (the autopilot called
    /// directly, no MAVLink, no tlog: the campaign's runner). qemu and serial are refused.
    #[arg(long, value_parser = LinkSpec::parse, default_value = "inproc")]
    link: LinkSpec,
    /// Ground station UDP address (IP:PORT) the telemetry goes to; `listen:IP:PORT` to bind
    /// that address and answer the first ground station that sends to it (port 0: the
    /// system picks one, printed as `gcs: listening on IP:PORT`); or `none`. Without it,
    /// telemetry goes to 127.0.0.1:14550 only at `--speed 1` or slower or with
    /// `--wait-for-gcs` (docs/architecture.md).
    #[arg(long, value_parser = parse_gcs_address, value_name = "IP:PORT|listen:IP:PORT|none")]
    gcs: Option<String>,
    /// Simulated seconds per wall-clock second (0.01 to 1000), or `max`.
    #[arg(long, value_parser = parse_speed, default_value = "max", value_name = "FACTOR|max")]
    speed: Speed,
    /// MAVLink log of the run (both directions); default `run.tlog` in the output folder.
    #[arg(long, value_name = "FILE")]
    tlog: Option<PathBuf>,
    /// MAVLink 2 signing key, 64 hexadecimal digits, as for `maneuver`: the firmware requires
    /// signed frames from the start, the simulator signs its own, and a ground station must
    /// sign with the same key.
    #[arg(long, value_parser = parse_signing_key, value_name = "HEX")]
    signing_key: Option<SecretKey>,
    #[command(flatten)]
    firmware: FirmwareArgs,
}

impl Default for MissionLinkArgs {
    fn default() -> Self {
        MissionLinkArgs {
            link: LinkSpec::InProcess,
            gcs: None,
            speed: Speed(None),
            tlog: None,
            signing_key: None,
            firmware: FirmwareArgs::default(),
        }
    }
}

impl Default for MissionArgs {
    fn default() -> Self {
        MissionArgs {
            seed: DEFAULT_MISSION_SEED,
            problem: Medium::Air,
            vehicle: Vehicle::Hybrid,
            ideal_sensors: false,
            json: false,
            out: None,
            faults: Vec::new(),
            wait_for_gcs: false,
            link: MissionLinkArgs::default(),
            edge_cost: EdgeCost::StopStop,
        }
    }
}

/// The plan of the `--fault` values; `help` prints the kinds and exits 0, a bad fault exits
/// 2 with one line naming it.
fn fault_plan(items: &[String]) -> FaultPlan {
    if items.iter().any(|f| f == "help") {
        // A closed pipe (`| head`) is not an error worth a panic.
        let _ = writeln!(std::io::stdout(), "{FAULT_HELP}");
        std::process::exit(0);
    }
    FaultPlan::parse(items).unwrap_or_else(|e| exit_bad_input(&e))
}

fn run_mission(args: &MissionArgs) {
    let spec = MissionSpec {
        seed: args.seed,
        problem: args.problem,
        vehicle: args.vehicle,
    };
    let options = MissionOptions {
        sensors: if args.ideal_sensors {
            SensorConfig::ideal()
        } else {
            SensorConfig::default()
        },
        trace: true,
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        faults: fault_plan(&args.faults),
        edge_cost: args.edge_cost,
        ..MissionOptions::default()
    };
    let link = &args.link;
    if let Some(why) =
        sitl::mission::unsupported_link(&link.link).filter(|_| link.link != LinkSpec::Direct)
    {
        exit_bad_input(why);
    }
    if link.link == LinkSpec::Direct && args.wait_for_gcs {
        exit_bad_input("--wait-for-gcs needs a MAVLink link, not direct");
    }
    if link.link == LinkSpec::Direct && link.signing_key.is_some() {
        exit_bad_input("--signing-key needs a MAVLink link, not direct");
    }
    // A mission's firmware runs in this process (inproc) or in a thread of it (udp, tcp).
    link.firmware.check_link(&link.link, true);
    println!(
        "mission: cave {} , {} problem, {} vehicle",
        args.seed,
        args.problem.name(),
        args.vehicle.name()
    );
    let dir = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "out/mission-{}-{}-{}",
            args.seed,
            args.problem.name(),
            args.vehicle.name()
        ))
    });
    ensure_dir(&dir);
    let (run, linked) = fly_mission(args, &spec, &options, &dir);
    if let Err(e) = sitl::mission_output::write_all(&dir, &run) {
        exit_failure(&anyhow::Error::new(e).context(format!("writing {}", dir.display())));
    }
    let r = &run.result;
    println!(
        "{}: {} in {:.1} s, flown {:.1} m at {:.2} m/s, energy {:.0} J (graph prediction {:.0} J stop-stop, {:.0} J dynamic), {} re-plans, {} medium changes, {} nodes, {:.0}x real time",
        if r.solved { "solved" } else { "NOT solved" },
        r.reason,
        r.duration_s,
        r.path_length_m,
        r.mean_speed_mps,
        r.actual_energy_j,
        r.graph_cost_j,
        r.dynamic_cost_j,
        r.replans,
        r.medium_changes,
        r.nodes_final,
        r.real_time_factor
    );
    print_cave_truth(args.vehicle, &run.scenario);
    let mut json = serde_json::to_value(r).unwrap_or_default();
    if let Some((lockstep, firmware, tlog)) = &linked {
        json["link"] = print_mission_link(&args.link.link, lockstep, firmware, tlog);
    }
    println!("output: {}", dir.display());
    if !options.faults.is_empty() {
        println!("faults: {}", options.faults);
    }
    if args.json {
        println!("{json}");
    }
}

/// A linked mission's counters and its tlog.
type LinkRecord = (
    sitl::link::LockstepCounters,
    sitl::mission::FirmwareRecord,
    PathBuf,
);

/// Flies the mission over the link `args` name (exits on a setup error).
fn fly_mission(
    args: &MissionArgs,
    spec: &MissionSpec,
    options: &MissionOptions,
    dir: &Path,
) -> (sitl::mission::MissionRun, Option<LinkRecord>) {
    let link = &args.link;
    let flown = if link.link == LinkSpec::Direct {
        sitl::mission::run(spec, options).map(|run| (run, None))
    } else {
        let tlog = link.tlog.clone().unwrap_or_else(|| dir.join("run.tlog"));
        if let Some(parent) = tlog.parent().filter(|d| !d.as_os_str().is_empty()) {
            ensure_dir(parent);
        }
        let link_options = LinkOptions {
            link: link.link.clone(),
            gcs: ground_station(link.gcs.as_deref(), link.speed.0, args.wait_for_gcs),
            tlog: Some(tlog.clone()),
            // The mission folder's state.csv is written from the trace below.
            state_csv: None,
            speed: link.speed.0,
            signing_key: link.signing_key.clone(),
            storage: link.firmware.storage.clone(),
            trusted_link: link.firmware.trusted_link,
        };
        let start = if args.wait_for_gcs {
            MissionStart::WaitForGcs
        } else {
            MissionStart::Scripted
        };
        sitl::mission::run_linked(spec, options, &link_options, start).map(|linked| {
            if let Some(why) = &linked.link_error {
                eprintln!("link failed: {why}");
            }
            (linked.run, Some((linked.lockstep, linked.firmware, tlog)))
        })
    };
    match flown {
        Ok(flown) => flown,
        Err(MissionSetupError::Scenario(e)) => exit_bad_input(&e.to_string()),
        Err(MissionSetupError::Unsupported(why)) => exit_bad_input(&why),
        Err(e) => exit_failure(&anyhow::anyhow!("{e}")),
    }
}

/// Whether the cave's truth connects the start and the goal (for the record).
fn print_cave_truth(vehicle: Vehicle, scenario: &sitl::scenario::Scenario) {
    let cave = &scenario.cave;
    let to_cave = |v: firmware::planning::voxel::Voxel| [v.i as usize, v.j as usize, v.k as usize];
    let domain = match vehicle {
        Vehicle::Hybrid => sitl::cave::Domain::Hybrid,
        Vehicle::Air => sitl::cave::Domain::Only(Medium::Air),
        Vehicle::Water => sitl::cave::Domain::Only(Medium::Water),
    };
    let connected = cave.connects(
        to_cave(scenario.start),
        to_cave(scenario.goal),
        domain,
        sitl::cave::Neighbourhood::Face,
    );
    println!(
        "cave truth (flood fill, for the record; the vehicle only knows the prior map): start and goal are {}",
        if connected {
            "connected"
        } else {
            "NOT connected, so 'no path' is the right answer"
        }
    );
}

fn sensors(common: &Common) -> SensorConfig {
    if common.ideal_sensors {
        SensorConfig::ideal()
    } else {
        SensorConfig::default()
    }
}

fn ensure_dir(dir: &Path) {
    if let Err(e) = std::fs::create_dir_all(dir) {
        exit_failure(&anyhow::anyhow!("cannot create {}: {e}", dir.display()));
    }
}

/// The lockstep and link-fault counters of a linked run.
type LinkReport = (sitl::link::LockstepCounters, sitl::link::FaultCounters);

fn run_maneuver(
    medium: Medium,
    from: [f64; 3],
    to: [f64; 3],
    wait_for_gcs: bool,
    common: &Common,
) -> (ManeuverResult, Option<LinkReport>) {
    let mut spec = ManeuverSpec::new(medium, from, to);
    spec.sensors = sensors(common);
    spec.seed = common.seed;
    spec.faults = fault_plan(&common.faults);
    spec.trace_every = if common.plot.is_some() || common.csv.is_some() {
        10
    } else {
        0
    };
    let start = if wait_for_gcs {
        ManeuverStart::WaitForGcs
    } else {
        ManeuverStart::Scripted
    };
    let mut link_report = None;
    let flown = match link_options(common, &format!("maneuver-{}", medium.name()), wait_for_gcs) {
        Some(options) => fly_linked_report(&spec, &options, start).map(|flown| {
            link_report = Some((flown.lockstep, flown.faults));
            flown.result
        }),
        None if wait_for_gcs => exit_bad_input("--wait-for-gcs needs a MAVLink link, not direct"),
        None => fly(&spec),
    };
    let result = match flown {
        Ok(r) => r,
        Err(ManeuverError::OutOfLimits(why)) => exit_bad_input(&why),
        Err(e) => exit_failure(&anyhow::anyhow!("{e}")),
    };
    if let Some(dir) = &common.plot {
        ensure_dir(dir);
        let path = dir.join(format!("maneuver-{}.png", medium.name()));
        let title = format!(
            "{} maneuver ({}, {}, {}) -> ({}, {}, {})",
            medium.name(),
            from[0],
            from[1],
            from[2],
            to[0],
            to[1],
            to[2]
        );
        if let Err(e) = appendix_figure(&path, &title, &result.trace) {
            exit_failure(&anyhow::Error::new(e).context(format!("writing {}", path.display())));
        }
        println!("figure: {}", path.display());
    }
    if let Some(csv) = &common.csv {
        if let Err(e) = write_trace_csv(csv, &result.trace) {
            exit_failure(&anyhow::Error::new(e).context(format!("writing {}", csv.display())));
        }
        println!("trace: {}", csv.display());
    }
    if !spec.faults.is_empty() {
        println!("faults: {}", spec.faults);
    }
    (result, link_report)
}

/// A maneuver flown by the firmware under QEMU; the JSON adds the link's traffic.
fn run_qemu_maneuver(
    medium: Medium,
    from: [f64; 3],
    to: [f64; 3],
    qemu: &QemuConfig,
    common: &Common,
) -> (ManeuverResult, serde_json::Value) {
    if common.plot.is_some() || common.csv.is_some() {
        exit_bad_input(
            "--plot and --csv need the in-process link (the QEMU link records no trace)",
        );
    }
    if !common.faults.is_empty() {
        exit_bad_input("--fault is not available with --link qemu");
    }
    let mut spec = ManeuverSpec::new(medium, from, to);
    spec.sensors = sensors(common);
    spec.seed = common.seed;
    let (r, stats) = match fly_qemu(&spec, qemu) {
        Ok(done) => done,
        Err(QemuError::Maneuver(ManeuverError::OutOfLimits(why))) => exit_bad_input(&why),
        Err(e) => exit_failure(&anyhow::anyhow!("{e}")),
    };
    println!(
        "  QEMU link: {} exchanges of {} ticks ({:.0} Hz simulated, {:.0} per wall second), {:.0} B/s to the firmware, {} B to / {} B from it",
        stats.exchanges,
        qemu.ticks_per_exchange,
        1000.0 / f64::from(qemu.ticks_per_exchange),
        stats.exchange_rate(),
        stats.to_firmware_rate(),
        stats.bytes_to_firmware,
        stats.bytes_from_firmware
    );
    println!("  {}", sitl::qemu::timing_line(&stats.timing));
    let mut json = maneuver_json(&r);
    json["link"] = json!({
        "kind": "qemu",
        "ticks_per_exchange": qemu.ticks_per_exchange,
        "exchanges": stats.exchanges,
        "exchanges_per_wall_s": stats.exchange_rate(),
        "bytes_to_firmware": stats.bytes_to_firmware,
        "bytes_from_firmware": stats.bytes_from_firmware,
        "to_firmware_bytes_per_s": stats.to_firmware_rate(),
    });
    json["timing"] = sitl::qemu::timing_json(&stats.timing);
    (r, json)
}

fn run_crossing(common: &Common) -> CrossingReport {
    let params = firmware::params::FlightParams::default();
    let faults = fault_plan(&common.faults);
    let options = link_options(common, "crossing", false);
    let flown = fly_crossing_with_faults(
        sensors(common),
        common.seed,
        params,
        options.as_ref(),
        &faults,
    );
    let report = match flown {
        Ok(r) => r,
        Err(e) => exit_failure(&anyhow::anyhow!("{e}")),
    };
    for l in &report.legs {
        println!(
            "crossing {:>4}: {} in {:.1} s, max height error {:.3} m, max tilt {:.1} deg, drift {:.3} m, largest force step: buoyancy {:.3} N, drag {:.3} N, thrust {:.3} N",
            l.direction,
            if l.reached { "reached" } else { "NOT reached" },
            l.duration_s,
            l.max_height_error_m,
            l.max_tilt_deg,
            l.max_horizontal_error_m,
            l.max_buoyancy_step_n,
            l.max_drag_step_n,
            l.max_thrust_step_n
        );
    }
    if let Some(dir) = &common.plot {
        ensure_dir(dir);
        let path = dir.join("crossing.png");
        if let Err(e) = appendix_figure(
            &path,
            "surface crossing: h = -2 m -> +2 m -> -2 m (surface at h = 0)",
            &report.trace,
        ) {
            exit_failure(&anyhow::Error::new(e).context(format!("writing {}", path.display())));
        }
        println!("figure: {}", path.display());
    }
    if let Some(csv) = &common.csv
        && let Err(e) = write_trace_csv(csv, &report.trace)
    {
        exit_failure(&anyhow::Error::new(e).context(format!("writing {}", csv.display())));
    }
    report
}

fn main() {
    let cli: Cli = parse_or_exit();
    match cli.command {
        Some(Command::Maneuver {
            medium,
            from,
            to,
            wait_for_gcs,
            qemu,
            common,
        }) => {
            let (r, json) = if common.link == LinkSpec::Qemu {
                if common.signing_key.is_some() {
                    exit_bad_input(
                        "--signing-key needs a MAVLink link; qemu exchanges compact lockstep frames",
                    );
                }
                common.firmware.check_link(&common.link, false);
                run_qemu_maneuver(medium, from, to, &qemu, &common)
            } else {
                let (r, link) = run_maneuver(medium, from, to, wait_for_gcs, &common);
                let mut json = maneuver_json(&r);
                if let Some((lockstep, faults)) = link {
                    print_link_report(&lockstep, &faults);
                    json["link"] = link_json(&lockstep, &faults);
                }
                (r, json)
            };
            print_maneuver(&r);
            if common.json {
                println!("{json}");
            }
            if !r.settled {
                std::process::exit(1);
            }
        }
        Some(Command::Crossing { common }) => {
            let r = run_crossing(&common);
            if common.json {
                println!(
                    "{}",
                    json!({
                        "legs": [leg_json(&r.legs[0]), leg_json(&r.legs[1])],
                        "non_finite": r.non_finite,
                        "sim_time_s": r.sim_time_s,
                        "real_time_factor": r.real_time_factor,
                    })
                );
            }
            if r.non_finite || !r.legs.iter().all(|l| l.reached) {
                std::process::exit(1);
            }
        }
        Some(Command::Mission(args)) => run_mission(&args),
        None => run_mission(&MissionArgs::default()),
    }
}
