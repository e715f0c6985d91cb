//! Simulated sensors: IMU, pressure depth, odometry and battery power monitor.
//!
//! Each sensor samples the true state of [`Physics`] at its own rate and adds white Gaussian
//! noise (and, for the IMU, a constant bias drawn once per run). The random stream is a
//! seeded PCG, so a run is reproducible from its seed. Non-finite truth is passed through
//! unchanged: hiding it is the firmware's job, and fault injection builds on it: the faults
//! of `crate::faults::SensorFaults` act on each frame after the sensor model.

use crate::energy::total_power;
use crate::physics::Physics;
use firmware::hal::{BatterySample, ImuSample, OdometrySample, SensorFrame};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use shared::frames::{GRAVITY, GRAVITY_VECTOR};
use shared::motor::BATTERY_VOLTAGE;

/// IMU output rate, Hz (the attitude loop rate).
pub const IMU_RATE_HZ: f64 = 1000.0;
/// Gyro rate noise density, rad/s/sqrt(Hz): ICM-42688-P datasheet, 2.8 mdps/sqrt(Hz).
pub const GYRO_NOISE_DENSITY: f64 = 2.8e-3 * std::f64::consts::PI / 180.0;
/// Accelerometer noise density, m/s^2/sqrt(Hz): ICM-42688-P datasheet, 70 ug/sqrt(Hz).
pub const ACCEL_NOISE_DENSITY: f64 = 70.0e-6 * GRAVITY;
/// Gyro full-scale range, rad/s: ICM-42688-P datasheet, largest FS_SEL, +-2000 dps.
pub const GYRO_FULL_SCALE: f64 = 2000.0 * std::f64::consts::PI / 180.0;
/// Accelerometer full-scale range, m/s^2: ICM-42688-P datasheet, largest FS_SEL, +-16 g.
pub const ACCEL_FULL_SCALE: f64 = 16.0 * GRAVITY;
/// Standard deviation of the gyro bias of one run, rad/s, per axis.
///
/// Chosen: 0.1 deg/s, the residue after the at-rest gyro calibration of start-up (the
/// ICM-42688-P's uncalibrated zero-rate offset is +-0.5 deg/s).
pub const GYRO_BIAS_STD: f64 = 0.1 * std::f64::consts::PI / 180.0;
/// Standard deviation of the accelerometer bias of one run, m/s^2, per axis.
///
/// Chosen: 5 mg, the residue after a six-position calibration (the ICM-42688-P's
/// uncalibrated zero-g offset is +-20 mg).
pub const ACCEL_BIAS_STD: f64 = 5.0e-3 * GRAVITY;

/// Depth sensor rate, Hz (MS5837-30BA at OSR 4096: two 8.2 ms conversions per sample).
pub const DEPTH_RATE_HZ: f64 = 50.0;
/// Depth noise, m: MS5837-30BA, about 0.3 mbar RMS at OSR 4096, i.e. 3 mm of water.
pub const DEPTH_NOISE_STD: f64 = 0.003;

/// Odometry rate, Hz (visual-inertial odometry or DVL class).
pub const ODOMETRY_RATE_HZ: f64 = 50.0;
/// Odometry position noise, m (chosen: 1 cm, visual-inertial odometry over a short run).
pub const POSITION_NOISE_STD: f64 = 0.01;
/// Odometry velocity noise, m/s (chosen: 2 cm/s, a DVL or VIO velocity estimate).
pub const VELOCITY_NOISE_STD: f64 = 0.02;

/// Battery monitor rate, Hz.
pub const BATTERY_RATE_HZ: f64 = 50.0;
/// Battery voltage noise, V (chosen: 10 mV, an INA226-class shunt monitor).
pub const VOLTAGE_NOISE_STD: f64 = 0.01;
/// Battery current noise, A (chosen: 50 mA, an INA226-class shunt monitor).
pub const CURRENT_NOISE_STD: f64 = 0.05;

/// Rates and noise of the sensors. A rate of 0 (or any non-positive or non-finite rate)
/// turns that sensor off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// IMU rate, Hz.
    pub imu_rate_hz: f64,
    /// Gyro white-noise density, rad/s/sqrt(Hz); per-sample noise is this times
    /// `sqrt(imu_rate_hz)`.
    pub gyro_noise_density: f64,
    /// Gyro bias standard deviation, rad/s.
    pub gyro_bias_std: f64,
    /// Accelerometer white-noise density, m/s^2/sqrt(Hz).
    pub accel_noise_density: f64,
    /// Accelerometer bias standard deviation, m/s^2.
    pub accel_bias_std: f64,
    /// Depth sensor rate, Hz.
    pub depth_rate_hz: f64,
    /// Depth noise per sample, m.
    pub depth_noise_std: f64,
    /// Odometry rate, Hz.
    pub odometry_rate_hz: f64,
    /// Odometry position noise per sample and axis, m.
    pub position_noise_std: f64,
    /// Odometry velocity noise per sample and axis, m/s.
    pub velocity_noise_std: f64,
    /// Battery monitor rate, Hz.
    pub battery_rate_hz: f64,
    /// Bus voltage noise per sample, V.
    pub voltage_noise_std: f64,
    /// Total current noise per sample, A.
    pub current_noise_std: f64,
}

impl Default for SensorConfig {
    /// Realistic noise at the documented rates.
    fn default() -> Self {
        SensorConfig {
            imu_rate_hz: IMU_RATE_HZ,
            gyro_noise_density: GYRO_NOISE_DENSITY,
            gyro_bias_std: GYRO_BIAS_STD,
            accel_noise_density: ACCEL_NOISE_DENSITY,
            accel_bias_std: ACCEL_BIAS_STD,
            depth_rate_hz: DEPTH_RATE_HZ,
            depth_noise_std: DEPTH_NOISE_STD,
            odometry_rate_hz: ODOMETRY_RATE_HZ,
            position_noise_std: POSITION_NOISE_STD,
            velocity_noise_std: VELOCITY_NOISE_STD,
            battery_rate_hz: BATTERY_RATE_HZ,
            voltage_noise_std: VOLTAGE_NOISE_STD,
            current_noise_std: CURRENT_NOISE_STD,
        }
    }
}

impl SensorConfig {
    /// The default rates with no noise and no bias (`--ideal-sensors`).
    pub fn ideal() -> Self {
        SensorConfig {
            gyro_noise_density: 0.0,
            gyro_bias_std: 0.0,
            accel_noise_density: 0.0,
            accel_bias_std: 0.0,
            depth_noise_std: 0.0,
            position_noise_std: 0.0,
            velocity_noise_std: 0.0,
            voltage_noise_std: 0.0,
            current_noise_std: 0.0,
            ..Self::default()
        }
    }

    /// Gyro noise standard deviation of one sample, rad/s.
    pub fn gyro_noise_std(&self) -> f64 {
        self.gyro_noise_density * self.imu_rate_hz.max(0.0).sqrt()
    }

    /// Accelerometer noise standard deviation of one sample, m/s^2.
    pub fn accel_noise_std(&self) -> f64 {
        self.accel_noise_density * self.imu_rate_hz.max(0.0).sqrt()
    }
}

/// When a sensor is next due.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Schedule {
    /// Sample period, us; `None` for a sensor that is off.
    period_us: Option<u64>,
    next_due_us: u64,
}

impl Schedule {
    fn new(rate_hz: f64) -> Self {
        let period_us = (rate_hz.is_finite() && rate_hz > 0.0)
            .then(|| ((1.0e6 / rate_hz).round() as u64).max(1));
        Schedule {
            period_us,
            next_due_us: 0,
        }
    }

    /// True when a sample is due at `time_us`; then schedules the next one a period later
    /// (or a period after `time_us` if the caller skipped more than a period).
    fn is_due(&mut self, time_us: u64) -> bool {
        let Some(period) = self.period_us else {
            return false;
        };
        if time_us < self.next_due_us {
            return false;
        }
        self.next_due_us += period;
        if self.next_due_us <= time_us {
            self.next_due_us = time_us + period;
        }
        true
    }
}

/// The vehicle's sensors for one run.
#[derive(Debug, Clone)]
pub struct Sensors {
    config: SensorConfig,
    rng: Pcg64Mcg,
    gyro_bias: Vector3<f64>,
    accel_bias: Vector3<f64>,
    imu: Schedule,
    depth: Schedule,
    odometry: Schedule,
    battery: Schedule,
}

impl Sensors {
    /// Sensors with the given settings; `seed` fixes the biases and every noise sample.
    pub fn new(config: SensorConfig, seed: u64) -> Self {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let gyro_bias = gaussian_vector(&mut rng, config.gyro_bias_std);
        let accel_bias = gaussian_vector(&mut rng, config.accel_bias_std);
        Sensors {
            config,
            rng,
            gyro_bias,
            accel_bias,
            imu: Schedule::new(config.imu_rate_hz),
            depth: Schedule::new(config.depth_rate_hz),
            odometry: Schedule::new(config.odometry_rate_hz),
            battery: Schedule::new(config.battery_rate_hz),
        }
    }

    /// The settings.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// This run's gyro bias, rad/s, body frame (truth, for logs and tests).
    pub fn gyro_bias(&self) -> [f64; 3] {
        self.gyro_bias.into()
    }

    /// This run's accelerometer bias, m/s^2, body frame (truth, for logs and tests).
    pub fn accel_bias(&self) -> [f64; 3] {
        self.accel_bias.into()
    }

    /// The samples of the sensors due at `time_us` (microseconds since boot), measuring the
    /// current state of `physics`. Sensors not due are `None`; the range scan is not
    /// produced here.
    pub fn sample(&mut self, physics: &Physics, time_us: u64) -> SensorFrame {
        let mut frame = SensorFrame {
            time_us,
            ..SensorFrame::default()
        };
        let state = physics.state();
        if self.imu.is_due(time_us) {
            // Specific force f^B = R^T (a^I - g^I).
            let specific_force = state.attitude.inverse_transform_vector(
                &(physics.forces().acceleration - Vector3::from(GRAVITY_VECTOR)),
            );
            let gyro_noise = self.config.gyro_noise_std();
            let accel_noise = self.config.accel_noise_std();
            let gyro = state.body_rates + self.gyro_bias + self.noise_vector(gyro_noise);
            let accel = specific_force + self.accel_bias + self.noise_vector(accel_noise);
            frame.imu = Some(ImuSample {
                gyro: to_f32(&gyro),
                accel: to_f32(&accel),
            });
        }
        if self.depth.is_due(time_us) {
            let depth = state.position.z - physics.config().water_surface;
            let reading = non_negative(depth) + self.noise(self.config.depth_noise_std);
            // A gauge depth never reads below the surface.
            frame.depth = Some(non_negative(reading) as f32);
        }
        if self.odometry.is_due(time_us) {
            let position = state.position + self.noise_vector(self.config.position_noise_std);
            let velocity = state.velocity + self.noise_vector(self.config.velocity_noise_std);
            frame.odometry = Some(OdometrySample {
                position: to_f32(&position),
                velocity: to_f32(&velocity),
            });
        }
        if self.battery.is_due(time_us) {
            // An ideal ESC passes the motors' electrical power on at the bus voltage.
            let current = total_power(physics) / BATTERY_VOLTAGE;
            frame.battery = Some(BatterySample {
                voltage: (BATTERY_VOLTAGE + self.noise(self.config.voltage_noise_std)) as f32,
                current: (current + self.noise(self.config.current_noise_std)) as f32,
            });
        }
        frame
    }

    fn noise(&mut self, std: f64) -> f64 {
        gaussian(&mut self.rng, std)
    }

    fn noise_vector(&mut self, std: f64) -> Vector3<f64> {
        gaussian_vector(&mut self.rng, std)
    }
}

/// `x` clamped below at 0; NaN passes through.
fn non_negative(x: f64) -> f64 {
    if x < 0.0 { 0.0 } else { x }
}

fn gaussian(rng: &mut Pcg64Mcg, std: f64) -> f64 {
    let unit: f64 = StandardNormal.sample(rng);
    unit * std
}

fn gaussian_vector(rng: &mut Pcg64Mcg, std: f64) -> Vector3<f64> {
    let x = gaussian(rng, std);
    let y = gaussian(rng, std);
    let z = gaussian(rng, std);
    Vector3::new(x, y, z)
}

fn to_f32(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::{PhysicsConfig, RigidBodyState};
    use nalgebra::UnitQuaternion;
    use shared::medium::Medium;
    use shared::motor::rotor_power;
    use shared::rotor::RotorConstants;
    use shared::vehicle::MASS;

    const SURFACE: f64 = 0.0;

    /// A vehicle 5 m under water, tilted, turning, moving and with its rotors spinning.
    fn busy_underwater() -> Physics {
        let mut physics = Physics::new(PhysicsConfig::with_surface(SURFACE));
        physics.set_state(RigidBodyState {
            position: Vector3::new(1.0, -2.0, SURFACE + 5.0),
            velocity: Vector3::new(0.3, -0.2, 0.1),
            attitude: UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7),
            body_rates: Vector3::new(0.5, -0.3, 0.2),
            rotor_speeds: [12.0, 14.0, 13.0, 11.0],
        });
        physics
    }

    fn mean_and_std(samples: &[f64]) -> (f64, f64) {
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    /// Checks that `samples` scatter around `centre` with standard deviation `std`.
    fn assert_gaussian_around(name: &str, samples: &[f64], centre: f64, std: f64) {
        let (mean, measured_std) = mean_and_std(samples);
        let n = samples.len() as f64;
        // Five standard errors of the mean; the std estimate's error is std / sqrt(2 n).
        assert!(
            (mean - centre).abs() < 5.0 * std / n.sqrt() + 1e-6 * centre.abs(),
            "{name}: mean {mean} vs {centre}"
        );
        assert!(
            (measured_std - std).abs() < 0.03 * std,
            "{name}: std {measured_std} vs {std}"
        );
    }

    #[test]
    fn noise_and_bias_statistics_match_the_configuration() {
        let physics = busy_underwater();
        let config = SensorConfig::default();
        let mut sensors = Sensors::new(config, 7);
        let state = *physics.state();
        let specific_force = state.attitude.inverse_transform_vector(
            &(physics.forces().acceleration - Vector3::from(GRAVITY_VECTOR)),
        );
        let n = 20_000;
        let mut gyro = vec![Vec::new(); 3];
        let mut accel = vec![Vec::new(); 3];
        let mut depth = Vec::new();
        let mut position = vec![Vec::new(); 3];
        let mut velocity = vec![Vec::new(); 3];
        let (mut voltage, mut current) = (Vec::new(), Vec::new());
        // Every 20 ms all four sensors are due.
        for k in 0..n {
            let frame = sensors.sample(&physics, k * 20_000);
            let all_due = frame.imu.is_some()
                && frame.depth.is_some()
                && frame.odometry.is_some()
                && frame.battery.is_some();
            assert!(all_due, "a sensor missed its slot at {}", frame.time_us);
            let imu = frame.imu.unwrap_or_default();
            let d = frame.depth.unwrap_or_default();
            let odometry = frame.odometry.unwrap_or_default();
            let battery = frame.battery.unwrap_or_default();
            for axis in 0..3 {
                gyro[axis].push(f64::from(imu.gyro[axis]));
                accel[axis].push(f64::from(imu.accel[axis]));
                position[axis].push(f64::from(odometry.position[axis]));
                velocity[axis].push(f64::from(odometry.velocity[axis]));
            }
            depth.push(f64::from(d));
            voltage.push(f64::from(battery.voltage));
            current.push(f64::from(battery.current));
        }
        let (gyro_bias, accel_bias) = (sensors.gyro_bias(), sensors.accel_bias());
        for axis in 0..3 {
            let g = state.body_rates[axis] + gyro_bias[axis];
            assert_gaussian_around("gyro", &gyro[axis], g, config.gyro_noise_std());
            let a = specific_force[axis] + accel_bias[axis];
            assert_gaussian_around("accel", &accel[axis], a, config.accel_noise_std());
            let p = state.position[axis];
            assert_gaussian_around("position", &position[axis], p, POSITION_NOISE_STD);
            let v = state.velocity[axis];
            assert_gaussian_around("velocity", &velocity[axis], v, VELOCITY_NOISE_STD);
        }
        assert_gaussian_around("depth", &depth, 5.0, DEPTH_NOISE_STD);
        assert_gaussian_around("voltage", &voltage, BATTERY_VOLTAGE, VOLTAGE_NOISE_STD);
        let k_q = RotorConstants::for_medium(Medium::Water).k_q;
        let power: f64 = state
            .rotor_speeds
            .iter()
            .map(|&w| rotor_power(k_q, w))
            .sum();
        assert_gaussian_around(
            "current",
            &current,
            power / BATTERY_VOLTAGE,
            CURRENT_NOISE_STD,
        );
        // ICM-42688-P at 1 kHz: 1.5 mrad/s and 0.022 m/s^2 per sample.
        assert!((config.gyro_noise_std() - 1.545e-3).abs() < 1e-5);
        assert!((config.accel_noise_std() - 0.0217).abs() < 1e-4);
    }

    #[test]
    fn biases_vary_between_runs_with_the_configured_spread() {
        let config = SensorConfig::default();
        let (mut gyro, mut accel) = (Vec::new(), Vec::new());
        for seed in 0..1000 {
            let sensors = Sensors::new(config, seed);
            gyro.extend(sensors.gyro_bias());
            accel.extend(sensors.accel_bias());
        }
        for (name, biases, std) in [
            ("gyro", gyro, GYRO_BIAS_STD),
            ("accel", accel, ACCEL_BIAS_STD),
        ] {
            let (mean, measured) = mean_and_std(&biases);
            assert!(
                mean.abs() < 5.0 * std / (biases.len() as f64).sqrt(),
                "{name}: {mean}"
            );
            assert!(
                (measured - std).abs() < 0.1 * std,
                "{name}: {measured} vs {std}"
            );
        }
    }

    #[test]
    fn ideal_sensors_report_the_truth_exactly() {
        let physics = busy_underwater();
        let mut sensors = Sensors::new(SensorConfig::ideal(), 3);
        let frame = sensors.sample(&physics, 0);
        let s = physics.state();
        assert_eq!(frame.imu.map(|i| i.gyro), Some(to_f32(&s.body_rates)));
        let odometry = frame.odometry.map(|o| (o.position, o.velocity));
        assert_eq!(odometry, Some((to_f32(&s.position), to_f32(&s.velocity))));
        assert_eq!(frame.depth, Some((s.position.z - SURFACE) as f32));
        let current = (total_power(&physics) / BATTERY_VOLTAGE) as f32;
        let battery = frame.battery.map(|b| (b.voltage, b.current));
        assert_eq!(battery, Some((BATTERY_VOLTAGE as f32, current)));
    }

    #[test]
    fn accelerometer_measures_thrust_over_mass_along_body_minus_z_at_any_tilt() {
        let omega = 400.0;
        for attitude in [
            UnitQuaternion::identity(),
            UnitQuaternion::from_euler_angles(0.4, -0.3, 1.2),
        ] {
            let mut physics = Physics::new(PhysicsConfig::open_air());
            physics.set_state(RigidBodyState {
                attitude,
                rotor_speeds: [omega; 4],
                ..RigidBodyState::default()
            });
            let mut sensors = Sensors::new(SensorConfig::ideal(), 0);
            let imu = sensors.sample(&physics, 0).imu;
            assert!(imu.is_some());
            // At rest in air only thrust acts besides gravity.
            let thrust = 4.0 * RotorConstants::for_medium(Medium::Air).k_t * omega * omega;
            let [x, y, z] = imu.unwrap_or_default().accel;
            assert!(x.abs() < 1e-5 && y.abs() < 1e-5, "{x} {y}");
            assert!((f64::from(z) + thrust / MASS).abs() < 1e-5, "{z}");
        }
        // Rotors off, at rest: free fall starts, the accelerometer reads zero.
        let physics = Physics::new(PhysicsConfig::open_air());
        let frame = Sensors::new(SensorConfig::ideal(), 0).sample(&physics, 0);
        assert_eq!(frame.imu.map(|s| s.accel), Some([0.0; 3]));
    }

    #[test]
    fn depth_reads_zero_in_air_and_non_finite_truth_passes_through() {
        let mut physics = Physics::new(PhysicsConfig::with_surface(SURFACE));
        physics.set_state(RigidBodyState {
            position: Vector3::new(0.0, 0.0, SURFACE - 2.0),
            ..RigidBodyState::default()
        });
        let mut sensors = Sensors::new(SensorConfig::default(), 1);
        for k in 0..200 {
            let frame = sensors.sample(&physics, k * 20_000);
            assert!(
                frame.depth.is_some_and(|d| (0.0..0.02).contains(&d)),
                "{:?}",
                frame.depth
            );
        }
        physics.set_state(RigidBodyState {
            position: Vector3::new(f64::NAN, 0.0, f64::NAN),
            ..RigidBodyState::default()
        });
        let frame = Sensors::new(SensorConfig::ideal(), 1).sample(&physics, 0);
        assert!(frame.depth.is_some_and(f32::is_nan));
        assert!(frame.odometry.is_some_and(|o| o.position[0].is_nan()));
    }

    #[test]
    fn each_sensor_fires_at_its_own_rate() {
        let physics = Physics::new(PhysicsConfig::open_air());
        let config = SensorConfig {
            battery_rate_hz: 10.0,
            depth_rate_hz: 0.0,
            ..SensorConfig::default()
        };
        let mut sensors = Sensors::new(config, 0);
        let mut counts = [0; 4];
        let mut odometry_times = Vec::new();
        for tick in 0..1000u64 {
            let frame = sensors.sample(&physics, tick * 1000);
            assert_eq!(frame.time_us, tick * 1000);
            assert!(frame.range.is_none());
            counts[0] += usize::from(frame.imu.is_some());
            counts[1] += usize::from(frame.depth.is_some());
            counts[2] += usize::from(frame.odometry.is_some());
            counts[3] += usize::from(frame.battery.is_some());
            if frame.odometry.is_some() {
                odometry_times.push(frame.time_us);
            }
        }
        assert_eq!(counts, [1000, 0, 50, 10]);
        assert!(odometry_times.windows(2).all(|w| w[1] - w[0] == 20_000));
        // A tick that comes late still samples once, then the schedule resumes from it.
        let mut late = Sensors::new(SensorConfig::default(), 0);
        assert!(late.sample(&physics, 0).odometry.is_some());
        assert!(late.sample(&physics, 95_000).odometry.is_some());
        assert!(late.sample(&physics, 100_000).odometry.is_none());
        assert!(late.sample(&physics, 115_000).odometry.is_some());
    }

    #[test]
    fn a_seed_reproduces_a_run_and_another_seed_does_not() {
        let physics = busy_underwater();
        let run = |seed| {
            let mut sensors = Sensors::new(SensorConfig::default(), seed);
            (0..100)
                .map(|k| sensors.sample(&physics, k * 1000))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(42), run(42));
        assert_ne!(run(42), run(43));
    }
}
