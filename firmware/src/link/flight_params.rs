//! [`ParameterTable`] over the flight stack's [`FlightParams`]: every tunable gain under a
//! MAVLink name of at most 16 characters, with bounds.
//!
//! Names: `AIR_` / `WAT_` prefix for the medium, then `POS_KP_X` .. `POS_KD_Z` (position
//! loop, paper eq. 2), `ATT_KP` and `ATT_KD_X` .. `ATT_KD_Z` (attitude loop, eq. C1), `VC`
//! (cruise speed of the trajectory generator, Section II-A), `MAX_TILT`, `POS_KI_X` ..
//! `POS_KI_Z` and `POS_I_MAX` (the position loop's integral gain and limit); then the
//! medium-independent `MAX_BODY_RATE` and `FRC_RATE_TAU`. `FRC_RATE_TAU` (time constant of
//! the thrust-vector derivative filter) is read-only: the position controller takes it once
//! at start-up. The failsafe settings (`crate::failsafe::FailsafeParams`) follow:
//! `FS_BATT_ENERGY` (usable battery energy, J), `FS_ENERGY_RES` (fraction kept in reserve),
//! `FS_GCS_TIMEOUT` (s) and `FS_GCS_ACTION` (0 continue, 1 hold, 2 return to start; only
//! those exact values are accepted). Last the geodetic origin of the local frame
//! (`FlightParams::origin`): `ORIGIN_LAT` and `ORIGIN_LON` in degrees, `ORIGIN_ALT` in metres
//! above mean sea level. They travel as `REAL32` like every parameter, which every ground
//! station reads, and so carry the origin to the nearest `f32` degree (0.4 m at 35 deg, 1.7 m
//! near 180 deg of longitude): SET_GPS_GLOBAL_ORIGIN sets it exactly (to 1e-7 degree, 1 mm),
//! and the persistent record keeps it exactly (`crate::storage`).

use super::params::{ParamError, ParameterTable};
use crate::failsafe::GcsLossAction;
use crate::geo::{GeoOrigin, GlobalPosition};
use crate::params::{FlightParams, MediumGains};

/// Description of one parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// MAVLink name.
    pub name: &'static str,
    /// Smallest accepted value.
    pub min: f32,
    /// Largest accepted value.
    pub max: f32,
    /// Whether PARAM_SET may change it.
    pub writable: bool,
}

const fn spec(name: &'static str, min: f32, max: f32) -> ParamSpec {
    ParamSpec {
        name,
        min,
        max,
        writable: true,
    }
}

/// Position gain bounds: `K_p` in 1/s^2, `K_d` in 1/s.
const POSITION_GAIN_MAX: f32 = 50.0;
/// Attitude `k_p` bound, N m.
const ATTITUDE_KP_MAX: f32 = 200.0;
/// Attitude `K_d` bound, N m s/rad.
const ATTITUDE_KD_MAX: f32 = 20.0;
/// Cruise speed bounds, m/s.
const CRUISE_SPEED_RANGE: (f32, f32) = (0.05, 5.0);
/// Tilt bounds, rad (below 90 degrees: the thrust must keep an upward component).
const MAX_TILT_RANGE: (f32, f32) = (0.05, 1.4);
/// Integral gain bound, 1/s^3 (the loop is stable below `K_p K_d`; the defaults are 1).
const INTEGRAL_GAIN_MAX: f32 = 20.0;
/// Integral limit bound, m/s^2 (about g: more is not a model error but a failure).
const INTEGRAL_LIMIT_MAX: f32 = 10.0;

/// Parameters per medium, in table order.
const PER_MEDIUM: usize = 16;
/// Index of the first failsafe parameter.
const FAILSAFE_FIRST: usize = 2 * PER_MEDIUM + 2;
/// Index of `FS_GCS_ACTION` (an enumeration, not a field of `f32`).
const GCS_ACTION_INDEX: usize = FAILSAFE_FIRST + 3;
/// Index of `ORIGIN_LAT`; `ORIGIN_LON` and `ORIGIN_ALT` follow (integers of
/// `GlobalPosition`, not fields of `f32`).
pub const ORIGIN_FIRST: usize = FAILSAFE_FIRST + 4;
/// Number of parameters.
pub const FLIGHT_PARAM_COUNT: usize = ORIGIN_FIRST + 3;
/// Origin altitude bounds, m above mean sea level (the shore of the Dead Sea is at -430 m).
const ORIGIN_ALT_RANGE_M: (f32, f32) = (-1_000.0, 10_000.0);

macro_rules! medium_specs {
    ($p:literal) => {
        [
            spec(concat!($p, "POS_KP_X"), 0.0, POSITION_GAIN_MAX),
            spec(concat!($p, "POS_KP_Y"), 0.0, POSITION_GAIN_MAX),
            spec(concat!($p, "POS_KP_Z"), 0.0, POSITION_GAIN_MAX),
            spec(concat!($p, "POS_KD_X"), 0.0, POSITION_GAIN_MAX),
            spec(concat!($p, "POS_KD_Y"), 0.0, POSITION_GAIN_MAX),
            spec(concat!($p, "POS_KD_Z"), 0.0, POSITION_GAIN_MAX),
            spec(concat!($p, "ATT_KP"), 0.0, ATTITUDE_KP_MAX),
            spec(concat!($p, "ATT_KD_X"), 0.0, ATTITUDE_KD_MAX),
            spec(concat!($p, "ATT_KD_Y"), 0.0, ATTITUDE_KD_MAX),
            spec(concat!($p, "ATT_KD_Z"), 0.0, ATTITUDE_KD_MAX),
            spec(
                concat!($p, "VC"),
                CRUISE_SPEED_RANGE.0,
                CRUISE_SPEED_RANGE.1,
            ),
            spec(concat!($p, "MAX_TILT"), MAX_TILT_RANGE.0, MAX_TILT_RANGE.1),
            spec(concat!($p, "POS_KI_X"), 0.0, INTEGRAL_GAIN_MAX),
            spec(concat!($p, "POS_KI_Y"), 0.0, INTEGRAL_GAIN_MAX),
            spec(concat!($p, "POS_KI_Z"), 0.0, INTEGRAL_GAIN_MAX),
            spec(concat!($p, "POS_I_MAX"), 0.0, INTEGRAL_LIMIT_MAX),
        ]
    };
}

const AIR_SPECS: [ParamSpec; PER_MEDIUM] = medium_specs!("AIR_");
const WATER_SPECS: [ParamSpec; PER_MEDIUM] = medium_specs!("WAT_");

/// Every parameter, in index order.
pub static FLIGHT_PARAM_SPECS: [ParamSpec; FLIGHT_PARAM_COUNT] = {
    let mut all = [spec("", 0.0, 0.0); FLIGHT_PARAM_COUNT];
    let mut i = 0;
    while i < PER_MEDIUM {
        all[i] = AIR_SPECS[i];
        all[PER_MEDIUM + i] = WATER_SPECS[i];
        i += 1;
    }
    all[2 * PER_MEDIUM] = spec("MAX_BODY_RATE", 0.1, 20.0);
    all[2 * PER_MEDIUM + 1] = ParamSpec {
        name: "FRC_RATE_TAU",
        min: 0.0,
        max: 1.0,
        writable: false,
    };
    all[FAILSAFE_FIRST] = spec("FS_BATT_ENERGY", 1.0e3, 1.0e8);
    all[FAILSAFE_FIRST + 1] = spec("FS_ENERGY_RES", 0.0, 0.9);
    all[FAILSAFE_FIRST + 2] = spec("FS_GCS_TIMEOUT", 0.5, 120.0);
    all[GCS_ACTION_INDEX] = spec("FS_GCS_ACTION", 0.0, 2.0);
    all[ORIGIN_FIRST] = spec("ORIGIN_LAT", -90.0, 90.0);
    all[ORIGIN_FIRST + 1] = spec("ORIGIN_LON", -180.0, 180.0);
    all[ORIGIN_FIRST + 2] = spec("ORIGIN_ALT", ORIGIN_ALT_RANGE_M.0, ORIGIN_ALT_RANGE_M.1);
    all
};

/// Origin parameter `index` (`0..3`: latitude and longitude in degrees, altitude in m).
fn origin_get(origin: &GlobalPosition, index: usize) -> Option<f32> {
    match index {
        0 => Some((f64::from(origin.lat_e7) * 1e-7) as f32),
        1 => Some((f64::from(origin.lon_e7) * 1e-7) as f32),
        2 => Some((f64::from(origin.alt_mm) * 1e-3) as f32),
        _ => None,
    }
}

/// Writes origin parameter `index` (in range, checked by the caller) into `origin`.
fn origin_set(origin: &mut GlobalPosition, index: usize, value: f32) -> Result<(), ParamError> {
    let scaled = |scale: f64| libm::round(f64::from(value) * scale) as i32;
    let mut moved = *origin;
    match index {
        0 => moved.lat_e7 = scaled(1e7),
        1 => moved.lon_e7 = scaled(1e7),
        2 => moved.alt_mm = scaled(1e3),
        _ => return Err(ParamError::UnknownIndex),
    }
    GeoOrigin::new(moved).map_err(|_| ParamError::OutOfRange)?;
    *origin = moved;
    Ok(())
}

/// The field of medium parameter `index` (`0..PER_MEDIUM`).
fn medium_field(gains: &mut MediumGains, index: usize) -> Option<&mut f32> {
    let position = &mut gains.position;
    let attitude = &mut gains.attitude;
    match index {
        0..=2 => position.kp.get_mut(index),
        3..=5 => position.kd.get_mut(index - 3),
        6 => Some(&mut attitude.kp),
        7..=9 => attitude.kd.get_mut(index - 7),
        10 => Some(&mut gains.cruise_speed),
        11 => Some(&mut gains.max_tilt),
        12..=14 => position.ki.get_mut(index - 12),
        15 => Some(&mut position.integral_limit),
        _ => None,
    }
}

/// The field of parameter `index` (the same order as [`FLIGHT_PARAM_SPECS`]).
fn field(params: &mut FlightParams, index: usize) -> Option<&mut f32> {
    match index {
        i if i < PER_MEDIUM => medium_field(&mut params.air, i),
        i if i < 2 * PER_MEDIUM => medium_field(&mut params.water, i - PER_MEDIUM),
        i if i == 2 * PER_MEDIUM => Some(&mut params.max_body_rate),
        i if i == 2 * PER_MEDIUM + 1 => Some(&mut params.force_rate_filter),
        i if i == FAILSAFE_FIRST => Some(&mut params.failsafe.battery_energy_j),
        i if i == FAILSAFE_FIRST + 1 => Some(&mut params.failsafe.energy_reserve),
        i if i == FAILSAFE_FIRST + 2 => Some(&mut params.failsafe.gcs_timeout_s),
        _ => None,
    }
}

impl ParameterTable for FlightParams {
    fn count(&self) -> u16 {
        FLIGHT_PARAM_COUNT as u16
    }

    fn name(&self, index: u16) -> Option<&str> {
        FLIGHT_PARAM_SPECS.get(usize::from(index)).map(|s| s.name)
    }

    fn get(&self, index: u16) -> Option<f32> {
        if usize::from(index) == GCS_ACTION_INDEX {
            return Some(self.failsafe.gcs_action as u8 as f32);
        }
        if let Some(i) = usize::from(index).checked_sub(ORIGIN_FIRST) {
            return origin_get(&self.origin, i);
        }
        let mut copy = *self;
        field(&mut copy, usize::from(index)).map(|value| *value)
    }

    fn index_of(&self, name: &str) -> Option<u16> {
        FLIGHT_PARAM_SPECS
            .iter()
            .position(|s| s.name == name)
            .and_then(|i| u16::try_from(i).ok())
    }

    fn set(&mut self, index: u16, value: f32) -> Result<f32, ParamError> {
        let spec = FLIGHT_PARAM_SPECS
            .get(usize::from(index))
            .ok_or(ParamError::UnknownIndex)?;
        if !spec.writable {
            return Err(ParamError::ReadOnly);
        }
        if !(spec.min..=spec.max).contains(&value) {
            return Err(ParamError::OutOfRange);
        }
        if usize::from(index) == GCS_ACTION_INDEX {
            self.failsafe.gcs_action =
                GcsLossAction::from_param(value).ok_or(ParamError::OutOfRange)?;
            return Ok(value);
        }
        if let Some(i) = usize::from(index).checked_sub(ORIGIN_FIRST) {
            origin_set(&mut self.origin, i, value)?;
            return origin_get(&self.origin, i).ok_or(ParamError::UnknownIndex);
        }
        let slot = field(self, usize::from(index)).ok_or(ParamError::UnknownIndex)?;
        *slot = value;
        Ok(value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::params::PARAM_ID_LEN;

    #[test]
    fn names_are_unique_short_and_index_back() {
        let p = FlightParams::default();
        assert_eq!(usize::from(p.count()), FLIGHT_PARAM_COUNT);
        for i in 0..p.count() {
            let name = p.name(i).unwrap();
            assert!(!name.is_empty() && name.len() <= PARAM_ID_LEN, "{name}");
            assert!(name.is_ascii());
            assert_eq!(p.index_of(name), Some(i), "{name}");
            assert!(p.get(i).unwrap().is_finite());
        }
        assert_eq!(p.name(p.count()), None);
        assert_eq!(p.get(p.count()), None);
        assert_eq!(p.index_of("NO_SUCH_PARAM"), None);
    }

    #[test]
    fn every_parameter_is_its_own_field_and_defaults_are_in_bounds() {
        let defaults = FlightParams::default();
        for i in 0..defaults.count() {
            let s = FLIGHT_PARAM_SPECS[usize::from(i)];
            let value = defaults.get(i).unwrap();
            assert!((s.min..=s.max).contains(&value), "{} = {value}", s.name);
            let mut p = defaults;
            if usize::from(i) == GCS_ACTION_INDEX || usize::from(i) >= ORIGIN_FIRST {
                // The enumeration and the origin's integers: their own tests check them.
                continue;
            }
            // Writing one field through the table changes that field and no other.
            let mut copy = p;
            *field(&mut copy, usize::from(i)).unwrap() = -123.0;
            assert_ne!(copy, defaults, "{} reaches no field", s.name);
            for j in 0..p.count() {
                let expected = if j == i {
                    -123.0
                } else {
                    defaults.get(j).unwrap()
                };
                assert_eq!(copy.get(j), Some(expected), "{} vs {}", s.name, j);
            }
            if s.writable {
                let new = 0.5 * (s.min + s.max);
                assert_eq!(p.set(i, new), Ok(new));
                assert_eq!(p.get(i), Some(new));
            } else {
                assert_eq!(p.set(i, value), Err(ParamError::ReadOnly));
            }
        }
    }

    #[test]
    fn names_map_to_the_documented_fields() {
        let mut p = FlightParams::default();
        let idx = |p: &FlightParams, n: &str| p.index_of(n).unwrap();
        let i = idx(&p, "AIR_POS_KP_X");
        p.set(i, 4.5).unwrap();
        assert_eq!(p.air.position.kp[0], 4.5);
        let i = idx(&p, "WAT_ATT_KD_Z");
        p.set(i, 1.25).unwrap();
        assert_eq!(p.water.attitude.kd[2], 1.25);
        let i = idx(&p, "WAT_VC");
        p.set(i, 0.75).unwrap();
        assert_eq!(p.water.cruise_speed, 0.75);
        let i = idx(&p, "WAT_POS_KI_Z");
        p.set(i, 0.5).unwrap();
        assert_eq!(p.water.position.ki[2], 0.5);
        let i = idx(&p, "AIR_POS_I_MAX");
        p.set(i, 1.5).unwrap();
        assert_eq!(p.air.position.integral_limit, 1.5);
        let i = idx(&p, "MAX_BODY_RATE");
        p.set(i, 2.5).unwrap();
        assert_eq!(p.max_body_rate, 2.5);
    }

    #[test]
    fn out_of_range_and_non_finite_writes_are_refused() {
        let mut p = FlightParams::default();
        let i = p.index_of("AIR_VC").unwrap();
        for bad in [f32::NAN, f32::INFINITY, -1.0, 100.0] {
            assert_eq!(p.set(i, bad), Err(ParamError::OutOfRange));
        }
        assert_eq!(p, FlightParams::default());
        assert_eq!(p.set(999, 1.0), Err(ParamError::UnknownIndex));
    }

    #[test]
    fn the_origin_parameters_read_and_write_the_origin_in_degrees_and_metres() {
        let mut p = FlightParams::default();
        let (lat, lon, alt) = (
            p.index_of("ORIGIN_LAT").unwrap(),
            p.index_of("ORIGIN_LON").unwrap(),
            p.index_of("ORIGIN_ALT").unwrap(),
        );
        // The default, CMAC: -35.3632621, 149.1652374, 584 m.
        assert!((p.get(lat).unwrap() + 35.363_262).abs() < 1e-5);
        assert!((p.get(lon).unwrap() - 149.165_24).abs() < 2e-5);
        assert_eq!(p.get(alt), Some(584.0));
        // Wadi Rum's Lawrence's Spring: 29.5725 N, 35.4195 E, 1,040 m.
        assert_eq!(p.set(lat, 29.5725), Ok(29.5725));
        assert_eq!(p.set(lon, 35.4195), Ok(35.4195));
        assert_eq!(p.set(alt, 1040.0), Ok(1040.0));
        // To the f32 nearest the degrees: its spacing at 29.6 and 35.4 is 19 and 38 units of
        // 1e-7 degree (2 mm and 4 mm).
        assert!(
            (p.origin.lat_e7 - 295_725_000).abs() <= 19,
            "{:?}",
            p.origin
        );
        assert!(
            (p.origin.lon_e7 - 354_195_000).abs() <= 38,
            "{:?}",
            p.origin
        );
        assert_eq!(p.origin.alt_mm, 1_040_000);
        // Below sea level, to the millimetre.
        assert_eq!(p.set(alt, -430.5), Ok(-430.5));
        assert_eq!(p.origin.alt_mm, -430_500);
        let before = p;
        for (index, bad) in [(lat, 90.5), (lon, -181.0), (alt, 20_000.0), (lat, f32::NAN)] {
            assert_eq!(p.set(index, bad), Err(ParamError::OutOfRange), "{bad}");
        }
        assert_eq!(p, before);
    }

    #[test]
    fn gcs_loss_action_takes_exactly_its_three_values() {
        let mut p = FlightParams::default();
        let i = p.index_of("FS_GCS_ACTION").unwrap();
        assert_eq!(
            p.get(i),
            Some(0.0),
            "continue by default: a cave has no link"
        );
        for (value, action) in [
            (1.0, GcsLossAction::Hold),
            (2.0, GcsLossAction::ReturnToStart),
            (0.0, GcsLossAction::Continue),
        ] {
            assert_eq!(p.set(i, value), Ok(value));
            assert_eq!(p.failsafe.gcs_action, action);
            assert_eq!(p.get(i), Some(value));
        }
        for bad in [0.5, 1.5, -1.0, 3.0, f32::NAN] {
            assert_eq!(p.set(i, bad), Err(ParamError::OutOfRange), "{bad}");
        }
        assert_eq!(p, FlightParams::default());
        let r = p.index_of("FS_ENERGY_RES").unwrap();
        assert_eq!(p.set(r, 0.25), Ok(0.25));
        assert_eq!(p.failsafe.energy_reserve, 0.25);
    }
}
