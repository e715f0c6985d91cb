//! Issue 2: the flight core in closed loop (firmware control chain + sitl physics).

use firmware::flight::FlightMode;
use firmware::params::FlightParams;
use nalgebra::Vector3;
use shared::Medium;
use shared::rotor::RotorConstants;
use sitl::crossing::fly_crossing;
use sitl::maneuver::{ManeuverSpec, fly, settling_bands};
use sitl::physics::{PhysicsConfig, RigidBodyState};
use sitl::sensors::SensorConfig;
use sitl::sim::{Pilot, SimConfig, Simulation};

/// Hovers for `seconds` after alignment; returns (largest deviation from the start, rotor
/// speeds at the end).
fn hover(medium: Medium, sensors: SensorConfig, seconds: f64) -> (f64, [f64; 4]) {
    let physics = match medium {
        Medium::Air => PhysicsConfig::open_air(),
        Medium::Water => PhysicsConfig::open_water(),
    };
    let config = SimConfig {
        physics,
        sensors,
        seed: 3,
        params: FlightParams::default(),
    };
    let start = Vector3::new(1.0, -2.0, 0.5);
    let initial = RigidBodyState {
        position: start,
        rotor_speeds: [RotorConstants::hover_speed(medium); 4],
        ..RigidBodyState::default()
    };
    let mut sim = Simulation::new(&config, initial).expect("simulation");
    for _ in 0..1000 {
        sim.step_clamped();
    }
    sim.arm().expect("arm");
    assert_eq!(sim.firmware.status().mode, FlightMode::Hold);
    let mut worst = 0.0f64;
    for _ in 0..(seconds * 1000.0) as usize {
        sim.step();
        worst = worst.max((sim.hardware.physics.state().position - start).norm());
    }
    (worst, sim.hardware.physics.state().rotor_speeds)
}

#[test]
fn hover_holds_position_with_the_medium_hover_speed() {
    for medium in Medium::ALL {
        let (worst, speeds) = hover(medium, SensorConfig::ideal(), 10.0);
        let k_t = RotorConstants::for_medium(medium).k_t;
        let expected = (medium.buoyancy_factor() * shared::vehicle::weight() / (4.0 * k_t)).sqrt();
        assert!(worst < 0.01, "{medium:?}: drifted {worst} m");
        for s in speeds {
            assert!(
                (s - expected).abs() / expected < 2e-3,
                "{medium:?}: rotor {s} rad/s vs sqrt(b m g / 4 K_T) = {expected}"
            );
        }
    }
}

#[test]
fn hover_with_default_sensor_noise_stays_within_odometry_noise() {
    for medium in Medium::ALL {
        let (worst, _) = hover(medium, SensorConfig::default(), 10.0);
        assert!(
            worst < 0.03,
            "{medium:?}: drifted {worst} m with noisy sensors"
        );
    }
}

/// The appendix maneuver (0,0,0) -> (1,2,3). Bounds (docs/model.md): the 2 % criterion is met
/// no later than 2 s after the trajectory ends; overshoot below 2 % on every axis; the
/// estimator stays within 2 degrees and 5 cm of the truth with the default sensor noise.
#[test]
fn appendix_maneuver_settles_in_air_and_water() {
    let target = [1.0, 2.0, 3.0];
    for medium in Medium::ALL {
        let mut spec = ManeuverSpec::new(medium, [0.0; 3], target);
        spec.trace_every = 10;
        let r = fly(&spec).expect("maneuver");
        assert!(!r.non_finite, "{medium:?}: non-finite state");
        assert!(r.settled, "{medium:?}: not settled: {r:?}");
        assert!(
            r.settling_time_s <= r.trajectory_duration_s + 2.0,
            "{medium:?}: settling {} s",
            r.settling_time_s
        );
        assert!(
            r.overshoot_pct < 2.0,
            "{medium:?}: overshoot {} %",
            r.overshoot_pct
        );
        let bands = settling_bands(target);
        for axis in 0..3 {
            assert!((r.final_position[axis] - target[axis]).abs() <= bands[axis]);
        }
        assert!(
            r.max_attitude_error_deg < 2.0,
            "{medium:?}: estimator attitude error {}",
            r.max_attitude_error_deg
        );
        assert!(
            r.max_position_error_m < 0.05,
            "{medium:?}: estimator position error {}",
            r.max_position_error_m
        );
        assert!(r.energy_j > 0.0 && r.energy_j.is_finite());
        assert!(r.trace.iter().all(|s| {
            s.position
                .iter()
                .chain(&s.rotor_rpm)
                .chain(&s.euler_deg)
                .all(|v| v.is_finite())
        }));
        // The metered energy is the integral of the logged power (trapezoid over the 10 ms trace).
        let moving: Vec<_> = r
            .trace
            .iter()
            .filter(|s| s.time >= 0.0 && s.time <= r.settling_time_s)
            .collect();
        let integral: f64 = moving
            .windows(2)
            .map(|w| 0.5 * (w[0].power + w[1].power) * (w[1].time - w[0].time))
            .sum();
        assert!(
            (integral - r.energy_j).abs() / r.energy_j < 0.03,
            "{medium:?}: {integral} vs {}",
            r.energy_j
        );
    }
}

#[test]
fn water_moves_cost_less_energy_than_air_moves() {
    let air = fly(&ManeuverSpec::new(Medium::Air, [0.0; 3], [2.0, 0.0, 0.0])).expect("air");
    let water = fly(&ManeuverSpec::new(Medium::Water, [0.0; 3], [2.0, 0.0, 0.0])).expect("water");
    assert!(air.settled && water.settled);
    assert!(
        water.energy_j < air.energy_j,
        "water {} J, air {} J",
        water.energy_j,
        air.energy_j
    );
}

#[test]
fn surface_crossing_is_continuous_and_controlled() {
    let r = fly_crossing(SensorConfig::default(), 5, FlightParams::default()).expect("crossing");
    assert!(!r.non_finite);
    for leg in &r.legs {
        assert!(leg.reached, "{leg:?}");
        // Buoyancy changes by (1 - b) m g = 9.5 N over the 15 cm hull: at <= 0.6 m/s that is
        // at most 0.06 N per 1 ms step (smoothstep slope 1.5); drag is small at these speeds.
        assert!(leg.max_buoyancy_step_n < 0.12, "{leg:?}");
        assert!(leg.max_drag_step_n < 1.0, "{leg:?}");
        assert!(leg.max_tilt_deg < 10.0, "{leg:?}");
        assert!(leg.max_height_error_m < 0.3, "{leg:?}");
        assert!(leg.max_horizontal_error_m < 0.1, "{leg:?}");
    }
}

#[test]
fn a_leg_started_from_a_stop_starts_at_rest_and_stays_on_its_line() {
    // Paper Section III-D's receding horizon: the autopilot hands over the next nodes when the
    // setpoint reaches n1. After a stop (n1 = n2) the trajectory's zero-length last segment is
    // still decelerating there; the next leg must start from rest at the node, or a long leg
    // (a slow surface crossing) turns that transient into metres of excursion.
    let physics = PhysicsConfig::open_air();
    let config = SimConfig {
        physics,
        sensors: SensorConfig::default(),
        seed: 5,
        params: FlightParams::default(),
    };
    let initial = RigidBodyState {
        position: Vector3::new(0.0, 0.0, -1.0),
        rotor_speeds: [RotorConstants::hover_speed(Medium::Air); 4],
        ..RigidBodyState::default()
    };
    let mut sim = Simulation::new(&config, initial).expect("simulation");
    for _ in 0..1000 {
        sim.step_clamped();
    }
    sim.arm().expect("arm");
    let stop = [3.0f32, -2.0, -1.0];
    let node_time = sim.firmware.follow(stop, stop).expect("stop leg");
    let handover = sim.time() + node_time;
    while sim.time() < handover {
        sim.step();
    }
    let far = [3.0f32, -2.0, -9.0];
    sim.firmware.follow(far, far).expect("climb");
    let trajectory = *sim.firmware.trajectory().expect("climbing");
    let start = trajectory.sample(0.0);
    assert_eq!(start.velocity, [0.0; 3]);
    assert_eq!(start.acceleration, [0.0; 3]);
    let off_line = (0..=200)
        .map(|i| trajectory.sample(trajectory.duration() * f64::from(i) / 200.0))
        .map(|s| (s.position[0] - 3.0).hypot(s.position[1] + 2.0))
        .fold(0.0, f64::max);
    assert!(off_line < 1e-6, "{off_line} m off the vertical line");
}
