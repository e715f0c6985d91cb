//! `sitl`: fly the AQWUA firmware in the simulated world.

use clap::{Parser, Subcommand};
use firmware::link::SecretKey;
use firmware::planning::energy::EdgeCost;
use serde_json::json;
use shared::Medium;
use sitl::cli::{exit_bad_input, exit_failure, parse_or_exit, parse_vec3};
use sitl::crossing::{CrossingReport, LegReport, fly_crossing_with_faults};
use sitl::faults::{FAULT_HELP, FaultPlan};
use sitl::figures::{appendix_figure, write_trace_csv};
use sitl::link::{LinkSpec, ground_station, parse_gcs_address, parse_signing_key};
use sitl::linked::LinkOptions;
use sitl::maneuver::{
    ManeuverError, ManeuverResult, ManeuverSpec, ManeuverStart, fly, fly_linked_report,
};
use sitl::mission::{MissionOptions, MissionSetupError, MissionSpec, MissionStart, Vehicle};
use sitl::qemu::{QemuConfig, QemuError, fly_qemu};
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
    /// Ground station UDP address (IP:PORT) the telemetry goes to, or `none`. Without it,
    /// telemetry goes to 127.0.0.1:14550 only at `--speed 1` or slower or with
    /// `--wait-for-gcs` (docs/architecture.md).
    #[arg(long, value_parser = parse_gcs_address, value_name = "IP:PORT|none")]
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
}

/// Pacing of a linked run.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Speed(Option<f64>);

fn parse_speed(text: &str) -> Result<Speed, String> {
    sitl::linked::parse_speed(text).map(Speed)
}

/// The link options of a run whose output folder is `out/<run>`.
fn link_options(common: &Common, run: &str, wait_for_gcs: bool) -> Option<LinkOptions> {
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
    /// Ground station UDP address (IP:PORT) the telemetry goes to, or `none`. Without it,
    /// telemetry goes to 127.0.0.1:14550 only at `--speed 1` or slower or with
    /// `--wait-for-gcs` (docs/architecture.md).
    #[arg(long, value_parser = parse_gcs_address, value_name = "IP:PORT|none")]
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
}

impl Default for MissionLinkArgs {
    fn default() -> Self {
        MissionLinkArgs {
            link: LinkSpec::InProcess,
            gcs: None,
            speed: Speed(None),
            tlog: None,
            signing_key: None,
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
    let flown = if link.link == LinkSpec::Direct {
        sitl::mission::run(&spec, &options).map(|run| (run, None))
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
        };
        let start = if args.wait_for_gcs {
            MissionStart::WaitForGcs
        } else {
            MissionStart::Scripted
        };
        sitl::mission::run_linked(&spec, &options, &link_options, start).map(|linked| {
            if let Some(why) = &linked.link_error {
                eprintln!("link failed: {why}");
            }
            (linked.run, Some((linked.lockstep, linked.firmware, tlog)))
        })
    };
    let (run, linked) = match flown {
        Ok(flown) => flown,
        Err(MissionSetupError::Scenario(e)) => exit_bad_input(&e.to_string()),
        Err(MissionSetupError::Unsupported(why)) => exit_bad_input(&why),
        Err(e) => exit_failure(&anyhow::anyhow!("{e}")),
    };
    if let Err(e) = sitl::mission_output::write_all(&dir, &run) {
        exit_failure(&e.context(format!("writing {}", dir.display())));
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
    let cave = &run.scenario.cave;
    let to_cave = |v: firmware::planning::voxel::Voxel| [v.i as usize, v.j as usize, v.k as usize];
    let domain = match args.vehicle {
        Vehicle::Hybrid => sitl::cave::Domain::Hybrid,
        Vehicle::Air => sitl::cave::Domain::Only(Medium::Air),
        Vehicle::Water => sitl::cave::Domain::Only(Medium::Water),
    };
    let connected = cave.connects(
        to_cave(run.scenario.start),
        to_cave(run.scenario.goal),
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
    let mut json = serde_json::to_value(r).unwrap_or_default();
    if let Some((lockstep, firmware, tlog)) = &linked {
        println!(
            "  MAVLink link: {} lockstep ticks ({} lost, {} late, {} duplicated), {} telemetry frames, {} range requests ({} resent), tlog {}",
            lockstep.ticks,
            lockstep.lost,
            lockstep.late,
            lockstep.duplicated,
            lockstep.telemetry_frames,
            firmware.ranges.requests,
            firmware.ranges.resent,
            tlog.display()
        );
        println!(
            "  dropped: {} frames refused and {} bytes skipped from the firmware, {} and {} from the ground station; firmware errors_comm {}, {} commands unanswered",
            lockstep.rejected_frames,
            lockstep.skipped_bytes,
            lockstep.gcs_rejected_frames,
            lockstep.gcs_skipped_bytes,
            firmware.link.comm_errors(),
            firmware.link.commands_dropped
        );
        json["link"] = json!({
            "kind": link_name(&args.link.link),
            "ticks": lockstep.ticks,
            "lost": lockstep.lost,
            "late": lockstep.late,
            "duplicated": lockstep.duplicated,
            "telemetry_frames": lockstep.telemetry_frames,
            "gcs_frames": lockstep.gcs_frames,
            "range_requests": firmware.ranges.requests,
            "range_requests_resent": firmware.ranges.resent,
            "firmware_tx_dropped": firmware.link.tx_dropped,
            "firmware_status_dropped": firmware.link.status_dropped,
            "firmware_commands_dropped": firmware.link.commands_dropped,
            "firmware_comm_errors": firmware.link.comm_errors(),
            "rejected_frames": lockstep.rejected_frames,
            "skipped_bytes": lockstep.skipped_bytes,
            "gcs_rejected_frames": lockstep.gcs_rejected_frames,
            "gcs_skipped_bytes": lockstep.gcs_skipped_bytes,
        });
    }
    println!("output: {}", dir.display());
    if !options.faults.is_empty() {
        println!("faults: {}", options.faults);
    }
    if args.json {
        println!("{json}");
    }
}

fn link_name(link: &LinkSpec) -> &'static str {
    match link {
        LinkSpec::Direct => "direct",
        LinkSpec::InProcess => "inproc",
        LinkSpec::Udp(_) => "udp",
        LinkSpec::Tcp(_) => "tcp",
        LinkSpec::Qemu => "qemu",
        LinkSpec::Serial { .. } => "serial",
    }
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

fn maneuver_json(r: &ManeuverResult) -> serde_json::Value {
    json!({
        "medium": r.medium.name(),
        "from": r.from,
        "target": r.target,
        "settled": r.settled,
        "settling_time_s": r.settling_time_s,
        "overshoot_pct": r.overshoot_pct,
        "final_position": r.final_position,
        "energy_j": r.energy_j,
        "rotor_rpm": r.rotor_rpm,
        "max_tilt_deg": r.max_tilt_deg,
        "max_attitude_error_deg": r.max_attitude_error_deg,
        "max_position_error_m": r.max_position_error_m,
        "trajectory_duration_s": r.trajectory_duration_s,
        "sim_time_s": r.sim_time_s,
        "real_time_factor": r.real_time_factor,
        "non_finite": r.non_finite,
    })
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
            exit_failure(&e.context(format!("writing {}", path.display())));
        }
        println!("figure: {}", path.display());
    }
    if let Some(csv) = &common.csv {
        if let Err(e) = write_trace_csv(csv, &result.trace) {
            exit_failure(&e.context(format!("writing {}", csv.display())));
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
    (r, json)
}

fn print_link_report(l: &sitl::link::LockstepCounters, f: &sitl::link::FaultCounters) {
    println!(
        "  link: {} ticks, {} resent, {} late, {} duplicated answers, {} + {} frames refused (firmware + ground station); faults: {} of {} + {} packets lost, {} duplicated, {} reordered, {} corrupted, {} delayed",
        l.ticks,
        l.lost,
        l.late,
        l.duplicated,
        l.rejected_frames,
        l.gcs_rejected_frames,
        f.lost,
        f.packets_out,
        f.packets_in,
        f.duplicated,
        f.reordered,
        f.corrupted,
        f.delayed
    );
}

fn link_json(l: &sitl::link::LockstepCounters, f: &sitl::link::FaultCounters) -> serde_json::Value {
    json!({
        "ticks": l.ticks,
        "resent": l.lost,
        "late": l.late,
        "duplicated_answers": l.duplicated,
        "telemetry_frames": l.telemetry_frames,
        "rejected_frames": l.rejected_frames,
        "skipped_bytes": l.skipped_bytes,
        "gcs_rejected_frames": l.gcs_rejected_frames,
        "gcs_skipped_bytes": l.gcs_skipped_bytes,
        "faults": {
            "packets_out": f.packets_out,
            "packets_in": f.packets_in,
            "lost": f.lost,
            "duplicated": f.duplicated,
            "reordered": f.reordered,
            "corrupted": f.corrupted,
            "delayed": f.delayed,
        },
    })
}

fn print_maneuver(r: &ManeuverResult) {
    println!(
        "{} maneuver ({:.2}, {:.2}, {:.2}) -> ({:.2}, {:.2}, {:.2}): {} in {:.2} s, overshoot {:.2} %, energy {:.1} J, max tilt {:.1} deg",
        r.medium.name(),
        r.from[0],
        r.from[1],
        r.from[2],
        r.target[0],
        r.target[1],
        r.target[2],
        if r.settled {
            "settled (2 % criterion)"
        } else {
            "NOT settled"
        },
        r.settling_time_s,
        r.overshoot_pct,
        r.energy_j,
        r.max_tilt_deg
    );
    println!(
        "  final position ({:.3}, {:.3}, {:.3}) m, rotors {:.0} {:.0} {:.0} {:.0} rpm, estimator error <= {:.2} deg / {:.3} m, {:.0}x real time",
        r.final_position[0],
        r.final_position[1],
        r.final_position[2],
        r.rotor_rpm[0],
        r.rotor_rpm[1],
        r.rotor_rpm[2],
        r.rotor_rpm[3],
        r.max_attitude_error_deg,
        r.max_position_error_m,
        r.real_time_factor
    );
}

fn leg_json(l: &LegReport) -> serde_json::Value {
    json!({
        "direction": l.direction,
        "max_height_error_m": l.max_height_error_m,
        "max_tilt_deg": l.max_tilt_deg,
        "max_horizontal_error_m": l.max_horizontal_error_m,
        "max_buoyancy_step_n": l.max_buoyancy_step_n,
        "max_drag_step_n": l.max_drag_step_n,
        "max_thrust_step_n": l.max_thrust_step_n,
        "reached": l.reached,
        "duration_s": l.duration_s,
        "energy_j": l.energy_j,
    })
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
            exit_failure(&e.context(format!("writing {}", path.display())));
        }
        println!("figure: {}", path.display());
    }
    if let Some(csv) = &common.csv
        && let Err(e) = write_trace_csv(csv, &report.trace)
    {
        exit_failure(&e.context(format!("writing {}", csv.display())));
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
