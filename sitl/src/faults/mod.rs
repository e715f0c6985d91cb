//! Fault injection: what goes wrong in a run, parsed from `KIND[:PARAMS][@START[+DURATION]]`
//! and realised deterministically from the run's seed (issue 6, docs/reliability.md).
//!
//! A [`FaultPlan`] is a list of [`ScheduledFault`]s. Each acts where it physically acts:
//! the sensor faults in [`SensorFaults`] (applied by `crate::sensors::Sensors`), the vehicle
//! and environment faults in [`PhysicalFaults`] (a [`Disturbance`] of `crate::physics`), the
//! range-ray faults in [`RangeFaults`] (the cave mission's range sensors) and the link
//! faults in [`LinkFaults`] (applied by `crate::link::FaultyTransport`). Every random draw
//! comes from a PCG seeded with the run's seed and a stream of its own per layer, so the same
//! seed gives the same faults.
//!
//! Times are simulated seconds since boot (the `SensorFrame` clock); a fault without a window
//! acts for the whole run.
//!
//! This module holds the faults, their bounds and the plan; the text grammar is `spec`
//! ([`FAULT_HELP`]), and each layer's faults are realised in a module of their own: `sensor`,
//! `physical`, `range` and `link`.
//!
//! [`Disturbance`]: crate::physics::Disturbance

mod link;
mod physical;
mod range;
mod sensor;
mod spec;
#[cfg(test)]
mod tests;

pub use link::{LinkFaults, PacketFate, PacketKey};
pub use physical::{GUST_CORRELATION_TIME_S, PhysicalFaults};
pub use range::RangeFaults;
pub use sensor::SensorFaults;
pub use spec::FAULT_HELP;

use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

/// Most faults one plan holds (the plan is a fixed array so that run options stay `Copy`).
pub const MAX_FAULTS: usize = 16;
/// Longest one-way link latency a plan accepts, ms.
pub const MAX_LATENCY_MS: f64 = 10_000.0;
/// Largest `imu-noise` scale: 1000 x the datasheet density is a gyro noise of about 1.5 rad/s
/// per 1 kHz sample, already far beyond a working IMU (and still below its full scale).
pub const MAX_IMU_NOISE_SCALE: f64 = 1000.0;
/// Largest |`buoyancy`| error, N: the vehicle's weight (`shared::vehicle::MASS` x g, 37.9 N).
/// The modelled buoyancy is 0.75 of the weight (`shared::medium::WATER_BUOYANCY_FACTOR`), so
/// -0.75 W is no buoyancy at all; an error of more than the weight is not this hull
/// (ArduSub's depth-hold autotest uses +-10 N).
pub const MAX_BUOYANCY_ERROR_N: f64 = shared::vehicle::MASS * shared::frames::GRAVITY;
/// Fastest `current`, m/s (norm): beyond the flood currents measured in flooded caves and
/// river springs (a few m/s); the vehicle's water speed is well below it.
pub const MAX_CURRENT_MPS: f64 = 5.0;
/// Strongest mean `gust` wind, m/s (norm): Beaufort 12 (hurricane force) starts at 32.7 m/s.
pub const MAX_WIND_MPS: f64 = 32.7;
/// Largest `gust` turbulence standard deviation, m/s.
pub const MAX_TURBULENCE_STD_MPS: f64 = 10.0;
/// Latest window start and longest window duration, simulated s: one day (every run is far
/// shorter; `MISSION_TIME_LIMIT_S` is two hours).
pub const MAX_FAULT_TIME_S: f64 = 86_400.0;

/// The sensor of the frame a fault acts on: the firmware's own [`Sensor`] names them (the
/// failsafe monitor's), so the two sides never disagree.
pub use firmware::failsafe::Sensor;

/// What a sensor fault acts on: one sensor of the frame, or all of them. The range array has
/// faults of its own (`ray-miss`, `ray-false`), so `Sensor::Range` is not a target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorTarget {
    /// One sensor.
    One(Sensor),
    /// Every sensor a fault of this kind can act on (IMU, depth, odometry, battery).
    All,
}

impl SensorTarget {
    /// Whether this names `one`.
    fn covers(self, one: Sensor) -> bool {
        match self {
            SensorTarget::All => true,
            SensorTarget::One(sensor) => sensor == one,
        }
    }
}

/// One IMU channel: a sensor and an axis of the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImuChannel {
    /// Gyro (rad/s) when true, accelerometer (m/s^2) when false.
    pub gyro: bool,
    /// Body axis 0 (x, forward), 1 (y, right) or 2 (z, down).
    pub axis: usize,
}

/// One kind of fault and its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// Extra white noise on gyro and accelerometer, in multiples of the datasheet noise
    /// (`crate::sensors::GYRO_NOISE_DENSITY`, `ACCEL_NOISE_DENSITY`) at the IMU rate.
    ImuNoise {
        /// Multiple of the datasheet noise, >= 0.
        scale: f64,
    },
    /// A bias on one IMU channel (a step at the window's start).
    ImuBias {
        /// Channel.
        channel: ImuChannel,
        /// Bias, rad/s (gyro) or m/s^2 (accelerometer).
        value: f64,
    },
    /// The sensor delivers no samples (`None` in the `SensorFrame`).
    Dropout {
        /// Sensor.
        sensor: SensorTarget,
    },
    /// The sensor repeats the last sample it gave before the window, at its own rate.
    Stale {
        /// Sensor.
        sensor: SensorTarget,
    },
    /// The sensor delivers NaN in every value.
    NonFinite {
        /// Sensor.
        sensor: SensorTarget,
    },
    /// A ray that hits reports clear to its maximum range (no echo).
    RayMiss {
        /// Probability per ray, in [0, 1].
        probability: f64,
    },
    /// A clear ray reports an obstacle at a uniformly drawn group along it (a spurious echo).
    RayFalseHit {
        /// Probability per ray, in [0, 1].
        probability: f64,
    },
    /// Buoyancy error: an extra upward force on the hull, scaled by its submerged fraction.
    Buoyancy {
        /// Force, N; positive is up (more buoyant than the model).
        newtons: f64,
    },
    /// A damaged rotor: it delivers `1 - loss` of its thrust and reaction torque.
    Rotor {
        /// Rotor index in `shared::vehicle::ROTORS`.
        index: usize,
        /// Fraction lost, in [0, 1].
        loss: f64,
    },
    /// Water current: the water moves at this velocity; drag acts on the relative velocity.
    Current {
        /// Water velocity, inertial frame, m/s.
        velocity: [f64; 3],
    },
    /// Wind with turbulence: the air moves at this velocity plus a Gauss-Markov gust.
    Gust {
        /// Mean wind velocity, inertial frame, m/s.
        velocity: [f64; 3],
        /// Standard deviation of the turbulence per axis, m/s.
        turbulence_std: f64,
    },
    /// Each link packet is dropped.
    Loss {
        /// Probability per packet, in [0, 1].
        probability: f64,
    },
    /// Each link packet arrives late (wall-clock time: the lockstep waits for it).
    Latency {
        /// One-way delay, ms.
        milliseconds: f64,
    },
    /// Each link packet is delivered twice.
    Duplicate {
        /// Probability per packet, in [0, 1].
        probability: f64,
    },
    /// Each link packet is held back and delivered after the next one.
    Reorder {
        /// Probability per packet, in [0, 1].
        probability: f64,
    },
    /// Each link packet has one byte replaced by a different value.
    Corrupt {
        /// Probability per packet, in [0, 1].
        probability: f64,
    },
}

/// Where a fault acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultLayer {
    /// The `SensorFrame` (IMU, depth, odometry, battery).
    Sensors,
    /// Forces on the vehicle.
    Physics,
    /// The range rays and the pointed rangefinder.
    Range,
    /// The bytes between the simulator and the firmware.
    Link,
}

impl Fault {
    /// The layer this fault acts in.
    pub fn layer(&self) -> FaultLayer {
        match self {
            Fault::ImuNoise { .. }
            | Fault::ImuBias { .. }
            | Fault::Dropout { .. }
            | Fault::Stale { .. }
            | Fault::NonFinite { .. } => FaultLayer::Sensors,
            Fault::RayMiss { .. } | Fault::RayFalseHit { .. } => FaultLayer::Range,
            Fault::Buoyancy { .. }
            | Fault::Rotor { .. }
            | Fault::Current { .. }
            | Fault::Gust { .. } => FaultLayer::Physics,
            Fault::Loss { .. }
            | Fault::Latency { .. }
            | Fault::Duplicate { .. }
            | Fault::Reorder { .. }
            | Fault::Corrupt { .. } => FaultLayer::Link,
        }
    }
}

/// When a fault acts: from `start_s` for `duration_s` (infinite: to the end of the run).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Start, simulated s since boot.
    pub start_s: f64,
    /// Duration, s (`f64::INFINITY`: the rest of the run).
    pub duration_s: f64,
}

impl Window {
    /// The whole run.
    pub const ALWAYS: Window = Window {
        start_s: 0.0,
        duration_s: f64::INFINITY,
    };

    /// Whether the window holds the time `time_us` (microseconds since boot).
    /// The edges are rounded to whole microseconds, the resolution of the clock.
    pub fn contains(&self, time_us: u64) -> bool {
        let start_us = (self.start_s * 1e6).round();
        let duration_us = (self.duration_s * 1e6).round();
        let t = time_us as f64;
        t >= start_us && t - start_us < duration_us
    }
}

/// A fault and when it acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledFault {
    /// What goes wrong.
    pub fault: Fault,
    /// When.
    pub window: Window,
}

impl ScheduledFault {
    /// Whether the fault acts at `time_us` (microseconds since boot).
    fn active(&self, time_us: u64) -> bool {
        self.window.contains(time_us)
    }
}

/// The faults of one run (at most [`MAX_FAULTS`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultPlan {
    slots: [Option<ScheduledFault>; MAX_FAULTS],
}

impl FaultPlan {
    /// No faults.
    pub const NONE: FaultPlan = FaultPlan {
        slots: [None; MAX_FAULTS],
    };

    /// Adds a fault; a full plan is an error.
    pub fn push(&mut self, fault: ScheduledFault) -> Result<(), String> {
        let slot = self
            .slots
            .iter_mut()
            .find(|s| s.is_none())
            .ok_or_else(|| format!("more than {MAX_FAULTS} faults"))?;
        *slot = Some(fault);
        Ok(())
    }

    /// The faults, in the order given.
    pub fn iter(&self) -> impl Iterator<Item = &ScheduledFault> {
        self.slots.iter().flatten()
    }

    /// Whether the plan holds no fault.
    pub fn is_empty(&self) -> bool {
        self.iter().next().is_none()
    }

    /// Whether any fault acts in `layer`.
    pub fn has(&self, layer: FaultLayer) -> bool {
        self.iter().any(|f| f.fault.layer() == layer)
    }

    fn of_layer(&self, layer: FaultLayer) -> Vec<ScheduledFault> {
        self.iter()
            .filter(|f| f.fault.layer() == layer)
            .copied()
            .collect()
    }

    /// The sensor faults, realised from `seed`.
    pub fn sensor_faults(&self, seed: u64) -> SensorFaults {
        SensorFaults::new(self.of_layer(FaultLayer::Sensors), seed)
    }

    /// The vehicle and environment faults, realised from `seed`.
    pub fn physical_faults(&self, seed: u64) -> PhysicalFaults {
        PhysicalFaults::new(self.of_layer(FaultLayer::Physics), seed)
    }

    /// The range-ray faults, realised from `seed`.
    pub fn range_faults(&self, seed: u64) -> RangeFaults {
        RangeFaults::new(self.of_layer(FaultLayer::Range), seed)
    }

    /// The link faults, realised from `seed`.
    pub fn link_faults(&self, seed: u64) -> LinkFaults {
        LinkFaults::new(self.of_layer(FaultLayer::Link), seed)
    }
}

/// A draw of a zero-mean normal of standard deviation `std`.
fn gaussian(rng: &mut Pcg64Mcg, std: f64) -> f64 {
    let unit: f64 = StandardNormal.sample(rng);
    unit * std
}
