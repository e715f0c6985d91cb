//! 6-DOF rigid-body physics of the AQWUA in air, in water and across the surface.
//!
//! Equations (paper Section II-B to II-E, design brief section 3), inertial frame h down:
//!
//! * Newton: `m x'' = R T^B + b(f) m g + R F_D^B`, where `m g - F_buoy = b(f) m g` with `b`
//!   blended by the submerged fraction `f` of the body (II-C), and the body drag
//!   `F_D^B = -1/2 rho C_D A |v^B| .* v^B` elementwise, `rho` the blended density of the body.
//! * Rotor `i`: `T_i = K_T(rho_i) Omega_i^2` along body -z and reaction torque
//!   `K_Q(rho_i) Omega_i^2` about body z with the sign of its spin, `rho_i` the blended density
//!   at its hub (II-E).
//! * Euler: `J w' = U - w x J w - D_w w`, `D_w` blended between the media by `f` (II-D).
//! * Kinematics: `q' = 1/2 q (x) [0, w]` (paper eq. quatEOM).
//!
//! The rigid body is integrated with classical RK4 at a fixed step, the quaternion
//! renormalised after each step. Each rotor follows its commanded speed with a first-order
//! lag, solved exactly inside the step, so every RK4 stage sees the rotor speed of its time.
//! The commanded speed is clamped to the motor's limit in the rotor's medium at the start of
//! the step; a rotor that plunges at an air speed above the water limit spins down with the
//! same lag.
//!
//! A [`Disturbance`] (fault injection, `crate::faults`) adds a buoyancy error on the submerged
//! hull, scales each rotor's thrust and torque, and moves the water and the air: drag acts on
//! the velocity relative to the fluid, `v - (f v_water + (1 - f) v_air)`.
//!
//! As in the paper, buoyancy acts through the centre of mass (a reduced gravity, no
//! hydrostatic righting moment), and rotor inertia, blade flapping, ground and surface
//! effects and added mass are not modelled.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use shared::frames::GRAVITY_VECTOR;
use shared::medium::Medium;
use shared::motor::max_rotor_speed;
use shared::rotor::{thrust_constant, torque_constant};
use shared::transition::{body_fraction, rotor_fraction};
use shared::vehicle::{
    ATTITUDE_DRAG_AIR, ATTITUDE_DRAG_WATER, DRAG_AREA, INERTIA, MASS, MOTOR_TIME_CONSTANT,
    ROTOR_PLANE_HEIGHT, ROTORS,
};

/// Default integration step, s (1 kHz, the attitude loop rate; design brief section 2).
pub const DEFAULT_TIME_STEP: f64 = 1.0e-3;

/// Distance, m, between the vehicle and the water surface of [`PhysicsConfig::open_air`]
/// and [`PhysicsConfig::open_water`]: twice the longest maneuver the command line accepts
/// (100 m), so no flight reaches it, and within the depth sensor's range (the MS5837-30BA's
/// 290 m, `firmware::failsafe::DEPTH_MAX`), so open water reads a depth the firmware fuses
/// as it does in a cave, not one it rejects as implausible.
pub const OPEN_MEDIUM_SURFACE_DISTANCE: f64 = 200.0;

/// Settings of the physics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsConfig {
    /// Integration step, s. Positive and finite.
    pub time_step: f64,
    /// Height `h_s` of the water surface plane, m (inertial h, positive down). Below it
    /// (`h > h_s`) is water.
    pub water_surface: f64,
    /// Rotor speed time constant, s. Positive and finite.
    pub rotor_time_constant: f64,
    /// Attitude drag `D_w` in air, N m s/rad (diagonal).
    pub attitude_drag_air: [f64; 3],
    /// Attitude drag `D_w` in water, N m s/rad (diagonal).
    pub attitude_drag_water: [f64; 3],
}

impl PhysicsConfig {
    /// Air everywhere a flight can reach: the surface lies [`OPEN_MEDIUM_SURFACE_DISTANCE`]
    /// below the origin.
    pub fn open_air() -> Self {
        Self::with_surface(OPEN_MEDIUM_SURFACE_DISTANCE)
    }

    /// Water everywhere a flight can reach: the surface lies
    /// [`OPEN_MEDIUM_SURFACE_DISTANCE`] above the origin.
    pub fn open_water() -> Self {
        Self::with_surface(-OPEN_MEDIUM_SURFACE_DISTANCE)
    }

    /// Default settings with the water surface at `h = water_surface`.
    pub fn with_surface(water_surface: f64) -> Self {
        PhysicsConfig {
            time_step: DEFAULT_TIME_STEP,
            water_surface,
            rotor_time_constant: MOTOR_TIME_CONSTANT,
            attitude_drag_air: ATTITUDE_DRAG_AIR,
            attitude_drag_water: ATTITUDE_DRAG_WATER,
        }
    }

    /// The firmware configuration flown in this world: the default one with its water level
    /// at this physics' surface. The one place the two are made equal: every closed loop,
    /// test and bench takes the firmware's configuration from here.
    pub fn flight_config(&self) -> firmware::flight::FlightConfig {
        firmware::flight::FlightConfig {
            water_level: self.water_surface as f32,
            ..firmware::flight::FlightConfig::default()
        }
    }

    /// Checks that the settings describe a physics that can be integrated.
    pub fn validate(&self) -> Result<(), &'static str> {
        if !(self.time_step.is_finite() && self.time_step > 0.0) {
            return Err("time step must be positive and finite");
        }
        if !(self.rotor_time_constant.is_finite() && self.rotor_time_constant > 0.0) {
            return Err("rotor time constant must be positive and finite");
        }
        if !self.water_surface.is_finite() {
            return Err("water surface height must be finite");
        }
        let drags = self
            .attitude_drag_air
            .iter()
            .chain(&self.attitude_drag_water);
        if !drags.into_iter().all(|d| d.is_finite() && *d >= 0.0) {
            return Err("attitude drag must be finite and non-negative");
        }
        Ok(())
    }
}

impl Default for PhysicsConfig {
    /// [`PhysicsConfig::open_air`].
    fn default() -> Self {
        Self::open_air()
    }
}

/// What faults change in the forces (fault injection, `crate::faults::PhysicalFaults`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disturbance {
    /// Buoyancy error: extra upward force on the fully submerged hull, N (scaled by the
    /// submerged fraction; positive is up).
    pub buoyancy_error_n: f64,
    /// Fraction of its nominal thrust and torque each rotor delivers, in [0, 1].
    pub rotor_effectiveness: [f64; 4],
    /// Velocity of the water, inertial frame, m/s.
    pub water_velocity: Vector3<f64>,
    /// Velocity of the air, inertial frame, m/s.
    pub air_velocity: Vector3<f64>,
}

impl Disturbance {
    /// Nothing disturbs the nominal model.
    pub const NONE: Disturbance = Disturbance {
        buoyancy_error_n: 0.0,
        rotor_effectiveness: [1.0; 4],
        water_velocity: Vector3::new(0.0, 0.0, 0.0),
        air_velocity: Vector3::new(0.0, 0.0, 0.0),
    };
}

impl Default for Disturbance {
    /// [`Disturbance::NONE`].
    fn default() -> Self {
        Self::NONE
    }
}

/// The true state of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// Position of the centre of mass, inertial frame, m (h down).
    pub position: Vector3<f64>,
    /// Velocity, inertial frame, m/s.
    pub velocity: Vector3<f64>,
    /// Attitude, body to inertial (Hamilton, scalar first).
    pub attitude: UnitQuaternion<f64>,
    /// Angular rate `[p, q, r]`, body frame, rad/s.
    pub body_rates: Vector3<f64>,
    /// Rotor speeds, rad/s, in the order of `shared::vehicle::ROTORS`.
    pub rotor_speeds: [f64; 4],
}

impl Default for RigidBodyState {
    /// At rest at the origin, level, rotors stopped.
    fn default() -> Self {
        RigidBodyState {
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rates: Vector3::zeros(),
            rotor_speeds: [0.0; 4],
        }
    }
}

/// Everything that acts on the vehicle at one state, evaluated at the current state.
///
/// Forces are in the inertial frame (N), moments in the body frame (N m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceBreakdown {
    /// Total rotor thrust `R T^B`.
    pub thrust: Vector3<f64>,
    /// Weight `m g`.
    pub gravity: Vector3<f64>,
    /// Buoyancy as it acts on the vehicle, `-F_buoy = -(1 - b) m g` (points up).
    pub buoyancy: Vector3<f64>,
    /// Body drag `R F_D^B` on the velocity relative to the fluid.
    pub drag: Vector3<f64>,
    /// Buoyancy error of the [`Disturbance`] (zero without faults).
    pub buoyancy_error: Vector3<f64>,
    /// Sum of the five forces above.
    pub total: Vector3<f64>,
    /// Roll and pitch moment of the rotor thrusts about the centre of mass.
    pub thrust_moment: Vector3<f64>,
    /// Yaw moment of the rotors' reaction torques.
    pub reaction_moment: Vector3<f64>,
    /// Gyroscopic term `-w x J w`.
    pub gyroscopic_moment: Vector3<f64>,
    /// Attitude drag `-D_w w`.
    pub attitude_drag_moment: Vector3<f64>,
    /// Sum of the four moments above.
    pub total_moment: Vector3<f64>,
    /// Acceleration of the centre of mass, inertial frame, m/s^2.
    pub acceleration: Vector3<f64>,
    /// Angular acceleration, body frame, rad/s^2.
    pub angular_acceleration: Vector3<f64>,
    /// Submerged fraction of the body in [0, 1].
    pub body_water_fraction: f64,
    /// Blended fluid density around the body, kg/m^3.
    pub body_density: f64,
    /// Blended buoyancy factor `b` in [0.75, 1].
    pub buoyancy_factor: f64,
    /// Submerged fraction of each rotor disk in [0, 1].
    pub rotor_water_fraction: [f64; 4],
    /// Blended fluid density at each rotor hub, kg/m^3.
    pub rotor_density: [f64; 4],
    /// Thrust of each rotor, N.
    pub rotor_thrust: [f64; 4],
    /// Shaft torque each rotor demands, `K_Q(rho_i) Omega_i^2`, N m.
    pub rotor_torque: [f64; 4],
}

/// The simulated vehicle: state, settings and the forces at the current state.
#[derive(Debug, Clone)]
pub struct Physics {
    config: PhysicsConfig,
    state: RigidBodyState,
    forces: ForceBreakdown,
    /// Faults acting now.
    disturbance: Disturbance,
    /// Where the disturbance comes from.
    /// `exp(-dt / (2 tau))`: rotor lag decay over half a step.
    half_step_decay: f64,
    /// `exp(-dt / tau)`: rotor lag decay over a whole step.
    full_step_decay: f64,
    /// Rotor speed limit of a dry and of a fully wet rotor, rad/s (the common cases, cached).
    dry_and_wet_speed_limits: [f64; 2],
}

/// The part of the state RK4 integrates; the quaternion is not kept unit between stages.
#[derive(Debug, Clone, Copy)]
struct Kinematics {
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    attitude: Quaternion<f64>,
    body_rates: Vector3<f64>,
}

impl Kinematics {
    fn from_state(state: &RigidBodyState) -> Self {
        Kinematics {
            position: state.position,
            velocity: state.velocity,
            attitude: *state.attitude.quaternion(),
            body_rates: state.body_rates,
        }
    }

    /// `self + h * rate`.
    fn advanced(&self, rate: &Kinematics, h: f64) -> Self {
        Kinematics {
            position: self.position + rate.position * h,
            velocity: self.velocity + rate.velocity * h,
            attitude: self.attitude + rate.attitude * h,
            body_rates: self.body_rates + rate.body_rates * h,
        }
    }

    /// Time derivative, given the forces evaluated at this point.
    fn rate(&self, forces: &ForceBreakdown) -> Self {
        Kinematics {
            position: self.velocity,
            velocity: forces.acceleration,
            attitude: self.attitude * Quaternion::from_imag(self.body_rates) * 0.5,
            body_rates: forces.angular_acceleration,
        }
    }
}

impl Physics {
    /// A vehicle at rest at the origin with the given settings.
    ///
    /// # Panics
    /// If `config` fails [`PhysicsConfig::validate`] (a programming error: validate user
    /// input first).
    pub fn new(config: PhysicsConfig) -> Self {
        let validity = config.validate();
        assert!(validity.is_ok(), "invalid physics config: {validity:?}");
        let ratio = config.time_step / config.rotor_time_constant;
        let state = RigidBodyState::default();
        Physics {
            config,
            state,
            forces: evaluate(
                &config,
                &Disturbance::NONE,
                &Kinematics::from_state(&state),
                &state.rotor_speeds,
            ),
            disturbance: Disturbance::NONE,
            half_step_decay: (-0.5 * ratio).exp(),
            full_step_decay: (-ratio).exp(),
            dry_and_wet_speed_limits: [0.0, 1.0]
                .map(|f| max_rotor_speed(torque_constant(Medium::blended_density(f)))),
        }
    }

    /// The settings.
    pub fn config(&self) -> &PhysicsConfig {
        &self.config
    }

    /// The true state.
    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }

    /// Replaces the true state (initial conditions, prescribed motion in tests) and
    /// re-evaluates the forces there.
    pub fn set_state(&mut self, state: RigidBodyState) {
        self.state = state;
        self.forces = evaluate(
            &self.config,
            &self.disturbance,
            &Kinematics::from_state(&state),
            &state.rotor_speeds,
        );
    }

    /// Replaces the disturbance and re-evaluates the forces.
    pub fn set_disturbance(&mut self, disturbance: Disturbance) {
        self.disturbance = disturbance;
        self.set_state(self.state);
    }

    /// The disturbance acting now.
    pub fn disturbance(&self) -> &Disturbance {
        &self.disturbance
    }

    /// Forces, moments and accelerations at the current state.
    pub fn forces(&self) -> &ForceBreakdown {
        &self.forces
    }

    /// Highest speed each rotor may be commanded to in its current medium, rad/s
    /// (`shared::motor::max_rotor_speed` with `K_Q` at the hub's blended density).
    pub fn rotor_speed_limits(&self) -> [f64; 4] {
        let mut limits = [0.0; 4];
        let fractions = self.forces.rotor_water_fraction;
        for ((limit, fraction), rho) in limits
            .iter_mut()
            .zip(fractions)
            .zip(self.forces.rotor_density)
        {
            *limit = match fraction {
                0.0 => self.dry_and_wet_speed_limits[0],
                1.0 => self.dry_and_wet_speed_limits[1],
                _ => max_rotor_speed(torque_constant(rho)),
            };
        }
        limits
    }

    /// Advances the simulation by one time step with the given rotor speed commands, rad/s.
    ///
    /// A command is clamped to `[0, limit]` of [`Physics::rotor_speed_limits`] at the start of
    /// the step; a NaN or infinite command is treated as 0 (the ESC stops the motor).
    pub fn step(&mut self, rotor_commands: &[f64; 4]) {
        let dt = self.config.time_step;
        let limits = self.rotor_speed_limits();
        let mut target = [0.0; 4];
        for ((t, command), limit) in target.iter_mut().zip(rotor_commands).zip(limits) {
            *t = if command.is_finite() {
                command.max(0.0).min(limit)
            } else {
                0.0
            };
        }
        let start = self.state.rotor_speeds;
        let lagged = |decay: f64| -> [f64; 4] {
            let mut speeds = [0.0; 4];
            for ((s, w0), t) in speeds.iter_mut().zip(start).zip(target) {
                *s = t + (w0 - t) * decay;
            }
            speeds
        };
        let mid_speeds = lagged(self.half_step_decay);
        let end_speeds = lagged(self.full_step_decay);

        let y0 = Kinematics::from_state(&self.state);
        let k1 = y0.rate(&self.forces);
        let y2 = y0.advanced(&k1, 0.5 * dt);
        let k2 = y2.rate(&evaluate(&self.config, &self.disturbance, &y2, &mid_speeds));
        let y3 = y0.advanced(&k2, 0.5 * dt);
        let k3 = y3.rate(&evaluate(&self.config, &self.disturbance, &y3, &mid_speeds));
        let y4 = y0.advanced(&k3, dt);
        let k4 = y4.rate(&evaluate(&self.config, &self.disturbance, &y4, &end_speeds));

        let sixth = dt / 6.0;
        let combine = |a: Vector3<f64>, b, c, d| (a + (b + c) * 2.0 + d) * sixth;
        let attitude =
            y0.attitude + (k1.attitude + (k2.attitude + k3.attitude) * 2.0 + k4.attitude) * sixth;
        self.set_state(RigidBodyState {
            position: y0.position + combine(k1.position, k2.position, k3.position, k4.position),
            velocity: y0.velocity + combine(k1.velocity, k2.velocity, k3.velocity, k4.velocity),
            attitude: UnitQuaternion::from_quaternion(attitude),
            body_rates: y0.body_rates
                + combine(k1.body_rates, k2.body_rates, k3.body_rates, k4.body_rates),
            rotor_speeds: end_speeds,
        });
    }
}

/// Linear blend `a + f (b - a)` of two diagonal matrices.
fn blend_diagonal(a: &[f64; 3], b: &[f64; 3], f: f64) -> Vector3<f64> {
    Vector3::new(
        a[0] + f * (b[0] - a[0]),
        a[1] + f * (b[1] - a[1]),
        a[2] + f * (b[2] - a[2]),
    )
}

/// Body-to-inertial rotation matrix of the unit quaternion `q / |q|` (Hamilton, scalar
/// first), without normalising `q` first.
fn rotation_matrix(q: &Quaternion<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let s = 2.0 / (w * w + x * x + y * y + z * z);
    let (xx, yy, zz) = (s * x * x, s * y * y, s * z * z);
    let (xy, xz, yz) = (s * x * y, s * x * z, s * y * z);
    let (wx, wy, wz) = (s * w * x, s * w * y, s * w * z);
    Matrix3::new(
        1.0 - yy - zz,
        xy - wz,
        xz + wy,
        xy + wz,
        1.0 - xx - zz,
        yz - wx,
        xz - wy,
        yz + wx,
        1.0 - xx - yy,
    )
}

/// Forces and accelerations at kinematic state `y` with rotor speeds `rotor_speeds`.
fn evaluate(
    config: &PhysicsConfig,
    disturbance: &Disturbance,
    y: &Kinematics,
    rotor_speeds: &[f64; 4],
) -> ForceBreakdown {
    let rotation = rotation_matrix(&y.attitude);
    let depth = y.position.z - config.water_surface;

    let body_water_fraction = body_fraction(depth);
    let body_density = Medium::blended_density(body_water_fraction);
    let buoyancy_factor = Medium::blended_buoyancy_factor(body_water_fraction);

    let mut rotor_water_fraction = [0.0; 4];
    let mut rotor_density = [0.0; 4];
    let mut rotor_thrust = [0.0; 4];
    let mut rotor_torque = [0.0; 4];
    let mut thrust_moment = Vector3::zeros();
    let mut yaw_moment = 0.0;
    // Depth of a body point p below the centre is the third row of R times p.
    let depth_row = rotation.row(2);
    for (i, rotor) in ROTORS.iter().enumerate() {
        let [x, y_pos] = rotor.position;
        let hub_depth =
            depth + depth_row[0] * x + depth_row[1] * y_pos + depth_row[2] * -ROTOR_PLANE_HEIGHT;
        let fraction = rotor_fraction(hub_depth);
        let rho = Medium::blended_density(fraction);
        let omega_squared = rotor_speeds[i] * rotor_speeds[i] * disturbance.rotor_effectiveness[i];
        let thrust = thrust_constant(rho) * omega_squared;
        let torque = torque_constant(rho) * omega_squared;
        // r x F with r = [x, y, -H] and F = [0, 0, -T]: [-y T, x T, 0].
        thrust_moment += Vector3::new(-y_pos * thrust, x * thrust, 0.0);
        yaw_moment += torque * rotor.spin.yaw_sign();
        rotor_water_fraction[i] = fraction;
        rotor_density[i] = rho;
        rotor_thrust[i] = thrust;
        rotor_torque[i] = torque;
    }
    let total_thrust: f64 = rotor_thrust.iter().sum();

    let weight = Vector3::from(GRAVITY_VECTOR) * MASS;
    let gravity = weight;
    let buoyancy = -weight * (1.0 - buoyancy_factor);
    let thrust = rotation.column(2) * -total_thrust;
    let fluid_velocity = disturbance.water_velocity * body_water_fraction
        + disturbance.air_velocity * (1.0 - body_water_fraction);
    let body_velocity = rotation.transpose() * (y.velocity - fluid_velocity);
    let drag_area = Vector3::from(DRAG_AREA);
    let body_drag = -0.5
        * body_density
        * drag_area
            .component_mul(&body_velocity.abs())
            .component_mul(&body_velocity);
    let drag = rotation * body_drag;
    let buoyancy_error = Vector3::new(
        0.0,
        0.0,
        -disturbance.buoyancy_error_n * body_water_fraction,
    );
    let total = thrust + gravity + buoyancy + drag + buoyancy_error;

    let inertia = Vector3::from(INERTIA);
    let w = y.body_rates;
    let reaction_moment = Vector3::new(0.0, 0.0, yaw_moment);
    let gyroscopic_moment = -w.cross(&inertia.component_mul(&w));
    let attitude_drag = blend_diagonal(
        &config.attitude_drag_air,
        &config.attitude_drag_water,
        body_water_fraction,
    );
    let attitude_drag_moment = -attitude_drag.component_mul(&w);
    let total_moment = thrust_moment + reaction_moment + gyroscopic_moment + attitude_drag_moment;

    ForceBreakdown {
        thrust,
        gravity,
        buoyancy,
        drag,
        buoyancy_error,
        total,
        thrust_moment,
        reaction_moment,
        gyroscopic_moment,
        attitude_drag_moment,
        total_moment,
        acceleration: total / MASS,
        angular_acceleration: total_moment.component_div(&inertia),
        body_water_fraction,
        body_density,
        buoyancy_factor,
        rotor_water_fraction,
        rotor_density,
        rotor_thrust,
        rotor_torque,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::frames::GRAVITY;
    use shared::medium::{AIR_DENSITY, WATER_DENSITY};
    use shared::rotor::RotorConstants;
    use shared::vehicle::{ARM_LENGTH, BODY_HEIGHT, ROTOR_TRANSITION_HEIGHT, Spin, weight};

    fn physics_at(config: PhysicsConfig, state: RigidBodyState) -> Physics {
        let mut physics = Physics::new(config);
        physics.set_state(state);
        physics
    }

    fn spinning(speeds: [f64; 4]) -> RigidBodyState {
        RigidBodyState {
            rotor_speeds: speeds,
            ..RigidBodyState::default()
        }
    }

    #[test]
    fn rotation_matrix_is_that_of_the_normalised_quaternion() {
        let q = Quaternion::new(0.9, -0.3, 0.5, 0.2) * 1.7;
        let expected = UnitQuaternion::from_quaternion(q)
            .to_rotation_matrix()
            .into_inner();
        assert!((rotation_matrix(&q) - expected).norm() < 1e-14);
    }

    #[test]
    fn hover_speed_holds_the_body_still_in_air_and_in_water() {
        for (config, medium) in [
            (PhysicsConfig::open_air(), Medium::Air),
            (PhysicsConfig::open_water(), Medium::Water),
        ] {
            let k_t = thrust_constant(medium.density());
            let hover = (medium.buoyancy_factor() * MASS * GRAVITY / (4.0 * k_t)).sqrt();
            let mut physics = physics_at(config, spinning([hover; 4]));
            let a = physics.forces().acceleration.norm();
            assert!(a < 1e-12, "{medium:?}: |a| = {a}");
            for _ in 0..2000 {
                physics.step(&[hover; 4]);
            }
            let s = physics.state();
            assert!(s.position.norm() < 1e-9, "{medium:?}: {:?}", s.position);
            assert!(
                s.body_rates.norm() < 1e-12,
                "{medium:?}: {:?}",
                s.body_rates
            );
            assert!(physics.forces().total_moment.norm() < 1e-12);
        }
    }

    #[test]
    fn free_fall_in_air_follows_the_quadratic_drag_solution() {
        let mut physics = Physics::new(PhysicsConfig::open_air());
        let a0 = physics.forces().acceleration;
        assert!(
            (a0 - Vector3::new(0.0, 0.0, GRAVITY)).norm() < 1e-15,
            "{a0:?}"
        );
        // m h'' = m g - 1/2 rho f3 h'^2: h(t) = (v_t^2 / g) ln cosh(g t / v_t).
        let terminal = (2.0 * MASS * GRAVITY / (Medium::Air.density() * DRAG_AREA[2])).sqrt();
        let seconds = 2.0;
        let steps = (seconds / DEFAULT_TIME_STEP).round() as usize;
        for _ in 0..steps {
            physics.step(&[0.0; 4]);
        }
        let x = GRAVITY * seconds / terminal;
        let h = terminal * terminal / GRAVITY * x.cosh().ln();
        let v = terminal * x.tanh();
        let s = physics.state();
        assert!(
            (s.position.z - h).abs() < 1e-9 * h,
            "{} vs {h}",
            s.position.z
        );
        assert!(
            (s.velocity.z - v).abs() < 1e-9 * v,
            "{} vs {v}",
            s.velocity.z
        );
        // Drag is visible after 2 s: the fall is measurably shorter than g t^2 / 2.
        assert!(0.5 * GRAVITY * seconds * seconds - h > 0.05);
    }

    #[test]
    fn faster_counter_clockwise_rotors_yaw_the_nose_right() {
        let k = RotorConstants::for_medium(Medium::Air);
        let (fast, slow) = (450.0, 400.0);
        let speeds = ROTORS.map(|r| match r.spin {
            Spin::CounterClockwise => fast,
            Spin::Clockwise => slow,
        });
        let mut physics = physics_at(PhysicsConfig::open_air(), spinning(speeds));
        let moment = physics.forces().total_moment;
        let expected = 2.0 * k.k_q * (fast * fast - slow * slow);
        assert!((moment.z - expected).abs() < 1e-12 * expected, "{moment:?}");
        assert!(
            moment.x.abs() < 1e-12 && moment.y.abs() < 1e-12,
            "{moment:?}"
        );
        for _ in 0..100 {
            physics.step(&speeds);
        }
        let (roll, pitch, yaw) = physics.state().attitude.euler_angles();
        assert!(physics.state().body_rates.z > 0.0 && yaw > 0.0, "yaw {yaw}");
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
    }

    #[test]
    fn left_rotors_roll_right_side_down_and_front_rotors_pitch_nose_up() {
        let k_t = RotorConstants::for_medium(Medium::Air).k_t;
        let (strong, weak) = (440.0, 420.0);
        let arm = ARM_LENGTH * std::f64::consts::FRAC_1_SQRT_2;
        let lever = 2.0 * arm * k_t * (strong * strong - weak * weak);
        let right_axis = Vector3::new(0.0, 1.0, 0.0);
        let nose_axis = Vector3::new(1.0, 0.0, 0.0);
        // Left rotors have y < 0, front rotors x > 0 (FRD).
        type IsStrong = fn(&[f64; 2]) -> bool;
        let cases: [(IsStrong, usize); 2] = [(|p| p[1] < 0.0, 0), (|p| p[0] > 0.0, 1)];
        for (is_strong, axis) in cases {
            let speeds = ROTORS.map(|r| if is_strong(&r.position) { strong } else { weak });
            let mut physics = physics_at(PhysicsConfig::open_air(), spinning(speeds));
            let moment = physics.forces().total_moment;
            assert!((moment[axis] - lever).abs() < 1e-12 * lever, "{moment:?}");
            assert!(moment.z.abs() < 1e-12);
            for _ in 0..100 {
                physics.step(&speeds);
            }
            let attitude = physics.state().attitude;
            if axis == 0 {
                assert!(physics.state().body_rates.x > 0.0);
                // Right side down: the body's right axis points below the horizon.
                assert!((attitude * right_axis).z > 0.0);
            } else {
                assert!(physics.state().body_rates.y > 0.0);
                // Nose up: the body's forward axis points above the horizon (h is down).
                assert!((attitude * nose_axis).z < 0.0);
            }
        }
    }

    /// Relative drifts of rotational energy and inertial angular momentum after `seconds`
    /// of torque-free rotation integrated at `time_step`.
    fn torque_free_drift(time_step: f64, seconds: f64) -> (f64, f64) {
        let config = PhysicsConfig {
            time_step,
            attitude_drag_air: [0.0; 3],
            ..PhysicsConfig::open_air()
        };
        let initial = RigidBodyState {
            attitude: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
            body_rates: Vector3::new(3.0, 0.5, 2.0),
            ..RigidBodyState::default()
        };
        let inertia = Vector3::from(INERTIA);
        let invariants = |s: &RigidBodyState| {
            let h = inertia.component_mul(&s.body_rates);
            (0.5 * s.body_rates.dot(&h), s.attitude * h)
        };
        let mut physics = physics_at(config, initial);
        let (e0, l0) = invariants(&initial);
        let steps = (seconds / time_step).round() as usize;
        for _ in 0..steps {
            physics.step(&[0.0; 4]);
            let q = physics.state().attitude.quaternion().norm();
            assert!((q - 1.0).abs() < 1e-14, "|q| = {q}");
        }
        let (e, l) = invariants(physics.state());
        ((e - e0).abs() / e0, (l - l0).norm() / l0.norm())
    }

    #[test]
    fn torque_free_rotation_conserves_energy_and_momentum_with_fourth_order_error() {
        let (energy, momentum) = torque_free_drift(DEFAULT_TIME_STEP, 5.0);
        assert!(energy < 1e-10 && momentum < 1e-10, "{energy} {momentum}");
        // RK4: halving the step divides the error by 2^4 = 16 (measured 18.3 for the energy,
        // whose next-order term still shows at these steps, and 16.05 for the momentum).
        let (e_coarse, l_coarse) = torque_free_drift(0.01, 5.0);
        let (e_fine, l_fine) = torque_free_drift(0.005, 5.0);
        for ratio in [e_coarse / e_fine, l_coarse / l_fine] {
            assert!(
                (13.0..21.0).contains(&ratio),
                "halving dt shrank the error {ratio}x"
            );
        }
    }

    #[test]
    fn quaternion_stays_unit_while_tumbling_through_the_surface() {
        let mut physics = physics_at(
            PhysicsConfig::with_surface(0.5),
            RigidBodyState {
                body_rates: Vector3::new(4.0, -3.0, 2.0),
                ..RigidBodyState::default()
            },
        );
        for k in 0..3000 {
            let w = 200.0 + 150.0 * (k as f64 * 0.01).sin();
            physics.step(&[w, 0.5 * w, 1.5 * w, w]);
            let norm = physics.state().attitude.quaternion().norm();
            assert!((norm - 1.0).abs() < 1e-14, "step {k}: |q| = {norm}");
        }
        let s = physics.state();
        assert!(s.position.iter().chain(&s.velocity).all(|x| x.is_finite()));
    }

    #[test]
    fn crossing_the_surface_changes_buoyancy_drag_and_thrust_continuously() {
        let surface = 0.0;
        let config = PhysicsConfig::with_surface(surface);
        let hover = RotorConstants::hover_speed(Medium::Water);
        let sink_speed = 1.0;
        let step_size = 1e-3;
        let mut physics = Physics::new(config);
        let mut samples = Vec::new();
        for k in 0..=2000 {
            let h = surface - 1.0 + k as f64 * step_size;
            physics.set_state(RigidBodyState {
                position: Vector3::new(0.0, 0.0, h),
                velocity: Vector3::new(0.0, 0.0, sink_speed),
                rotor_speeds: [hover; 4],
                ..RigidBodyState::default()
            });
            samples.push(*physics.forces());
        }
        let first = samples[0];
        let last = samples[samples.len() - 1];
        assert_eq!(
            (first.body_water_fraction, last.body_water_fraction),
            (0.0, 1.0)
        );
        let largest_step = |value: &dyn Fn(&ForceBreakdown) -> f64| {
            samples
                .windows(2)
                .map(|p| (value(&p[1]) - value(&p[0])).abs())
                .fold(0.0, f64::max)
        };
        let drag_change = 0.5
            * (Medium::Water.density() - Medium::Air.density())
            * DRAG_AREA[2]
            * sink_speed
            * sink_speed;
        let thrust_change = (RotorConstants::for_medium(Medium::Water).k_t
            - RotorConstants::for_medium(Medium::Air).k_t)
            * hover
            * hover;
        type Quantity = Box<dyn Fn(&ForceBreakdown) -> f64>;
        let quantities: Vec<(&str, Quantity, f64, f64)> = vec![
            (
                "buoyancy",
                Box::new(|f| f.buoyancy.z),
                0.25 * weight(),
                BODY_HEIGHT,
            ),
            ("drag", Box::new(|f| f.drag.z), drag_change, BODY_HEIGHT),
            (
                "thrust 1",
                Box::new(|f| f.rotor_thrust[0]),
                thrust_change,
                ROTOR_TRANSITION_HEIGHT,
            ),
            (
                "thrust 3",
                Box::new(|f| f.rotor_thrust[2]),
                thrust_change,
                ROTOR_TRANSITION_HEIGHT,
            ),
        ];
        for (name, value, change, extent) in quantities {
            let total = (value(&last) - value(&first)).abs();
            assert!(
                (total - change).abs() < 1e-9 * change,
                "{name}: {total} vs {change}"
            );
            // A smoothstep over `extent` has a largest slope of 1.5 / extent, so no
            // 1 mm step can exceed 1.5 change (1 mm / extent); a jump would be `change`.
            let bound = 1.5 * change * step_size / extent;
            let step = largest_step(&*value);
            assert!(step <= bound * (1.0 + 1e-9), "{name}: {step} N > {bound} N");
            assert!(step < 0.01 * weight(), "{name}: {step} N per mm");
            assert!(
                step < change / 20.0,
                "{name}: {step} N of {change} N at once"
            );
        }
    }

    #[test]
    fn rotor_hubs_sit_above_the_centre_and_tilt_with_the_body() {
        let config = PhysicsConfig::with_surface(0.0);
        let level = physics_at(
            config,
            RigidBodyState {
                position: Vector3::new(0.0, 0.0, ROTOR_PLANE_HEIGHT),
                ..RigidBodyState::default()
            },
        );
        for f in level.forces().rotor_water_fraction {
            assert!((f - 0.5).abs() < 1e-12, "{f}");
        }
        let pitch = -0.1;
        let centre_depth = ROTOR_PLANE_HEIGHT;
        let nose_down = physics_at(
            config,
            RigidBodyState {
                position: Vector3::new(0.0, 0.0, centre_depth),
                attitude: UnitQuaternion::from_euler_angles(0.0, pitch, 0.0),
                ..RigidBodyState::default()
            },
        );
        let fractions = nose_down.forces().rotor_water_fraction;
        for (rotor, f) in ROTORS.iter().zip(fractions) {
            // Pitch theta about body y moves a body point [x, y, z] down by
            // -x sin(theta) + z cos(theta).
            let hub_depth =
                centre_depth - rotor.position[0] * pitch.sin() - ROTOR_PLANE_HEIGHT * pitch.cos();
            assert!((f - rotor_fraction(hub_depth)).abs() < 1e-12, "{f}");
            if rotor.position[0] > 0.0 {
                assert!(f > 0.9, "front rotor should be wet: {f}");
            } else {
                assert!(f < 0.1, "rear rotor should be dry: {f}");
            }
        }
    }

    #[test]
    fn body_drag_uses_the_body_axis_area_and_opposes_motion() {
        let speed = 2.0;
        let pitched_up = RigidBodyState {
            velocity: Vector3::new(speed, 0.0, 0.0),
            attitude: UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
            ..RigidBodyState::default()
        };
        let level = RigidBodyState {
            attitude: UnitQuaternion::identity(),
            ..pitched_up
        };
        // Level, forward motion meets f1; pitched up 90 degrees, the belly (f3) leads.
        for (state, area) in [(level, DRAG_AREA[0]), (pitched_up, DRAG_AREA[2])] {
            let drag = physics_at(PhysicsConfig::open_water(), state).forces().drag;
            let expected = -0.5 * Medium::Water.density() * area * speed * speed;
            assert!(
                (drag.x - expected).abs() < 1e-9 * expected.abs(),
                "{drag:?}"
            );
            assert!(drag.y.abs() < 1e-9 && drag.z.abs() < 1e-9, "{drag:?}");
        }
    }

    #[test]
    fn rotor_lag_reaches_63_percent_in_one_time_constant() {
        let target = 300.0;
        let mut physics = Physics::new(PhysicsConfig::open_air());
        let steps = (MOTOR_TIME_CONSTANT / DEFAULT_TIME_STEP).round() as usize;
        for _ in 0..steps {
            physics.step(&[target; 4]);
        }
        let expected = target * (1.0 - (-1.0f64).exp());
        for w in physics.state().rotor_speeds {
            assert!((w - expected).abs() < 1e-9, "{w} vs {expected}");
        }
    }

    #[test]
    fn rotor_speeds_respect_the_limit_of_each_medium() {
        let mut limits = Vec::new();
        for (config, medium) in [
            (PhysicsConfig::open_air(), Medium::Air),
            (PhysicsConfig::open_water(), Medium::Water),
        ] {
            let limit = max_rotor_speed(torque_constant(medium.density()));
            let mut physics = Physics::new(config);
            for _ in 0..1000 {
                physics.step(&[1e6, f64::INFINITY, -50.0, f64::NAN]);
                let [w0, w1, w2, w3] = physics.state().rotor_speeds;
                assert!(w0 <= limit * (1.0 + 1e-12), "{medium:?}: {w0} > {limit}");
                assert_eq!((w1, w2, w3), (0.0, 0.0, 0.0));
            }
            let w0 = physics.state().rotor_speeds[0];
            assert!(
                (w0 - limit).abs() < 1e-9 * limit,
                "{medium:?}: {w0} vs {limit}"
            );
            limits.push(limit);
        }
        assert!(limits[1] < limits[0] / 5.0, "{limits:?}");
    }

    fn disturbed(config: PhysicsConfig, disturbance: Disturbance) -> Physics {
        let mut physics = Physics::new(config);
        physics.set_disturbance(disturbance);
        physics
    }

    #[test]
    fn a_buoyancy_error_pushes_the_submerged_hull_up_and_vanishes_in_air() {
        let extra = Disturbance {
            buoyancy_error_n: 10.0,
            ..Disturbance::NONE
        };
        let nominal = Physics::new(PhysicsConfig::open_water());
        let water = disturbed(PhysicsConfig::open_water(), extra);
        let lift = nominal.forces().total - water.forces().total;
        assert!(
            (lift - Vector3::new(0.0, 0.0, 10.0)).norm() < 1e-9,
            "{lift}"
        );
        // Half the hull under water: half the error.
        let mut half = disturbed(PhysicsConfig::with_surface(0.0), extra);
        half.set_state(RigidBodyState::default());
        let f = half.forces();
        assert!((f.buoyancy_error.z + 10.0 * f.body_water_fraction).abs() < 1e-12);
        assert!((f.body_water_fraction - 0.5).abs() < 1e-9);
        let air = disturbed(PhysicsConfig::open_air(), extra);
        assert_eq!(air.forces().buoyancy_error, Vector3::zeros());
    }

    #[test]
    fn a_damaged_rotor_delivers_its_fraction_of_thrust_and_torque() {
        let mut physics = disturbed(
            PhysicsConfig::open_air(),
            Disturbance {
                rotor_effectiveness: [1.0, 0.7, 1.0, 1.0],
                ..Disturbance::NONE
            },
        );
        physics.set_state(RigidBodyState {
            rotor_speeds: [500.0; 4],
            ..RigidBodyState::default()
        });
        let f = physics.forces();
        let k_t = RotorConstants::for_medium(Medium::Air).k_t;
        assert!((f.rotor_thrust[0] - k_t * 500.0 * 500.0).abs() < 1e-9);
        assert!((f.rotor_thrust[1] - 0.7 * f.rotor_thrust[0]).abs() < 1e-9);
        assert!((f.rotor_torque[1] - 0.7 * f.rotor_torque[2]).abs() < 1e-12);
        // The weaker rotor leaves a roll/pitch moment and a net yaw moment.
        assert!(f.thrust_moment.xy().norm() > 0.1);
        assert!(f.reaction_moment.z.abs() > 1e-3);
    }

    #[test]
    fn a_water_current_carries_a_passive_body_along() {
        let current = 0.5;
        let mut physics = disturbed(
            PhysicsConfig::open_water(),
            Disturbance {
                water_velocity: Vector3::new(current, 0.0, 0.0),
                ..Disturbance::NONE
            },
        );
        // Rotors off: the hull sinks and is swept downstream, never faster than the water.
        let mut vx = Vec::new();
        for _ in 0..60_000 {
            physics.step(&[0.0; 4]);
            vx.push(physics.state().velocity.x);
        }
        assert!(
            vx.windows(2)
                .all(|w| w[1] >= w[0] - 1e-12 && w[1] <= current)
        );
        // m dv/dt = 1/2 rho A (u - v)^2 integrates to u - v = u / (1 + k u t), k = rho A / 2m.
        let k = 0.5 * WATER_DENSITY * DRAG_AREA[0] / MASS;
        let expected = current - current / (1.0 + k * current * 60.0);
        let last = vx.last().copied().unwrap_or_default();
        assert!((last - expected).abs() < 1e-3, "{last} vs {expected}");
        assert!(physics.state().position.x > 20.0);
    }

    #[test]
    fn wind_drags_a_body_at_rest_along_the_wind() {
        let physics = disturbed(
            PhysicsConfig::open_air(),
            Disturbance {
                air_velocity: Vector3::new(0.0, 4.0, 0.0),
                ..Disturbance::NONE
            },
        );
        let drag = physics.forces().drag;
        let expected = 0.5 * AIR_DENSITY * DRAG_AREA[1] * 16.0;
        assert!(
            (drag - Vector3::new(0.0, expected, 0.0)).norm() < 1e-12,
            "{drag}"
        );
        // The same wind does nothing under water.
        let water = disturbed(PhysicsConfig::open_water(), *physics.disturbance());
        assert_eq!(water.forces().drag, Vector3::zeros());
    }
}
