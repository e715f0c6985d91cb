//! Trajectory generator for air and water (paper Section II-A).
//!
//! Through three nodes `n0 -> n1 -> n2` and independently per axis, two 7th-order polynomials
//! `s01` (on `[0, T1]`) and `s12` (on `[0, T2]`, local time) join with the paper's constraints:
//!
//! 1. `s01(0) = x0`, `s01'(0) = v0`, `s01''(0) = a0` (the vehicle's state at `n0`);
//! 2. `s12(T2) = x2`, `s12'(T2) = 0`, `s12''(T2) = 0` (rest at `n2`);
//! 3. `s01(T1) = s12(0) = x1`, `s01'(T1) = s12'(0) = v1`, `s01''(T1) = s12''(0)`.
//!
//! The segment durations come from the cruise speed `v_c` along the straight legs and the node
//! velocity `v1` has magnitude `v_c` along `n0 -> n1` (optionally pre-filtered, see
//! [`node_velocity`]). The 16 coefficients per axis leave 5 degrees of freedom, fixed by the
//! paper's minimum arc length `sum of integral sqrt(1 + xdot^2) dt`. The explicit solution
//! uses its quadratic expansion `sqrt(1 + u^2) ~ 1 + u^2 / 2`, i.e. it minimises
//! `integral xdot^2 dt` over both segments: an equality-constrained least squares solved in
//! closed form through its KKT system. The matrix depends only on `T1` and `T2`, so one LU
//! factorisation serves all three axes.
//!
//! Receding use (paper Section III-D): plan `n_i -> n_{i+1} -> n_{i+2}`, fly until
//! [`Trajectory::node_time`], re-plan from the state sampled there.
//!
//! Arithmetic is `f64`: the solve runs once per node, so soft-float cost on the MCU is paid
//! rarely and buys conditioning for long or very unequal segments.

use nalgebra::{SMatrix, SVector};

/// Shortest duration a segment may have, in seconds. Coincident nodes (a zero-length leg)
/// get this duration instead of zero, so `n2 == n1` plans a stop at `n1` and `n0 == n1`
/// a short manoeuvre that brings the vehicle back to `n0`.
pub const MIN_SEGMENT_DURATION_S: f64 = 0.1;

/// Samples over the whole trajectory used to find its peak acceleration.
const PEAK_SAMPLES: usize = 64;
/// Re-solves allowed to bring the peak acceleration under its limit.
const ACCELERATION_LIMIT_ITERATIONS: usize = 4;
/// Relative slack on the acceleration limit.
const ACCELERATION_LIMIT_TOLERANCE: f64 = 0.02;

/// Number of polynomial coefficients per segment and axis (7th order).
const COEFFICIENTS: usize = 8;
/// Coefficients left free after the fixed ones (`a0, a1, a2` and `b0, b1`): `a3..a7, b2..b7`.
const FREE: usize = 11;
/// Constraints that still act on the free coefficients.
const COUPLED_CONSTRAINTS: usize = 6;
/// Size of the reduced KKT system.
const KKT: usize = FREE + COUPLED_CONSTRAINTS;
/// Index of the first free coefficient of `s01` (`a3`) and of `s12` (`b2`).
const FIRST_FREE_A: usize = 3;
const FIRST_FREE_B: usize = 2;
/// Position of `b2` inside the free vector (after `a3..a7`).
const B_OFFSET: usize = COEFFICIENTS - FIRST_FREE_A;

/// Position, velocity and acceleration of the vehicle (inertial frame, SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicState {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub acceleration: [f64; 3],
}

impl KinematicState {
    /// The vehicle at rest at `position`.
    pub const fn at_rest(position: [f64; 3]) -> Self {
        Self {
            position,
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
        }
    }
}

/// A sample of the trajectory: what the position controller tracks. Jerk feeds the
/// derivative of the desired thrust vector (paper Section II-B, desired body rates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub acceleration: [f64; 3],
    pub jerk: [f64; 3],
}

/// Why a trajectory could not be planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrajectoryError {
    /// A node, the start state or a derived segment duration is NaN or infinite.
    NonFiniteInput,
    /// The cruise speed is not a finite number greater than zero.
    InvalidCruiseSpeed,
    /// The KKT system could not be solved (it is regular for positive durations, so this
    /// signals extreme inputs, e.g. durations whose ratio overflows).
    SingularSystem,
}

impl core::fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            TrajectoryError::NonFiniteInput => {
                "a node, the start state or a duration is not finite"
            }
            TrajectoryError::InvalidCruiseSpeed => {
                "the cruise speed is not a finite positive number"
            }
            TrajectoryError::SingularSystem => "the trajectory's linear system is singular",
        })
    }
}

/// One polynomial segment per axis in normalised time `tau = t / duration`:
/// `p(tau) = sum c_i tau^i`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    duration: f64,
    coefficients: [[f64; COEFFICIENTS]; 3],
}

impl Segment {
    /// Position and its first three time derivatives at local time `t` in `[0, duration]`.
    fn sample(&self, t: f64) -> Setpoint {
        let tau = t / self.duration;
        let mut out = Setpoint {
            position: [0.0; 3],
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
            jerk: [0.0; 3],
        };
        let inverse = 1.0 / self.duration;
        for (axis, c) in self.coefficients.iter().enumerate() {
            let [p, d1, d2, d3] = horner_with_derivatives(c, tau);
            // `axis` < 3 because `coefficients` has three rows.
            out.position[axis] = p;
            out.velocity[axis] = d1 * inverse;
            out.acceleration[axis] = d2 * inverse * inverse;
            out.jerk[axis] = d3 * inverse * inverse * inverse;
        }
        out
    }
}

/// `p(tau), p'(tau), p''(tau), p'''(tau)` of `sum c_i tau^i` by Horner's scheme.
fn horner_with_derivatives(c: &[f64; COEFFICIENTS], tau: f64) -> [f64; 4] {
    let mut d = [0.0; 4];
    for &ci in c.iter().rev() {
        d[3] = d[3] * tau + d[2];
        d[2] = d[2] * tau + d[1];
        d[1] = d[1] * tau + d[0];
        d[0] = d[0] * tau + ci;
    }
    // Horner accumulates the Taylor coefficients p^(k) / k!.
    [d[0], d[1], 2.0 * d[2], 6.0 * d[3]]
}

/// A trajectory past its node within this distance of its goal is settled there, m.
pub const SETTLED_POSITION_M: f64 = 0.01;

/// ... with its setpoint speed below this, m/s.
pub const SETTLED_SPEED_MPS: f64 = 0.02;

/// The two-segment trajectory `n0 -> n1 -> n2` of paper Section II-A.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    first: Segment,
    second: Segment,
    goal: [f64; 3],
}

impl Trajectory {
    /// As [`Self::through_nodes`], slowed down until the peak acceleration is at most
    /// `max_acceleration` (m/s^2).
    ///
    /// The paper times segments by the cruise speed alone, which makes short edges violent
    /// (a 1 m move in 1 s needs about 9 m/s^2, a 43 degree tilt). With zero node velocities
    /// the accelerations scale with the square of the speed, so the speed is divided by
    /// `sqrt(peak / max)` and the trajectory re-solved, a few times at most.
    pub fn through_nodes_limited(
        start: &KinematicState,
        n1: [f64; 3],
        n2: [f64; 3],
        cruise_speed: f64,
        max_acceleration: f64,
        prefilter: bool,
    ) -> Result<Self, TrajectoryError> {
        let mut speed = cruise_speed;
        let mut trajectory = Self::through_nodes(start, n1, n2, speed, prefilter)?;
        if !(max_acceleration.is_finite() && max_acceleration > 0.0) {
            return Ok(trajectory);
        }
        for _ in 0..ACCELERATION_LIMIT_ITERATIONS {
            let peak = trajectory.peak_acceleration();
            if peak <= max_acceleration * (1.0 + ACCELERATION_LIMIT_TOLERANCE) {
                break;
            }
            speed /= libm::sqrt(peak / max_acceleration) * (1.0 + ACCELERATION_LIMIT_TOLERANCE);
            trajectory = Self::through_nodes(start, n1, n2, speed, prefilter)?;
        }
        Ok(trajectory)
    }

    /// Largest acceleration magnitude along the trajectory (sampled), m/s^2.
    pub fn peak_acceleration(&self) -> f64 {
        let mut peak = 0.0f64;
        let duration = self.duration();
        for i in 0..=PEAK_SAMPLES {
            let a = self
                .sample(duration * i as f64 / PEAK_SAMPLES as f64)
                .acceleration;
            peak = peak.max(libm::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]));
        }
        peak
    }

    /// Plans from `start` (at `n0`) through `n1` to rest at `n2` at `cruise_speed` (m/s).
    /// `prefilter` applies the paper's overshoot pre-filter to the velocity at `n1`.
    pub fn through_nodes(
        start: &KinematicState,
        n1: [f64; 3],
        n2: [f64; 3],
        cruise_speed: f64,
        prefilter: bool,
    ) -> Result<Self, TrajectoryError> {
        if !(cruise_speed.is_finite() && cruise_speed > 0.0) {
            return Err(TrajectoryError::InvalidCruiseSpeed);
        }
        let all_finite = [start.position, start.velocity, start.acceleration, n1, n2]
            .iter()
            .flatten()
            .all(|v| v.is_finite());
        if !all_finite {
            return Err(TrajectoryError::NonFiniteInput);
        }
        let n0 = start.position;
        let t1 = segment_duration(n0, n1, cruise_speed);
        let t2 = segment_duration(n1, n2, cruise_speed);
        if !(t1.is_finite() && t2.is_finite()) {
            return Err(TrajectoryError::NonFiniteInput);
        }
        let v1 = node_velocity(n0, n1, n2, cruise_speed, prefilter);

        let kkt = kkt_matrix(t1, t2);
        let mut rhs = SMatrix::<f64, KKT, 3>::zeros();
        // `from_fn` hands out `axis` in 0..3, in range for every three-element array here.
        let fixed: [FixedCoefficients; 3] = core::array::from_fn(|axis| {
            let boundary = AxisBoundary {
                x0: start.position[axis],
                v0: start.velocity[axis],
                a0: start.acceleration[axis],
                x1: n1[axis],
                v1: v1[axis],
                x2: n2[axis],
            };
            let (f, column) = kkt_rhs(&boundary, t1, t2);
            rhs.set_column(axis, &column);
            f
        });
        let solution = kkt
            .lu()
            .solve(&rhs)
            .ok_or(TrajectoryError::SingularSystem)?;
        if solution.iter().any(|v| !v.is_finite()) {
            return Err(TrajectoryError::SingularSystem);
        }

        let mut first = Segment {
            duration: t1,
            coefficients: [[0.0; COEFFICIENTS]; 3],
        };
        let mut second = Segment {
            duration: t2,
            coefficients: [[0.0; COEFFICIENTS]; 3],
        };
        let axes = fixed
            .iter()
            .zip(solution.column_iter())
            .zip(first.coefficients.iter_mut())
            .zip(second.coefficients.iter_mut());
        for (((f, z), a), b) in axes {
            *a = [f.a0, f.a1, f.a2, 0.0, 0.0, 0.0, 0.0, 0.0];
            for (slot, value) in a.iter_mut().skip(FIRST_FREE_A).zip(z.iter()) {
                *slot = *value;
            }
            *b = [f.b0, f.b1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
            for (slot, value) in b.iter_mut().skip(FIRST_FREE_B).zip(z.iter().skip(B_OFFSET)) {
                *slot = *value;
            }
        }
        Ok(Self {
            first,
            second,
            goal: n2,
        })
    }

    /// Samples the trajectory at time `t` after the start. Before the start (or for a NaN
    /// time) it returns the start state; after [`Self::duration`] it returns rest at `n2`.
    pub fn sample(&self, t: f64) -> Setpoint {
        if t.is_nan() || t <= 0.0 {
            return self.first.sample(0.0);
        }
        if t < self.first.duration {
            return self.first.sample(t);
        }
        let local = t - self.first.duration;
        if local < self.second.duration {
            return self.second.sample(local);
        }
        Setpoint {
            position: self.goal,
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
            jerk: [0.0; 3],
        }
    }

    /// `T1`: arrival time at `n1`, where the receding-horizon user re-plans.
    pub fn node_time(&self) -> f64 {
        self.first.duration
    }

    /// `n2`, where the trajectory ends at rest.
    pub fn goal(&self) -> [f64; 3] {
        self.goal
    }

    /// Whether at time `t` the trajectory is past `n1` and its setpoint is within
    /// [`SETTLED_POSITION_M`] of `n2` and slower than [`SETTLED_SPEED_MPS`]: what is left is
    /// the zero-length last segment of a stop, which only winds its acceleration down.
    pub fn settled_at(&self, t: f64) -> bool {
        let s = self.sample(t);
        t >= self.node_time()
            && norm(difference(s.position, self.goal)) < SETTLED_POSITION_M
            && norm(s.velocity) < SETTLED_SPEED_MPS
    }

    /// `T1 + T2`: arrival time at rest at `n2`.
    pub fn duration(&self) -> f64 {
        self.first.duration + self.second.duration
    }
}

/// Straight-leg duration at cruise speed, floored at [`MIN_SEGMENT_DURATION_S`].
fn segment_duration(from: [f64; 3], to: [f64; 3], cruise_speed: f64) -> f64 {
    let length = norm(difference(to, from));
    (length / cruise_speed).max(MIN_SEGMENT_DURATION_S)
}

/// Velocity at `n1`: magnitude `cruise_speed` along `n0 -> n1` (paper Section II-A).
///
/// Pre-filter: with `u01`, `u12` the unit vectors of the legs into and out of `n1`, each
/// component `c` with `u01_c * u12_c <= 0` is set to zero. The paper zeroes a component that
/// "changes sign"; we also zero one that stops (`u12_c = 0`), because a node velocity in a
/// direction the next leg does not move in overshoots the same way. A zero-length leg has a
/// zero unit vector, so all its components count as zero.
pub fn node_velocity(
    n0: [f64; 3],
    n1: [f64; 3],
    n2: [f64; 3],
    cruise_speed: f64,
    prefilter: bool,
) -> [f64; 3] {
    let u01 = unit_or_zero(difference(n1, n0));
    let u12 = unit_or_zero(difference(n2, n1));
    let mut velocity = [0.0; 3];
    for ((v, a), b) in velocity.iter_mut().zip(u01).zip(u12) {
        let keep = !prefilter || a * b > 0.0;
        *v = if keep { cruise_speed * a } else { 0.0 };
    }
    velocity
}

fn difference(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(v: [f64; 3]) -> f64 {
    libm::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
}

fn unit_or_zero(v: [f64; 3]) -> [f64; 3] {
    let n = norm(v);
    if n > 0.0 && n.is_finite() {
        [v[0] / n, v[1] / n, v[2] / n]
    } else {
        [0.0; 3]
    }
}

/// One axis' boundary data.
#[derive(Debug, Clone, Copy)]
struct AxisBoundary {
    x0: f64,
    v0: f64,
    a0: f64,
    x1: f64,
    v1: f64,
    x2: f64,
}

/// Normalised-time coefficients fixed directly by the boundary conditions.
#[derive(Debug, Clone, Copy)]
struct FixedCoefficients {
    a0: f64,
    a1: f64,
    a2: f64,
    b0: f64,
    b1: f64,
}

/// `Q_ij = integral_0^1 (i tau^(i-1)) (j tau^(j-1)) dtau = i j / (i + j - 1)`: the Gram
/// matrix of the velocity cost in normalised time (zero for the constant term).
fn velocity_gram(i: usize, j: usize) -> f64 {
    if i == 0 || j == 0 {
        return 0.0;
    }
    (i * j) as f64 / (i + j - 1) as f64
}

/// Cost weights and constraint scale: the cost `integral xdot^2 dt` of a segment is
/// `(1 / T) c^T Q c` in normalised time. Multiplying by `m = min(T1, T2)` keeps every weight
/// in `(0, 1]`; the acceleration-continuity row is scaled by `m^2` for the same reason.
fn weights(t1: f64, t2: f64) -> (f64, f64) {
    let m = t1.min(t2);
    (m / t1, m / t2)
}

/// The reduced KKT matrix `[H C^T; C 0]` over the free coefficients `a3..a7, b2..b7`.
///
/// Constraint rows (each in normalised time):
/// 0. `sum_{i>=3} a_i = x1 - a0 - a1 - a2` (position at `n1`);
/// 1. `sum_{i>=2} b_i = x2 - b0 - b1` (position at `n2`);
/// 2. `sum_{i>=2} i b_i = -b1` (rest at `n2`);
/// 3. `sum_{i>=2} i (i-1) b_i = 0` (zero acceleration at `n2`);
/// 4. `sum_{i>=3} i a_i = v1 T1 - a1 - 2 a2` (velocity at `n1`);
/// 5. `w1^2 sum_{i>=3} i (i-1) a_i - w2^2 2 b2 = -w1^2 2 a2` (acceleration continuity).
fn kkt_matrix(t1: f64, t2: f64) -> SMatrix<f64, KKT, KKT> {
    let (w1, w2) = weights(t1, t2);
    let mut m = SMatrix::<f64, KKT, KKT>::zeros();
    // Every index below is bounded by a const loop range: rows and columns < KKT.
    // Hessian blocks (the factor 2 of the gradient is dropped on both sides).
    for r in 0..B_OFFSET {
        for c in 0..B_OFFSET {
            m[(r, c)] = w1 * velocity_gram(r + FIRST_FREE_A, c + FIRST_FREE_A);
        }
    }
    for r in 0..(FREE - B_OFFSET) {
        for c in 0..(FREE - B_OFFSET) {
            m[(B_OFFSET + r, B_OFFSET + c)] =
                w2 * velocity_gram(r + FIRST_FREE_B, c + FIRST_FREE_B);
        }
    }
    let mut constraints = SMatrix::<f64, COUPLED_CONSTRAINTS, FREE>::zeros();
    for k in 0..B_OFFSET {
        let i = (k + FIRST_FREE_A) as f64;
        constraints[(0, k)] = 1.0;
        constraints[(4, k)] = i;
        constraints[(5, k)] = w1 * w1 * i * (i - 1.0);
    }
    for k in 0..(FREE - B_OFFSET) {
        let i = (k + FIRST_FREE_B) as f64;
        constraints[(1, B_OFFSET + k)] = 1.0;
        constraints[(2, B_OFFSET + k)] = i;
        constraints[(3, B_OFFSET + k)] = i * (i - 1.0);
    }
    constraints[(5, B_OFFSET)] = -2.0 * w2 * w2;
    m.fixed_view_mut::<COUPLED_CONSTRAINTS, FREE>(FREE, 0)
        .copy_from(&constraints);
    m.fixed_view_mut::<FREE, COUPLED_CONSTRAINTS>(0, FREE)
        .copy_from(&constraints.transpose());
    m
}

/// Fixed coefficients and the KKT right-hand side `[-g; d]` of one axis.
fn kkt_rhs(b: &AxisBoundary, t1: f64, t2: f64) -> (FixedCoefficients, SVector<f64, KKT>) {
    let (w1, w2) = weights(t1, t2);
    let fixed = FixedCoefficients {
        a0: b.x0,
        a1: b.v0 * t1,
        a2: 0.5 * b.a0 * t1 * t1,
        b0: b.x1,
        b1: b.v1 * t2,
    };
    let mut rhs = SVector::<f64, KKT>::zeros();
    // Gradient of the cost from the fixed coefficients (only indices >= 1 carry cost).
    for k in 0..B_OFFSET {
        let i = k + FIRST_FREE_A;
        rhs[k] = -w1 * (velocity_gram(i, 1) * fixed.a1 + velocity_gram(i, 2) * fixed.a2);
    }
    for k in 0..(FREE - B_OFFSET) {
        let i = k + FIRST_FREE_B;
        rhs[B_OFFSET + k] = -w2 * velocity_gram(i, 1) * fixed.b1;
    }
    rhs[FREE] = b.x1 - fixed.a0 - fixed.a1 - fixed.a2;
    rhs[FREE + 1] = b.x2 - fixed.b0 - fixed.b1;
    rhs[FREE + 2] = -fixed.b1;
    rhs[FREE + 3] = 0.0;
    rhs[FREE + 4] = b.v1 * t1 - fixed.a1 - 2.0 * fixed.a2;
    rhs[FREE + 5] = -w1 * w1 * 2.0 * fixed.a2;
    (fixed, rhs)
}

#[cfg(test)]
mod tests {

    #[test]
    fn acceleration_limit_slows_short_moves_and_keeps_boundary_conditions() {
        let start = KinematicState::at_rest([0.0; 3]);
        let fast =
            Trajectory::through_nodes(&start, [0.5, 0.0, 0.0], [1.0, 0.0, 0.0], 1.0, true).unwrap();
        assert!(
            fast.peak_acceleration() > 6.0,
            "{}",
            fast.peak_acceleration()
        );
        let limited = Trajectory::through_nodes_limited(
            &start,
            [0.5, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            1.0,
            3.0,
            true,
        )
        .unwrap();
        assert!(
            limited.peak_acceleration() <= 3.0 * 1.03,
            "{}",
            limited.peak_acceleration()
        );
        assert!(limited.duration() > fast.duration());
        let end = limited.sample(limited.duration());
        assert!((end.position[0] - 1.0).abs() < 1e-9 && end.velocity[0].abs() < 1e-9);
        // A long move already within the limit is left alone.
        let long =
            Trajectory::through_nodes(&start, [4.0, 0.0, 0.0], [8.0, 0.0, 0.0], 1.0, true).unwrap();
        let same = Trajectory::through_nodes_limited(
            &start,
            [4.0, 0.0, 0.0],
            [8.0, 0.0, 0.0],
            1.0,
            3.0,
            true,
        )
        .unwrap();
        assert_eq!(long, same);
    }
    extern crate std;

    use super::*;
    use proptest::prelude::*;
    use std::format;

    const TOLERANCE: f64 = 1e-6;

    fn close(a: f64, b: f64, scale: f64) -> bool {
        libm::fabs(a - b) <= TOLERANCE * (1.0 + scale)
    }

    fn assert_vec_close(label: &str, a: [f64; 3], b: [f64; 3]) {
        let scale = norm(a).max(norm(b));
        for axis in 0..3 {
            assert!(
                close(a[axis], b[axis], scale),
                "{label} axis {axis}: {} vs {}",
                a[axis],
                b[axis]
            );
        }
    }

    fn vec3(range: f64) -> impl Strategy<Value = [f64; 3]> {
        prop::array::uniform3(-range..range)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Every constraint of paper Section II-A holds at the segment ends.
        #[test]
        fn boundary_conditions_hold(
            n0 in vec3(10.0), n1 in vec3(10.0), n2 in vec3(10.0),
            v0 in vec3(3.0), a0 in vec3(5.0),
            cruise_speed in 0.2..3.0f64, prefilter in any::<bool>(),
        ) {
            let start = KinematicState { position: n0, velocity: v0, acceleration: a0 };
            let trajectory = Trajectory::through_nodes(&start, n1, n2, cruise_speed, prefilter)
                .map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
            let v1 = node_velocity(n0, n1, n2, cruise_speed, prefilter);

            let at_start = trajectory.sample(0.0);
            assert_vec_close("s01(0)", at_start.position, n0);
            assert_vec_close("s01'(0)", at_start.velocity, v0);
            assert_vec_close("s01''(0)", at_start.acceleration, a0);

            let end_first = trajectory.first.sample(trajectory.first.duration);
            let begin_second = trajectory.second.sample(0.0);
            assert_vec_close("s01(T1)", end_first.position, n1);
            assert_vec_close("s12(0)", begin_second.position, n1);
            assert_vec_close("s01'(T1)", end_first.velocity, v1);
            assert_vec_close("s12'(0)", begin_second.velocity, v1);
            assert_vec_close("s01''(T1) = s12''(0)", end_first.acceleration, begin_second.acceleration);

            let end = trajectory.second.sample(trajectory.second.duration);
            assert_vec_close("s12(T2)", end.position, n2);
            assert_vec_close("s12'(T2)", end.velocity, [0.0; 3]);
            assert_vec_close("s12''(T2)", end.acceleration, [0.0; 3]);

            let expected_t1 = (norm(difference(n1, n0)) / cruise_speed).max(MIN_SEGMENT_DURATION_S);
            let expected_t2 = (norm(difference(n2, n1)) / cruise_speed).max(MIN_SEGMENT_DURATION_S);
            prop_assert!(close(trajectory.node_time(), expected_t1, expected_t1));
            prop_assert!(close(trajectory.duration(), expected_t1 + expected_t2, expected_t1 + expected_t2));
        }

        /// Velocity, acceleration and jerk are the time derivatives of the sampled position:
        /// equal to those of the segment's polynomial, and to central differences of the
        /// samples within the differences' exact truncation error.
        #[test]
        fn derivatives_match_finite_differences(
            n0 in vec3(5.0), n1 in vec3(5.0), n2 in vec3(5.0),
            v0 in vec3(2.0), a0 in vec3(2.0), cruise_speed in 0.5..2.0f64,
            fraction in 0.05..0.95f64, second in any::<bool>(),
        ) {
            let start = KinematicState { position: n0, velocity: v0, acceleration: a0 };
            let trajectory = Trajectory::through_nodes(&start, n1, n2, cruise_speed, true)
                .map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
            let t = if second {
                trajectory.node_time() + fraction * (trajectory.duration() - trajectory.node_time())
            } else {
                fraction * trajectory.node_time()
            };
            let h = 1e-4 * trajectory.node_time().min(trajectory.duration() - trajectory.node_time());
            let (minus, centre, plus) = (trajectory.sample(t - h), trajectory.sample(t), trajectory.sample(t + h));
            for (axis, d) in polynomial_derivatives(&trajectory, t).iter().enumerate() {
                let sampled = [centre.position[axis], centre.velocity[axis], centre.acceleration[axis], centre.jerk[axis]];
                for (order, value) in sampled.iter().enumerate() {
                    // Horner's scheme and the term-by-term sum round differently, by a few
                    // ulp of the largest term.
                    let terms = derivative_terms(&trajectory, t, axis, order);
                    prop_assert!(libm::fabs(value - d[order]) <= 1e-12 * (1.0 + terms),
                        "axis {axis} order {order}: {value} vs {}", d[order]);
                }
                let scale = 1.0 + libm::fabs(d[1]) + libm::fabs(d[2]) + libm::fabs(d[3]);
                let differenced = [
                    (minus.position[axis], plus.position[axis]),
                    (minus.velocity[axis], plus.velocity[axis]),
                    (minus.acceleration[axis], plus.acceleration[axis]),
                ];
                for (order, (below, above)) in differenced.into_iter().enumerate() {
                    let difference = (above - below) / (2.0 * h);
                    // The central difference of a polynomial is its derivative plus
                    // f''' h^2/6 + f^(5) h^4/120 + f^(7) h^6/5040 of the differenced f (the
                    // jerk term for the position, the snap for the velocity, the crackle for
                    // the acceleration); 1e-5 of the scale covers the rounding.
                    let truncation = central_difference_truncation(d, order, h);
                    prop_assert!(
                        libm::fabs(difference - d[order + 1]) <= 1.01 * truncation + 1e-5 * scale,
                        "axis {axis} order {order}: {difference} vs {} (truncation {truncation})",
                        d[order + 1]
                    );
                }
            }
        }
    }

    /// `i! / (i - k)!`: the factor the `k`-th derivative puts on `tau^i` (`i >= k`).
    fn falling_factorial(i: usize, k: usize) -> f64 {
        (i + 1 - k..=i).map(|f| f as f64).product()
    }

    /// The segment of `trajectory` flown at `t` (inside the trajectory) and the local
    /// normalised time there.
    fn segment_at(trajectory: &Trajectory, t: f64) -> (&Segment, f64) {
        if t < trajectory.first.duration {
            (&trajectory.first, t / trajectory.first.duration)
        } else {
            let local = t - trajectory.first.duration;
            (&trajectory.second, local / trajectory.second.duration)
        }
    }

    /// The terms `i!/(i-k)! c_i tau^(i-k) / T^k` of the `k`-th time derivative of `axis` at
    /// `t`, whose sum is that derivative.
    fn derivative_term_values(
        trajectory: &Trajectory,
        t: f64,
        axis: usize,
        k: usize,
    ) -> impl Iterator<Item = f64> {
        let (segment, tau) = segment_at(trajectory, t);
        let c = segment.coefficients[axis];
        let per_time = libm::pow(segment.duration, k as f64);
        (k..COEFFICIENTS).map(move |i| {
            falling_factorial(i, k) * c[i] * libm::pow(tau, (i - k) as f64) / per_time
        })
    }

    /// Every time derivative (orders 0 to 7) of each axis at `t`, summed term by term from
    /// the polynomial's coefficients.
    fn polynomial_derivatives(trajectory: &Trajectory, t: f64) -> [[f64; COEFFICIENTS]; 3] {
        core::array::from_fn(|axis| {
            core::array::from_fn(|k| derivative_term_values(trajectory, t, axis, k).sum())
        })
    }

    /// The sum of the absolute terms of the `k`-th derivative of `axis` at `t`: the size its
    /// rounding error is relative to.
    fn derivative_terms(trajectory: &Trajectory, t: f64, axis: usize, k: usize) -> f64 {
        derivative_term_values(trajectory, t, axis, k)
            .map(libm::fabs)
            .sum()
    }

    /// The truncation error of the central difference with step `h` of the derivative of
    /// order `order` (`d`: the derivatives at the centre): the sum over odd `m >= 3` of
    /// `|d[order + m]| h^(m-1) / m!`, every term of the Taylor series of a degree-7
    /// polynomial.
    fn central_difference_truncation(d: &[f64; COEFFICIENTS], order: usize, h: f64) -> f64 {
        [(3, 6.0), (5, 120.0), (7, 5040.0)]
            .iter()
            .filter_map(|&(m, factorial)| {
                d.get(order + m)
                    .map(|dm| libm::fabs(*dm) * libm::pow(h, (m - 1) as f64) / factorial)
            })
            .sum()
    }

    /// Dimension of the feasible set per axis: 16 coefficients, 11 constraints.
    const NULL_SPACE: usize = 5;
    /// Simpson intervals per segment (even).
    const SIMPSON_INTERVALS: usize = 400;

    /// `d/dtau [tau^p (1 - tau)^q]`.
    fn bump_derivative(p: i32, q: i32, tau: f64) -> f64 {
        let one_minus = 1.0 - tau;
        let left = if p == 0 {
            0.0
        } else {
            p as f64 * libm::pow(tau, (p - 1) as f64) * libm::pow(one_minus, q as f64)
        };
        let right = if q == 0 {
            0.0
        } else {
            q as f64 * libm::pow(tau, p as f64) * libm::pow(one_minus, (q - 1) as f64)
        };
        left - right
    }

    /// Velocities (real time) of a basis of the homogeneous constraints, built independently
    /// of the KKT code: on `s01`, `tau^3 (1-tau)^3 {1, tau}` vanish to second order at both
    /// ends; on `s12`, `sigma^3 (1-sigma)^3 {1, sigma}` likewise; the coupled direction
    /// `T1^2 tau^3 (1-tau)^2` / `T2^2 sigma^2 (1-sigma)^3` has zero velocity at `n1` and equal
    /// accelerations (2) from both sides.
    fn null_space_velocity(k: usize, second: bool, tau: f64, t1: f64, t2: f64) -> f64 {
        match (k, second) {
            (0, false) => bump_derivative(3, 3, tau) / t1,
            (1, false) => bump_derivative(4, 3, tau) / t1,
            (2, true) => bump_derivative(3, 3, tau) / t2,
            (3, true) => bump_derivative(4, 3, tau) / t2,
            (4, false) => t1 * bump_derivative(3, 2, tau),
            (4, true) => t2 * bump_derivative(2, 3, tau),
            _ => 0.0,
        }
    }

    /// `integral xdot^2 dt` over both segments of one axis, for the closed-form solution
    /// plus `sum z_k phi_k`, by Simpson's rule on precomputed nodes.
    struct QuadraticCostOracle {
        /// Per Simpson node: Simpson weight * dt, closed-form velocity, basis velocities.
        nodes: std::vec::Vec<(f64, f64, [f64; NULL_SPACE])>,
    }

    impl QuadraticCostOracle {
        fn new(trajectory: &Trajectory, axis: usize) -> Self {
            let (t1, t2) = (trajectory.first.duration, trajectory.second.duration);
            let mut nodes = std::vec::Vec::new();
            for (segment, second) in [(&trajectory.first, false), (&trajectory.second, true)] {
                let h = segment.duration / SIMPSON_INTERVALS as f64;
                for j in 0..=SIMPSON_INTERVALS {
                    let simpson = if j == 0 || j == SIMPSON_INTERVALS {
                        1.0
                    } else if j % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    let tau = j as f64 / SIMPSON_INTERVALS as f64;
                    let velocity = segment.sample(tau * segment.duration).velocity[axis];
                    let basis =
                        core::array::from_fn(|k| null_space_velocity(k, second, tau, t1, t2));
                    nodes.push((simpson * h / 3.0, velocity, basis));
                }
            }
            let mut oracle = Self { nodes };
            // Diagonal preconditioning: every basis direction gets unit cost.
            for k in 0..NULL_SPACE {
                let size = libm::sqrt(
                    oracle
                        .nodes
                        .iter()
                        .map(|(w, _, b)| w * b[k] * b[k])
                        .sum::<f64>(),
                );
                for node in &mut oracle.nodes {
                    node.2[k] /= size;
                }
            }
            oracle
        }

        fn cost(&self, z: &[f64; NULL_SPACE]) -> f64 {
            self.nodes
                .iter()
                .map(|(w, v, b)| {
                    let xdot = v + b.iter().zip(z).map(|(bk, zk)| bk * zk).sum::<f64>();
                    w * xdot * xdot
                })
                .sum()
        }
    }

    /// Plain Nelder-Mead (reflection 1, expansion 2, contraction 1/2, shrink 1/2).
    fn nelder_mead(
        f: impl Fn(&[f64; NULL_SPACE]) -> f64,
        start: [f64; NULL_SPACE],
        step: f64,
        iterations: usize,
    ) -> [f64; NULL_SPACE] {
        let mut simplex: std::vec::Vec<([f64; NULL_SPACE], f64)> = (0..=NULL_SPACE)
            .map(|i| {
                let mut x = start;
                if i > 0 {
                    x[i - 1] += step;
                }
                (x, f(&x))
            })
            .collect();
        let combine = |a: &[f64; NULL_SPACE], b: &[f64; NULL_SPACE], t: f64| -> [f64; NULL_SPACE] {
            core::array::from_fn(|k| a[k] + t * (b[k] - a[k]))
        };
        for _ in 0..iterations {
            simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
            let (best, worst) = (simplex[0].1, simplex[NULL_SPACE].1);
            if worst - best <= 1e-16 * libm::fabs(best) {
                break;
            }
            let centroid: [f64; NULL_SPACE] = core::array::from_fn(|k| {
                simplex[..NULL_SPACE].iter().map(|(x, _)| x[k]).sum::<f64>() / NULL_SPACE as f64
            });
            let worst_x = simplex[NULL_SPACE].0;
            let reflected = combine(&centroid, &worst_x, -1.0);
            let fr = f(&reflected);
            if fr < best {
                let expanded = combine(&centroid, &worst_x, -2.0);
                let fe = f(&expanded);
                simplex[NULL_SPACE] = if fe < fr {
                    (expanded, fe)
                } else {
                    (reflected, fr)
                };
            } else if fr < simplex[NULL_SPACE - 1].1 {
                simplex[NULL_SPACE] = (reflected, fr);
            } else {
                let contracted = combine(&centroid, &worst_x, 0.5);
                let fc = f(&contracted);
                if fc < worst {
                    simplex[NULL_SPACE] = (contracted, fc);
                } else {
                    let best_x = simplex[0].0;
                    for vertex in simplex.iter_mut().skip(1) {
                        vertex.0 = combine(&best_x, &vertex.0, 0.5);
                        vertex.1 = f(&vertex.0);
                    }
                }
            }
        }
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        simplex[0].0
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// The closed form is the minimiser of `integral xdot^2 dt` over the feasible set: a
        /// derivative-free search over an independently built null space, started away from
        /// it, finds no lower cost and returns to it.
        #[test]
        fn closed_form_matches_numerical_minimiser(
            n0 in vec3(5.0), n1 in vec3(5.0), n2 in vec3(5.0),
            v0 in vec3(2.0), a0 in vec3(2.0), cruise_speed in 0.5..2.0f64,
            prefilter in any::<bool>(), offset in prop::array::uniform5(-1.0..1.0f64),
        ) {
            let start = KinematicState { position: n0, velocity: v0, acceleration: a0 };
            let trajectory = Trajectory::through_nodes(&start, n1, n2, cruise_speed, prefilter)
                .map_err(|e| TestCaseError::fail(format!("{e:?}")))?;
            for axis in 0..3 {
                let oracle = QuadraticCostOracle::new(&trajectory, axis);
                let closed = oracle.cost(&[0.0; NULL_SPACE]);
                let mut z = offset;
                for _ in 0..4 {
                    z = nelder_mead(|z| oracle.cost(z), z, 0.1, 4000);
                }
                let numerical = oracle.cost(&z);
                prop_assert!(numerical >= closed * (1.0 - 1e-9) - 1e-12, "minimiser beat the closed form: {numerical} < {closed}");
                prop_assert!(numerical <= closed * (1.0 + 1e-6) + 1e-12, "axis {axis}: {numerical} vs {closed}");
                let distance = libm::sqrt(z.iter().map(|v| v * v).sum::<f64>());
                prop_assert!(distance < 1e-2 * (1.0 + libm::sqrt(closed)), "axis {axis}: coefficients differ by {distance}");
            }
        }
    }

    /// Largest position along x over a dense grid of the whole trajectory.
    fn max_x(trajectory: &Trajectory) -> f64 {
        const SAMPLES: usize = 20_000;
        (0..=SAMPLES)
            .map(|k| trajectory.sample(trajectory.duration() * k as f64 / SAMPLES as f64))
            .map(|s| s.position[0])
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Paper Fig. 2: 1D, 0 -> 1 -> 0 from rest. Without the pre-filter the node velocity
    /// points on past `n1` and the path overshoots; with it the peak is `n1` itself.
    #[test]
    fn prefilter_removes_overshoot_of_the_1d_example() -> Result<(), TrajectoryError> {
        let start = KinematicState::at_rest([0.0; 3]);
        for cruise_speed in [0.5, 1.0, 2.0] {
            let plan = |prefilter| {
                Trajectory::through_nodes(
                    &start,
                    [1.0, 0.0, 0.0],
                    [0.0; 3],
                    cruise_speed,
                    prefilter,
                )
            };
            let (raw, filtered) = (plan(false)?, plan(true)?);
            assert!(max_x(&raw) > 1.0 + 1e-3, "no overshoot without pre-filter");
            assert!(max_x(&filtered) <= 1.0 + 1e-9, "overshoot with pre-filter");
            assert_eq!(filtered.sample(filtered.node_time()).velocity, [0.0; 3]);
        }
        Ok(())
    }

    #[test]
    fn prefilter_zeroes_components_that_reverse_or_stop() {
        // In x the legs reverse, in y the second leg does not move, in z both legs agree.
        let v = node_velocity([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 1.0, 3.0], 2.0, true);
        let along = 2.0 / libm::sqrt(3.0);
        assert_eq!(v[0], 0.0);
        assert_eq!(v[1], 0.0);
        assert!(libm::fabs(v[2] - along) < 1e-12);
        let unfiltered = node_velocity(
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0],
            [0.0, 1.0, 3.0],
            2.0,
            false,
        );
        for c in unfiltered {
            assert!(libm::fabs(c - along) < 1e-12);
        }
        // A zero-length leg out of n1 zeroes every component.
        assert_eq!(
            node_velocity([0.0; 3], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 1.0, true),
            [0.0; 3]
        );
    }

    #[test]
    fn invalid_inputs_are_errors() {
        let start = KinematicState::at_rest([0.0; 3]);
        for speed in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(
                Trajectory::through_nodes(&start, [1.0; 3], [2.0; 3], speed, true),
                Err(TrajectoryError::InvalidCruiseSpeed)
            );
        }
        let nan_start = KinematicState {
            velocity: [0.0, f64::NAN, 0.0],
            ..start
        };
        assert_eq!(
            Trajectory::through_nodes(&nan_start, [1.0; 3], [2.0; 3], 1.0, true),
            Err(TrajectoryError::NonFiniteInput)
        );
        assert_eq!(
            Trajectory::through_nodes(&start, [f64::INFINITY, 0.0, 0.0], [2.0; 3], 1.0, true),
            Err(TrajectoryError::NonFiniteInput)
        );
        // Finite nodes so far apart that the duration overflows.
        assert_eq!(
            Trajectory::through_nodes(&start, [1e300, -1e300, 0.0], [0.0; 3], 1e-10, false),
            Err(TrajectoryError::NonFiniteInput)
        );
    }

    fn all_finite(s: &Setpoint) -> bool {
        [s.position, s.velocity, s.acceleration, s.jerk]
            .iter()
            .flatten()
            .all(|v| v.is_finite())
    }

    #[test]
    fn coincident_nodes_give_finite_trajectories() -> Result<(), TrajectoryError> {
        let node = [1.0, -2.0, 3.0];
        let at_rest = KinematicState::at_rest(node);
        for prefilter in [false, true] {
            let hold = Trajectory::through_nodes(&at_rest, node, node, 1.0, prefilter)?;
            for k in 0..=100 {
                let s = hold.sample(hold.duration() * k as f64 / 100.0);
                assert_vec_close("hold position", s.position, node);
                assert_vec_close("hold velocity", s.velocity, [0.0; 3]);
                assert!(all_finite(&s));
            }
        }
        // n2 == n1 with the pre-filter: a stop at n1.
        let stop =
            Trajectory::through_nodes(&KinematicState::at_rest([0.0; 3]), node, node, 1.0, true)?;
        let at_node = stop.sample(stop.node_time());
        assert_vec_close("stop position", at_node.position, node);
        assert_vec_close("stop velocity", at_node.velocity, [0.0; 3]);
        // Moving start on a zero-length first leg: finite everywhere.
        let moving = KinematicState {
            position: node,
            velocity: [1.0, 0.5, -0.3],
            acceleration: [0.2; 3],
        };
        let back = Trajectory::through_nodes(&moving, node, [4.0, 0.0, 0.0], 1.0, false)?;
        for k in 0..=100 {
            assert!(all_finite(&back.sample(back.duration() * k as f64 / 100.0)));
        }
        Ok(())
    }

    #[test]
    fn sampling_outside_the_trajectory_clamps() -> Result<(), TrajectoryError> {
        let start = KinematicState {
            position: [0.0; 3],
            velocity: [0.3, 0.0, 0.0],
            acceleration: [0.1, 0.0, 0.0],
        };
        let trajectory =
            Trajectory::through_nodes(&start, [1.0, 1.0, 0.0], [2.0, 0.0, 1.0], 1.0, true)?;
        assert_eq!(trajectory.sample(-5.0), trajectory.sample(0.0));
        assert_eq!(trajectory.sample(f64::NAN), trajectory.sample(0.0));
        let after = trajectory.sample(trajectory.duration() + 1.0);
        assert_eq!(after.position, [2.0, 0.0, 1.0]);
        assert_eq!(after.velocity, [0.0; 3]);
        assert_eq!(after.acceleration, [0.0; 3]);
        assert_eq!(after.jerk, [0.0; 3]);
        Ok(())
    }
}
