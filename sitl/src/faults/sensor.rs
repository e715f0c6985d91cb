//! The sensor faults of a run (`imu-noise`, `imu-bias`, `dropout`, `stale`, `non-finite`),
//! applied to each `SensorFrame` after the sensor model.

use super::{Fault, FaultPlan, ScheduledFault, Sensor, gaussian};
use firmware::hal::{BatterySample, ImuSample, OdometrySample, SensorFrame};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// Random-stream id of the sensor faults, mixed into the run's seed.
const SENSOR_STREAM: u64 = 0x5e45_0f17;

/// The last fresh sample of each sensor, for `stale`.
#[derive(Debug, Clone, Copy, Default)]
struct HeldSamples {
    imu: Option<ImuSample>,
    depth: Option<f32>,
    odometry: Option<OdometrySample>,
    battery: Option<BatterySample>,
}

/// The sensor faults of a run, applied to each `SensorFrame` after the sensor model.
#[derive(Debug, Clone)]
pub struct SensorFaults {
    faults: Vec<ScheduledFault>,
    rng: Pcg64Mcg,
    held: HeldSamples,
}

impl Default for SensorFaults {
    fn default() -> Self {
        FaultPlan::NONE.sensor_faults(0)
    }
}

/// Replaces a due sample by the held one (stale), `None` (dropout) or NaN (non-finite).
fn degrade<T: Copy>(
    sample: &mut Option<T>,
    held: &mut Option<T>,
    effect: SampleEffect,
    nan: impl Fn(T) -> T,
) {
    match effect {
        SampleEffect::Fresh => {
            if sample.is_some() {
                *held = *sample;
            }
        }
        SampleEffect::Stale => {
            if sample.is_some() {
                *sample = *held;
            }
        }
        SampleEffect::NonFinite => *sample = sample.map(nan),
        SampleEffect::Dropout => *sample = None,
    }
}

/// What happens to one sensor's sample this tick; later variants win.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum SampleEffect {
    Fresh,
    Stale,
    NonFinite,
    Dropout,
}

impl SensorFaults {
    /// The sensor faults `faults`, realised from `seed`.
    pub(super) fn new(faults: Vec<ScheduledFault>, seed: u64) -> Self {
        SensorFaults {
            faults,
            rng: Pcg64Mcg::seed_from_u64(seed ^ SENSOR_STREAM),
            held: HeldSamples::default(),
        }
    }

    /// Whether there is no sensor fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    fn effect(&self, sensor: Sensor, time_us: u64) -> SampleEffect {
        let mut effect = SampleEffect::Fresh;
        for f in self.faults.iter().filter(|f| f.active(time_us)) {
            let this = match f.fault {
                Fault::Stale { sensor: s } if s.covers(sensor) => SampleEffect::Stale,
                Fault::NonFinite { sensor: s } if s.covers(sensor) => SampleEffect::NonFinite,
                Fault::Dropout { sensor: s } if s.covers(sensor) => SampleEffect::Dropout,
                _ => SampleEffect::Fresh,
            };
            effect = effect.max(this);
        }
        effect
    }

    /// Applies the faults active at `frame.time_us` to the samples of `frame`.
    pub fn apply(&mut self, frame: &mut SensorFrame) {
        let t = frame.time_us;
        if let Some(imu) = &mut frame.imu {
            for f in self.faults.iter().filter(|f| f.active(t)) {
                match f.fault {
                    Fault::ImuNoise { scale } => {
                        let rate = crate::sensors::IMU_RATE_HZ.sqrt();
                        let gyro_std = scale * crate::sensors::GYRO_NOISE_DENSITY * rate;
                        let accel_std = scale * crate::sensors::ACCEL_NOISE_DENSITY * rate;
                        for g in &mut imu.gyro {
                            *g += gaussian(&mut self.rng, gyro_std) as f32;
                        }
                        for a in &mut imu.accel {
                            *a += gaussian(&mut self.rng, accel_std) as f32;
                        }
                    }
                    Fault::ImuBias { channel, value } => {
                        let values = if channel.gyro {
                            &mut imu.gyro
                        } else {
                            &mut imu.accel
                        };
                        if let Some(v) = values.get_mut(channel.axis) {
                            *v += value as f32;
                        }
                    }
                    _ => {}
                }
            }
        }
        let nan3 = [f32::NAN; 3];
        let effect = self.effect(Sensor::Imu, t);
        degrade(&mut frame.imu, &mut self.held.imu, effect, |_| ImuSample {
            gyro: nan3,
            accel: nan3,
        });
        let effect = self.effect(Sensor::Depth, t);
        degrade(&mut frame.depth, &mut self.held.depth, effect, |_| f32::NAN);
        let effect = self.effect(Sensor::Odometry, t);
        degrade(&mut frame.odometry, &mut self.held.odometry, effect, |_| {
            OdometrySample {
                position: nan3,
                velocity: nan3,
            }
        });
        let effect = self.effect(Sensor::Battery, t);
        degrade(&mut frame.battery, &mut self.held.battery, effect, |_| {
            BatterySample {
                voltage: f32::NAN,
                current: f32::NAN,
            }
        });
    }
}
