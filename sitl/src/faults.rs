//! Fault injection: what goes wrong in a run, parsed from `KIND[:PARAMS][@START[+DURATION]]`
//! and realised deterministically from the run's seed (issue 6, docs/reliability.md).
//!
//! A [`FaultPlan`] is a list of [`ScheduledFault`]s. Each acts where it physically acts:
//! the sensor faults in [`SensorFaults`] (applied by `crate::sensors::Sensors`), the vehicle
//! and environment faults in [`PhysicalFaults`] (a [`Disturbance`] of `crate::physics`), the
//! range-ray faults in [`RangeFaults`] (the cave mission's range sensors) and the link
//! faults in `crate::link::FaultyTransport`. Every random draw comes from a PCG seeded with
//! the run's seed and a stream of its own per layer, so the same seed gives the same faults.
//!
//! Times are simulated seconds since boot (the `SensorFrame` clock); a fault without a window
//! acts for the whole run.

use crate::physics::Disturbance;
use firmware::hal::{RangeScan, SensorFrame};
use firmware::planning::rays::{RAY_DIRECTIONS, RayExtent, ray_steps};
use firmware::planning::voxel::Voxel;
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

/// Most faults one plan holds (the plan is a fixed array so that run options stay `Copy`).
pub const MAX_FAULTS: usize = 16;
/// Correlation time of the turbulence of a gust, s (first-order Gauss-Markov process, the
/// time scale of the low-altitude Dryden model's lateral gusts at a few m/s airspeed).
pub const GUST_CORRELATION_TIME_S: f64 = 1.0;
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
/// Random-stream ids of the fault layers, mixed into the run's seed.
const SENSOR_STREAM: u64 = 0x5e45_0f17;
const PHYSICS_STREAM: u64 = 0x9b15_0f17;
const RANGE_STREAM: u64 = 0x4a7e_0f17;
const LINK_STREAM: u64 = 0x11c4_0f17;

/// The grammar and the fault kinds, one line each, printed by `--fault help`.
pub const FAULT_HELP: &str = "\
fault grammar: KIND[:PARAMS][@START[+DURATION]]  (times in simulated s since boot, at most 86400; no window = whole run)
  imu-noise:SCALE          extra white IMU noise, SCALE x the ICM-42688-P datasheet density (0..=1000)
  imu-bias:CH=VALUE        bias step on one IMU channel: gx|gy|gz rad/s (|v| <= 34.9, 2000 dps), ax|ay|az m/s^2 (|v| <= 157, 16 g) (body FRD)
  dropout:SENSOR           no samples from SENSOR (imu|depth|odometry|battery|all)
  stale:SENSOR             SENSOR repeats its last sample from before the window (none if none)
  non-finite:SENSOR        SENSOR delivers NaN
  ray-miss:P               each range ray that hits an obstacle reports clear with probability P
  ray-false-hit:P          each clear range ray reports an obstacle with probability P
  buoyancy:N               extra upward force N newtons on the submerged hull, |N| <= 37.9 (the weight; ArduSub tests +-10)
  rotor:INDEX=LOSS         rotor INDEX (0..3, order of shared::vehicle::ROTORS) loses fraction LOSS of thrust and torque
  current:VX,VY,VH         water current, m/s, inertial frame (h down), norm <= 5
  gust:VX,VY,VH[,STD]      wind, m/s, inertial frame, norm <= 32.7, plus Gauss-Markov turbulence of STD <= 10 m/s
  loss:P                   each link packet (either direction) is dropped with probability P
  latency:MS               each link packet is delivered MS milliseconds (wall time) late, MS <= 10000
  duplicate:P              each link packet is delivered twice with probability P
  reorder:P                each link packet is held back behind the next one with probability P
  corrupt:P                each link packet has one byte flipped with probability P";

/// A sensor of the `SensorFrame`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// Gyro and accelerometer.
    Imu,
    /// Pressure depth.
    Depth,
    /// Odometry position and velocity.
    Odometry,
    /// Battery power monitor.
    Battery,
    /// Every sensor above.
    All,
}

impl Sensor {
    fn parse(text: &str) -> Result<Self, String> {
        Ok(match text {
            "imu" => Sensor::Imu,
            "depth" => Sensor::Depth,
            "odometry" => Sensor::Odometry,
            "battery" => Sensor::Battery,
            "all" => Sensor::All,
            _ => {
                return Err(format!(
                    "unknown sensor '{text}' (expected imu, depth, odometry, battery or all)"
                ));
            }
        })
    }

    fn name(self) -> &'static str {
        match self {
            Sensor::Imu => "imu",
            Sensor::Depth => "depth",
            Sensor::Odometry => "odometry",
            Sensor::Battery => "battery",
            Sensor::All => "all",
        }
    }

    /// Whether this names `one` (a single sensor).
    fn covers(self, one: Sensor) -> bool {
        self == Sensor::All || self == one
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

impl ImuChannel {
    fn parse(text: &str) -> Result<Self, String> {
        let (gyro, axis) = match text {
            "gx" => (true, 0),
            "gy" => (true, 1),
            "gz" => (true, 2),
            "ax" => (false, 0),
            "ay" => (false, 1),
            "az" => (false, 2),
            _ => {
                return Err(format!(
                    "unknown IMU channel '{text}' (expected gx, gy, gz, ax, ay or az)"
                ));
            }
        };
        Ok(ImuChannel { gyro, axis })
    }

    fn name(self) -> String {
        format!(
            "{}{}",
            if self.gyro { 'g' } else { 'a' },
            ['x', 'y', 'z'].get(self.axis).copied().unwrap_or('?')
        )
    }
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
        sensor: Sensor,
    },
    /// The sensor repeats the last sample it gave before the window, at its own rate.
    Stale {
        /// Sensor.
        sensor: Sensor,
    },
    /// The sensor delivers NaN in every value.
    NonFinite {
        /// Sensor.
        sensor: Sensor,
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

    /// Parses `KIND[:PARAMS]` (no window).
    fn parse(kind: &str, params: Option<&str>) -> Result<Self, String> {
        let need = |what: &str| params.ok_or_else(|| format!("{kind} needs :{what}"));
        let fault = match kind {
            "imu-noise" => Fault::ImuNoise {
                scale: at_most(
                    non_negative(need("SCALE")?, "noise scale")?,
                    MAX_IMU_NOISE_SCALE,
                    "noise scale",
                    "x the datasheet",
                )?,
            },
            "imu-bias" => {
                let (channel, value) = split_pair(need("CH=VALUE")?, '=', "CH=VALUE")?;
                let channel = ImuChannel::parse(channel)?;
                let (limit, unit) = if channel.gyro {
                    (
                        crate::sensors::GYRO_FULL_SCALE,
                        "rad/s (the gyro's full scale)",
                    )
                } else {
                    (
                        crate::sensors::ACCEL_FULL_SCALE,
                        "m/s^2 (the accelerometer's full scale)",
                    )
                };
                Fault::ImuBias {
                    channel,
                    value: at_most(number(value, "bias")?, limit, "bias", unit)?,
                }
            }
            "dropout" => Fault::Dropout {
                sensor: Sensor::parse(need("SENSOR")?)?,
            },
            "stale" => Fault::Stale {
                sensor: Sensor::parse(need("SENSOR")?)?,
            },
            "non-finite" => Fault::NonFinite {
                sensor: Sensor::parse(need("SENSOR")?)?,
            },
            "ray-miss" => Fault::RayMiss {
                probability: probability(need("P")?)?,
            },
            "ray-false-hit" => Fault::RayFalseHit {
                probability: probability(need("P")?)?,
            },
            "buoyancy" => Fault::Buoyancy {
                newtons: at_most(
                    number(need("N")?, "buoyancy force")?,
                    MAX_BUOYANCY_ERROR_N,
                    "buoyancy force",
                    "N (the vehicle's weight)",
                )?,
            },
            "rotor" => {
                let (index, loss) = split_pair(need("INDEX=LOSS")?, '=', "INDEX=LOSS")?;
                let index = match index.parse::<usize>() {
                    Ok(i) if i < shared::vehicle::ROTORS.len() => i,
                    _ => return Err(format!("rotor index '{index}' is not 0, 1, 2 or 3")),
                };
                let loss = probability(loss).map_err(|_| {
                    format!("rotor thrust loss '{loss}' is not a fraction in [0, 1]")
                })?;
                Fault::Rotor { index, loss }
            }
            "current" => Fault::Current {
                velocity: speed_at_most(
                    vector(need("VX,VY,VH")?, "current")?,
                    MAX_CURRENT_MPS,
                    "current",
                )?,
            },
            "gust" => {
                let text = need("VX,VY,VH[,STD]")?;
                let parts: Vec<&str> = text.split(',').collect();
                let (wind, std) = match parts.as_slice() {
                    [x, y, h] => ([*x, *y, *h], 0.0),
                    [x, y, h, std] => (
                        [*x, *y, *h],
                        at_most(
                            non_negative(std, "turbulence")?,
                            MAX_TURBULENCE_STD_MPS,
                            "turbulence",
                            "m/s",
                        )?,
                    ),
                    _ => return Err(format!("gust '{text}' is not VX,VY,VH[,STD]")),
                };
                Fault::Gust {
                    velocity: speed_at_most(
                        vector(&wind.join(","), "gust")?,
                        MAX_WIND_MPS,
                        "gust",
                    )?,
                    turbulence_std: std,
                }
            }
            "loss" => Fault::Loss {
                probability: probability(need("P")?)?,
            },
            "latency" => {
                let ms = non_negative(need("MS")?, "latency")?;
                if ms > MAX_LATENCY_MS {
                    return Err(format!("latency {ms} ms exceeds {MAX_LATENCY_MS} ms"));
                }
                Fault::Latency { milliseconds: ms }
            }
            "duplicate" => Fault::Duplicate {
                probability: probability(need("P")?)?,
            },
            "reorder" => Fault::Reorder {
                probability: probability(need("P")?)?,
            },
            "corrupt" => Fault::Corrupt {
                probability: probability(need("P")?)?,
            },
            _ => {
                return Err(format!(
                    "unknown fault kind '{kind}' (see --fault help: imu-noise, imu-bias, dropout, stale, non-finite, ray-miss, ray-false-hit, buoyancy, rotor, current, gust, loss, latency, duplicate, reorder, corrupt)"
                ));
            }
        };
        Ok(fault)
    }
}

impl core::fmt::Display for Fault {
    /// The canonical `KIND:PARAMS` text ([`ScheduledFault::parse`] reads it back).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let v = |v: &[f64; 3]| format!("{},{},{}", v[0], v[1], v[2]);
        match self {
            Fault::ImuNoise { scale } => write!(f, "imu-noise:{scale}"),
            Fault::ImuBias { channel, value } => write!(f, "imu-bias:{}={value}", channel.name()),
            Fault::Dropout { sensor } => write!(f, "dropout:{}", sensor.name()),
            Fault::Stale { sensor } => write!(f, "stale:{}", sensor.name()),
            Fault::NonFinite { sensor } => write!(f, "non-finite:{}", sensor.name()),
            Fault::RayMiss { probability } => write!(f, "ray-miss:{probability}"),
            Fault::RayFalseHit { probability } => write!(f, "ray-false-hit:{probability}"),
            Fault::Buoyancy { newtons } => write!(f, "buoyancy:{newtons}"),
            Fault::Rotor { index, loss } => write!(f, "rotor:{index}={loss}"),
            Fault::Current { velocity } => write!(f, "current:{}", v(velocity)),
            Fault::Gust {
                velocity,
                turbulence_std,
            } => write!(f, "gust:{},{turbulence_std}", v(velocity)),
            Fault::Loss { probability } => write!(f, "loss:{probability}"),
            Fault::Latency { milliseconds } => write!(f, "latency:{milliseconds}"),
            Fault::Duplicate { probability } => write!(f, "duplicate:{probability}"),
            Fault::Reorder { probability } => write!(f, "reorder:{probability}"),
            Fault::Corrupt { probability } => write!(f, "corrupt:{probability}"),
        }
    }
}

fn number(text: &str, what: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{what} '{text}' is not a finite number")),
    }
}

fn non_negative(text: &str, what: &str) -> Result<f64, String> {
    let v = number(text, what)?;
    if v < 0.0 {
        return Err(format!("{what} '{text}' is negative"));
    }
    Ok(v)
}

/// `value` if |value| <= `limit`, else an error naming the bound and its `unit`.
fn at_most(value: f64, limit: f64, what: &str, unit: &str) -> Result<f64, String> {
    if value.abs() > limit {
        let shown = if value.abs() >= 1e6 {
            format!("{value:e}")
        } else {
            format!("{value}")
        };
        return Err(format!("{what} {shown} is beyond +-{limit:.1} {unit}"));
    }
    Ok(value)
}

/// `velocity` if its norm is at most `limit` m/s.
fn speed_at_most(velocity: [f64; 3], limit: f64, what: &str) -> Result<[f64; 3], String> {
    let norm = velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm > limit {
        return Err(format!("{what} speed {norm} m/s is beyond {limit} m/s"));
    }
    Ok(velocity)
}

fn probability(text: &str) -> Result<f64, String> {
    let p = number(text, "probability")?;
    if !(0.0..=1.0).contains(&p) {
        return Err(format!("probability '{text}' is not in [0, 1]"));
    }
    Ok(p)
}

fn vector(text: &str, what: &str) -> Result<[f64; 3], String> {
    crate::cli::parse_vec3(text).map_err(|e| format!("{what}: {e}"))
}

fn split_pair<'a>(text: &'a str, at: char, shape: &str) -> Result<(&'a str, &'a str), String> {
    text.split_once(at)
        .filter(|(a, b)| !a.is_empty() && !b.is_empty())
        .ok_or_else(|| format!("'{text}' is not {shape}"))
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

    fn parse(text: &str) -> Result<Self, String> {
        let (start, duration) = match text.split_once('+') {
            Some((s, d)) => (s, Some(d)),
            None => (text, None),
        };
        let start_s = at_most(
            non_negative(start, "window start")?,
            MAX_FAULT_TIME_S,
            "window start",
            "s",
        )?;
        let duration_s = match duration {
            Some(d) => {
                let d = at_most(
                    non_negative(d, "window duration")?,
                    MAX_FAULT_TIME_S,
                    "window duration",
                    "s",
                )?;
                if d == 0.0 {
                    return Err("window duration is zero".to_string());
                }
                d
            }
            None => f64::INFINITY,
        };
        Ok(Window {
            start_s,
            duration_s,
        })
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
    /// Parses `KIND[:PARAMS][@START[+DURATION]]`; the error is one line naming the cause.
    pub fn parse(text: &str) -> Result<Self, String> {
        let text = text.trim();
        let inner = || -> Result<Self, String> {
            let (body, window) = match text.split_once('@') {
                Some((body, window)) => (body, Window::parse(window)?),
                None => (text, Window::ALWAYS),
            };
            let (kind, params) = match body.split_once(':') {
                Some((kind, params)) => (kind, Some(params)),
                None => (body, None),
            };
            Ok(ScheduledFault {
                fault: Fault::parse(kind, params)?,
                window,
            })
        };
        inner().map_err(|e| format!("fault '{text}': {e}"))
    }

    fn active(&self, time_us: u64) -> bool {
        self.window.contains(time_us)
    }
}

impl core::fmt::Display for ScheduledFault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}", self.fault)?;
        let w = self.window;
        if w != Window::ALWAYS {
            write!(f, "@{}", w.start_s)?;
            if w.duration_s.is_finite() {
                write!(f, "+{}", w.duration_s)?;
            }
        }
        Ok(())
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

    /// Parses one fault per item (the repeated `--fault` values).
    pub fn parse<S: AsRef<str>>(items: &[S]) -> Result<Self, String> {
        let mut plan = FaultPlan::NONE;
        for item in items {
            plan.push(ScheduledFault::parse(item.as_ref())?)?;
        }
        Ok(plan)
    }

    /// Parses a fault file: one fault per line; blank lines and `#` comments are skipped.
    /// An error names the line.
    pub fn parse_file_text(text: &str) -> Result<Self, String> {
        let mut plan = FaultPlan::NONE;
        for (number, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let fault =
                ScheduledFault::parse(line).map_err(|e| format!("line {}: {e}", number + 1))?;
            plan.push(fault)
                .map_err(|e| format!("line {}: {e}", number + 1))?;
        }
        Ok(plan)
    }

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
        SensorFaults {
            faults: self.of_layer(FaultLayer::Sensors),
            rng: Pcg64Mcg::seed_from_u64(seed ^ SENSOR_STREAM),
            held: HeldSamples::default(),
        }
    }

    /// The vehicle and environment faults, realised from `seed`.
    pub fn physical_faults(&self, seed: u64) -> PhysicalFaults {
        PhysicalFaults {
            faults: self.of_layer(FaultLayer::Physics),
            rng: Pcg64Mcg::seed_from_u64(seed ^ PHYSICS_STREAM),
            turbulence: None,
            last_time_us: None,
        }
    }

    /// The range-ray faults, realised from `seed`.
    pub fn range_faults(&self, seed: u64) -> RangeFaults {
        RangeFaults {
            faults: self.of_layer(FaultLayer::Range),
            rng: Pcg64Mcg::seed_from_u64(seed ^ RANGE_STREAM),
        }
    }

    /// The link faults, realised from `seed`.
    pub fn link_faults(&self, seed: u64) -> LinkFaults {
        LinkFaults {
            faults: self.of_layer(FaultLayer::Link),
            rng: Pcg64Mcg::seed_from_u64(seed ^ LINK_STREAM),
        }
    }
}

impl core::fmt::Display for FaultPlan {
    /// The faults' canonical texts separated by spaces (empty for no faults).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        for (i, fault) in self.iter().enumerate() {
            if i > 0 {
                write!(f, " ")?;
            }
            write!(f, "{fault}")?;
        }
        Ok(())
    }
}

fn gaussian(rng: &mut Pcg64Mcg, std: f64) -> f64 {
    let unit: f64 = StandardNormal.sample(rng);
    unit * std
}

/// The last fresh sample of each sensor, for `stale`.
#[derive(Debug, Clone, Copy, Default)]
struct HeldSamples {
    imu: Option<firmware::hal::ImuSample>,
    depth: Option<f32>,
    odometry: Option<firmware::hal::OdometrySample>,
    battery: Option<firmware::hal::BatterySample>,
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
        degrade(&mut frame.imu, &mut self.held.imu, effect, |_| {
            firmware::hal::ImuSample {
                gyro: nan3,
                accel: nan3,
            }
        });
        let effect = self.effect(Sensor::Depth, t);
        degrade(&mut frame.depth, &mut self.held.depth, effect, |_| f32::NAN);
        let effect = self.effect(Sensor::Odometry, t);
        degrade(&mut frame.odometry, &mut self.held.odometry, effect, |_| {
            firmware::hal::OdometrySample {
                position: nan3,
                velocity: nan3,
            }
        });
        let effect = self.effect(Sensor::Battery, t);
        degrade(&mut frame.battery, &mut self.held.battery, effect, |_| {
            firmware::hal::BatterySample {
                voltage: f32::NAN,
                current: f32::NAN,
            }
        });
    }
}

/// The vehicle and environment faults of a run: the [`Disturbance`] at each tick.
#[derive(Debug, Clone)]
pub struct PhysicalFaults {
    faults: Vec<ScheduledFault>,
    rng: Pcg64Mcg,
    /// Turbulence of the gusts, inertial, m/s (one Gauss-Markov state for all gusts; `None`
    /// while no gust with turbulence acts).
    turbulence: Option<Vector3<f64>>,
    last_time_us: Option<u64>,
}

impl Default for PhysicalFaults {
    fn default() -> Self {
        FaultPlan::NONE.physical_faults(0)
    }
}

impl PhysicalFaults {
    /// Whether there is no physical fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The disturbance at `time_us`, advancing the gust turbulence from the previous call
    /// (exact discretisation of `dx = -x/tau dt + sigma sqrt(2/tau) dW`).
    pub fn disturbance_at(&mut self, time_us: u64) -> Disturbance {
        let dt = self
            .last_time_us
            .map_or(0.0, |last| time_us.saturating_sub(last) as f64 * 1e-6);
        self.last_time_us = Some(time_us);
        let mut d = Disturbance::NONE;
        let mut turbulence_std: f64 = 0.0;
        for f in self.faults.iter().filter(|f| f.active(time_us)) {
            match f.fault {
                Fault::Buoyancy { newtons } => d.buoyancy_error_n += newtons,
                Fault::Rotor { index, loss } => {
                    if let Some(factor) = d.rotor_effectiveness.get_mut(index) {
                        *factor *= 1.0 - loss;
                    }
                }
                Fault::Current { velocity } => d.water_velocity += Vector3::from(velocity),
                Fault::Gust {
                    velocity,
                    turbulence_std: std,
                } => {
                    d.air_velocity += Vector3::from(velocity);
                    turbulence_std = turbulence_std.max(std);
                }
                _ => {}
            }
        }
        if turbulence_std > 0.0 {
            let decay = (-dt / GUST_CORRELATION_TIME_S).exp();
            let kick = turbulence_std * (1.0 - decay * decay).sqrt();
            let turbulence = match self.turbulence {
                Some(previous) => previous.map(|c| decay * c + gaussian(&mut self.rng, kick)),
                // The first gusty tick starts from the stationary distribution.
                None => Vector3::from_fn(|_, _| gaussian(&mut self.rng, turbulence_std)),
            };
            self.turbulence = Some(turbulence);
            d.air_velocity += turbulence;
        } else {
            self.turbulence = None;
        }
        d
    }
}

/// The range-ray faults of a run.
#[derive(Debug, Clone)]
pub struct RangeFaults {
    faults: Vec<ScheduledFault>,
    rng: Pcg64Mcg,
}

impl Default for RangeFaults {
    fn default() -> Self {
        FaultPlan::NONE.range_faults(0)
    }
}

impl RangeFaults {
    /// Whether there is no range fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Probabilities of a miss and of a false hit at `time_us` (the largest of each kind).
    fn probabilities(&self, time_us: u64) -> (f64, f64) {
        let (mut miss, mut false_hit) = (0.0f64, 0.0f64);
        for f in self.faults.iter().filter(|f| f.active(time_us)) {
            match f.fault {
                Fault::RayMiss { probability } => miss = miss.max(probability),
                Fault::RayFalseHit { probability } => false_hit = false_hit.max(probability),
                _ => {}
            }
        }
        (miss, false_hit)
    }

    /// Applies the faults to a sweep of the 26 rays of `max_range_m`: a hit becomes clear to
    /// the maximum range; a clear ray that saw at least one group becomes a hit on one of
    /// its groups, drawn uniformly.
    pub fn corrupt_scan(&mut self, scan: &mut RangeScan, time_us: u64, max_range_m: f32) {
        let (miss, false_hit) = self.probabilities(time_us);
        if miss == 0.0 && false_hit == 0.0 {
            return;
        }
        for (reading, direction) in scan.rays.iter_mut().zip(RAY_DIRECTIONS) {
            let steps = ray_steps(direction, max_range_m);
            match RayExtent::from_reading(*reading, direction, steps) {
                Some(RayExtent::Hit { .. }) if self.rng.random_bool(miss) => {
                    *reading = RayExtent::Clear { last_group: steps }.to_reading(direction);
                }
                Some(RayExtent::Clear { last_group })
                    if last_group >= 1 && self.rng.random_bool(false_hit) =>
                {
                    let group = self.rng.random_range(1..=last_group);
                    *reading = RayExtent::Hit { group }.to_reading(direction);
                }
                _ => {}
            }
        }
    }

    /// Applies the faults to the pointed rangefinder's probe of an edge whose voxels, from
    /// the start, are `path`: an obstacle found is missed; a clear edge reports one of its
    /// voxels after the start, drawn uniformly.
    pub fn corrupt_probe(
        &mut self,
        found: Option<Voxel>,
        path: &[Voxel],
        time_us: u64,
    ) -> Option<Voxel> {
        let (miss, false_hit) = self.probabilities(time_us);
        match found {
            Some(_) if miss > 0.0 && self.rng.random_bool(miss) => None,
            None if path.len() > 1 && false_hit > 0.0 && self.rng.random_bool(false_hit) => {
                let k = self.rng.random_range(1..path.len());
                path.get(k).copied()
            }
            other => other,
        }
    }
}

/// What happens to one link packet.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PacketFate {
    /// Dropped.
    pub lost: bool,
    /// Delivered twice.
    pub duplicated: bool,
    /// Held back behind the next packet.
    pub reordered: bool,
    /// Index (modulo the length) and XOR mask (non-zero) of a corrupted byte.
    pub corruption: Option<(usize, u8)>,
    /// Wall-clock delay, s.
    pub delay_s: f64,
}

/// The link faults of a run: the fate of each packet.
#[derive(Debug, Clone)]
pub struct LinkFaults {
    faults: Vec<ScheduledFault>,
    rng: Pcg64Mcg,
}

impl Default for LinkFaults {
    fn default() -> Self {
        FaultPlan::NONE.link_faults(0)
    }
}

impl LinkFaults {
    /// Whether there is no link fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// The longest latency any window of the plan holds, s.
    pub fn max_latency_s(&self) -> f64 {
        self.faults
            .iter()
            .filter_map(|f| match f.fault {
                Fault::Latency { milliseconds } => Some(milliseconds * 1e-3),
                _ => None,
            })
            .fold(0.0, f64::max)
    }

    /// Draws the fate of one packet sent at simulated time `time_us`. Each kind draws once
    /// per packet whether or not it is active, so the stream of fates depends only on the
    /// seed and the packet count.
    pub fn fate(&mut self, time_us: u64) -> PacketFate {
        let mut fate = PacketFate::default();
        for f in &self.faults {
            let active = f.active(time_us);
            let draw: f64 = self.rng.random();
            let mask: u8 = self.rng.random_range(1..=u8::MAX);
            let index: usize = self.rng.random_range(0..usize::from(u16::MAX));
            match f.fault {
                Fault::Loss { probability } if active => fate.lost |= draw < probability,
                Fault::Duplicate { probability } if active => {
                    fate.duplicated |= draw < probability;
                }
                Fault::Reorder { probability } if active => fate.reordered |= draw < probability,
                Fault::Corrupt { probability } if active && draw < probability => {
                    fate.corruption = Some((index, mask));
                }
                Fault::Latency { milliseconds } if active => {
                    fate.delay_s = fate.delay_s.max(milliseconds * 1e-3);
                }
                _ => {}
            }
        }
        fate
    }
}

#[cfg(test)]
#[allow(clippy::panic)]
mod tests {
    use super::*;
    use crate::physics::{Physics, PhysicsConfig, RigidBodyState};
    use crate::sensors::{SensorConfig, Sensors};
    use firmware::planning::rays::DEFAULT_MAX_RANGE_M;
    use firmware::planning::voxel::{VoxelMap, VoxelState, WaterLevel};

    fn plan(items: &[&str]) -> FaultPlan {
        FaultPlan::parse(items).unwrap_or_else(|e| panic!("{e}"))
    }

    fn only(text: &str) -> ScheduledFault {
        ScheduledFault::parse(text).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn every_kind_parses_and_prints_back_the_same_fault() {
        let cases = [
            "imu-noise:3",
            "imu-bias:gx=0.01@2",
            "imu-bias:az=-0.5@1.5+2",
            "dropout:odometry@10+1.5",
            "stale:depth@3",
            "non-finite:all@1+0.1",
            "ray-miss:0.2",
            "ray-false-hit:0.05",
            "buoyancy:10",
            "buoyancy:-10",
            "rotor:2=0.3",
            "current:0.3,-0.1,0",
            "gust:2,0,0,0.5",
            "loss:0.2",
            "latency:50",
            "duplicate:0.1",
            "reorder:0.1",
            "corrupt:0.01@5+5",
        ];
        for text in cases {
            let fault = only(text);
            assert_eq!(only(&fault.to_string()), fault, "{text}");
        }
        let f = only("buoyancy:+10@5");
        assert_eq!(f.fault, Fault::Buoyancy { newtons: 10.0 });
        assert_eq!(
            f.window,
            Window {
                start_s: 5.0,
                duration_s: f64::INFINITY
            }
        );
        assert_eq!(
            only("gust:1,2,3").fault,
            Fault::Gust {
                velocity: [1.0, 2.0, 3.0],
                turbulence_std: 0.0
            }
        );
        let bias = only("imu-bias:ay=0.2").fault;
        let channel = ImuChannel {
            gyro: false,
            axis: 1,
        };
        assert_eq!(
            bias,
            Fault::ImuBias {
                channel,
                value: 0.2
            }
        );
        assert_eq!(only("loss:0.2").fault.layer(), FaultLayer::Link);
        assert_eq!(only("rotor:0=1").fault.layer(), FaultLayer::Physics);
    }

    #[test]
    fn bad_faults_are_refused_with_one_line_naming_the_cause() {
        let cases = [
            ("", "unknown fault kind"),
            ("wobble:1", "unknown fault kind 'wobble'"),
            ("loss", "loss needs :P"),
            ("loss:1.5", "not in [0, 1]"),
            ("loss:-0.1", "not in [0, 1]"),
            ("loss:nan", "not a finite number"),
            ("latency:-5", "negative"),
            ("latency:20000", "exceeds"),
            ("rotor:4=0.5", "rotor index '4'"),
            ("rotor:1", "not INDEX=LOSS"),
            ("rotor:1=2", "not a fraction"),
            ("imu-bias:gw=1", "unknown IMU channel 'gw'"),
            ("imu-bias:gx=", "not CH=VALUE"),
            ("dropout:lidar", "unknown sensor 'lidar'"),
            ("current:1,2", "expected X,Y,Z"),
            ("gust:1,2,3,-1", "negative"),
            ("imu-noise:2@-1", "window start '-1' is negative"),
            ("imu-noise:2@1+0", "window duration is zero"),
            ("imu-noise:2@1+x", "window duration 'x'"),
            // Physical bounds (docs/reliability.md, "Bounds").
            ("buoyancy:1e300", "beyond +-37.9 N"),
            ("buoyancy:-38", "beyond +-37.9 N"),
            ("imu-noise:1001", "beyond +-1000.0"),
            ("imu-bias:gz=35", "gyro's full scale"),
            ("imu-bias:ax=-157", "accelerometer's full scale"),
            ("current:4,4,0", "current speed"),
            ("gust:0,0,33", "gust speed"),
            ("gust:1,0,0,11", "turbulence 11 is beyond"),
            ("loss:0.1@1e300", "window start 1e300 is beyond"),
            ("loss:0.1@1+86401", "window duration 86401 is beyond"),
        ];
        for (text, cause) in cases {
            let Err(e) = ScheduledFault::parse(text) else {
                panic!("'{text}' was accepted");
            };
            assert!(!e.contains('\n'), "{e}");
            assert!(e.starts_with(&format!("fault '{text}'")), "{e}");
            assert!(e.contains(cause), "'{text}': {e}");
        }
        let too_many: Vec<String> = (0..=MAX_FAULTS).map(|_| "loss:0.1".into()).collect();
        assert!(FaultPlan::parse(&too_many).is_err_and(|e| e.contains("more than 16")));
    }

    #[test]
    fn faults_at_their_physical_bounds_are_accepted() {
        for text in [
            "buoyancy:-37.9",
            "buoyancy:37.9",
            "imu-noise:1000",
            "imu-bias:gx=34.9",
            "imu-bias:az=-156.9",
            "current:3,4,0",
            "gust:32.7,0,0,10",
            "loss:0.1@86400+86400",
        ] {
            assert!(ScheduledFault::parse(text).is_ok(), "{text}");
        }
    }

    #[test]
    fn a_fault_file_skips_comments_and_names_the_bad_line() {
        let text = "# campaign faults\n\nbuoyancy:+10   # ArduSub's test value\nrotor:1=0.2@30\n";
        let p = FaultPlan::parse_file_text(text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(p.to_string(), "buoyancy:10 rotor:1=0.2@30");
        assert_eq!(p, plan(&["buoyancy:10", "rotor:1=0.2@30"]));
        let e = FaultPlan::parse_file_text("loss:0.1\n\nloss:2\n").err();
        assert!(e.is_some_and(|e| e.starts_with("line 3: fault 'loss:2'")));
        assert!(FaultPlan::parse_file_text("# nothing\n").is_ok_and(|p| p.is_empty()));
    }

    #[test]
    fn windows_start_and_end_where_they_say() {
        let w = only("loss:1@1.5+0.5").window;
        assert!(!w.contains(1_499_999));
        assert!(w.contains(1_500_000));
        assert!(w.contains(1_999_999));
        assert!(!w.contains(2_000_000));
        assert!(Window::ALWAYS.contains(0) && Window::ALWAYS.contains(u64::MAX / 2));
    }

    /// A vehicle at rest in open air, rotors at hover.
    fn hovering() -> Physics {
        let mut physics = Physics::new(PhysicsConfig::open_air());
        physics.set_state(RigidBodyState {
            rotor_speeds: [shared::rotor::RotorConstants::hover_speed(shared::Medium::Air); 4],
            ..RigidBodyState::default()
        });
        physics
    }

    fn frames(plan: &FaultPlan, seed: u64, ticks: u64) -> Vec<SensorFrame> {
        let physics = hovering();
        let mut sensors = Sensors::new(SensorConfig::ideal(), seed);
        let mut faults = plan.sensor_faults(seed);
        (0..ticks)
            .map(|k| {
                let mut frame = sensors.sample(&physics, k * 1000);
                faults.apply(&mut frame);
                frame
            })
            .collect()
    }

    #[test]
    fn an_imu_bias_step_shifts_the_reading_by_the_bias_from_its_start() {
        let clean = frames(&FaultPlan::NONE, 1, 100);
        let biased = frames(
            &plan(&["imu-bias:az=0.5@0.05", "imu-bias:gy=0.02@0.05"]),
            1,
            100,
        );
        for (k, (c, b)) in clean.iter().zip(&biased).enumerate() {
            let (c, b) = (c.imu.unwrap_or_default(), b.imu.unwrap_or_default());
            let (accel_shift, gyro_shift) = if k >= 50 { (0.5, 0.02) } else { (0.0, 0.0) };
            assert!(
                (b.accel[2] - c.accel[2] - accel_shift).abs() < 1e-5,
                "tick {k}"
            );
            assert!(
                (b.gyro[1] - c.gyro[1] - gyro_shift).abs() < 1e-6,
                "tick {k}"
            );
            assert_eq!((b.accel[0], b.gyro[2]), (c.accel[0], c.gyro[2]));
        }
    }

    #[test]
    fn imu_noise_adds_the_scaled_datasheet_noise() {
        let truth = frames(&FaultPlan::NONE, 2, 1)[0].imu.unwrap_or_default();
        let noisy = frames(&plan(&["imu-noise:3"]), 2, 20_000);
        let gyro: Vec<f64> = noisy
            .iter()
            .map(|f| f64::from(f.imu.unwrap_or_default().gyro[0] - truth.gyro[0]))
            .collect();
        let std = (gyro.iter().map(|g| g * g).sum::<f64>() / gyro.len() as f64).sqrt();
        let expected = 3.0 * SensorConfig::default().gyro_noise_std();
        assert!(
            (std - expected).abs() < 0.03 * expected,
            "{std} vs {expected}"
        );
    }

    #[test]
    fn dropout_gives_no_samples_stale_repeats_and_non_finite_gives_nan() {
        // Odometry every 20 ms; the window 100..160 ms holds the samples at 100, 120, 140.
        let moving = |time_us: u64| {
            let mut physics = hovering();
            let mut state = *physics.state();
            state.position.x = time_us as f64 * 1e-6;
            physics.set_state(state);
            physics
        };
        let run = |faults: &[&str]| {
            let p = plan(faults);
            let mut sensors = Sensors::new(SensorConfig::ideal(), 3);
            let mut faults = p.sensor_faults(3);
            (0..300u64)
                .map(|k| {
                    let mut frame = sensors.sample(&moving(k * 1000), k * 1000);
                    faults.apply(&mut frame);
                    frame
                })
                .collect::<Vec<_>>()
        };
        let inside = |f: &SensorFrame| (100_000..160_000).contains(&f.time_us);
        for f in run(&["dropout:odometry@0.1+0.06"]) {
            let due = f.time_us % 20_000 == 0;
            assert_eq!(f.odometry.is_some(), due && !inside(&f), "{}", f.time_us);
            assert!(f.imu.is_some());
        }
        for f in run(&["stale:odometry@0.1+0.06"])
            .iter()
            .filter(|f| f.odometry.is_some())
        {
            let x = f.odometry.unwrap_or_default().position[0];
            let expected = if inside(f) {
                0.08
            } else {
                f.time_us as f32 * 1e-6
            };
            assert!((x - expected).abs() < 1e-6, "{} {x}", f.time_us);
        }
        for f in run(&["non-finite:all@0.1+0.06"]) {
            let imu = f.imu.unwrap_or_default();
            assert_eq!(imu.gyro[0].is_nan(), inside(&f));
            if let Some(d) = f.depth {
                assert_eq!(d.is_nan(), inside(&f));
            }
        }
        // A dropout wins over stale data of the same sensor; stale data with nothing held
        // before the window is no data.
        let both = run(&["stale:imu@0.05", "dropout:imu@0.1+0.06"]);
        assert!(both.iter().all(|f| f.imu.is_some() != inside(f)));
        assert!(run(&["stale:battery"]).iter().all(|f| f.battery.is_none()));
    }

    #[test]
    fn the_same_seed_realises_the_same_faults_and_another_seed_does_not() {
        let p = plan(&[
            "imu-noise:2",
            "gust:1,0,0,0.5",
            "ray-miss:0.5",
            "loss:0.3",
            "corrupt:0.3",
        ]);
        assert_eq!(frames(&p, 7, 200), frames(&p, 7, 200));
        assert_ne!(frames(&p, 7, 200), frames(&p, 8, 200));
        let winds = |seed| {
            let mut f = p.physical_faults(seed);
            (0..200)
                .map(|k| f.disturbance_at(k * 1000))
                .collect::<Vec<_>>()
        };
        assert_eq!(winds(7), winds(7));
        assert_ne!(winds(7), winds(8));
        let fates = |seed| {
            let mut f = p.link_faults(seed);
            (0..200).map(|k| f.fate(k * 1000)).collect::<Vec<_>>()
        };
        assert_eq!(fates(7), fates(7));
        assert_ne!(fates(7), fates(8));
    }

    #[test]
    fn physical_faults_set_the_disturbance_inside_their_windows() {
        let p = plan(&[
            "buoyancy:+10@1",
            "rotor:3=0.25",
            "rotor:3=0.2",
            "current:0.5,0,0.1@0+2",
            "gust:0,3,0",
        ]);
        let mut f = p.physical_faults(1);
        let early = f.disturbance_at(500_000);
        assert_eq!(early.buoyancy_error_n, 0.0);
        assert_eq!(early.rotor_effectiveness, [1.0, 1.0, 1.0, 0.75 * 0.8]);
        assert_eq!(early.water_velocity, Vector3::new(0.5, 0.0, 0.1));
        assert_eq!(early.air_velocity, Vector3::new(0.0, 3.0, 0.0));
        let late = f.disturbance_at(2_500_000);
        assert_eq!(late.buoyancy_error_n, 10.0);
        assert_eq!(late.water_velocity, Vector3::zeros());
    }

    #[test]
    fn gust_turbulence_has_the_configured_spread_and_correlation_time() {
        let mut f = plan(&["gust:1,0,0,0.8"]).physical_faults(5);
        let dt_us = 50_000;
        let samples: Vec<f64> = (0..100_000u64)
            .map(|k| f.disturbance_at(k * dt_us).air_velocity.y)
            .collect();
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        assert!((var.sqrt() - 0.8).abs() < 0.04, "std {}", var.sqrt());
        // Lag-one autocorrelation of a Gauss-Markov process: exp(-dt / tau).
        let lag: f64 = samples
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (n - 1.0)
            / var;
        let expected = (-(dt_us as f64) * 1e-6 / GUST_CORRELATION_TIME_S).exp();
        assert!((lag - expected).abs() < 0.01, "{lag} vs {expected}");
    }

    /// A room of free air voxels 9 x 9 x 9 with walls all around; the water far below.
    fn room() -> VoxelMap {
        let mut m = VoxelMap::new([11, 11, 11], [0.0; 3], WaterLevel::below_layer(100))
            .unwrap_or_else(|e| panic!("{e:?}"));
        for i in 0..11 {
            for j in 0..11 {
                for k in 0..11 {
                    if [i, j, k].iter().any(|&c| c == 0 || c == 10) {
                        m.set_state(Voxel::new(i, j, k), VoxelState::AssumedObstacle);
                    }
                }
            }
        }
        m
    }

    #[test]
    fn ray_faults_miss_hits_and_invent_obstacles_at_their_rate() {
        let truth = room();
        let centre = Voxel::new(5, 5, 5);
        // Range 2 m from the centre of a 9-voxel room: every ray is clear.
        let clear = crate::range_sensor::scan(&truth, centre, 2.0);
        assert!(clear.rays.iter().all(|r| !r.hit));
        let near = Voxel::new(1, 5, 5);
        let hits = crate::range_sensor::scan(&truth, near, DEFAULT_MAX_RANGE_M);
        let hit_count = hits.rays.iter().filter(|r| r.hit).count();
        assert!(hit_count >= 9, "{hit_count}");

        let mut misses = plan(&["ray-miss:1@1"]).range_faults(1);
        let mut scan = hits;
        misses.corrupt_scan(&mut scan, 0, DEFAULT_MAX_RANGE_M);
        assert_eq!(scan, hits, "before the window");
        misses.corrupt_scan(&mut scan, 1_000_000, DEFAULT_MAX_RANGE_M);
        for (reading, direction) in scan.rays.iter().zip(RAY_DIRECTIONS) {
            let max = RayExtent::Clear {
                last_group: ray_steps(direction, DEFAULT_MAX_RANGE_M),
            };
            assert_eq!(*reading, max.to_reading(direction));
        }

        let (mut invented, trials) = (0usize, 400);
        let mut false_hits = plan(&["ray-false-hit:0.25"]).range_faults(2);
        for _ in 0..trials {
            let mut scan = clear;
            false_hits.corrupt_scan(&mut scan, 0, 2.0);
            for (reading, original) in scan.rays.iter().zip(clear.rays) {
                if reading.hit {
                    invented += 1;
                    assert!(reading.distance < original.distance);
                }
            }
        }
        let rate = invented as f64 / (trials * clear.rays.len()) as f64;
        assert!((rate - 0.25).abs() < 0.02, "{rate}");

        let path = [centre, Voxel::new(6, 5, 5), Voxel::new(7, 5, 5)];
        let mut probe = plan(&["ray-false-hit:1", "ray-miss:1"]).range_faults(3);
        let invented = probe.corrupt_probe(None, &path, 0);
        assert!(invented.is_some_and(|v| v != centre && path.contains(&v)));
        assert_eq!(probe.corrupt_probe(Some(path[2]), &path, 0), None);
    }

    #[test]
    fn packet_fates_follow_their_probabilities_and_latency() {
        let mut f =
            plan(&["loss:0.2", "duplicate:0.1", "latency:50@1", "corrupt:0.05"]).link_faults(9);
        assert!((f.max_latency_s() - 0.05).abs() < 1e-12);
        let n = 20_000;
        let fates: Vec<PacketFate> = (0..n).map(|k| f.fate(k * 100)).collect();
        let rate = |pick: fn(&PacketFate) -> bool| {
            fates.iter().filter(|x| pick(x)).count() as f64 / n as f64
        };
        assert!((rate(|x| x.lost) - 0.2).abs() < 0.015);
        assert!((rate(|x| x.duplicated) - 0.1).abs() < 0.01);
        assert!((rate(|x| x.corruption.is_some()) - 0.05).abs() < 0.008);
        assert_eq!(rate(|x| x.reordered), 0.0);
        assert!(
            fates
                .iter()
                .all(|x| x.corruption.is_none_or(|(_, mask)| mask != 0))
        );
        // Latency only from 1 s on.
        assert_eq!(f.fate(999_999).delay_s, 0.0);
        assert!((f.fate(1_000_000).delay_s - 0.05).abs() < 1e-12);
    }
}
