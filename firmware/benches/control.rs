//! One firmware control tick: estimator, position (every 4th tick), attitude and mixer.
//!
//! `cargo bench -p firmware --bench control`

use criterion::{Criterion, criterion_group, criterion_main};
use firmware::flight::{FlightConfig, FlightStack};
use firmware::hal::{ImuSample, OdometrySample, SensorFrame};
use firmware::params::FlightParams;
use std::hint::black_box;

fn hovering_stack() -> FlightStack {
    let mut stack =
        FlightStack::new(FlightConfig::default(), FlightParams::default()).expect("default rates");
    let frame = SensorFrame {
        time_us: 0,
        imu: Some(ImuSample {
            gyro: [0.0; 3],
            accel: [0.0, 0.0, -9.81],
        }),
        odometry: Some(OdometrySample::default()),
        ..SensorFrame::default()
    };
    stack.step(&frame);
    stack.arm().expect("estimator ready");
    stack.fly_to([1.0, 2.0, 3.0]).expect("trajectory");
    stack
}

fn control_tick(c: &mut Criterion) {
    let mut stack = hovering_stack();
    let mut time_us = 1000u64;
    c.bench_function(
        "firmware tick (estimator + loops due + mixer), mean over 4 ticks",
        |b| {
            b.iter(|| {
                for _ in 0..4 {
                    time_us += 1000;
                    let frame = SensorFrame {
                        time_us,
                        imu: Some(ImuSample {
                            gyro: [0.001, -0.002, 0.0],
                            accel: [0.1, -0.05, -9.8],
                        }),
                        ..SensorFrame::default()
                    };
                    black_box(stack.step(black_box(&frame)));
                }
            })
        },
    );
}

criterion_group!(benches, control_tick);
criterion_main!(benches);
