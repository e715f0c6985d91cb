//! One closed-loop tick: sensors, the whole firmware tick, physics and energy meter.
//! The real-time factor is 1 ms divided by the time per tick.
//!
//! `cargo bench -p sitl --bench closed_loop`

use criterion::{Criterion, criterion_group, criterion_main};
use firmware::flight::FlightConfig;
use firmware::params::FlightParams;
use shared::Medium;
use shared::rotor::RotorConstants;
use sitl::physics::{PhysicsConfig, RigidBodyState};
use sitl::sensors::SensorConfig;
use sitl::sim::{SimConfig, Simulation};

fn flying(medium: Medium) -> Simulation {
    let physics = match medium {
        Medium::Air => PhysicsConfig::open_air(),
        Medium::Water => PhysicsConfig::open_water(),
    };
    let flight = FlightConfig {
        water_level: physics.water_surface as f32,
        ..FlightConfig::default()
    };
    let config = SimConfig {
        physics,
        sensors: SensorConfig::default(),
        seed: 1,
        flight,
        params: FlightParams::default(),
    };
    let initial = RigidBodyState {
        rotor_speeds: [RotorConstants::hover_speed(medium); 4],
        ..RigidBodyState::default()
    };
    let mut sim = Simulation::new(&config, initial).expect("simulation");
    for _ in 0..1000 {
        sim.step_clamped();
    }
    sim.firmware.arm().expect("arm");
    sim.firmware.fly_to([1.0, 2.0, 3.0]).expect("trajectory");
    sim
}

fn closed_loop(c: &mut Criterion) {
    for medium in Medium::ALL {
        let mut sim = flying(medium);
        c.bench_function(
            &format!("closed-loop tick, {} (1 ms simulated)", medium.name()),
            |b| b.iter(|| sim.step()),
        );
    }
}

criterion_group!(benches, closed_loop);
criterion_main!(benches);
