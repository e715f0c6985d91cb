//! The text grammar of faults, `KIND[:PARAMS][@START[+DURATION]]`: parsing within the bounds
//! of docs/reliability.md ("Bounds"), the canonical text each fault prints back as, and the
//! `--fault help` summary.

use super::{
    Fault, FaultPlan, ImuChannel, MAX_BUOYANCY_ERROR_N, MAX_CURRENT_MPS, MAX_FAULT_TIME_S,
    MAX_IMU_NOISE_SCALE, MAX_LATENCY_MS, MAX_TURBULENCE_STD_MPS, MAX_WIND_MPS, ScheduledFault,
    Sensor, SensorTarget, Window,
};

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

impl SensorTarget {
    fn parse(text: &str) -> Result<Self, String> {
        Ok(match text {
            "imu" => SensorTarget::One(Sensor::Imu),
            "depth" => SensorTarget::One(Sensor::Depth),
            "odometry" => SensorTarget::One(Sensor::Odometry),
            "battery" => SensorTarget::One(Sensor::Battery),
            "all" => SensorTarget::All,
            _ => {
                return Err(format!(
                    "unknown sensor '{text}' (expected imu, depth, odometry, battery or all)"
                ));
            }
        })
    }

    fn name(self) -> &'static str {
        match self {
            SensorTarget::One(Sensor::Imu) => "imu",
            SensorTarget::One(Sensor::Depth) => "depth",
            SensorTarget::One(Sensor::Odometry) => "odometry",
            SensorTarget::One(Sensor::Battery) => "battery",
            // Not a fault target (the parser never makes it); named for completeness.
            SensorTarget::One(Sensor::Range) => "range",
            SensorTarget::All => "all",
        }
    }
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

/// The `KIND` and `PARAMS` of one fault's text.
#[derive(Debug, Clone, Copy)]
struct Body<'a> {
    kind: &'a str,
    params: Option<&'a str>,
}

impl<'a> Body<'a> {
    /// The parameters, or an error naming the shape `what` they must have.
    fn need(self, what: &str) -> Result<&'a str, String> {
        self.params
            .ok_or_else(|| format!("{} needs :{what}", self.kind))
    }
}

impl Fault {
    /// Parses `KIND[:PARAMS]` (no window).
    fn parse(kind: &str, params: Option<&str>) -> Result<Self, String> {
        let body = Body { kind, params };
        sensor_fault(body)
            .or_else(|| range_fault(body))
            .or_else(|| physical_fault(body))
            .or_else(|| link_fault(body))
            .unwrap_or_else(|| {
                Err(format!(
                    "unknown fault kind '{kind}' (see --fault help: imu-noise, imu-bias, dropout, stale, non-finite, ray-miss, ray-false-hit, buoyancy, rotor, current, gust, loss, latency, duplicate, reorder, corrupt)"
                ))
            })
    }
}

/// A fault of the `SensorFrame`, or `None` for a kind of another layer.
fn sensor_fault(body: Body<'_>) -> Option<Result<Fault, String>> {
    let sensor = || SensorTarget::parse(body.need("SENSOR")?);
    Some(match body.kind {
        "imu-noise" => body.need("SCALE").and_then(imu_noise),
        "imu-bias" => body.need("CH=VALUE").and_then(imu_bias),
        "dropout" => sensor().map(|sensor| Fault::Dropout { sensor }),
        "stale" => sensor().map(|sensor| Fault::Stale { sensor }),
        "non-finite" => sensor().map(|sensor| Fault::NonFinite { sensor }),
        _ => return None,
    })
}

/// `imu-noise:SCALE`.
fn imu_noise(scale: &str) -> Result<Fault, String> {
    let scale = non_negative(scale, "noise scale")?;
    Ok(Fault::ImuNoise {
        scale: at_most(scale, MAX_IMU_NOISE_SCALE, "noise scale", "x the datasheet")?,
    })
}

/// `imu-bias:CH=VALUE`, the value within the channel's full scale.
fn imu_bias(params: &str) -> Result<Fault, String> {
    let (channel, value) = split_pair(params, '=', "CH=VALUE")?;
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
    Ok(Fault::ImuBias {
        channel,
        value: at_most(number(value, "bias")?, limit, "bias", unit)?,
    })
}

/// A fault of the range rays, or `None` for a kind of another layer.
fn range_fault(body: Body<'_>) -> Option<Result<Fault, String>> {
    let p = || probability(body.need("P")?);
    Some(match body.kind {
        "ray-miss" => p().map(|probability| Fault::RayMiss { probability }),
        "ray-false-hit" => p().map(|probability| Fault::RayFalseHit { probability }),
        _ => return None,
    })
}

/// A fault of the vehicle or its environment, or `None` for a kind of another layer.
fn physical_fault(body: Body<'_>) -> Option<Result<Fault, String>> {
    Some(match body.kind {
        "buoyancy" => body.need("N").and_then(buoyancy),
        "rotor" => body.need("INDEX=LOSS").and_then(rotor),
        "current" => body.need("VX,VY,VH").and_then(current),
        "gust" => body.need("VX,VY,VH[,STD]").and_then(gust),
        _ => return None,
    })
}

/// `buoyancy:N`, at most the vehicle's weight.
fn buoyancy(newtons: &str) -> Result<Fault, String> {
    Ok(Fault::Buoyancy {
        newtons: at_most(
            number(newtons, "buoyancy force")?,
            MAX_BUOYANCY_ERROR_N,
            "buoyancy force",
            "N (the vehicle's weight)",
        )?,
    })
}

/// `rotor:INDEX=LOSS`.
fn rotor(params: &str) -> Result<Fault, String> {
    let (index, loss) = split_pair(params, '=', "INDEX=LOSS")?;
    let index = match index.parse::<usize>() {
        Ok(i) if i < shared::vehicle::ROTORS.len() => i,
        _ => return Err(format!("rotor index '{index}' is not 0, 1, 2 or 3")),
    };
    let loss = probability(loss)
        .map_err(|_| format!("rotor thrust loss '{loss}' is not a fraction in [0, 1]"))?;
    Ok(Fault::Rotor { index, loss })
}

/// `current:VX,VY,VH`.
fn current(velocity: &str) -> Result<Fault, String> {
    Ok(Fault::Current {
        velocity: speed_at_most(vector(velocity, "current")?, MAX_CURRENT_MPS, "current")?,
    })
}

/// `gust:VX,VY,VH[,STD]` (no STD: no turbulence).
fn gust(text: &str) -> Result<Fault, String> {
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
    Ok(Fault::Gust {
        velocity: speed_at_most(vector(&wind.join(","), "gust")?, MAX_WIND_MPS, "gust")?,
        turbulence_std: std,
    })
}

/// A fault of the link's packets, or `None` for a kind of another layer.
fn link_fault(body: Body<'_>) -> Option<Result<Fault, String>> {
    let p = || probability(body.need("P")?);
    Some(match body.kind {
        "loss" => p().map(|probability| Fault::Loss { probability }),
        "latency" => body.need("MS").and_then(latency),
        "duplicate" => p().map(|probability| Fault::Duplicate { probability }),
        "reorder" => p().map(|probability| Fault::Reorder { probability }),
        "corrupt" => p().map(|probability| Fault::Corrupt { probability }),
        _ => return None,
    })
}

/// `latency:MS`, at most [`MAX_LATENCY_MS`].
fn latency(milliseconds: &str) -> Result<Fault, String> {
    let ms = non_negative(milliseconds, "latency")?;
    if ms > MAX_LATENCY_MS {
        return Err(format!("latency {ms} ms exceeds {MAX_LATENCY_MS} ms"));
    }
    Ok(Fault::Latency { milliseconds: ms })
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

impl Window {
    /// Parses `START[+DURATION]`.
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

impl FaultPlan {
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
