//! `tools campaign`: the paper's Monte Carlo experiment (Sections IV-V). For every cave seed
//! the air problem is flown by the hybrid and the air-only vehicle and the water problem by the
//! hybrid and the water-only vehicle; every run is committed to an SQLite database as it
//! finishes, so a killed campaign resumes where it stopped, and shards of one campaign merge.

pub mod db;
pub mod outcomes;
pub mod report;
pub mod stats;

use std::collections::HashSet;
use std::fmt;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use clap::{Args, Subcommand};
use firmware::planning::energy::EdgeCost;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use shared::Medium;
use sitl::mission::{MissionRunner, MissionSpec, RoadmapCapacity, Vehicle};

use crate::error::Error;
use db::{CampaignDb, Definition, Identity, RunRecord};

/// The four runs of one cave: (problem, vehicle), paper Section IV.
pub const RUNS_PER_CAVE: [(Medium, Vehicle); 4] = [
    (Medium::Air, Vehicle::Hybrid),
    (Medium::Air, Vehicle::Air),
    (Medium::Water, Vehicle::Hybrid),
    (Medium::Water, Vehicle::Water),
];

/// The paper's failure energy: a failed run counts as the whole battery, J (Section V).
pub const PAPER_FAILURE_ENERGY_J: f64 = 1.2e6;
/// Most worker threads `--jobs` asks for (far beyond any machine this runs on; a typo such as
/// `--jobs 1000000` would otherwise try to start a million threads).
pub const MAX_JOBS: u64 = 1024;

/// One of `count` disjoint shards: seed index `i` belongs to shard `i % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

impl Shard {
    /// The whole campaign.
    pub const ALL: Shard = Shard { index: 0, count: 1 };
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(text: &str) -> Result<Shard, String> {
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| format!("shard '{text}' is not K/N"))?;
        let parse = |s: &str| {
            s.trim()
                .parse::<u64>()
                .map_err(|_| format!("shard '{text}': '{s}' is not a whole number"))
        };
        let (index, count) = (parse(k)?, parse(n)?);
        if count == 0 || index >= count {
            return Err(format!("shard '{text}' needs 0 <= K < N"));
        }
        Ok(Shard { index, count })
    }
}

/// Which missions a campaign flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CampaignPlan {
    /// Number of caves of the whole campaign.
    pub caves: u64,
    /// Seed of the first cave; cave `i` has seed `first_seed + i`.
    pub first_seed: u64,
    /// The part of the seeds this process flies.
    pub shard: Shard,
}

impl CampaignPlan {
    /// The plan of `caves` caves from `first_seed` for `shard`; every seed must fit SQLite's
    /// i64 (the database's integer), so a plan whose last seed does not is refused up front.
    pub fn new(caves: u64, first_seed: u64, shard: Shard) -> Result<CampaignPlan, String> {
        if caves == 0 {
            return Err("--caves must be at least 1".to_string());
        }
        let last = first_seed
            .checked_add(caves - 1)
            .filter(|&last| i64::try_from(last).is_ok());
        if last.is_none() {
            return Err(format!(
                "--first-seed {first_seed} with --caves {caves}: the last seed exceeds {} (SQLite's i64)",
                i64::MAX
            ));
        }
        Ok(CampaignPlan {
            caves,
            first_seed,
            shard,
        })
    }

    /// The missions of this shard in seed order, four per cave ([`RUNS_PER_CAVE`]).
    pub fn specs(&self) -> crate::error::Result<Vec<MissionSpec>> {
        let mut specs = Vec::new();
        for index in (0..self.caves).filter(|i| i % self.shard.count == self.shard.index) {
            let seed = self
                .first_seed
                .checked_add(index)
                .ok_or(Error::SeedsOverflow)?;
            specs.extend(RUNS_PER_CAVE.map(|(problem, vehicle)| MissionSpec {
                seed,
                problem,
                vehicle,
            }));
        }
        Ok(specs)
    }
}

/// What one campaign invocation did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CampaignProgress {
    /// Missions of the plan.
    pub planned: usize,
    /// Missions already in the database, not flown again.
    pub skipped: usize,
    /// Missions flown and recorded now.
    pub flown: usize,
    /// Of those, the ones the runner could not fly (recorded with their error).
    pub errors: usize,
}

/// Flies the runner on one spec; a panic in the runner is recorded as an error.
fn fly(
    runner: &dyn MissionRunner,
    spec: &MissionSpec,
) -> Result<sitl::mission::MissionResult, String> {
    match catch_unwind(AssertUnwindSafe(|| runner.run(spec))) {
        // The database records why a mission could not be flown as its words.
        Ok(outcome) => outcome.map_err(|e| e.to_string()),
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(format!("runner panicked: {message}"))
        }
    }
}

/// Runs the missions of `plan` that `db_path` does not hold yet, `jobs` at a time (all cores
/// when `None`), committing each as it finishes from this thread. With `progress` a bar with
/// ETA is drawn on stderr.
pub fn run_campaign(
    db_path: &Path,
    plan: &CampaignPlan,
    runner: &dyn MissionRunner,
    jobs: Option<usize>,
    progress: bool,
) -> crate::error::Result<CampaignProgress> {
    let identity = Identity {
        parameters_json: runner.parameters_json(),
        code_version: runner.code_version(),
    };
    let definition = Definition {
        first_seed: plan.first_seed,
        caves: plan.caves,
        shard_count: plan.shard.count,
        shards: std::iter::once(plan.shard.index).collect(),
    };
    let mut db = CampaignDb::open_or_create(db_path, &identity, &definition)?;
    let specs = plan.specs()?;
    let finished: HashSet<db::RunKey> = db.finished_keys()?.into_iter().collect();
    let pending: Vec<MissionSpec> = specs
        .iter()
        .filter(|s| !finished.contains(&db::key_of(s)))
        .copied()
        .collect();
    let mut outcome = CampaignProgress {
        planned: specs.len(),
        skipped: specs.len() - pending.len(),
        flown: 0,
        errors: 0,
    };
    let bar = progress_bar(pending.len(), progress)?;
    let pool = worker_pool(jobs)?;
    let flights = Flights {
        runner,
        identity: &identity,
        shard: plan.shard.to_string(),
    };
    let recorded = fly_and_record(&mut db, &pending, &flights, &pool, &bar, &mut outcome);
    bar.finish_and_clear();
    recorded?;
    Ok(outcome)
}

/// The bar of `missions` flights with ETA on stderr, hidden unless `visible`.
fn progress_bar(missions: usize, visible: bool) -> crate::error::Result<ProgressBar> {
    let bar = if visible {
        ProgressBar::new(missions as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} missions, ETA {eta_precise} {msg}",
        )
        .map_err(Error::ProgressTemplate)?
        .progress_chars("=> "),
    );
    Ok(bar)
}

/// The worker threads: `jobs` of them, or one per core when `None`.
fn worker_pool(jobs: Option<usize>) -> crate::error::Result<rayon::ThreadPool> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(jobs) = jobs {
        pool = pool.num_threads(jobs.max(1));
    }
    pool.build().map_err(Error::WorkerThreads)
}

/// Flies `pending` on the workers of `pool` while this thread commits each run as it
/// arrives, counting them in `outcome` and on `bar`. A run that cannot be committed stops
/// the workers: missions not started yet are not flown.
fn fly_and_record(
    db: &mut CampaignDb,
    pending: &[MissionSpec],
    flights: &Flights<'_>,
    pool: &rayon::ThreadPool,
    bar: &ProgressBar,
    outcome: &mut CampaignProgress,
) -> crate::error::Result<()> {
    let stop = AtomicBool::new(false);
    let (sender, receiver) = mpsc::channel::<RunRecord>();
    std::thread::scope(|scope| -> crate::error::Result<()> {
        let workers = scope.spawn(|| {
            pool.install(|| {
                pending.par_iter().for_each_with(sender, |sender, spec| {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    if sender.send(flights.fly_timed(spec)).is_err() {
                        stop.store(true, Ordering::Relaxed);
                    }
                });
            });
        });
        let result = record_all(db, receiver, &stop, bar, outcome);
        // On an early stop the receiver has been dropped, so pending sends fail and end the
        // workers.
        if workers.join().is_err() {
            return Err(Error::WorkerPanicked);
        }
        result
    })
}

/// The flights of one campaign run: the runner and what each run's record carries besides
/// its outcome.
struct Flights<'a> {
    runner: &'a dyn MissionRunner,
    identity: &'a Identity,
    shard: String,
}

impl Flights<'_> {
    /// Flies one spec ([`fly`]) and times it: the run's record for the database.
    fn fly_timed(&self, spec: &MissionSpec) -> RunRecord {
        let started = Instant::now();
        let outcome = fly(self.runner, spec);
        RunRecord {
            spec: *spec,
            outcome,
            identity: self.identity.clone(),
            shard: self.shard.clone(),
            wall_time_s: started.elapsed().as_secs_f64(),
            finished_at_ms: 0,
        }
    }
}

/// Commits the runs arriving on `receiver` until the workers are done, counting them in
/// `outcome` and on `bar`; the first that cannot be committed raises `stop` and ends it.
fn record_all(
    db: &mut CampaignDb,
    receiver: mpsc::Receiver<RunRecord>,
    stop: &AtomicBool,
    bar: &ProgressBar,
    outcome: &mut CampaignProgress,
) -> crate::error::Result<()> {
    for record in receiver {
        let failed = record.outcome.is_err();
        if let Err(e) = db.record(record) {
            stop.store(true, Ordering::Relaxed);
            return Err(Error::RecordRun(e));
        }
        outcome.flown += 1;
        outcome.errors += usize::from(failed);
        bar.inc(1);
    }
    Ok(())
}

/// Arguments of `tools campaign`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct CampaignArgs {
    /// `merge` or `report`; without one, fly the campaign.
    #[command(subcommand)]
    pub action: Option<CampaignAction>,
    /// Options of a campaign run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// Subcommands of `tools campaign`.
#[derive(Debug, Subcommand)]
pub enum CampaignAction {
    /// Combine shard databases into one.
    Merge(MergeArgs),
    /// Write the report of a campaign database.
    Report(ReportArgs),
}

/// Options of a campaign run.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Number of caves, at least 1.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..))]
    pub caves: u64,
    /// Seed of the first cave; the last seed (first + caves - 1) must fit SQLite's i64.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(0..=i64::MAX as u64))]
    pub first_seed: u64,
    /// Missions flown in parallel, 1 to 1024 (default: all cores).
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_JOBS))]
    pub jobs: Option<usize>,
    /// Campaign database; an existing one is resumed.
    #[arg(long, value_name = "FILE.sqlite", default_value = "campaign.sqlite")]
    pub db: PathBuf,
    /// Write the report (report.md and figures) into this directory at the end.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Fly only the seeds of shard K of N (seed index % N == K).
    #[arg(long, value_name = "K/N", default_value = "0/1")]
    pub shard: Shard,
    /// Energy a failed mission counts as in the "all scenarios" means, J (positive).
    #[arg(long, value_name = "J", default_value_t = PAPER_FAILURE_ENERGY_J, value_parser = parse_failure_energy)]
    pub failure_energy: f64,
    /// Edge cost of the planner: stop-stop (the paper's) or dynamic. Recorded in the
    /// parameters; both predictions are recorded for every run.
    #[arg(long, default_value = "stop-stop")]
    pub edge_cost: EdgeCost,
    /// Roadmap node capacity of the planner: 1024 (the flight controller's) or 2048 (twice
    /// that, with the edge pool to match; more than the STM32F405's SRAM holds). Recorded in
    /// the parameters when it is not the board's.
    #[arg(long, value_name = "NODES", default_value = "1024")]
    pub roadmap_nodes: RoadmapCapacity,
    /// Inject the faults of this file into every mission: one fault per line,
    /// KIND[:PARAMS][@START[+DURATION]], `#` comments (docs/reliability.md). They are
    /// recorded in the campaign's parameters.
    #[arg(long, value_name = "FILE")]
    pub faults: Option<PathBuf>,
}

impl RunArgs {
    /// The plan of these arguments ([`CampaignPlan::new`]).
    pub fn plan(&self) -> Result<CampaignPlan, String> {
        CampaignPlan::new(self.caves, self.first_seed, self.shard)
    }
}

/// The fault plan of `--faults FILE` (none without the flag).
pub fn fault_plan(args: &RunArgs) -> crate::error::Result<sitl::faults::FaultPlan> {
    let Some(path) = &args.faults else {
        return Ok(sitl::faults::FaultPlan::NONE);
    };
    let text = std::fs::read_to_string(path).map_err(|source| Error::FaultFile {
        path: path.clone(),
        source,
    })?;
    sitl::faults::FaultPlan::parse_file_text(&text).map_err(|message| Error::Faults {
        path: path.clone(),
        message,
    })
}

/// Arguments of `tools campaign merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Output database (created, or extended when it has the same parameters).
    #[arg(long, value_name = "OUT.sqlite")]
    pub db: PathBuf,
    /// Shard databases to combine.
    #[arg(required = true, value_name = "DB")]
    pub inputs: Vec<PathBuf>,
}

/// Arguments of `tools campaign report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Campaign database.
    #[arg(long, value_name = "FILE.sqlite")]
    pub db: PathBuf,
    /// Directory for report.md and the figures.
    #[arg(long, value_name = "DIR")]
    pub report: PathBuf,
    /// Energy a failed mission counts as in the "all scenarios" means, J (positive).
    #[arg(long, value_name = "J", default_value_t = PAPER_FAILURE_ENERGY_J, value_parser = parse_failure_energy)]
    pub failure_energy: f64,
}

/// Parses `--failure-energy`: a positive, finite number of joules.
fn parse_failure_energy(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(joules) if joules.is_finite() && joules > 0.0 => Ok(joules),
        _ => Err(format!("'{text}' is not a positive number of joules")),
    }
}

fn write_report_of(db_path: &Path, dir: &Path, failure_energy_j: f64) -> crate::error::Result<()> {
    let records = CampaignDb::open_read_only(db_path)?.records()?;
    let path = report::write_report(&records, dir, failure_energy_j)?;
    println!("report: {}", path.display());
    Ok(())
}

/// Runs `tools campaign` (and its `merge` and `report` subcommands). Flying needs `runner`;
/// merging and reporting do not.
pub fn run(args: &CampaignArgs, runner: Option<&dyn MissionRunner>) -> crate::error::Result<()> {
    match &args.action {
        Some(CampaignAction::Merge(merge)) => {
            let inputs: Vec<&Path> = merge.inputs.iter().map(PathBuf::as_path).collect();
            let added = CampaignDb::merge(&merge.db, &inputs)?;
            println!(
                "merged {} databases into {}: {added} runs added",
                inputs.len(),
                merge.db.display()
            );
            Ok(())
        }
        Some(CampaignAction::Report(report_args)) => write_report_of(
            &report_args.db,
            &report_args.report,
            report_args.failure_energy,
        ),
        None => {
            let run_args = &args.run;
            let runner = runner.ok_or(Error::NoRunner)?;
            let plan = run_args.plan().map_err(Error::Arguments)?;
            let done = run_campaign(&run_args.db, &plan, runner, run_args.jobs, true)?;
            println!(
                "campaign {}: {} missions planned, {} already recorded, {} flown ({} errors), db {}",
                plan.shard,
                done.planned,
                done.skipped,
                done.flown,
                done.errors,
                run_args.db.display()
            );
            match &run_args.report {
                Some(dir) => write_report_of(&run_args.db, dir, run_args.failure_energy),
                None => Ok(()),
            }
        }
    }
}
