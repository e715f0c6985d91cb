//! `tools trajectory`: the paper's pre-filter example (Section II-A, Fig. 2), 1D `0 -> 1 -> 0`
//! from rest, planned by the firmware's trajectory generator.
//!
//! With `--cost quadratic` (default) the trajectory is the firmware's closed form, the
//! minimiser of `integral xdot^2 dt`. With `--cost arc-length` the paper's true cost
//! `integral sqrt(1 + xdot^2) dt` is minimised numerically over the same feasible set:
//! Newton's method over the 5-dimensional null space of the constraints, starting from the
//! closed form.

use std::path::{Path, PathBuf};

use firmware::trajectory::{KinematicState, Trajectory, TrajectoryError};
use nalgebra::{SMatrix, SVector};
use plotters::prelude::*;
use serde::Serialize;

/// Why `tools trajectory` failed.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryRunError {
    /// The firmware's trajectory generator refused the example.
    #[error("trajectory generator: {0}")]
    Generator(TrajectoryError),
    /// The arc-length Hessian has no Cholesky factor.
    #[error("arc-length Hessian is not positive definite")]
    NotPositiveDefinite,
    /// Newton's method ran out of steps.
    #[error("arc-length minimiser did not converge in {0} Newton steps")]
    NotConverged(usize),
    /// The plot could not be drawn.
    #[error("plot {}", path.display())]
    PlotFile {
        /// The file.
        path: PathBuf,
        /// Why.
        source: Box<TrajectoryRunError>,
    },
    /// The bundled font does not parse.
    #[error("the bundled plot font does not parse")]
    Font,
    /// The plot did not split into two panels.
    #[error("expected two plot panels")]
    Panels,
    /// plotters' message.
    #[error("{0}")]
    Draw(String),
    /// The JSON line could not be serialised.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for TrajectoryRunError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        TrajectoryRunError::Draw(e.to_string())
    }
}

/// A result of this command, [`TrajectoryRunError`] unless told otherwise.
type Result<T, E = TrajectoryRunError> = std::result::Result<T, E>;

/// The example's nodes along x: start, turn-around node, goal.
const START_X: f64 = 0.0;
const NODE_X: f64 = 1.0;
const GOAL_X: f64 = 0.0;
/// Simpson intervals per segment for the cost and the reported integrals (even).
const INTERVALS_PER_SEGMENT: usize = 4000;
/// Newton stops when the Newton decrement `-g . step` (twice the predicted cost reduction)
/// falls below this fraction of the cost.
const NEWTON_DECREMENT_TOLERANCE: f64 = 1e-14;
const NEWTON_MAX_ITERATIONS: usize = 100;
/// Smallest step fraction the line search tries before taking it anyway.
const LINE_SEARCH_MIN_FRACTION: f64 = 1e-6;
/// Font for plot text (DejaVu Sans Mono, Bitstream Vera licence, see `assets/`).
use sitl::plot::FONT_FAMILY as PLOT_FONT_FAMILY;

/// Which cost selects the trajectory among those meeting the constraints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cost {
    /// `integral xdot^2 dt`: the firmware's closed form.
    Quadratic,
    /// `integral sqrt(1 + xdot^2) dt`: the paper's arc length, minimised numerically.
    ArcLength,
}

/// Arguments of `tools trajectory`.
#[derive(Debug, clap::Args)]
pub struct TrajectoryArgs {
    /// Apply the paper's pre-filter to the velocity at the node.
    #[arg(long, value_enum)]
    prefilter: Switch,
    /// Cruise speed v_c in m/s, 0.01 to 100.
    #[arg(long, default_value_t = 1.0, value_parser = parse_positive_speed, allow_negative_numbers = true)]
    cruise_speed: f64,
    /// Cost that picks the trajectory.
    #[arg(long, value_enum, default_value_t = Cost::Quadratic)]
    cost: Cost,
    /// Write a PNG of x(t) and xdot(t) here.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print one JSON object with the figures as the last line of stdout.
    #[arg(long)]
    json: bool,
}

/// An on/off command-line switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Switch {
    On,
    Off,
}

/// Range of `--cruise-speed`, m/s: the vehicle cruises at 1 m/s in air and 0.5 m/s in water;
/// below 1 cm/s the example's segments last days and its integrals lose every digit (1e-300
/// printed NaN), above 100 m/s it describes no vehicle.
pub const CRUISE_SPEED_RANGE_MPS: std::ops::RangeInclusive<f64> = 0.01..=100.0;

fn parse_positive_speed(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if CRUISE_SPEED_RANGE_MPS.contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "cruise speed must be in {}..={} m/s, got '{text}'",
            CRUISE_SPEED_RANGE_MPS.start(),
            CRUISE_SPEED_RANGE_MPS.end()
        ))
    }
}

/// Figures of one run, as printed with `--json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub prefilter: bool,
    pub cost: Cost,
    pub cruise_speed: f64,
    /// Largest excursion beyond the node, percent of the 1 m step.
    pub overshoot_pct: f64,
    /// `integral |xdot| dt`, metres.
    pub travel_m: f64,
    /// `integral sqrt(1 + xdot^2) dt`, the paper's cost.
    pub arc_length: f64,
    /// `integral xdot^2 dt`, the firmware's cost.
    pub velocity_cost: f64,
    pub duration_s: f64,
    pub node_time_s: f64,
    pub node_velocity: f64,
    /// Newton iterations of the arc-length minimiser (0 for the closed form).
    pub minimiser_iterations: usize,
}

/// Runs the command.
pub fn run(args: &TrajectoryArgs) -> Result<()> {
    let prefilter = args.prefilter == Switch::On;
    let profile = Profile::plan(prefilter, args.cruise_speed, args.cost)?;
    let summary = profile.summary(prefilter, args.cruise_speed, args.cost);
    print_human(&summary);
    if let Some(path) = &args.plot {
        plot(&profile, &summary, path).map_err(|e| TrajectoryRunError::PlotFile {
            path: path.clone(),
            source: Box::new(e),
        })?;
        println!("plot written to {}", path.display());
    }
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    }
    Ok(())
}

fn print_human(s: &Summary) {
    println!(
        "1D example {START_X} -> {NODE_X} -> {GOAL_X}, v_c = {} m/s, pre-filter {}, cost {:?}",
        s.cruise_speed,
        if s.prefilter { "on" } else { "off" },
        s.cost
    );
    println!(
        "  segments: T1 = {:.4} s, T2 = {:.4} s, node velocity {:.4} m/s",
        s.node_time_s,
        s.duration_s - s.node_time_s,
        s.node_velocity
    );
    println!("  overshoot beyond the node: {:.4} %", s.overshoot_pct);
    println!("  travel integral |xdot| dt: {:.6} m", s.travel_m);
    println!(
        "  arc length integral sqrt(1 + xdot^2) dt: {:.6}",
        s.arc_length
    );
    println!("  velocity cost integral xdot^2 dt: {:.6}", s.velocity_cost);
}

/// Number of free directions left by the constraints (16 coefficients, 11 constraints).
const NULL_SPACE: usize = 5;

/// The example's x(t): the firmware's closed form plus `sum z_k phi_k(t)` over a basis of
/// the constraints' null space (zero for the quadratic cost).
#[derive(Debug, Clone)]
struct Profile {
    trajectory: Trajectory,
    correction: [f64; NULL_SPACE],
    iterations: usize,
}

/// `tau^p (1 - tau)^q` and its first derivative in `tau`.
fn bump(p: i32, q: i32, tau: f64) -> (f64, f64) {
    let s = 1.0 - tau;
    let value = tau.powi(p) * s.powi(q);
    let left = if p == 0 {
        0.0
    } else {
        f64::from(p) * tau.powi(p - 1) * s.powi(q)
    };
    let right = if q == 0 {
        0.0
    } else {
        f64::from(q) * tau.powi(p) * s.powi(q - 1)
    };
    (value, left - right)
}

impl Profile {
    fn plan(prefilter: bool, cruise_speed: f64, cost: Cost) -> Result<Self> {
        let start = KinematicState::at_rest([START_X, 0.0, 0.0]);
        let trajectory = Trajectory::through_nodes(
            &start,
            [NODE_X, 0.0, 0.0],
            [GOAL_X, 0.0, 0.0],
            cruise_speed,
            prefilter,
        )
        .map_err(TrajectoryRunError::Generator)?;
        let mut profile = Self {
            trajectory,
            correction: [0.0; NULL_SPACE],
            iterations: 0,
        };
        if cost == Cost::ArcLength {
            profile.minimise_arc_length()?;
        }
        Ok(profile)
    }

    fn node_time(&self) -> f64 {
        self.trajectory.node_time()
    }

    fn second_duration(&self) -> f64 {
        self.trajectory.duration() - self.trajectory.node_time()
    }

    /// Position and velocity of null-space direction `k` at time `t`. Each direction
    /// vanishes with its first two derivatives wherever the constraints fix them: on `s01`,
    /// `tau^3 (1-tau)^3 {1, tau}`; on `s12`, `sigma^3 (1-sigma)^3 {1, sigma}`; and the coupled
    /// `T1^2 tau^3 (1-tau)^2` / `T2^2 sigma^2 (1-sigma)^3`, with zero velocity at the node and
    /// the same acceleration (2) on both sides of it.
    fn basis(&self, k: usize, t: f64) -> (f64, f64) {
        let (t1, t2) = (self.node_time(), self.second_duration());
        let in_first = t < t1;
        let (tau, duration) = if in_first {
            (t / t1, t1)
        } else {
            ((t - t1) / t2, t2)
        };
        let (value, slope, scale) = match (k, in_first) {
            (0, true) => (bump(3, 3, tau).0, bump(3, 3, tau).1, 1.0),
            (1, true) => (bump(4, 3, tau).0, bump(4, 3, tau).1, 1.0),
            (2, false) => (bump(3, 3, tau).0, bump(3, 3, tau).1, 1.0),
            (3, false) => (bump(4, 3, tau).0, bump(4, 3, tau).1, 1.0),
            (4, true) => (bump(3, 2, tau).0, bump(3, 2, tau).1, t1 * t1),
            (4, false) => (bump(2, 3, tau).0, bump(2, 3, tau).1, t2 * t2),
            _ => (0.0, 0.0, 0.0),
        };
        (scale * value, scale * slope / duration)
    }

    fn position_velocity(&self, t: f64) -> (f64, f64) {
        let s = self.trajectory.sample(t);
        let (mut x, mut v) = (s.position[0], s.velocity[0]);
        if t < self.trajectory.duration() {
            for (k, z) in self.correction.iter().enumerate() {
                let (bx, bv) = self.basis(k, t);
                x += z * bx;
                v += z * bv;
            }
        }
        (x, v)
    }

    /// Simpson nodes `(t, weight)` over both segments, each segment integrated on its own so
    /// the jerk discontinuity at the node falls on a grid point.
    fn quadrature(&self) -> Vec<(f64, f64)> {
        let mut nodes = Vec::with_capacity(2 * (INTERVALS_PER_SEGMENT + 1));
        for (offset, duration) in [
            (0.0, self.node_time()),
            (self.node_time(), self.second_duration()),
        ] {
            let h = duration / INTERVALS_PER_SEGMENT as f64;
            for j in 0..=INTERVALS_PER_SEGMENT {
                let simpson = if j == 0 || j == INTERVALS_PER_SEGMENT {
                    1.0
                } else if j % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                // Sample the last point of a segment from inside it (its left limit).
                let t = if j == INTERVALS_PER_SEGMENT {
                    offset + duration * (1.0 - 1e-12)
                } else {
                    offset + j as f64 * h
                };
                nodes.push((t, simpson * h / 3.0));
            }
        }
        nodes
    }

    /// `J(z) = integral sqrt(1 + xdot^2) dt` on the quadrature nodes.
    fn arc_length(&self, nodes: &[(f64, f64)]) -> f64 {
        nodes
            .iter()
            .map(|&(t, w)| w * (1.0 + self.position_velocity(t).1.powi(2)).sqrt())
            .sum()
    }

    /// Damped Newton on the arc length, convex in `z` because `xdot` is affine in `z`;
    /// gradient and Hessian by the same Simpson rule, steps halved until the cost drops.
    fn minimise_arc_length(&mut self) -> Result<()> {
        let nodes = self.quadrature();
        let mut cost = self.arc_length(&nodes);
        for iteration in 1..=NEWTON_MAX_ITERATIONS {
            let mut gradient = SVector::<f64, NULL_SPACE>::zeros();
            let mut hessian = SMatrix::<f64, NULL_SPACE, NULL_SPACE>::zeros();
            for &(t, w) in &nodes {
                let (_, u) = self.position_velocity(t);
                let root = (1.0 + u * u).sqrt();
                let phi = SVector::<f64, NULL_SPACE>::from_fn(|k, _| self.basis(k, t).1);
                gradient += phi * (w * u / root);
                hessian += phi * phi.transpose() * (w / (root * root * root));
            }
            let step = hessian
                .cholesky()
                .ok_or(TrajectoryRunError::NotPositiveDefinite)?
                .solve(&(-gradient));
            if -gradient.dot(&step) < NEWTON_DECREMENT_TOLERANCE * cost {
                self.iterations = iteration;
                return Ok(());
            }
            let start = self.correction;
            let mut fraction = 1.0;
            loop {
                for ((z, z0), dz) in self.correction.iter_mut().zip(start).zip(step.iter()) {
                    *z = z0 + fraction * dz;
                }
                let trial = self.arc_length(&nodes);
                // Near the optimum the decrease drowns in rounding: accept a full step there.
                if trial <= cost || fraction < LINE_SEARCH_MIN_FRACTION {
                    cost = trial;
                    break;
                }
                fraction *= 0.5;
            }
        }
        Err(TrajectoryRunError::NotConverged(NEWTON_MAX_ITERATIONS))
    }

    fn summary(&self, prefilter: bool, cruise_speed: f64, cost: Cost) -> Summary {
        let mut travel = 0.0;
        let mut arc_length = 0.0;
        let mut velocity_cost = 0.0;
        let mut peak = f64::NEG_INFINITY;
        for (t, w) in self.quadrature() {
            let (x, v) = self.position_velocity(t);
            travel += w * v.abs();
            arc_length += w * (1.0 + v * v).sqrt();
            velocity_cost += w * v * v;
            peak = peak.max(x);
        }
        let step = NODE_X - START_X;
        Summary {
            prefilter,
            cost,
            cruise_speed,
            overshoot_pct: 100.0 * (peak - NODE_X).max(0.0) / step,
            travel_m: travel,
            arc_length,
            velocity_cost,
            duration_s: self.trajectory.duration(),
            node_time_s: self.node_time(),
            node_velocity: self.position_velocity(self.node_time()).1,
            minimiser_iterations: self.iterations,
        }
    }
}

/// Points of x(t) and xdot(t) drawn per plot.
const PLOT_SAMPLES: usize = 1000;

/// A plot being drawn.
type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws x(t) above xdot(t).
fn plot(profile: &Profile, summary: &Summary, path: &Path) -> Result<()> {
    if !sitl::plot::ensure_font() {
        return Err(TrajectoryRunError::Font);
    }
    let duration = profile.trajectory.duration();
    let samples = sample(profile);
    let root = BitMapBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "0 -> 1 -> 0, v_c = {} m/s, pre-filter {}, {:?} cost: overshoot {:.2} %",
        summary.cruise_speed,
        if summary.prefilter { "on" } else { "off" },
        summary.cost,
        summary.overshoot_pct
    );
    let root = root.titled(&title, (PLOT_FONT_FAMILY, 18))?;
    let panels = root.split_evenly((2, 1));
    let [top, bottom] = panels.as_slice() else {
        return Err(TrajectoryRunError::Panels);
    };
    draw_position(top, &samples, duration)?;
    draw_velocity(bottom, &samples, duration)?;
    root.present()?;
    Ok(())
}

/// `(t, x, xdot)` at [`PLOT_SAMPLES`] even steps over the whole trajectory, both ends
/// included.
fn sample(profile: &Profile) -> Vec<(f64, f64, f64)> {
    let duration = profile.trajectory.duration();
    (0..=PLOT_SAMPLES)
        .map(|k| {
            let t = duration * k as f64 / PLOT_SAMPLES as f64;
            let (x, v) = profile.position_velocity(t);
            (t, x, v)
        })
        .collect()
}

/// The upper panel: x(t) against the node's x, with a legend.
fn draw_position(area: &Area<'_>, samples: &[(f64, f64, f64)], duration: f64) -> Result<()> {
    let (x_min, x_max) = range(samples.iter().map(|s| s.1).chain([NODE_X]));
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..duration, x_min..x_max)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("x [m]")
        .label_style((PLOT_FONT_FAMILY, 14))
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            [(0.0, NODE_X), (duration, NODE_X)],
            BLACK.mix(0.4),
        ))?
        .label("node n1")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.4)));
    chart
        .draw_series(LineSeries::new(
            samples.iter().map(|s| (s.0, s.1)),
            BLUE.stroke_width(2),
        ))?
        .label("x(t)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    chart
        .configure_series_labels()
        .label_font((PLOT_FONT_FAMILY, 14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// The lower panel: xdot(t).
fn draw_velocity(area: &Area<'_>, samples: &[(f64, f64, f64)], duration: f64) -> Result<()> {
    let (v_min, v_max) = range(samples.iter().map(|s| s.2));
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..duration, v_min..v_max)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("xdot [m/s]")
        .label_style((PLOT_FONT_FAMILY, 14))
        .draw()?;
    chart.draw_series(LineSeries::new(
        samples.iter().map(|s| (s.0, s.2)),
        RED.stroke_width(2),
    ))?;
    Ok(())
}

/// Range of the values with a 5 % margin (never empty).
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let margin = 0.05 * (hi - lo).max(1e-3);
    (lo - margin, hi + margin)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The null-space directions keep every constraint: they vanish to first order at the
    /// start, node and goal, and their accelerations match at the node (finite differences).
    #[test]
    fn basis_directions_are_homogeneous() -> Result<()> {
        let profile = Profile::plan(false, 0.7, Cost::Quadratic)?;
        let (t1, total) = (profile.node_time(), profile.trajectory.duration());
        let h = 1e-5;
        for k in 0..NULL_SPACE {
            let at = |t: f64| profile.basis(k, t);
            for t in [0.0, t1 - 1e-12, t1, total - 1e-12] {
                let (x, v) = at(t);
                assert!(
                    x.abs() < 1e-9 && v.abs() < 1e-9,
                    "direction {k} at {t}: {x}, {v}"
                );
            }
            let left = (at(t1 - 1e-12).1 - at(t1 - h).1) / h;
            let right = (at(t1 + h).1 - at(t1).1) / h;
            assert!(
                (left - right).abs() < 1e-3,
                "direction {k}: {left} vs {right}"
            );
            let slope = (at(0.3 * t1 + h).0 - at(0.3 * t1 - h).0) / (2.0 * h);
            assert!((slope - at(0.3 * t1).1).abs() < 1e-6);
        }
        Ok(())
    }

    /// Newton's optimum is a minimum of the arc length: random null-space moves only add.
    #[test]
    fn arc_length_optimum_is_not_improved_by_perturbations() -> Result<()> {
        for prefilter in [false, true] {
            let optimum = Profile::plan(prefilter, 1.3, Cost::ArcLength)?;
            let best = optimum.summary(prefilter, 1.3, Cost::ArcLength).arc_length;
            for k in 0..NULL_SPACE {
                for sign in [-1.0, 1.0] {
                    let mut moved = optimum.clone();
                    if let Some(z) = moved.correction.get_mut(k) {
                        *z += sign * 1e-3;
                    }
                    let cost = moved.summary(prefilter, 1.3, Cost::ArcLength).arc_length;
                    assert!(cost > best, "direction {k}: {cost} <= {best}");
                }
            }
            let closed = Profile::plan(prefilter, 1.3, Cost::Quadratic)?;
            assert!(closed.summary(prefilter, 1.3, Cost::Quadratic).arc_length >= best);
        }
        Ok(())
    }
}
