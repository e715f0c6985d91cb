//! The report's figures computed from the database rows: which problems count, the
//! statistics of each column, the paired comparisons of the vehicles and the Fig. 8 energies.

use std::collections::{BTreeMap, BTreeSet};

use shared::Medium;
use sitl::mission::{MissionResult, Vehicle};

use super::{
    COLUMNS, Column, ColumnStats, EnergyBar, EnergyTable, PairedComparison, PredictionPoint, Report,
};
use crate::campaign::db::RunRecord;
use crate::campaign::outcomes::{self, Connectivity};
use crate::campaign::stats;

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

/// The rows of a database grouped into problems: the counted ones and what was left out.
struct Accounting {
    /// The counted problems, by cave seed and medium (air first).
    problems: Vec<Problem>,
    /// Distinct caves in the rows.
    caves: usize,
    /// Problems with a runner error in one of their rows.
    excluded_error: usize,
    /// Problems with a row missing.
    excluded_incomplete: usize,
    /// Runner error texts with their counts.
    errors: BTreeMap<String, usize>,
}

impl Accounting {
    /// Groups `records` by problem and counts the problems whose both rows are there without
    /// error.
    fn of(records: &[RunRecord]) -> Accounting {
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
        Accounting {
            problems,
            caves: by_problem
                .keys()
                .map(|k| k.0)
                .collect::<BTreeSet<_>>()
                .len(),
            excluded_error,
            excluded_incomplete,
            errors,
        }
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
        let Accounting {
            problems,
            caves,
            excluded_error,
            excluded_incomplete,
            errors,
        } = Accounting::of(records);
        let problems = problems.as_slice();
        let counted =
            [Medium::Air, Medium::Water].map(|m| problems.iter().filter(|p| p.medium == m).count());
        let columns: Vec<ColumnStats> = COLUMNS
            .iter()
            .map(|&c| column_stats(c, problems, connectivity))
            .collect();
        let hybrid_solved = problems.iter().filter(|p| p.hybrid.solved).count();
        let single_solved = problems.iter().filter(|p| p.single.solved).count();
        let n = problems.len() as u64;
        let (h, s) = (hybrid_solved as u64, single_solved as u64);
        let [only_hybrid, only_single] = discordant(problems);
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
            caves,
            counted,
            excluded_error,
            excluded_incomplete,
            errors,
            solved_overall: [hybrid_solved, single_solved],
            chi_squared: stats::chi_squared_2x2([[h, n - h], [s, n - s]]),
            discordant: [only_hybrid, only_single],
            mcnemar: stats::mcnemar(only_hybrid, only_single),
            paired: [Medium::Air, Medium::Water].map(|m| paired_comparison(m, problems)),
            graph_below_actual: [
                solved_runs.len(),
                solved_runs
                    .iter()
                    .filter(|r| r.graph_cost_j < r.actual_energy_j)
                    .count(),
            ],
            longest_success_j,
            energy_requested: energy_table(problems, failure_energy_j),
            energy_own_scale: longest_success_j
                .filter(|&e| e > 0.0)
                .map(|e| energy_table(problems, 1.2 * e)),
            columns,
            edge_costs: edge_costs(records),
        }
    }
}

/// The statistics of `column` over the counted problems of its medium.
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

/// Hybrid against single-medium on the `medium` problems both solve.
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

/// The Fig. 8 energies, an unsolved problem counting at `failure_energy_j`.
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

/// Problems solved by the hybrid alone and by the single-medium vehicle alone.
fn discordant(problems: &[Problem]) -> [u64; 2] {
    let only_hybrid = problems
        .iter()
        .filter(|p| p.hybrid.solved && !p.single.solved)
        .count() as u64;
    let only_single = problems
        .iter()
        .filter(|p| !p.hybrid.solved && p.single.solved)
        .count() as u64;
    [only_hybrid, only_single]
}

/// The planner edge costs of the rows, sorted, each once.
fn edge_costs(records: &[RunRecord]) -> Vec<String> {
    records
        .iter()
        .map(|r| edge_cost_of(&r.identity.parameters_json))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

/// The planner edge cost in a runner's parameters JSON (`unrecorded` when it has none).
fn edge_cost_of(parameters_json: &str) -> String {
    serde_json::from_str::<serde_json::Value>(parameters_json)
        .ok()
        .and_then(|v| v.get("edge_cost")?.as_str().map(str::to_string))
        .unwrap_or_else(|| "unrecorded".to_string())
}

/// Index of a medium in the per-medium arrays: air, water.
fn medium_index(medium: Medium) -> usize {
    match medium {
        Medium::Air => 0,
        Medium::Water => 1,
    }
}

/// The single-medium vehicle of a problem medium.
fn single_vehicle(problem: Medium) -> Vehicle {
    match problem {
        Medium::Air => Vehicle::Air,
        Medium::Water => Vehicle::Water,
    }
}
