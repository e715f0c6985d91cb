//! `tools soak`: many cave missions with random faults (issue 6, item 5; docs/reliability.md,
//! section "Soak"). Each mission draws its cave, problem, vehicle and a plan of one to three
//! faults from the soak seed and its index, as fault TEXT in the documented grammar parsed by
//! `FaultPlan::parse`, so every mission can be flown again with `sitl mission`. The soak
//! counts panics, non-finite values in the trace and the result, the failsafes the firmware
//! entered, the missions solved and why the others ended, and checks every `.tlog`.

use std::collections::BTreeMap;
use std::io::Read;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::Serialize;
use sitl::link::{LinkSpec, TlogReader};
use sitl::linked::LinkOptions;
use sitl::mission::{MissionOptions, MissionRun, MissionSetupError, MissionSpec, MissionStart};

use crate::campaign::RUNS_PER_CAVE;
use crate::error::Error;

pub mod wall_hits;
use wall_hits::{Judged, WallHits};

/// Cave seeds a soak mission draws from: `1..=CAVE_SEEDS`.
pub const CAVE_SEEDS: u64 = 100_000;
/// Earliest start of a fault window, simulated s since boot: after the alignment (1 s) and
/// the scripted arm, upload and start commands, which are sent once (docs/reliability.md,
/// "The link faults and the lockstep").
pub const FAULT_START_MIN_S: f64 = 3.0;
/// Latest start of a fault window, s (cave missions last tens to hundreds of seconds).
pub const FAULT_START_MAX_S: f64 = 40.0;
/// Shortest fault window, s.
pub const FAULT_DURATION_MIN_S: f64 = 0.5;
/// Longest fault window, s.
pub const FAULT_DURATION_MAX_S: f64 = 15.0;
/// Most faults of one mission.
pub const MAX_FAULTS_PER_MISSION: u32 = 3;

/// How the faults are chosen (`--faults`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FaultMode {
    /// One to three faults per mission, drawn from the soak seed and the mission index.
    Random,
}

/// How a soak mission reaches the firmware (`--link`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SoakLink {
    /// The firmware vehicle behind in-process MAVLink (`sitl::mission::run_linked`), with a
    /// `.tlog` per mission that is checked.
    Inproc,
    /// The autopilot called directly (`sitl::mission::run`): faster, no link, no log.
    Direct,
}

impl SoakLink {
    fn name(self) -> &'static str {
        match self {
            SoakLink::Inproc => "inproc",
            SoakLink::Direct => "direct",
        }
    }
}

/// Arguments of `tools soak`.
#[derive(Debug, Args)]
pub struct SoakArgs {
    /// Number of missions.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub missions: u32,
    /// How the faults are chosen.
    #[arg(long, value_enum)]
    pub faults: FaultMode,
    /// Soak seed: with the mission index it fixes each mission's cave, problem, vehicle and
    /// faults.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Missions flown in parallel, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=crate::campaign::MAX_JOBS))]
    pub jobs: Option<u64>,
    /// Folder of the missions' `.tlog` files.
    #[arg(long, value_name = "DIR", default_value = "out/soak")]
    pub out: PathBuf,
    /// inproc (MAVLink, tlog checked) or direct (no link, faster).
    #[arg(long, value_enum, default_value = "inproc")]
    pub link: SoakLink,
    /// Keep each `.tlog` after checking it (a default mission writes ~100 MB).
    #[arg(long)]
    pub keep_logs: bool,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

/// One soak mission before it flies: the mission and its faults as a user would type them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SoakMission {
    /// Index in the soak, from 0.
    pub index: u32,
    /// Cave, problem and vehicle.
    pub spec: MissionSpec,
    /// Faults, one `--fault` value each, in the grammar of `sitl::faults`.
    pub faults: Vec<String>,
}

impl SoakMission {
    /// The `sitl mission` command that flies this mission again.
    pub fn command(&self, link: SoakLink) -> String {
        let mut command = format!(
            "sitl mission --seed {} --problem {} --vehicle {} --link {} --gcs none",
            self.spec.seed,
            self.spec.problem.name(),
            self.spec.vehicle.name(),
            link.name()
        );
        for fault in &self.faults {
            command.push_str(" --fault ");
            command.push_str(fault);
        }
        command
    }
}

/// splitmix64 finaliser: decorrelates nearby seeds and indices.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `value` with `places` decimals (a value that rounds to zero without a minus sign).
fn decimal(value: f64, places: usize) -> String {
    let text = format!("{value:.places$}");
    match text.strip_prefix('-') {
        Some(zero) if zero.chars().all(|c| c == '0' || c == '.') => zero.to_string(),
        _ => text,
    }
}

/// A magnitude in `low..high` with a random sign.
fn signed(rng: &mut Pcg64Mcg, low: f64, high: f64) -> f64 {
    let magnitude = rng.random_range(low..high);
    if rng.random_bool(0.5) {
        magnitude
    } else {
        -magnitude
    }
}

/// The fault kinds a soak draws from, the link kinds last. Latency is left out: it is
/// wall-clock time and would only slow the soak down.
const FAULT_KINDS: [&str; 15] = [
    "imu-noise",
    "imu-bias",
    "dropout",
    "stale",
    "non-finite",
    "ray-miss",
    "ray-false-hit",
    "buoyancy",
    "rotor",
    "current",
    "gust",
    "loss",
    "duplicate",
    "reorder",
    "corrupt",
];
/// The link kinds at the end of [`FAULT_KINDS`].
const LINK_FAULT_KINDS: usize = 4;

/// The kinds a mission over `link` may draw: the link kinds only over the link.
fn fault_kinds(link: SoakLink) -> &'static [&'static str] {
    match link {
        SoakLink::Inproc => &FAULT_KINDS,
        SoakLink::Direct => FAULT_KINDS
            .get(..FAULT_KINDS.len() - LINK_FAULT_KINDS)
            .unwrap_or(&[]),
    }
}

/// One fault of `kind` with drawn parameters and window, as text.
fn draw_fault(rng: &mut Pcg64Mcg, kind: &str) -> String {
    const SENSORS: [&str; 5] = ["imu", "depth", "odometry", "battery", "all"];
    const CHANNELS: [&str; 6] = ["gx", "gy", "gz", "ax", "ay", "az"];
    let pick = |rng: &mut Pcg64Mcg, names: &[&str]| {
        names
            .get(rng.random_range(0..names.len()))
            .copied()
            .unwrap_or_default()
            .to_string()
    };
    let params = match kind {
        "imu-noise" => decimal(rng.random_range(1.0..5.0), 1),
        "imu-bias" => {
            let channel = pick(rng, &CHANNELS);
            let value = if channel.starts_with('g') {
                decimal(signed(rng, 0.005, 0.05), 3)
            } else {
                decimal(signed(rng, 0.1, 0.5), 2)
            };
            format!("{channel}={value}")
        }
        "dropout" | "stale" | "non-finite" => pick(rng, &SENSORS),
        "ray-miss" => decimal(rng.random_range(0.01..0.2), 2),
        "ray-false-hit" => decimal(rng.random_range(0.01..0.1), 2),
        // ArduSub's tests use +-10 N.
        "buoyancy" => if rng.random_bool(0.5) { "+10" } else { "-10" }.to_string(),
        "rotor" => format!(
            "{}={}",
            rng.random_range(0..shared::vehicle::ROTORS.len()),
            decimal(rng.random_range(0.05..0.3), 2)
        ),
        "current" => [0.3, 0.3, 0.1]
            .map(|limit| decimal(signed(rng, 0.0, limit), 2))
            .join(","),
        "gust" => {
            let wind = [2.0, 2.0, 0.5].map(|limit| decimal(signed(rng, 0.0, limit), 2));
            format!(
                "{},{}",
                wind.join(","),
                decimal(rng.random_range(0.0..0.5), 2)
            )
        }
        "loss" => decimal(rng.random_range(0.01..0.2), 2),
        "duplicate" | "reorder" => decimal(rng.random_range(0.01..0.1), 2),
        "corrupt" => decimal(rng.random_range(0.01..0.05), 2),
        _ => String::new(),
    };
    let start = rng.random_range(FAULT_START_MIN_S..FAULT_START_MAX_S);
    let duration = rng.random_range(FAULT_DURATION_MIN_S..FAULT_DURATION_MAX_S);
    format!(
        "{kind}:{params}@{}+{}",
        decimal(start, 1),
        decimal(duration, 1)
    )
}

/// Mission `index` of the soak with `seed`: a cave seed, a (problem, vehicle) of
/// [`RUNS_PER_CAVE`] in turn (any four consecutive missions fly all four) and one to
/// [`MAX_FAULTS_PER_MISSION`] faults, the link kinds only when the mission flies over the link.
pub fn plan_mission(seed: u64, index: u32, link: SoakLink) -> SoakMission {
    let mut rng = Pcg64Mcg::seed_from_u64(mix(mix(seed) ^ u64::from(index)));
    let cave_seed = rng.random_range(1..=CAVE_SEEDS);
    let turn = (mix(seed) as usize).wrapping_add(index as usize) % RUNS_PER_CAVE.len();
    // `turn` is below the length by the modulo.
    let (problem, vehicle) = RUNS_PER_CAVE[turn];
    let kinds = fault_kinds(link);
    let count = rng.random_range(1..=MAX_FAULTS_PER_MISSION);
    let faults = (0..count)
        .map(|_| {
            let kind = kinds
                .get(rng.random_range(0..kinds.len()))
                .copied()
                .unwrap_or_default();
            draw_fault(&mut rng, kind)
        })
        .collect();
    SoakMission {
        index,
        spec: MissionSpec {
            seed: cave_seed,
            problem,
            vehicle,
        },
        faults,
    }
}

/// What a `.tlog` held when it read back whole.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct TlogSummary {
    /// Frames.
    pub frames: u64,
    /// Bytes of the file.
    pub bytes: u64,
}

/// Checks a MAVProxy-style `.tlog` (per record: 8 bytes big-endian microseconds, then one
/// whole MAVLink frame): it reads back whole with the simulator's own reader
/// ([`TlogReader`]: every frame's checksum matches the dialect, no trailing partial record),
/// the timestamps never go back, and there is at least one frame. The error names the record
/// and its byte offset.
pub fn check_tlog(reader: impl Read) -> Result<TlogSummary, String> {
    let mut log = TlogReader::new(reader);
    let mut last_stamp = 0u64;
    let mut frames = 0;
    while let Some(record) = log.next_record().map_err(|e| e.to_string())? {
        if record.stamp_us < last_stamp {
            return Err(format!(
                "record {} at byte {}: timestamp {} us goes back from {last_stamp} us",
                record.index, record.offset, record.stamp_us
            ));
        }
        last_stamp = record.stamp_us;
        frames += 1;
    }
    if frames == 0 {
        return Err("the log holds no frame".to_string());
    }
    Ok(TlogSummary {
        frames,
        bytes: log.bytes_read(),
    })
}

/// [`check_tlog`] of a file.
pub fn check_tlog_file(path: &Path) -> Result<TlogSummary, String> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    check_tlog(file).map_err(|e| format!("{}: {e}", path.display()))
}

/// Non-finite values of a flown mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct NonFiniteCount {
    /// Trace samples with a non-finite time, position, estimate, setpoint, speed, power or
    /// energy, plus non-finite result figures, plus a run stopped on a non-finite state.
    pub values: u32,
    /// Linked trace samples whose estimate or setpoint was not known yet from telemetry: the
    /// simulator fills an unknown triple with NaN (`LinkedSimulation::view`); not counted.
    pub unknown_telemetry: u32,
}

/// Counts the non-finite values of `run`. Over the link an all-NaN estimate or setpoint is
/// "no telemetry yet", not a state; a partly non-finite or infinite one counts.
pub fn count_non_finite(run: &MissionRun, linked: bool) -> NonFiniteCount {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let unknown = |v: &[f64; 3]| linked && v.iter().all(|x| x.is_nan());
    let mut count = NonFiniteCount::default();
    for s in &run.trace {
        let told = [&s.estimate, &s.setpoint];
        if told.iter().any(|v| unknown(v)) {
            count.unknown_telemetry += 1;
        }
        let told_finite = told.iter().all(|v| unknown(v) || finite(&v[..]));
        let own = finite(&[s.time, s.speed, s.power, s.energy]) && finite(&s.position);
        if !(own && told_finite) {
            count.values += 1;
        }
    }
    let r = &run.result;
    count.values += r.figures().iter().filter(|x| !x.is_finite()).count() as u32;
    count.values += u32::from(r.reason == firmware::outcome::Outcome::NonFiniteState);
    count
}

/// What one soak mission did.
#[derive(Debug, Clone, Serialize)]
pub struct MissionReport {
    /// Index in the soak.
    pub index: u32,
    /// Cave seed.
    pub cave: u64,
    /// Problem medium.
    pub problem: &'static str,
    /// Vehicle.
    pub vehicle: &'static str,
    /// The faults as typed.
    pub faults: Vec<String>,
    /// The `sitl mission` command that flies it again.
    pub command: String,
    /// Whether the goal was reached (false when the mission did not fly).
    pub solved: bool,
    /// Why it ended: the outcome's words (`firmware::outcome`), followed by the cause for
    /// `link failed: ...`; `panic: ...` or `setup: ...` when it did not finish.
    pub reason: String,
    /// The panic message, if it panicked.
    pub panic: Option<String>,
    /// Why it could not be flown, if it could not (the cave cannot host the problem, ...).
    pub setup_error: Option<String>,
    /// Non-finite values.
    pub non_finite: NonFiniteCount,
    /// Failsafes the firmware entered (`firmware::failsafe::Failsafe` names).
    pub failsafes: Vec<String>,
    /// Simulated mission time, s.
    pub duration_s: f64,
    /// Wall time, s.
    pub wall_s: f64,
    /// The log check: `Ok` with its size, `Err` with the cause; `None` without a log.
    pub log: Option<Result<TlogSummary, String>>,
}

/// Flies `plan`, catching a panic.
fn fly(plan: &SoakMission, link: SoakLink, out: &Path, keep_logs: bool) -> MissionReport {
    let started = Instant::now();
    let mut report = MissionReport::unflown(plan, link);
    let faults = match sitl::faults::FaultPlan::parse(&plan.faults) {
        Ok(faults) => faults,
        Err(e) => {
            report.setup_error = Some(e.clone());
            report.reason = format!("setup: {e}");
            return report;
        }
    };
    let options = MissionOptions {
        trace: true,
        faults,
        ..MissionOptions::default()
    };
    let tlog = out.join(format!("mission-{}.tlog", plan.index));
    let flown = catch_unwind(AssertUnwindSafe(|| {
        fly_on(link, &plan.spec, &options, &tlog)
    }));
    match flown {
        Ok(Ok((run, link_error))) => report.flew(&run, link_error, link),
        Ok(Err(e)) => report.not_flown(&e),
        Err(payload) => report.panicked(panic_message(payload.as_ref())),
    }
    if link == SoakLink::Inproc && tlog.exists() {
        report.log = Some(check_tlog_file(&tlog));
        if !keep_logs {
            // A log that cannot be removed stays behind; the soak goes on.
            let _removed = std::fs::remove_file(&tlog);
        }
    }
    report.wall_s = started.elapsed().as_secs_f64();
    report
}

/// Flies `spec` with `options` over `link` (the in-process link logs to `tlog`): the run
/// and, when the link failed, why.
fn fly_on(
    link: SoakLink,
    spec: &MissionSpec,
    options: &MissionOptions,
    tlog: &Path,
) -> Result<(MissionRun, Option<String>), MissionSetupError> {
    match link {
        SoakLink::Direct => sitl::mission::run(spec, options).map(|run| (run, None)),
        SoakLink::Inproc => {
            let link_options = LinkOptions {
                link: LinkSpec::InProcess,
                gcs: None,
                tlog: Some(tlog.to_path_buf()),
                state_csv: None,
                speed: None,
                signing_key: None,
                storage: None,
                trusted_link: false,
            };
            sitl::mission::run_linked(spec, options, &link_options, MissionStart::Scripted)
                .map(|linked| (linked.run, linked.link_error))
        }
    }
}

/// The text of a caught panic's payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string())
}

impl MissionReport {
    /// What judging its wall hit needs.
    fn judged(&self) -> Judged {
        Judged {
            index: self.index,
            problem: self.problem.to_string(),
            vehicle: self.vehicle.to_string(),
            faults: self.faults.clone(),
            reason: self.reason.clone(),
            command: self.command.clone(),
        }
    }

    /// The report of `plan` before it flies: nothing solved, measured or logged yet.
    fn unflown(plan: &SoakMission, link: SoakLink) -> MissionReport {
        MissionReport {
            index: plan.index,
            cave: plan.spec.seed,
            problem: plan.spec.problem.name(),
            vehicle: plan.spec.vehicle.name(),
            faults: plan.faults.clone(),
            command: plan.command(link),
            solved: false,
            reason: String::new(),
            panic: None,
            setup_error: None,
            non_finite: NonFiniteCount::default(),
            failsafes: Vec::new(),
            duration_s: 0.0,
            wall_s: 0.0,
            log: None,
        }
    }

    /// The mission flew to an end over `link` (which failed when `link_error` says why).
    fn flew(&mut self, run: &MissionRun, link_error: Option<String>, link: SoakLink) {
        self.solved = run.result.solved;
        self.reason = match link_error {
            Some(why) => format!("{}: {why}", run.result.reason),
            None => run.result.reason.to_string(),
        };
        self.duration_s = run.result.duration_s;
        self.non_finite = count_non_finite(run, link == SoakLink::Inproc);
        self.failsafes = run.failsafes.iter().map(|k| format!("{k:?}")).collect();
    }

    /// The mission could not be flown.
    fn not_flown(&mut self, e: &MissionSetupError) {
        let why = match e {
            MissionSetupError::Scenario(e) => e.to_string(),
            other => other.to_string(),
        };
        self.reason = format!("setup: {why}");
        self.setup_error = Some(why);
    }

    /// The mission panicked with `message`.
    fn panicked(&mut self, message: String) {
        self.reason = format!("panic: {message}");
        self.panic = Some(message);
    }
}

/// The figures of a soak.
#[derive(Debug, Clone, Serialize)]
pub struct SoakSummary {
    /// Missions planned.
    pub missions: u32,
    /// Soak seed.
    pub seed: u64,
    /// Link.
    pub link: SoakLink,
    /// Missions that panicked.
    pub panics: u32,
    /// Non-finite values over all missions.
    pub non_finite: u32,
    /// Missions that flew to an end (not a panic, not a setup error).
    pub flown: u32,
    /// Missions that could not be flown (setup errors).
    pub setup_errors: u32,
    /// Missions that reached their goal.
    pub solved: u32,
    /// Missions per end reason.
    pub reasons: BTreeMap<String, u32>,
    /// Missions that entered each failsafe.
    pub failsafes: BTreeMap<String, u32>,
    /// Faults drawn per kind.
    pub fault_kinds: BTreeMap<String, u32>,
    /// Logs checked.
    pub logs_checked: u32,
    /// Logs that failed the check.
    pub logs_bad: u32,
    /// Frames in the logs that read back.
    pub log_frames: u64,
    /// Wall time of the soak, s.
    pub wall_s: f64,
    /// The wall hits judged against the no-safe-action table ([`wall_hits`]).
    pub wall_hits: WallHits,
    /// Every mission.
    pub runs: Vec<MissionReport>,
}

impl SoakSummary {
    fn of(args: &SoakArgs, runs: Vec<MissionReport>, wall_s: f64) -> SoakSummary {
        let mut s = SoakSummary {
            missions: args.missions,
            seed: args.seed,
            link: args.link,
            panics: 0,
            non_finite: 0,
            flown: 0,
            setup_errors: 0,
            solved: 0,
            reasons: BTreeMap::new(),
            failsafes: BTreeMap::new(),
            fault_kinds: BTreeMap::new(),
            logs_checked: 0,
            logs_bad: 0,
            log_frames: 0,
            wall_s,
            wall_hits: WallHits::default(),
            runs: Vec::new(),
        };
        for r in &runs {
            s.panics += u32::from(r.panic.is_some());
            s.setup_errors += u32::from(r.setup_error.is_some());
            s.flown += u32::from(r.panic.is_none() && r.setup_error.is_none());
            s.solved += u32::from(r.solved);
            s.non_finite += r.non_finite.values;
            let reason = if r.panic.is_some() {
                "panic".to_string()
            } else {
                r.reason.clone()
            };
            *s.reasons.entry(reason).or_default() += 1;
            for kind in &r.failsafes {
                *s.failsafes.entry(kind.clone()).or_default() += 1;
            }
            for fault in &r.faults {
                let kind = fault.split([':', '@']).next().unwrap_or_default();
                *s.fault_kinds.entry(kind.to_string()).or_default() += 1;
            }
            if let Some(log) = &r.log {
                s.logs_checked += 1;
                match log {
                    Ok(summary) => s.log_frames += summary.frames,
                    Err(_) => s.logs_bad += 1,
                }
            }
        }
        let judged: Vec<Judged> = runs.iter().map(MissionReport::judged).collect();
        s.wall_hits = WallHits::of(&judged);
        s.runs = runs;
        s
    }

    /// Why the soak failed, if it did: any panic, non-finite value or unreadable log.
    pub fn failure(&self) -> Option<String> {
        if self.panics == 0 && self.non_finite == 0 && self.logs_bad == 0 {
            return None;
        }
        Some(format!(
            "soak failed: {} panics, {} non-finite values, {} of {} logs unreadable",
            self.panics, self.non_finite, self.logs_bad, self.logs_checked
        ))
    }

    /// The report table.
    pub fn table(&self) -> String {
        let mut out = format!(
            "soak: {} missions, seed {}, link {}, random faults, {:.1} s wall\n\n",
            self.missions,
            self.seed,
            self.link.name(),
            self.wall_s
        );
        out.push_str(
            "|   # |  cave | problem | vehicle | end | failsafes | faults |\n|---|---|---|---|---|---|---|\n",
        );
        for r in &self.runs {
            let failsafes = if r.failsafes.is_empty() {
                "-".to_string()
            } else {
                r.failsafes.join(" ")
            };
            let log = match &r.log {
                Some(Err(e)) => format!(" (log: {e})"),
                _ => String::new(),
            };
            let non_finite = match r.non_finite.values {
                0 => String::new(),
                n => format!(" ({n} non-finite)"),
            };
            out.push_str(&format!(
                "| {:3} | {:5} | {} | {} | {}{non_finite}{log} | {failsafes} | {} |\n",
                r.index,
                r.cave,
                r.problem,
                r.vehicle,
                r.reason,
                r.faults.join(" ")
            ));
        }
        out.push_str(&self.figures());
        out
    }

    /// The report's figures after the table of missions: counts, ends, failsafes, faults,
    /// the wall hits judged, and the missions to reproduce.
    fn figures(&self) -> String {
        let mut out = String::from("\n| figure | value |\n|---|---|\n");
        let rows = [
            ("missions", self.missions.to_string()),
            ("flown to an end", self.flown.to_string()),
            ("setup errors (not flown)", self.setup_errors.to_string()),
            ("solved", self.solved.to_string()),
            ("panics", self.panics.to_string()),
            ("non-finite values", self.non_finite.to_string()),
            (
                "logs readable",
                format!(
                    "{} of {} ({} frames)",
                    self.logs_checked - self.logs_bad,
                    self.logs_checked,
                    self.log_frames
                ),
            ),
        ];
        for (name, value) in rows {
            out.push_str(&format!("| {name} | {value} |\n"));
        }
        let counts = |title: &str, map: &BTreeMap<String, u32>| {
            let mut text = format!("\n{title}:");
            if map.is_empty() {
                text.push_str(" none");
            }
            for (name, n) in map {
                text.push_str(&format!(" {name} {n};"));
            }
            text
        };
        out.push_str(&counts("ends", &self.reasons));
        out.push_str(&counts("failsafes entered (missions)", &self.failsafes));
        out.push_str(&counts("faults drawn", &self.fault_kinds));
        out.push('\n');
        out.push_str(&self.wall_hits.table());
        for r in self
            .runs
            .iter()
            .filter(|r| self.wall_hits.ours.contains(&r.index))
        {
            out.push_str(&format!(
                "wall hit of ours, mission {}: {}\n",
                r.index, r.command
            ));
        }
        for r in self.runs.iter().filter(|r| {
            r.panic.is_some() || r.non_finite.values > 0 || matches!(r.log, Some(Err(_)))
        }) {
            out.push_str(&format!("reproduce mission {}: {}\n", r.index, r.command));
        }
        out
    }
}

/// Flies the soak of `args`, `jobs` missions at a time, with a progress bar on stderr.
pub fn soak(args: &SoakArgs) -> crate::error::Result<SoakSummary> {
    if args.link == SoakLink::Inproc {
        std::fs::create_dir_all(&args.out).map_err(|source| crate::error::FileError::Create {
            path: args.out.clone(),
            source,
        })?;
    }
    let plans: Vec<SoakMission> = (0..args.missions)
        .map(|i| plan_mission(args.seed, i, args.link))
        .collect();
    let bar = ProgressBar::new(plans.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} missions, ETA {eta_precise}",
        )
        .map_err(Error::ProgressTemplate)?
        .progress_chars("=> "),
    );
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(jobs) = args.jobs {
        pool = pool.num_threads(usize::try_from(jobs).unwrap_or(usize::MAX));
    }
    let pool = pool.build().map_err(Error::WorkerThreads)?;
    let started = Instant::now();
    let runs: Vec<MissionReport> = pool.install(|| {
        plans
            .par_iter()
            .map(|plan| {
                let report = fly(plan, args.link, &args.out, args.keep_logs);
                bar.inc(1);
                report
            })
            .collect()
    });
    bar.finish_and_clear();
    Ok(SoakSummary::of(args, runs, started.elapsed().as_secs_f64()))
}

/// `tools soak`: flies, prints the table (and the JSON line with `--json`), and fails with
/// the one-line cause when a mission panicked, a value was non-finite or a log unreadable.
pub fn run(args: &SoakArgs) -> crate::error::Result<()> {
    let summary = soak(args)?;
    print!("{}", summary.table());
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    }
    if let Some(why) = summary.failure() {
        return Err(Error::SoakFailed(why));
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;
    use sitl::faults::FaultPlan;

    #[test]
    fn mission_plans_are_deterministic_parse_and_cover_every_kind_and_run() {
        let mut kinds = std::collections::BTreeSet::new();
        let mut runs = std::collections::BTreeSet::new();
        for index in 0..400 {
            let plan = plan_mission(7, index, SoakLink::Inproc);
            assert_eq!(plan, plan_mission(7, index, SoakLink::Inproc));
            assert!((1..=MAX_FAULTS_PER_MISSION as usize).contains(&plan.faults.len()));
            let parsed = FaultPlan::parse(&plan.faults).unwrap_or_else(|e| panic!("{e}"));
            for fault in parsed.iter() {
                let w = fault.window;
                assert!((FAULT_START_MIN_S..=FAULT_START_MAX_S).contains(&w.start_s));
                assert!((FAULT_DURATION_MIN_S..=FAULT_DURATION_MAX_S).contains(&w.duration_s));
            }
            for text in &plan.faults {
                kinds.insert(text.split(':').next().unwrap_or_default().to_string());
            }
            assert!((1..=CAVE_SEEDS).contains(&plan.spec.seed));
            runs.insert((plan.spec.problem.name(), plan.spec.vehicle.name()));
            // Without a link, no link fault.
            let direct = plan_mission(7, index, SoakLink::Direct);
            let parsed = FaultPlan::parse(&direct.faults).unwrap_or_else(|e| panic!("{e}"));
            assert!(!parsed.has(sitl::faults::FaultLayer::Link), "{direct:?}");
        }
        assert_eq!(
            kinds.len(),
            fault_kinds(SoakLink::Inproc).len(),
            "{kinds:?}"
        );
        assert!(!kinds.contains("latency"));
        assert_eq!(runs.len(), RUNS_PER_CAVE.len());
        assert_ne!(
            plan_mission(7, 0, SoakLink::Inproc),
            plan_mission(8, 0, SoakLink::Inproc)
        );
        let command = plan_mission(7, 3, SoakLink::Inproc).command(SoakLink::Inproc);
        assert!(command.starts_with("sitl mission --seed "), "{command}");
        assert!(
            command.contains(" --link inproc --gcs none --fault "),
            "{command}"
        );
    }

    fn report_of(index: u32) -> MissionReport {
        let plan = plan_mission(1, index, SoakLink::Inproc);
        MissionReport {
            index,
            cave: plan.spec.seed,
            problem: plan.spec.problem.name(),
            vehicle: plan.spec.vehicle.name(),
            command: plan.command(SoakLink::Inproc),
            faults: plan.faults,
            solved: true,
            reason: firmware::outcome::Outcome::GoalReached.to_string(),
            panic: None,
            setup_error: None,
            non_finite: NonFiniteCount::default(),
            failsafes: vec!["SampleRejected".into()],
            duration_s: 100.0,
            wall_s: 0.5,
            log: Some(Ok(TlogSummary {
                frames: 10,
                bytes: 400,
            })),
        }
    }

    #[test]
    fn a_panic_a_non_finite_value_or_a_bad_log_fails_the_soak_and_a_setup_error_does_not() {
        let args = SoakArgs {
            missions: 4,
            faults: FaultMode::Random,
            seed: 1,
            jobs: None,
            out: PathBuf::from("unused"),
            link: SoakLink::Inproc,
            keep_logs: false,
            json: false,
        };
        let clean: Vec<MissionReport> = (0..4).map(report_of).collect();
        let mut not_flown = clean.clone();
        not_flown[2].setup_error = Some("cave 5: no free water".into());
        let summary = SoakSummary::of(&args, not_flown, 1.0);
        assert_eq!((summary.setup_errors, summary.flown), (1, 3));
        assert_eq!(summary.failure(), None);
        assert_eq!(summary.log_frames, 40);

        let mut broken = clean;
        broken[0].panic = Some("index out of bounds".into());
        broken[1].non_finite.values = 2;
        broken[3].log = Some(Err(
            "record 3 at byte 99: frame checksum does not match".into()
        ));
        let summary = SoakSummary::of(&args, broken, 1.0);
        assert_eq!(
            summary.failure().as_deref(),
            Some("soak failed: 1 panics, 2 non-finite values, 1 of 4 logs unreadable")
        );
        assert_eq!(summary.reasons.get("panic"), Some(&1));
        let table = summary.table();
        for index in [0, 1, 3] {
            assert!(table.contains(&format!("reproduce mission {index}: sitl mission")));
        }
        assert!(!table.contains("reproduce mission 2"));
    }

    #[test]
    fn decimals_never_print_a_negative_zero() {
        assert_eq!(decimal(-0.001, 2), "0.00");
        assert_eq!(decimal(-0.006, 2), "-0.01");
        assert_eq!(decimal(1.26, 1), "1.3");
    }

    /// A log of `frames` HEARTBEAT records, 1 ms apart, written by the simulator's writer.
    fn heartbeat_log(frames: u64) -> Vec<u8> {
        use firmware::link::FrameEncoder;
        let path = std::env::temp_dir().join(format!("soak-unit-{}.tlog", std::process::id()));
        let mut writer = sitl::link::TlogWriter::create(&path).unwrap();
        let mut encoder = FrameEncoder::new(1, 1);
        let heartbeat = shared::mavlink::aqwua::HEARTBEAT_DATA {
            custom_mode: 0x0102_0304,
            mavlink_version: 3,
            ..Default::default()
        };
        for k in 0..frames {
            encoder.send(&heartbeat).unwrap();
            let bytes = encoder.pending().to_vec();
            encoder.consume(bytes.len());
            writer.record(k * 1000, &bytes).unwrap();
        }
        writer.flush().unwrap();
        drop(writer);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        bytes
    }

    #[test]
    fn the_log_check_reads_a_whole_log_and_finds_every_kind_of_damage() {
        let log = heartbeat_log(20);
        let record = log.len() / 20;
        let summary = check_tlog(log.as_slice()).unwrap();
        assert_eq!(
            summary,
            TlogSummary {
                frames: 20,
                bytes: log.len() as u64
            }
        );
        let fails = |bytes: &[u8], cause: &str| {
            let e = check_tlog(bytes).err().unwrap_or_default();
            assert!(e.contains(cause), "{cause}: {e}");
        };
        // A flipped payload byte of record 5.
        let mut corrupt = log.clone();
        corrupt[5 * record + 8 + firmware::link::frame::V2_HEADER_LEN + 1] ^= 0x40;
        fails(&corrupt, "record 5 at byte");
        fails(&corrupt, "checksum");
        // A log cut in the middle of its last frame, or of its last timestamp.
        fails(&log[..log.len() - 3], "truncated frame");
        fails(&log[..19 * record + 5], "truncated timestamp");
        // Record 7 stamped earlier than record 6.
        let mut back = log.clone();
        back[7 * record..7 * record + 8].copy_from_slice(&0u64.to_be_bytes());
        fails(&back, "goes back");
        // Garbage where a frame should start; an empty log.
        let mut garbage = log.clone();
        garbage[3 * record + 8] = 0x00;
        fails(&garbage, "no MAVLink magic byte");
        fails(&[], "no frame");
    }
}
