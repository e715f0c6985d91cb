//! The campaign report (paper Section V, Figs. 8-9): `report.md` with our figures next to the
//! paper's published ones, and PNG figures drawn with the shared bundled font.
//!
//! Problem accounting: a problem is a (cave, medium) pair. It is *counted* when both of its
//! vehicles (hybrid and the single-medium one) have a row and neither row is a runner error; a
//! problem with an error row (e.g. a cave that cannot host it) or a missing row (an unfinished
//! or sharded database) is excluded from every statistic and listed separately.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use shared::Medium;
use sitl::mission::{MissionResult, Vehicle};
use sitl::plot::{FONT_FAMILY, PALETTE, ensure_font};

use super::db::RunRecord;
use super::outcomes::{self, ColumnOutcomes, Connectivity};
use super::stats::{self, MeanSe, Regression, TestResult};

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

/// The single-medium vehicle of a problem medium.
fn single_vehicle(problem: Medium) -> Vehicle {
    match problem {
        Medium::Air => Vehicle::Air,
        Medium::Water => Vehicle::Water,
    }
}

/// One counted problem: the outcome of the hybrid and of the single-medium vehicle.
#[derive(Debug, Clone)]
struct Problem {
    seed: u64,
    medium: Medium,
    hybrid: MissionResult,
    single: MissionResult,
}

impl Problem {
    fn result(&self, vehicle: Vehicle) -> &MissionResult {
        if vehicle == Vehicle::Hybrid {
            &self.hybrid
        } else {
            &self.single
        }
    }
}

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

/// The planner edge cost in a runner's parameters JSON (`unrecorded` when it has none).
fn edge_cost_of(parameters_json: &str) -> String {
    serde_json::from_str::<serde_json::Value>(parameters_json)
        .ok()
        .and_then(|v| v.get("edge_cost")?.as_str().map(str::to_string))
        .unwrap_or_else(|| "unrecorded".to_string())
}

fn medium_index(medium: Medium) -> usize {
    match medium {
        Medium::Air => 0,
        Medium::Water => 1,
    }
}

fn percent(part: usize, whole: usize) -> Option<f64> {
    (whole > 0).then(|| 100.0 * part as f64 / whole as f64)
}

fn column_stats(column: Column, problems: &[Problem], connectivity: &Connectivity) -> ColumnStats {
    let mine: Vec<&Problem> = problems
        .iter()
        .filter(|p| p.medium == column.problem)
        .collect();
    let runs: Vec<(u64, &MissionResult)> = mine
        .iter()
        .map(|p| (p.seed, p.result(column.vehicle)))
        .collect();
    let solved: Vec<&MissionResult> = mine
        .iter()
        .map(|p| p.result(column.vehicle))
        .filter(|r| r.solved)
        .collect();
    let graph: Vec<f64> = solved.iter().map(|r| r.graph_cost_j).collect();
    let actual: Vec<f64> = solved.iter().map(|r| r.actual_energy_j).collect();
    let with_energy: Vec<&&MissionResult> =
        solved.iter().filter(|r| r.actual_energy_j > 0.0).collect();
    let abs_pct_of = |predicted: fn(&MissionResult) -> f64| -> Vec<f64> {
        with_energy
            .iter()
            .map(|r| 100.0 * (predicted(r) - r.actual_energy_j).abs() / r.actual_energy_j)
            .collect()
    };
    let abs_pct = abs_pct_of(|r| r.graph_cost_j);
    let dynamic_abs_pct = abs_pct_of(|r| r.dynamic_cost_j);
    let dynamic: Vec<f64> = solved.iter().map(|r| r.dynamic_cost_j).collect();
    let speeds: Vec<f64> = with_energy.iter().map(|r| r.mean_speed_mps).collect();
    let median_speed = stats::median(&speeds).filter(|&m| m > 0.0);
    let points: Vec<PredictionPoint> = match median_speed {
        Some(median) => with_energy
            .iter()
            .map(|r| PredictionPoint {
                speed_increase_pct: 100.0 * (r.mean_speed_mps - median) / median,
                length_m: r.path_length_m,
                relative_difference_pct: 100.0 * (r.graph_cost_j - r.actual_energy_j)
                    / r.actual_energy_j,
            })
            .collect(),
        None => Vec::new(),
    };
    let ys: Vec<f64> = points.iter().map(|p| p.relative_difference_pct).collect();
    let speed_x: Vec<f64> = points.iter().map(|p| p.speed_increase_pct).collect();
    let length_x: Vec<f64> = points.iter().map(|p| p.length_m).collect();
    ColumnStats {
        column,
        problems: mine.len(),
        solved: solved.len(),
        graph_j: stats::mean_se(&graph),
        actual_j: stats::mean_se(&actual),
        prediction_abs_pct: stats::mean(&abs_pct),
        dynamic_j: stats::mean_se(&dynamic),
        dynamic_prediction_abs_pct: stats::mean(&dynamic_abs_pct),
        graph_below_actual: solved
            .iter()
            .filter(|r| r.graph_cost_j < r.actual_energy_j)
            .count(),
        against_speed: stats::linear_regression(&speed_x, &ys),
        against_length: stats::linear_regression(&length_x, &ys),
        points,
        outcomes: outcomes::column_outcomes(&runs, column.problem, column.vehicle, connectivity),
    }
}

fn paired_comparison(medium: Medium, problems: &[Problem]) -> PairedComparison {
    let both: Vec<&Problem> = problems
        .iter()
        .filter(|p| p.medium == medium && p.hybrid.solved && p.single.solved)
        .collect();
    let hybrid: Vec<f64> = both.iter().map(|p| p.hybrid.actual_energy_j).collect();
    let single: Vec<f64> = both.iter().map(|p| p.single.actual_energy_j).collect();
    let (hybrid_mean_j, single_mean_j) = (stats::mean(&hybrid), stats::mean(&single));
    let saving_pct = match (hybrid_mean_j, single_mean_j) {
        (Some(h), Some(s)) if s > 0.0 => Some(100.0 * (1.0 - h / s)),
        _ => None,
    };
    PairedComparison {
        medium,
        both_solved: both.len(),
        hybrid_mean_j,
        single_mean_j,
        saving_pct,
        t_test: stats::paired_t(&hybrid, &single),
        f_test: stats::f_test(&hybrid, &single),
    }
}

fn energy_table(problems: &[Problem], failure_energy_j: f64) -> EnergyTable {
    let charge = |r: &MissionResult, graph: bool| match (r.solved, graph) {
        (false, _) => failure_energy_j,
        (true, true) => r.graph_cost_j,
        (true, false) => r.actual_energy_j,
    };
    let bar = |scenario: Option<Medium>, vehicle_is_hybrid: bool| {
        let results: Vec<&MissionResult> = problems
            .iter()
            .filter(|p| scenario.is_none_or(|m| p.medium == m))
            .map(|p| {
                if vehicle_is_hybrid {
                    &p.hybrid
                } else {
                    &p.single
                }
            })
            .collect();
        let values =
            |graph: bool| -> Vec<f64> { results.iter().map(|r| charge(r, graph)).collect() };
        EnergyBar {
            graph_j: stats::mean_se(&values(true)),
            actual_j: stats::mean_se(&values(false)),
        }
    };
    let scenarios = [Some(Medium::Air), Some(Medium::Water), None];
    EnergyTable {
        failure_energy_j,
        bars: scenarios.map(|s| [bar(s, true), bar(s, false)]),
    }
}

impl Report {
    /// Computes the report of `records`, counting a failure at `failure_energy_j`, with the
    /// problems' `connectivity` in the true caves ([`outcomes::connectivity`]).
    pub fn compute(
        records: &[RunRecord],
        failure_energy_j: f64,
        connectivity: &Connectivity,
    ) -> Report {
        type Runs<'a> = BTreeMap<Vehicle, &'a RunRecord>;
        let mut by_problem: BTreeMap<(u64, usize), Runs<'_>> = BTreeMap::new();
        let mut errors: BTreeMap<String, usize> = BTreeMap::new();
        for record in records {
            let key = (record.spec.seed, medium_index(record.spec.problem));
            by_problem
                .entry(key)
                .or_default()
                .insert(record.spec.vehicle, record);
            if let Err(text) = &record.outcome {
                *errors.entry(text.clone()).or_default() += 1;
            }
        }
        let mut problems = Vec::new();
        let (mut excluded_error, mut excluded_incomplete) = (0, 0);
        for (&(seed, medium_i), runs) in &by_problem {
            let medium = if medium_i == 0 {
                Medium::Air
            } else {
                Medium::Water
            };
            let outcome = |vehicle| runs.get(&vehicle).map(|r| r.outcome.as_ref());
            match (outcome(Vehicle::Hybrid), outcome(single_vehicle(medium))) {
                (Some(Ok(hybrid)), Some(Ok(single))) => problems.push(Problem {
                    seed,
                    medium,
                    hybrid: hybrid.clone(),
                    single: single.clone(),
                }),
                (Some(Err(_)), _) | (_, Some(Err(_))) => excluded_error += 1,
                _ => excluded_incomplete += 1,
            }
        }
        let counted =
            [Medium::Air, Medium::Water].map(|m| problems.iter().filter(|p| p.medium == m).count());
        let columns: Vec<ColumnStats> = COLUMNS
            .iter()
            .map(|&c| column_stats(c, &problems, connectivity))
            .collect();
        let hybrid_solved = problems.iter().filter(|p| p.hybrid.solved).count();
        let single_solved = problems.iter().filter(|p| p.single.solved).count();
        let n = problems.len() as u64;
        let (h, s) = (hybrid_solved as u64, single_solved as u64);
        let only_hybrid = problems
            .iter()
            .filter(|p| p.hybrid.solved && !p.single.solved)
            .count() as u64;
        let only_single = problems
            .iter()
            .filter(|p| !p.hybrid.solved && p.single.solved)
            .count() as u64;
        let solved_runs: Vec<&MissionResult> = problems
            .iter()
            .flat_map(|p| [&p.hybrid, &p.single])
            .filter(|r| r.solved)
            .collect();
        let longest_success_j = solved_runs
            .iter()
            .map(|r| r.actual_energy_j)
            .filter(|e| e.is_finite())
            .reduce(f64::max);
        Report {
            rows: records.len(),
            caves: by_problem
                .keys()
                .map(|k| k.0)
                .collect::<std::collections::BTreeSet<_>>()
                .len(),
            counted,
            excluded_error,
            excluded_incomplete,
            errors,
            solved_overall: [hybrid_solved, single_solved],
            chi_squared: stats::chi_squared_2x2([[h, n - h], [s, n - s]]),
            discordant: [only_hybrid, only_single],
            mcnemar: stats::mcnemar(only_hybrid, only_single),
            paired: [Medium::Air, Medium::Water].map(|m| paired_comparison(m, &problems)),
            graph_below_actual: [
                solved_runs.len(),
                solved_runs
                    .iter()
                    .filter(|r| r.graph_cost_j < r.actual_energy_j)
                    .count(),
            ],
            longest_success_j,
            energy_requested: energy_table(&problems, failure_energy_j),
            energy_own_scale: longest_success_j
                .filter(|&e| e > 0.0)
                .map(|e| energy_table(&problems, 1.2 * e)),
            columns,
            edge_costs: records
                .iter()
                .map(|r| edge_cost_of(&r.identity.parameters_json))
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect(),
        }
    }

    /// The report as Markdown; every missing figure prints as "n/a".
    pub fn to_markdown(&self) -> String {
        let mut md = String::new();
        self.write_markdown(&mut md);
        md
    }

    fn write_markdown(&self, md: &mut String) {
        let counted = self.counted[0] + self.counted[1];
        let _ = writeln!(md, "# Monte Carlo campaign (paper Sections IV-V)\n");
        let _ = writeln!(
            md,
            "{} runs over {} caves; {} problems counted ({} air, {} water); excluded: {} with a \
             runner error, {} incomplete (a run missing). A problem counts when both its vehicles \
             have a row without error.\n",
            self.rows,
            self.caves,
            counted,
            self.counted[0],
            self.counted[1],
            self.excluded_error,
            self.excluded_incomplete
        );
        if !self.errors.is_empty() {
            let _ = writeln!(md, "Runner errors:\n");
            for (text, count) in &self.errors {
                let _ = writeln!(md, "- {count} x `{}`", text.replace('`', "'"));
            }
            let _ = writeln!(md);
        }
        let _ = writeln!(
            md,
            "Planner edge cost: {}. Both predictions of every flown path are recorded: \
             stop-stop (every edge from rest to rest, the paper's graph cost) and dynamic \
             (each edge priced with the vehicle's speed at its ends: at rest where it stopped, \
             passing elsewhere).\n",
            self.edge_costs.join(", ")
        );
        self.write_columns(md);
        let labels: Vec<&str> = self.columns.iter().map(|c| c.column.label).collect();
        let columns: Vec<(usize, &ColumnOutcomes)> = self
            .columns
            .iter()
            .map(|c| (c.problems, &c.outcomes))
            .collect();
        outcomes::write_outcomes(md, &labels, &columns);
        self.write_solved(md);
        self.write_paired(md);
        let _ = writeln!(md, "## Energy, mean and standard error (paper Fig. 8)\n");
        let _ = writeln!(
            md,
            "Means over every counted problem of the scenario; a failed mission counts at the \
             failure energy for both the graph and the executed figure. Longest successful run: \
             {} J.\n",
            fmt_opt(self.longest_success_j, 0)
        );
        write_energy_table(md, &self.energy_requested, "the requested failure energy");
        match &self.energy_own_scale {
            Some(table) => write_energy_table(md, table, "1.2 x our longest successful run"),
            None => {
                let _ = writeln!(
                    md,
                    "With 1.2 x our longest successful run: n/a (no successful run).\n"
                );
            }
        }
        self.write_prediction(md);
    }

    fn write_columns(&self, md: &mut String) {
        let _ = writeln!(md, "## Per column (paper Fig. 8 table)\n");
        let heading: Vec<&str> = self.columns.iter().map(|c| c.column.label).collect();
        let _ = writeln!(md, "| | {} |", heading.join(" | "));
        let _ = writeln!(md, "|---|{}", "---|".repeat(self.columns.len()));
        let row = |md: &mut String, name: &str, cells: Vec<String>| {
            let _ = writeln!(md, "| {name} | {} |", cells.join(" | "));
        };
        row(
            md,
            "completed (ours)",
            self.columns
                .iter()
                .map(|c| format!("{} of {}", c.solved, c.problems))
                .collect(),
        );
        row(
            md,
            "completed (paper)",
            paper::COMPLETED_OF_200
                .iter()
                .map(|n| format!("{n} of {}", paper::CAVES))
                .collect(),
        );
        row(
            md,
            "prediction abs. diff. % (ours, stop-stop)",
            self.columns
                .iter()
                .map(|c| fmt_opt(c.prediction_abs_pct, 2))
                .collect(),
        );
        row(
            md,
            "prediction abs. diff. % (ours, dynamic)",
            self.columns
                .iter()
                .map(|c| fmt_opt(c.dynamic_prediction_abs_pct, 2))
                .collect(),
        );
        row(
            md,
            "prediction abs. diff. % (paper)",
            paper::PREDICTION_ABS_DIFF_PCT
                .iter()
                .map(|v| format!("{v:.2}"))
                .collect(),
        );
        row(
            md,
            "graph cost of solved, J",
            self.columns
                .iter()
                .map(|c| fmt_mean_se(c.graph_j))
                .collect(),
        );
        row(
            md,
            "dynamic prediction of solved, J",
            self.columns
                .iter()
                .map(|c| fmt_mean_se(c.dynamic_j))
                .collect(),
        );
        row(
            md,
            "executed energy of solved, J",
            self.columns
                .iter()
                .map(|c| fmt_mean_se(c.actual_j))
                .collect(),
        );
        row(
            md,
            "graph cost below executed",
            self.columns
                .iter()
                .map(|c| format!("{} of {}", c.graph_below_actual, c.solved))
                .collect(),
        );
        let _ = writeln!(md);
    }

    fn write_solved(&self, md: &mut String) {
        let counted = self.counted[0] + self.counted[1];
        let [hybrid, single] = self.solved_overall;
        let _ = writeln!(md, "## Solved problems (paper Section V)\n");
        let _ = writeln!(md, "| | ours | paper |\n|---|---|---|");
        let _ = writeln!(
            md,
            "| hybrid solved | {hybrid} of {counted} ({} %) | {} % |",
            fmt_opt(percent(hybrid, counted), 2),
            paper::SOLVED_HYBRID_PCT
        );
        let _ = writeln!(
            md,
            "| single-medium solved | {single} of {counted} ({} %) | {} % |",
            fmt_opt(percent(single, counted), 2),
            paper::SOLVED_SINGLE_PCT
        );
        let _ = writeln!(
            md,
            "| chi-squared 2x2, hybrid vs single-medium | {} | p ~ {:.0e} |",
            fmt_test(self.chi_squared),
            paper::CHI_SQUARED_P
        );
        let _ = writeln!(
            md,
            "| McNemar, paired problems (solved by hybrid only: {}, single only: {}) | {} | n/a |",
            self.discordant[0],
            self.discordant[1],
            fmt_test(self.mcnemar)
        );
        let paper_check = paper_chi_squared();
        let _ = writeln!(
            md,
            "\nChi-squared: Pearson, 1 dof, no continuity correction, on the table \
             [[hybrid solved, hybrid unsolved], [single solved, single unsolved]] over all counted \
             problems. The paper's counts ({} and {} of 400) through the same test give {}. \
             McNemar: Edwards' continuity correction, chi-squared with 1 dof.\n",
            paper_check.0,
            paper_check.1,
            fmt_test(paper_check.2)
        );
    }

    fn write_paired(&self, md: &mut String) {
        let _ = writeln!(
            md,
            "## Energy on problems both vehicles solve (paper Section V)\n"
        );
        let _ = writeln!(
            md,
            "| problem | both solved (ours / paper) | hybrid mean J | single mean J | hybrid saving % (ours / paper) | paired t-test | F-test |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|");
        for (i, p) in self.paired.iter().enumerate() {
            let _ = writeln!(
                md,
                "| {} | {} / {} | {} | {} | {} ({}) / {} ({}) | {} | {} |",
                p.medium.name(),
                p.both_solved,
                paper::BOTH_SOLVED.get(i).copied().unwrap_or_default(),
                fmt_opt(p.hybrid_mean_j, 0),
                fmt_opt(p.single_mean_j, 0),
                fmt_opt(p.saving_pct, 2),
                match p.t_test {
                    Some(t) if t.p_value < SIGNIFICANCE => "significant",
                    Some(t) if t.p_value.is_finite() => "not significant",
                    _ => "n/a",
                },
                paper::HYBRID_SAVING_PCT.get(i).copied().unwrap_or_default(),
                if paper::SAVING_SIGNIFICANT
                    .get(i)
                    .copied()
                    .unwrap_or_default()
                {
                    "significant"
                } else {
                    "not significant"
                },
                fmt_test(p.t_test),
                fmt_test(p.f_test)
            );
        }
        let _ = writeln!(
            md,
            "\nSaving: 1 - mean(hybrid) / mean(single) of the executed energies; significant: the \
             paired t-test's p below 0.05 (the paper's 95 %). t: paired, hybrid - single, \
             two-sided. F: var(hybrid) / var(single), two-sided.\n"
        );
    }

    fn write_prediction(&self, md: &mut String) {
        let [solved, below] = self.graph_below_actual;
        let _ = writeln!(md, "## Graph (stop-stop) prediction (paper Fig. 9)\n");
        let _ = writeln!(
            md,
            "Graph cost below executed energy: {below} of {solved} trajectories ({} %); paper: {} % \
             of {}.\n",
            fmt_opt(percent(below, solved), 1),
            paper::GRAPH_BELOW_ACTUAL_PCT,
            paper::TRAJECTORIES
        );
        let _ = writeln!(
            md,
            "Relative difference = (graph - executed) / executed in % (positive: over-predicted). \
             Speed increase = (mean speed - median mean speed of the column's solved runs) / that \
             median in %: the mission result carries no stop-stop duration, so the column median \
             stands in for the stop-stop speed. Length = flown trajectory length. The paper \
             reports negative slopes for all columns.\n"
        );
        let _ = writeln!(
            md,
            "| column | n | vs speed increase: slope, intercept, r^2, p(slope) | vs length: slope (%/m), intercept, r^2, p(slope) |"
        );
        let _ = writeln!(md, "|---|---|---|---|");
        for c in &self.columns {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} |",
                c.column.label,
                c.points.len(),
                fmt_regression(c.against_speed),
                fmt_regression(c.against_length)
            );
        }
        let _ = writeln!(md, "\n![energy](fig8_energy.png)\n");
        if self.energy_own_scale.is_some() {
            let _ = writeln!(md, "![energy, own scale](fig8_energy_own_scale.png)\n");
        }
        let _ = writeln!(md, "![prediction](fig9_prediction.png)");
    }
}

/// The paper's solved counts out of 400 and our chi-squared test on them.
fn paper_chi_squared() -> (u64, u64, Option<TestResult>) {
    let hybrid = (paper::SOLVED_HYBRID_PCT * 4.0).round() as u64;
    let single = (paper::SOLVED_SINGLE_PCT * 4.0).round() as u64;
    (
        hybrid,
        single,
        stats::chi_squared_2x2([[hybrid, 400 - hybrid], [single, 400 - single]]),
    )
}

fn write_energy_table(md: &mut String, table: &EnergyTable, what: &str) {
    let _ = writeln!(
        md,
        "Failures at {:.0} J ({what}):\n",
        table.failure_energy_j
    );
    let _ = writeln!(
        md,
        "| scenario | hybrid graph | hybrid executed | single-medium graph | single-medium executed |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|");
    for (name, bars) in SCENARIOS.iter().zip(&table.bars) {
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {} | {} |",
            fmt_mean_se(bars[0].graph_j),
            fmt_mean_se(bars[0].actual_j),
            fmt_mean_se(bars[1].graph_j),
            fmt_mean_se(bars[1].actual_j)
        );
    }
    let _ = writeln!(md);
}

fn fmt_opt(value: Option<f64>, decimals: usize) -> String {
    match value {
        Some(v) if v.is_finite() => format!("{v:.decimals$}"),
        _ => "n/a".to_string(),
    }
}

fn fmt_p(p: Option<f64>) -> String {
    match p {
        Some(p) if p.is_finite() => format!("{p:.3e}"),
        _ => "n/a".to_string(),
    }
}

fn fmt_mean_se(value: Option<MeanSe>) -> String {
    match value {
        Some(m) if m.mean.is_finite() => format!(
            "{:.0} +- {} (n = {})",
            m.mean,
            fmt_opt(m.standard_error, 0),
            m.n
        ),
        _ => "n/a".to_string(),
    }
}

/// Level below which a test's p-value counts as significant (the paper's 95 %).
const SIGNIFICANCE: f64 = 0.05;

fn fmt_test(test: Option<TestResult>) -> String {
    match test {
        Some(t) if t.statistic.is_finite() => format!(
            "stat {:.3}, dof {}, p = {}",
            t.statistic,
            t.dof,
            fmt_p(Some(t.p_value))
        ),
        _ => "n/a".to_string(),
    }
}

fn fmt_regression(r: Option<Regression>) -> String {
    match r {
        Some(r) if r.slope.is_finite() => format!(
            "{:.4}, {:.3}, {}, {}",
            r.slope,
            r.intercept,
            fmt_opt(r.r_squared, 3),
            fmt_p(r.slope_p_value)
        ),
        _ => "n/a".to_string(),
    }
}

/// Colour of a vehicle class in the figures: hybrid, single-medium.
fn class_colour(hybrid: bool) -> RGBColor {
    PALETTE[if hybrid { 0 } else { 1 }]
}

/// Fig. 8-like grouped bar chart with standard-error bars.
fn draw_energy_bars(path: &Path, table: &EnergyTable) -> anyhow::Result<()> {
    ensure_font();
    // Bars per group: hybrid graph, hybrid executed, single graph, single executed.
    let bar_value = |scenario: usize, bar: usize| -> Option<MeanSe> {
        let pair = table.bars.get(scenario)?.get(bar / 2)?;
        if bar.is_multiple_of(2) {
            pair.graph_j
        } else {
            pair.actual_j
        }
    };
    let mut top: f64 = 0.0;
    for scenario in 0..SCENARIOS.len() {
        for bar in 0..4 {
            if let Some(m) = bar_value(scenario, bar) {
                top = top.max(m.mean + m.standard_error.unwrap_or(0.0));
            }
        }
    }
    let top = if top.is_finite() && top > 0.0 {
        top * 1.45
    } else {
        1.0
    };
    let root = BitMapBackend::new(path, (960, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let group_width = 5.0;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Energy, mean and standard error (failures at {:.3e} J)",
                table.failure_energy_j
            ),
            (FONT_FAMILY, 22),
        )
        .margin(12)
        .x_label_area_size(34)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..group_width * SCENARIOS.len() as f64, 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_label_formatter(&|_| String::new())
        .y_desc("energy, J")
        .y_label_formatter(&|v| format!("{v:.2e}"))
        .label_style((FONT_FAMILY, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    let names = [
        "hybrid graph",
        "hybrid executed",
        "single-medium graph",
        "single-medium executed",
    ];
    for (bar, name) in names.iter().enumerate() {
        let colour = class_colour(bar < 2);
        let style = if bar.is_multiple_of(2) {
            colour.mix(0.4).filled()
        } else {
            colour.filled()
        };
        let rectangles: Vec<Rectangle<(f64, f64)>> = (0..SCENARIOS.len())
            .filter_map(|scenario| {
                let m = bar_value(scenario, bar)?;
                let x0 = scenario as f64 * group_width + 0.5 + bar as f64;
                Some(Rectangle::new([(x0, 0.0), (x0 + 0.9, m.mean)], style))
            })
            .collect();
        chart
            .draw_series(rectangles)?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], style));
        let whiskers: Vec<PathElement<(f64, f64)>> = (0..SCENARIOS.len())
            .filter_map(|scenario| {
                let m = bar_value(scenario, bar)?;
                let se = m.standard_error?;
                let x = scenario as f64 * group_width + 0.95 + bar as f64;
                Some(PathElement::new(
                    vec![(x, m.mean - se), (x, m.mean + se)],
                    BLACK.stroke_width(2),
                ))
            })
            .collect();
        chart.draw_series(whiskers)?;
    }
    // Group names under the axis, centred on their groups.
    let label_style =
        TextStyle::from((FONT_FAMILY, 16).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    for (i, name) in SCENARIOS.iter().enumerate() {
        let (x, y) = chart.backend_coord(&((i as f64 + 0.5) * group_width, 0.0));
        root.draw(&Text::new(*name, (x, y + 8), label_style.clone()))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperMiddle)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT_FAMILY, 12))
        .draw()?;
    root.present()?;
    Ok(())
}

/// Fig. 9-like scatter plots of the relative prediction difference with regression lines.
fn draw_prediction(path: &Path, columns: &[ColumnStats]) -> anyhow::Result<()> {
    ensure_font();
    let root = BitMapBackend::new(path, (1200, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let panels = root.split_evenly((1, 2));
    type Pick = fn(&PredictionPoint) -> f64;
    type PickRegression = fn(&ColumnStats) -> Option<Regression>;
    let axes: [(&str, &str, Pick, PickRegression); 2] = [
        (
            "vs speed increase",
            "speed increase over column median, %",
            |p| p.speed_increase_pct,
            |c| c.against_speed,
        ),
        (
            "vs trajectory length",
            "trajectory length, m",
            |p| p.length_m,
            |c| c.against_length,
        ),
    ];
    for (area, (title, x_label, pick, regression)) in panels.iter().zip(axes) {
        let all = columns.iter().flat_map(|c| &c.points);
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in all {
            let (x, y) = (pick(p), p.relative_difference_pct);
            if x.is_finite() && y.is_finite() {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, -1.0, 1.0);
        }
        let (xpad, ypad) = (((x1 - x0) * 0.05).max(1e-3), ((y1 - y0) * 0.08).max(1e-3));
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("relative prediction difference {title}"),
                (FONT_FAMILY, 18),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(x0 - xpad..x1 + xpad, y0 - ypad..y1 + ypad)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("(graph - executed) / executed, %")
            .label_style((FONT_FAMILY, 13))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (i, column) in columns.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let dots: Vec<Circle<(f64, f64), i32>> = column
                .points
                .iter()
                .map(|p| (pick(p), p.relative_difference_pct))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|xy| Circle::new(xy, 3, colour.filled()))
                .collect();
            chart
                .draw_series(dots)?
                .label(column.column.label)
                .legend(move |(x, y)| Circle::new((x + 7, y), 4, colour.filled()));
            if let Some(r) = regression(column) {
                let line = [x0 - xpad, x1 + xpad].map(|x| (x, r.intercept + r.slope * x));
                chart.draw_series(LineSeries::new(line, colour.stroke_width(2)))?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT_FAMILY, 12))
            .draw()?;
    }
    root.present()?;
    Ok(())
}

/// Writes `report.md`, `fig8_energy.png`, `fig8_energy_own_scale.png` (when there is a
/// successful run) and `fig9_prediction.png` into `dir`; returns the path of report.md.
pub fn write_report(
    records: &[RunRecord],
    dir: &Path,
    failure_energy_j: f64,
) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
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
    draw_energy_bars(&dir.join("fig8_energy.png"), &report.energy_requested)
        .context("drawing fig8_energy.png")?;
    if let Some(table) = &report.energy_own_scale {
        draw_energy_bars(&dir.join("fig8_energy_own_scale.png"), table)
            .context("drawing fig8_energy_own_scale.png")?;
    }
    draw_prediction(&dir.join("fig9_prediction.png"), &report.columns)
        .context("drawing fig9_prediction.png")?;
    let path = dir.join("report.md");
    std::fs::write(&path, report.to_markdown())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}
