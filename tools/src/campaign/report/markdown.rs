//! The report's text, `report.md`: the paper's tables with our figures beside the published
//! ones; every missing figure prints as "n/a".

use std::fmt::Write as _;

use super::{ColumnStats, EnergyTable, Report, SCENARIOS, paper};
use crate::campaign::outcomes::{self, ColumnOutcomes};
use crate::campaign::stats::{self, MeanSe, Regression, TestResult};

impl Report {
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

    /// The Fig. 8 table: one row per figure, one cell per column, ours beside the paper's.
    fn write_columns(&self, md: &mut String) {
        let _ = writeln!(md, "## Per column (paper Fig. 8 table)\n");
        let heading: Vec<&str> = self.columns.iter().map(|c| c.column.label).collect();
        let _ = writeln!(md, "| | {} |", heading.join(" | "));
        let _ = writeln!(md, "|---|{}", "---|".repeat(self.columns.len()));
        let ours = |cell: &dyn Fn(&ColumnStats) -> String| -> Vec<String> {
            self.columns.iter().map(cell).collect()
        };
        let rows = [
            (
                "completed (ours)",
                ours(&|c| format!("{} of {}", c.solved, c.problems)),
            ),
            (
                "completed (paper)",
                paper::COMPLETED_OF_200
                    .iter()
                    .map(|n| format!("{n} of {}", paper::CAVES))
                    .collect(),
            ),
            (
                "prediction abs. diff. % (ours, stop-stop)",
                ours(&|c| fmt_opt(c.prediction_abs_pct, 2)),
            ),
            (
                "prediction abs. diff. % (ours, dynamic)",
                ours(&|c| fmt_opt(c.dynamic_prediction_abs_pct, 2)),
            ),
            (
                "prediction abs. diff. % (paper)",
                paper::PREDICTION_ABS_DIFF_PCT
                    .iter()
                    .map(|v| format!("{v:.2}"))
                    .collect(),
            ),
            ("graph cost of solved, J", ours(&|c| fmt_mean_se(c.graph_j))),
            (
                "dynamic prediction of solved, J",
                ours(&|c| fmt_mean_se(c.dynamic_j)),
            ),
            (
                "executed energy of solved, J",
                ours(&|c| fmt_mean_se(c.actual_j)),
            ),
            (
                "graph cost below executed",
                ours(&|c| format!("{} of {}", c.graph_below_actual, c.solved)),
            ),
        ];
        for (name, cells) in rows {
            let _ = writeln!(md, "| {name} | {} |", cells.join(" | "));
        }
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

fn percent(part: usize, whole: usize) -> Option<f64> {
    (whole > 0).then(|| 100.0 * part as f64 / whole as f64)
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
