//! The campaign report (paper Section V, Figs. 8-9): `report.md` with our figures next to the
//! paper's published ones, and PNG figures drawn with the shared bundled font.
//!
//! Problem accounting: a problem is a (cave, medium) pair. It is *counted* when both of its
//! vehicles (hybrid and the single-medium one) have a row and neither row is a runner error; a
//! problem with an error row (e.g. a cave that cannot host it) or a missing row (an unfinished
//! or sharded database) is excluded from every statistic and listed separately.
//!
//! This module holds what the report shows ([`Report`]) and writes it ([`write_report`]);
//! `analysis` computes it from the database rows, `markdown` writes its text and `figures`
//! draws Figs. 8 and 9.

mod analysis;
mod figures;
mod markdown;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use shared::Medium;
use sitl::mission::Vehicle;

use crate::error::Error;

use super::db::RunRecord;
use super::outcomes::{self, ColumnOutcomes};
use super::stats::{MeanSe, Regression, TestResult};

/// The paper's published values (Section V and Fig. 8), the reference of the reproduction.
pub mod paper {
    /// Caves of the paper's campaign.
    pub const CAVES: u32 = 200;
    /// Completed of 200, columns as [`super::COLUMNS`]: hybrid (air), air-only, hybrid (water),
    /// water-only.
    pub const COMPLETED_OF_200: [u32; 4] = [148, 104, 134, 95];
    /// Mean |graph - actual| / actual in %, columns as [`super::COLUMNS`].
    pub const PREDICTION_ABS_DIFF_PCT: [f64; 4] = [23.17, 3.38, 20.42, 20.81];
    /// Share of the 400 problems the hybrid planner solved, %.
    pub const SOLVED_HYBRID_PCT: f64 = 70.5;
    /// Share of the 400 problems the single-medium planners solved, %.
    pub const SOLVED_SINGLE_PCT: f64 = 49.75;
    /// p-value of the paper's chi-squared test on the solved fractions.
    pub const CHI_SQUARED_P: f64 = 2e-9;
    /// Problems both vehicles solved: air, water.
    pub const BOTH_SOLVED: [u32; 2] = [104, 94];
    /// Hybrid energy saving on problems both solve, %: air (significant), water (not).
    pub const HYBRID_SAVING_PCT: [f64; 2] = [27.0, 2.7];
    /// Whether the paper found the saving significant at 95 %: air, water.
    pub const SAVING_SIGNIFICANT: [bool; 2] = [true, false];
    /// Trajectories (solved runs) of the paper's campaign.
    pub const TRAJECTORIES: u32 = 481;
    /// Share of those whose graph cost is below the executed cost, %.
    pub const GRAPH_BELOW_ACTUAL_PCT: f64 = 65.0;
}

/// A column of the paper's Fig. 8 table: a problem medium and the vehicle flying it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Column {
    /// Medium of the problem.
    pub problem: Medium,
    /// Vehicle.
    pub vehicle: Vehicle,
    /// Heading in the report.
    pub label: &'static str,
}

/// The four columns, in the paper's order.
pub const COLUMNS: [Column; 4] = [
    Column {
        problem: Medium::Air,
        vehicle: Vehicle::Hybrid,
        label: "hybrid (air)",
    },
    Column {
        problem: Medium::Air,
        vehicle: Vehicle::Air,
        label: "air-only",
    },
    Column {
        problem: Medium::Water,
        vehicle: Vehicle::Hybrid,
        label: "hybrid (water)",
    },
    Column {
        problem: Medium::Water,
        vehicle: Vehicle::Water,
        label: "water-only",
    },
];

/// One solved run as a point of the prediction analysis (paper Fig. 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionPoint {
    /// Mean speed relative to the column's median mean speed, %.
    pub speed_increase_pct: f64,
    /// Length of the flown trajectory, m.
    pub length_m: f64,
    /// (graph - actual) / actual, %.
    pub relative_difference_pct: f64,
}

/// Statistics of one column.
#[derive(Debug, Clone)]
pub struct ColumnStats {
    /// The column.
    pub column: Column,
    /// Counted problems.
    pub problems: usize,
    /// Of those, solved by this vehicle.
    pub solved: usize,
    /// Graph (stop-stop) cost of the solved runs, J.
    pub graph_j: Option<MeanSe>,
    /// Executed energy of the solved runs, J.
    pub actual_j: Option<MeanSe>,
    /// Mean |graph - actual| / actual of the solved runs, %.
    pub prediction_abs_pct: Option<f64>,
    /// Dynamic prediction of the solved runs (edges priced with their end speeds), J.
    pub dynamic_j: Option<MeanSe>,
    /// Mean |dynamic - actual| / actual of the solved runs, %.
    pub dynamic_prediction_abs_pct: Option<f64>,
    /// Solved runs whose graph cost is below the executed energy.
    pub graph_below_actual: usize,
    /// Points of the prediction analysis.
    pub points: Vec<PredictionPoint>,
    /// Relative difference against speed increase.
    pub against_speed: Option<Regression>,
    /// Relative difference against trajectory length.
    pub against_length: Option<Regression>,
    /// How the missions ended, beside the flood fill's connectivity.
    pub outcomes: ColumnOutcomes,
}

/// Hybrid against single-medium on the problems both solve (one problem medium).
#[derive(Debug, Clone)]
pub struct PairedComparison {
    /// Medium of the problems.
    pub medium: Medium,
    /// Problems both solved.
    pub both_solved: usize,
    /// Mean executed energy, hybrid, J.
    pub hybrid_mean_j: Option<f64>,
    /// Mean executed energy, single-medium, J.
    pub single_mean_j: Option<f64>,
    /// `1 - hybrid / single` of the means, %.
    pub saving_pct: Option<f64>,
    /// Paired t-test on the executed energies (hybrid - single).
    pub t_test: Option<TestResult>,
    /// F-test var(hybrid) / var(single).
    pub f_test: Option<TestResult>,
}

/// One bar pair of the Fig. 8-like chart: mean graph and executed energy with failures
/// counted at a failure energy.
#[derive(Debug, Clone, Copy)]
pub struct EnergyBar {
    /// Graph cost (failure energy for unsolved problems), J.
    pub graph_j: Option<MeanSe>,
    /// Executed energy (failure energy for unsolved problems), J.
    pub actual_j: Option<MeanSe>,
}

/// Scenario groups of Fig. 8: air problems, water problems, all.
pub const SCENARIOS: [&str; 3] = ["air scenarios", "water scenarios", "all scenarios"];

/// Fig. 8 energies with one failure energy: `[scenario][hybrid, single-medium]`.
#[derive(Debug, Clone)]
pub struct EnergyTable {
    /// Energy a failure counts as, J.
    pub failure_energy_j: f64,
    /// Bars per scenario ([`SCENARIOS`]) and vehicle class (hybrid, single-medium).
    pub bars: [[EnergyBar; 2]; 3],
}

/// Everything the report shows.
#[derive(Debug, Clone)]
pub struct Report {
    /// Rows in the database.
    pub rows: usize,
    /// Distinct caves in the database.
    pub caves: usize,
    /// Counted problems per medium: air, water.
    pub counted: [usize; 2],
    /// Problems excluded because a run errored.
    pub excluded_error: usize,
    /// Problems excluded because a run is missing.
    pub excluded_incomplete: usize,
    /// Error texts with their counts.
    pub errors: BTreeMap<String, usize>,
    /// The four columns.
    pub columns: Vec<ColumnStats>,
    /// Solved counts over all counted problems: hybrid, single-medium.
    pub solved_overall: [usize; 2],
    /// Chi-squared on hybrid vs single-medium solved fractions.
    pub chi_squared: Option<TestResult>,
    /// Problems solved by the hybrid alone, by the single-medium vehicle alone.
    pub discordant: [u64; 2],
    /// McNemar on the paired problems.
    pub mcnemar: Option<TestResult>,
    /// Air and water paired comparisons.
    pub paired: [PairedComparison; 2],
    /// Solved runs over all columns, and those with graph cost below executed energy.
    pub graph_below_actual: [usize; 2],
    /// Longest successful run (largest executed energy), J.
    pub longest_success_j: Option<f64>,
    /// Fig. 8 energies with the requested failure energy.
    pub energy_requested: EnergyTable,
    /// Fig. 8 energies with 1.2 x our longest successful run.
    pub energy_own_scale: Option<EnergyTable>,
    /// The planner edge costs of the rows (`edge_cost` of their parameters), sorted.
    pub edge_costs: Vec<String>,
}

/// Writes `report.md`, `fig8_energy.png`, `fig8_energy_own_scale.png` (when there is a
/// successful run) and `fig9_prediction.png` into `dir`; returns the path of report.md.
pub fn write_report(
    records: &[RunRecord],
    dir: &Path,
    failure_energy_j: f64,
) -> crate::error::Result<PathBuf> {
    std::fs::create_dir_all(dir).map_err(|source| crate::error::FileError::Create {
        path: dir.to_path_buf(),
        source,
    })?;
    let problems: BTreeMap<(u64, &str), (u64, Medium)> = records
        .iter()
        .map(|r| {
            let (seed, medium) = (r.spec.seed, r.spec.problem);
            ((seed, medium.name()), (seed, medium))
        })
        .collect();
    let problems: Vec<(u64, Medium)> = problems.into_values().collect();
    let report = Report::compute(
        records,
        failure_energy_j,
        &outcomes::connectivity(&problems),
    );
    figures::draw_energy_bars(&dir.join("fig8_energy.png"), &report.energy_requested)
        .map_err(|e| figure("fig8_energy.png", e))?;
    if let Some(table) = &report.energy_own_scale {
        figures::draw_energy_bars(&dir.join("fig8_energy_own_scale.png"), table)
            .map_err(|e| figure("fig8_energy_own_scale.png", e))?;
    }
    figures::draw_prediction(&dir.join("fig9_prediction.png"), &report.columns)
        .map_err(|e| figure("fig9_prediction.png", e))?;
    let path = dir.join("report.md");
    std::fs::write(&path, report.to_markdown()).map_err(|source| {
        crate::error::FileError::Write {
            path: path.clone(),
            source,
        }
    })?;
    Ok(path)
}

/// The error of drawing the report's figure `name`.
fn figure(name: &'static str, source: Error) -> Error {
    Error::Figure {
        name,
        source: Box::new(source),
    }
}
