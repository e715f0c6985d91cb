//! Cost of one physics step and one sensor frame (the closed loop must run >= 1000x real
//! time at 1 kHz, so a step must stay well under 1 us).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use sitl::physics::{Physics, PhysicsConfig, RigidBodyState};
use sitl::sensors::{SensorConfig, Sensors};
use std::hint::black_box;

/// A vehicle straddling the surface, so every transition-zone branch is exercised.
fn physics_at_the_surface() -> Physics {
    let mut physics = Physics::new(PhysicsConfig::with_surface(0.0));
    physics.set_state(RigidBodyState {
        position: Vector3::new(0.0, 0.0, 0.01),
        velocity: Vector3::new(0.5, 0.1, -0.2),
        attitude: UnitQuaternion::from_euler_angles(0.1, -0.05, 0.3),
        body_rates: Vector3::new(0.2, -0.1, 0.05),
        rotor_speeds: [200.0; 4],
    });
    physics
}

fn physics_step(c: &mut Criterion) {
    let mut physics = physics_at_the_surface();
    let start = *physics.state();
    let commands = [210.0, 190.0, 205.0, 195.0];
    let mut steps = 0u32;
    c.bench_function("physics step (at the surface)", |b| {
        b.iter(|| {
            // Keep the vehicle near the surface however long criterion runs.
            steps += 1;
            if steps.is_multiple_of(1000) {
                physics.set_state(start);
            }
            physics.step(black_box(&commands));
        })
    });
}

fn physics_step_open_air(c: &mut Criterion) {
    let mut physics = Physics::new(PhysicsConfig::open_air());
    let start = *physics.state();
    let commands = [430.0, 420.0, 425.0, 426.0];
    let mut steps = 0u32;
    c.bench_function("physics step (open air)", |b| {
        b.iter(|| {
            steps += 1;
            if steps.is_multiple_of(1000) {
                physics.set_state(start);
            }
            physics.step(black_box(&commands));
        })
    });
}

fn sensor_frame(c: &mut Criterion) {
    let physics = physics_at_the_surface();
    let mut sensors = Sensors::new(SensorConfig::default(), 1);
    let mut time_us = 0u64;
    c.bench_function("sensor frame (1 kHz tick)", |b| {
        b.iter(|| {
            time_us += 1000;
            black_box(sensors.sample(black_box(&physics), time_us))
        })
    });
}

criterion_group!(benches, physics_step, physics_step_open_air, sensor_frame);
criterion_main!(benches);
