//! How the campaign's missions ended, per column of the report, beside the flood fill of the
//! true cave: how many problems the cave connects, how many of those were solved, each
//! outcome's count (`firmware::outcome` words) and the false "no path" conclusions (the
//! cave connects start and goal, the mission concluded no path).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use firmware::outcome::Outcome;
use rayon::prelude::*;
use shared::Medium;
use sitl::cave::{Cave, CaveParams, Domain, Neighbourhood};
use sitl::mission::{MissionResult, Vehicle};

/// Whether a problem's start and goal connect in the true cave (flood fill over face
/// neighbours, `Cave::connects`), for the single-medium vehicle and for the hybrid, and the
/// shortest free path's length where they do (`Cave::free_distance`, m).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Connected {
    /// Through voxels of the problem's medium only.
    pub single_medium: bool,
    /// Through voxels of both media.
    pub hybrid: bool,
    /// Shortest free path through the problem's medium, m (face steps of 1 m voxels).
    pub single_medium_m: Option<usize>,
    /// Shortest free path through both media, m.
    pub hybrid_m: Option<usize>,
}

impl Connected {
    /// Whether the problem is connected for `vehicle`.
    pub fn for_vehicle(self, vehicle: Vehicle) -> bool {
        if vehicle == Vehicle::Hybrid {
            self.hybrid
        } else {
            self.single_medium
        }
    }

    /// The shortest free path for `vehicle`, m, where connected.
    pub fn shortest_m(self, vehicle: Vehicle) -> Option<usize> {
        if vehicle == Vehicle::Hybrid {
            self.hybrid_m
        } else {
            self.single_medium_m
        }
    }
}

/// Connectivity per problem, keyed by cave seed and problem medium name.
pub type Connectivity = BTreeMap<(u64, &'static str), Connected>;

/// The connectivity of each `(seed, medium)` problem in the caves of the default parameters
/// (the campaign's caves); a cave that cannot be generated or cannot host the problem is
/// left out (unknown).
pub fn connectivity(problems: &[(u64, Medium)]) -> Connectivity {
    problems
        .par_iter()
        .filter_map(|&(seed, medium)| {
            let cave = Cave::generate(seed, &CaveParams::default()).ok()?;
            let (start, goal) = cave.endpoints(medium).ok()?;
            let connects = |domain| cave.connects(start, goal, domain, Neighbourhood::Face);
            let distance = |domain| cave.free_distance(start, goal, domain, Neighbourhood::Face);
            let connected = Connected {
                single_medium: connects(Domain::Only(medium)),
                hybrid: connects(Domain::Hybrid),
                single_medium_m: distance(Domain::Only(medium)),
                hybrid_m: distance(Domain::Hybrid),
            };
            Some(((seed, medium.name()), connected))
        })
        .collect()
}

/// The outcomes of one column's counted problems.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ColumnOutcomes {
    /// Problems whose connectivity is known.
    pub known: usize,
    /// Of those, connected for the column's vehicle.
    pub connected: usize,
    /// Connected problems the vehicle solved.
    pub solved_connected: usize,
    /// Connected problems the mission concluded "no path" on (a false conclusion).
    pub false_no_path: usize,
    /// "No path" on problems the cave does not connect (a true conclusion).
    pub true_no_path: usize,
    /// Count of each outcome over every counted problem, in [`Outcome::all`] order (only
    /// outcomes that occurred).
    pub counts: Vec<(Outcome, usize)>,
    /// Flown length over the shortest free path of each solved connected problem, sorted.
    pub length_ratios: Vec<f64>,
}

/// Counts the outcomes of `runs` (cave seed and result of each counted problem of the
/// column with problem medium `medium` and vehicle `vehicle`).
pub fn column_outcomes(
    runs: &[(u64, &MissionResult)],
    medium: Medium,
    vehicle: Vehicle,
    connectivity: &Connectivity,
) -> ColumnOutcomes {
    let mut column = ColumnOutcomes::default();
    for &(seed, result) in runs {
        let Some(connected) = connectivity.get(&(seed, medium.name())) else {
            continue;
        };
        column.known += 1;
        let no_path = result.reason.is_no_path();
        if connected.for_vehicle(vehicle) {
            column.connected += 1;
            column.solved_connected += usize::from(result.solved);
            column.false_no_path += usize::from(no_path);
            if let Some(shortest) = connected.shortest_m(vehicle).filter(|&d| d > 0)
                && result.solved
            {
                column
                    .length_ratios
                    .push(result.path_length_m / shortest as f64);
            }
        } else {
            column.true_no_path += usize::from(no_path);
        }
    }
    column.length_ratios.sort_by(f64::total_cmp);
    column.counts = Outcome::all()
        .map(|outcome| {
            let n = runs.iter().filter(|(_, r)| r.reason == outcome).count();
            (outcome, n)
        })
        .filter(|&(_, n)| n > 0)
        .collect();
    column
}

/// The `q` quantile of sorted `values` (nearest rank), two decimals; `n/a` when empty.
fn quantile(values: &[f64], q: f64) -> String {
    if values.is_empty() {
        return "n/a".to_string();
    }
    let rank = ((q * values.len() as f64).ceil() as usize).clamp(1, values.len());
    format!("{:.2}", values[rank - 1])
}

/// Writes the section "Outcomes per column": connected, solved of connected, false and true
/// "no path", then one row per outcome that occurred in any column.
pub fn write_outcomes(md: &mut String, labels: &[&str], columns: &[(usize, &ColumnOutcomes)]) {
    let _ = writeln!(md, "## Outcomes per column\n");
    let _ = writeln!(
        md,
        "Connected: start and goal joined by free voxels of the true cave the vehicle may use \
         (flood fill over face neighbours, `sitl::cave::Cave::connects`). A false \"no path\" \
         is a connected problem the mission concluded no path on; a true one, a problem the \
         cave does not connect. Outcome words as the mission results print them \
         (`firmware::outcome`).\n"
    );
    let _ = writeln!(md, "| | {} |", labels.join(" | "));
    let _ = writeln!(md, "|---|{}", "---|".repeat(labels.len()));
    let row = |md: &mut String, name: &str, cell: &dyn Fn(usize, &ColumnOutcomes) -> String| {
        let cells: Vec<String> = columns.iter().map(|&(n, c)| cell(n, c)).collect();
        let _ = writeln!(md, "| {name} | {} |", cells.join(" | "));
    };
    row(md, "connected (flood fill)", &|n, c| {
        let unknown = n - c.known;
        match unknown {
            0 => format!("{} of {n}", c.connected),
            u => format!("{} of {} ({u} unknown)", c.connected, c.known),
        }
    });
    row(md, "solved of connected", &|_, c| {
        format!("{} of {}", c.solved_connected, c.connected)
    });
    row(md, "false \"no path\" (connected)", &|_, c| {
        c.false_no_path.to_string()
    });
    row(md, "true \"no path\" (not connected)", &|_, c| {
        c.true_no_path.to_string()
    });
    row(md, "flown / shortest free path, solved: median", &|_, c| {
        quantile(&c.length_ratios, 0.5)
    });
    row(
        md,
        "flown / shortest free path, solved: 90th percentile",
        &|_, c| quantile(&c.length_ratios, 0.9),
    );
    let seen: Vec<Outcome> = Outcome::all()
        .filter(|o| {
            columns
                .iter()
                .any(|(_, c)| c.counts.iter().any(|(x, _)| x == o))
        })
        .collect();
    for outcome in seen {
        row(md, &outcome.to_string(), &|_, c| {
            let n = c.counts.iter().find(|(x, _)| *x == outcome);
            n.map_or(0, |&(_, n)| n).to_string()
        });
    }
    let _ = writeln!(md);
}
