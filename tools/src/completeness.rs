//! `tools completeness`: how many of the problems a cave connects the planner solves. Every
//! problem of a seed range is flown kinematically (`tools plan`'s executor: the firmware's
//! mission logic, the truth's range scans, straight moves node to node) for the four columns
//! of the paper's experiment, and set beside the flood fill of the true cave: solved of
//! connected, the outcomes of the rest, false "no path" conclusions, the energy of the solved
//! problems and how far their flown length is from the shortest free path.

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Args;
use rayon::prelude::*;
use serde::Serialize;
use shared::Medium;
use sitl::cave::{Domain, Neighbourhood};
use sitl::mission::Vehicle;
use sitl::scenario::{ScenarioSettings, build_planner, prepare};

use crate::error::Error;
use crate::plan::{PlanReport, fly};

/// The four columns of the paper's table: (problem, vehicle).
pub const COLUMNS: [(Medium, Vehicle); 4] = [
    (Medium::Air, Vehicle::Hybrid),
    (Medium::Air, Vehicle::Air),
    (Medium::Water, Vehicle::Hybrid),
    (Medium::Water, Vehicle::Water),
];

/// Arguments of `tools completeness`.
#[derive(Debug, Args)]
pub struct CompletenessArgs {
    /// First cave seed (at most 2^63 - 1, as the campaign's).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    first_seed: u64,
    /// Number of caves (seeds `first_seed..first_seed + caves`).
    #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    caves: u64,
    /// Write every problem's row as one JSON line to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    rows: Option<PathBuf>,
}

/// One problem: the cave's truth beside the kinematic run.
#[derive(Debug, Clone, Serialize)]
pub struct ProblemRow {
    /// Cave seed.
    pub seed: u64,
    /// `air` or `water`.
    pub problem: &'static str,
    /// `hybrid`, `air` or `water`.
    pub vehicle: &'static str,
    /// Shortest free chain of face neighbours in the truth, m (`None`: not connected).
    pub free_distance_m: Option<usize>,
    /// The run (`None` when the problem could not be set up: its reason is in `error`).
    pub run: Option<PlanReport>,
    /// Why the problem could not be flown at all.
    pub error: Option<String>,
}

impl ProblemRow {
    fn solved(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.solved)
    }

    fn reason(&self) -> String {
        match (&self.run, &self.error) {
            (Some(r), _) => r.reason.to_string(),
            (None, Some(e)) => format!("setup: {e}"),
            (None, None) => "setup".into(),
        }
    }
}

/// Flies one problem and measures its truth.
pub fn fly_problem(seed: u64, problem: Medium, vehicle: Vehicle) -> ProblemRow {
    let mut row = ProblemRow {
        seed,
        problem: problem.name(),
        vehicle: vehicle.name(),
        free_distance_m: None,
        run: None,
        error: None,
    };
    let scenario = match prepare(seed, problem, vehicle) {
        Ok(s) => s,
        Err(e) => {
            row.error = Some(e.to_string());
            return row;
        }
    };
    let to_cave = |v: firmware::planning::voxel::Voxel| [v.i as usize, v.j as usize, v.k as usize];
    let domain = match vehicle {
        Vehicle::Hybrid => Domain::Hybrid,
        Vehicle::Air => Domain::Only(Medium::Air),
        Vehicle::Water => Domain::Only(Medium::Water),
    };
    row.free_distance_m = scenario.cave.free_distance(
        to_cave(scenario.start),
        to_cave(scenario.goal),
        domain,
        Neighbourhood::Face,
    );
    let settings = ScenarioSettings::default();
    let flown = firmware::planning::energy::EnergyTable::embedded()
        .map_err(Error::EmbeddedTable)
        .and_then(|model| {
            let planner = build_planner(&scenario, &settings, &model)?;
            fly(&scenario, planner, &model, &settings)
        });
    match flown {
        Ok(run) => row.run = Some(run),
        Err(e) => row.error = Some(crate::error::chain(&e)),
    }
    row
}

/// Figures of one column.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ColumnSummary {
    /// Problems.
    pub problems: usize,
    /// Problems whose start and goal the truth connects.
    pub connected: usize,
    /// Connected problems solved.
    pub solved_connected: usize,
    /// Problems solved that the truth does not connect (must be 0).
    pub solved_unconnected: usize,
    /// Connected problems concluded "no path".
    pub false_no_path: usize,
    /// Outcomes of the connected problems not solved, by reason.
    pub failures: BTreeMap<String, usize>,
    /// Mean stop-stop energy of the solved problems, J.
    pub mean_energy_j: f64,
    /// Mean ratio of flown length to the shortest free path over the solved problems.
    pub mean_length_ratio: f64,
}

/// Summarises the rows of one column.
pub fn summarise(rows: &[&ProblemRow]) -> ColumnSummary {
    let mut s = ColumnSummary {
        problems: rows.len(),
        ..ColumnSummary::default()
    };
    let (mut energy, mut ratio, mut ratios) = (0.0, 0.0, 0usize);
    for row in rows {
        let connected = row.free_distance_m.is_some();
        s.connected += usize::from(connected);
        if row.solved() {
            if let Some(run) = &row.run {
                energy += run.graph_cost_j;
                if let Some(d) = row.free_distance_m.filter(|&d| d > 0) {
                    ratio += run.path_length_m / d as f64;
                    ratios += 1;
                }
            }
            if connected {
                s.solved_connected += 1;
            } else {
                s.solved_unconnected += 1;
            }
        } else if connected {
            let reason = row.reason();
            s.false_no_path +=
                usize::from(row.run.as_ref().is_some_and(|r| {
                    matches!(r.reason, firmware::outcome::Outcome::NoPath { .. })
                }));
            *s.failures.entry(reason).or_default() += 1;
        }
    }
    let solved = s.solved_connected + s.solved_unconnected;
    s.mean_energy_j = if solved > 0 {
        energy / solved as f64
    } else {
        0.0
    };
    s.mean_length_ratio = if ratios > 0 {
        ratio / ratios as f64
    } else {
        0.0
    };
    s
}

/// Mean saving of `a` over `b` on the problems both solve, % of `b`'s energy; the count.
pub fn paired_saving(a: &[&ProblemRow], b: &[&ProblemRow]) -> (f64, usize) {
    let energy = |rows: &[&ProblemRow]| -> BTreeMap<u64, f64> {
        rows.iter()
            .filter(|r| r.solved())
            .filter_map(|r| r.run.as_ref().map(|run| (r.seed, run.graph_cost_j)))
            .collect()
    };
    let (ea, eb) = (energy(a), energy(b));
    let pairs: Vec<(f64, f64)> = ea
        .iter()
        .filter_map(|(seed, &x)| eb.get(seed).map(|&y| (x, y)))
        .collect();
    let (sa, sb) = pairs
        .iter()
        .fold((0.0, 0.0), |(sa, sb), (x, y)| (sa + x, sb + y));
    let saving = if sb > 0.0 {
        100.0 * (1.0 - sa / sb)
    } else {
        0.0
    };
    (saving, pairs.len())
}

/// Runs `tools completeness`.
pub fn run(args: &CompletenessArgs) -> crate::error::Result<()> {
    let last = args
        .first_seed
        .checked_add(args.caves)
        .ok_or(Error::SeedRangeOverflow)?;
    let jobs: Vec<(u64, Medium, Vehicle)> = (args.first_seed..last)
        .flat_map(|seed| COLUMNS.iter().map(move |&(p, v)| (seed, p, v)))
        .collect();
    let rows: Vec<ProblemRow> = jobs
        .par_iter()
        .map(|&(seed, p, v)| fly_problem(seed, p, v))
        .collect();
    if let Some(path) = &args.rows {
        let mut text = String::new();
        for row in &rows {
            text.push_str(&serde_json::to_string(row)?);
            text.push('\n');
        }
        std::fs::write(path, text).map_err(|source| crate::error::FileError::Write {
            path: path.clone(),
            source,
        })?;
    }
    let column = |p: Medium, v: Vehicle| -> Vec<&ProblemRow> {
        rows.iter()
            .filter(|r| r.problem == p.name() && r.vehicle == v.name())
            .collect()
    };
    println!(
        "caves {}..{} (kinematic, board capacities)",
        args.first_seed,
        last - 1
    );
    println!(
        "{:<16} {:>9} {:>7} {:>7} {:>10} {:>9} {:>7}  failures",
        "column", "connected", "solved", "%", "energy J", "len/free", "false-np"
    );
    for (p, v) in COLUMNS {
        let s = summarise(&column(p, v));
        println!(
            "{:<16} {:>9} {:>7} {:>6.1}% {:>10.0} {:>9.2} {:>7}  {:?}{}",
            format!("{} {}", v.name(), p.name()),
            s.connected,
            s.solved_connected,
            100.0 * s.solved_connected as f64 / s.connected.max(1) as f64,
            s.mean_energy_j,
            s.mean_length_ratio,
            s.false_no_path,
            s.failures,
            if s.solved_unconnected > 0 {
                format!(" SOLVED BUT NOT CONNECTED: {}", s.solved_unconnected)
            } else {
                String::new()
            }
        );
    }
    let (saving, pairs) = paired_saving(
        &column(Medium::Air, Vehicle::Hybrid),
        &column(Medium::Air, Vehicle::Air),
    );
    println!("air problems both solve: {pairs}; hybrid saves {saving:.1} % energy over air-only");
    let (saving, pairs) = paired_saving(
        &column(Medium::Water, Vehicle::Hybrid),
        &column(Medium::Water, Vehicle::Water),
    );
    println!(
        "water problems both solve: {pairs}; hybrid saves {saving:.1} % energy over water-only"
    );
    Ok(())
}
