//! The geodetic origin and the local-to-global transform, as ArduPilot does without GPS: the
//! local NED frame (metres from the origin, down positive) placed at a latitude, longitude and
//! altitude, for GLOBAL_POSITION_INT, HOME_POSITION, GPS_GLOBAL_ORIGIN and global-frame
//! mission items (issue 15).
//!
//! The transform is the flat-earth (equirectangular) one ArduPilot's `Location` uses: one unit
//! of latitude (1e-7 degree) is [`METRES_PER_E7_DEGREE`] metres north, one unit of longitude
//! that times the cosine of the origin's latitude east. Inside [`MAX_OFFSET_M`] of the origin
//! (a cave is tens of metres) its error against WGS-84 is far below a voxel.

/// Metres per 1e-7 degree of latitude: the WGS-84 equatorial radius 6,378,137 m times
/// 2 pi / 360 / 1e7 (ArduPilot's `LOCATION_SCALING_FACTOR`).
pub const METRES_PER_E7_DEGREE: f32 = 0.011_131_885;
/// Farthest a position may be from the origin, m: beyond it the flat-earth transform and the
/// `f32` metres lose centimetres, and no cave is that large.
pub const MAX_OFFSET_M: f32 = 100_000.0;
/// Latitude and longitude limits, 1e-7 degree.
const MAX_LAT_E7: i32 = 900_000_000;
const MAX_LON_E7: i32 = 1_800_000_000;

/// A point on the earth: latitude and longitude in 1e-7 degree, altitude above mean sea level
/// in millimetres (MAVLink's `lat`, `lon`, `alt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GlobalPosition {
    /// Latitude, 1e-7 degree, north positive.
    pub lat_e7: i32,
    /// Longitude, 1e-7 degree, east positive, in [-180, 180) degrees.
    pub lon_e7: i32,
    /// Altitude above mean sea level, mm.
    pub alt_mm: i32,
}

/// Why a position or an origin was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeoError {
    /// Latitude beyond +-90 degrees or longitude beyond +-180 degrees.
    OutOfRange,
    /// A coordinate is NaN or infinite.
    NotFinite,
    /// Farther than [`MAX_OFFSET_M`] from the origin.
    TooFar,
}

impl core::fmt::Display for GeoError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            GeoError::OutOfRange => f.write_str("latitude or longitude out of range"),
            GeoError::NotFinite => f.write_str("a coordinate is not finite"),
            GeoError::TooFar => write!(f, "farther than {MAX_OFFSET_M} m from the origin"),
        }
    }
}

/// Where the local frame's origin is on the earth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    position: GlobalPosition,
    /// Metres east per unit of longitude at the origin's latitude.
    metres_per_lon_unit: f32,
}

impl Default for GeoOrigin {
    /// ArduPilot SITL's default home (CMAC, Canberra Model Aircraft Club: -35.3632621,
    /// 149.1652374, 584 m), which ground-station users of SITL know.
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl GeoOrigin {
    /// The default origin ([`GeoOrigin::default`]).
    pub const DEFAULT: GeoOrigin = GeoOrigin {
        position: GlobalPosition {
            lat_e7: -353_632_621,
            lon_e7: 1_491_652_374,
            alt_mm: 584_000,
        },
        // cos(-35.3632621 degrees) = 0.815_499_06
        metres_per_lon_unit: METRES_PER_E7_DEGREE * 0.815_499_06,
    };

    /// An origin at `position`, or why not.
    pub fn new(position: GlobalPosition) -> Result<Self, GeoError> {
        if !(-MAX_LAT_E7..=MAX_LAT_E7).contains(&position.lat_e7)
            || !(-MAX_LON_E7..=MAX_LON_E7).contains(&position.lon_e7)
        {
            return Err(GeoError::OutOfRange);
        }
        let lat_rad = position.lat_e7 as f32 * 1e-7 * core::f32::consts::PI / 180.0;
        Ok(Self {
            position,
            metres_per_lon_unit: METRES_PER_E7_DEGREE * libm::cosf(lat_rad),
        })
    }

    /// The origin's position.
    pub fn position(&self) -> GlobalPosition {
        self.position
    }

    /// The global position of the local point `ned_m` (north, east, down, metres).
    pub fn to_global(&self, ned_m: [f32; 3]) -> Result<GlobalPosition, GeoError> {
        let [north, east, down] = ned_m;
        if !(north.is_finite() && east.is_finite() && down.is_finite()) {
            return Err(GeoError::NotFinite);
        }
        if libm::hypotf(north, east) > MAX_OFFSET_M || down.abs() > MAX_OFFSET_M {
            return Err(GeoError::TooFar);
        }
        let lat =
            i64::from(self.position.lat_e7) + libm::roundf(north / METRES_PER_E7_DEGREE) as i64;
        let lon_offset = if self.metres_per_lon_unit > 1e-9 {
            libm::roundf(east / self.metres_per_lon_unit) as i64
        } else {
            0
        };
        let lat = lat.clamp(-i64::from(MAX_LAT_E7), i64::from(MAX_LAT_E7));
        // Longitude wraps at the antimeridian into [-180, 180).
        let span = 2 * i64::from(MAX_LON_E7);
        let lon = (i64::from(self.position.lon_e7) + lon_offset + i64::from(MAX_LON_E7))
            .rem_euclid(span)
            - i64::from(MAX_LON_E7);
        let alt = i64::from(self.position.alt_mm) - libm::roundf(down * 1000.0) as i64;
        Ok(GlobalPosition {
            lat_e7: lat as i32,
            lon_e7: lon as i32,
            alt_mm: alt.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32,
        })
    }

    /// The local point (north, east, down, metres) of `global`, or why not.
    pub fn to_local(&self, global: GlobalPosition) -> Result<[f32; 3], GeoError> {
        if !(-MAX_LAT_E7..=MAX_LAT_E7).contains(&global.lat_e7)
            || !(-MAX_LON_E7..=MAX_LON_E7).contains(&global.lon_e7)
        {
            return Err(GeoError::OutOfRange);
        }
        let d_lat = i64::from(global.lat_e7) - i64::from(self.position.lat_e7);
        let span = 2 * i64::from(MAX_LON_E7);
        // The shorter way round in longitude.
        let d_lon = (i64::from(global.lon_e7) - i64::from(self.position.lon_e7)
            + i64::from(MAX_LON_E7))
        .rem_euclid(span)
            - i64::from(MAX_LON_E7);
        let north = d_lat as f32 * METRES_PER_E7_DEGREE;
        let east = d_lon as f32 * self.metres_per_lon_unit;
        let down = (i64::from(self.position.alt_mm) - i64::from(global.alt_mm)) as f32 / 1000.0;
        if libm::hypotf(north, east) > MAX_OFFSET_M || down.abs() > MAX_OFFSET_M {
            return Err(GeoError::TooFar);
        }
        Ok([north, east, down])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn origin(lat_deg: f64, lon_deg: f64) -> GeoOrigin {
        GeoOrigin::new(GlobalPosition {
            lat_e7: (lat_deg * 1e7) as i32,
            lon_e7: (lon_deg * 1e7) as i32,
            alt_mm: 10_000,
        })
        .unwrap()
    }

    #[test]
    fn the_default_origin_is_what_new_computes_for_it() {
        let computed = GeoOrigin::new(GeoOrigin::DEFAULT.position()).unwrap();
        let ratio = computed.metres_per_lon_unit / GeoOrigin::DEFAULT.metres_per_lon_unit;
        assert!((ratio - 1.0).abs() < 1e-6, "{ratio}");
    }

    #[test]
    fn one_degree_of_latitude_is_111_km_and_longitude_shrinks_with_the_cosine() {
        let o = origin(0.0, 0.0);
        let north = o.to_global([111_318.8 / 10.0, 0.0, 0.0]).unwrap();
        assert!((north.lat_e7 - 1_000_000).abs() <= 1, "{north:?}");
        let sixty = origin(60.0, 10.0);
        let east = sixty.to_global([0.0, 1000.0, 0.0]).unwrap();
        // At 60 degrees a unit of longitude is half as long: 1 km east is 2 x 1 km / 0.0111 m.
        let expected = (1000.0 / (METRES_PER_E7_DEGREE as f64 * 0.5)) as i32;
        assert!(
            (east.lon_e7 - 100_000_000 - expected).abs() <= 2,
            "{east:?}"
        );
        // Down is below: altitude falls.
        assert_eq!(o.to_global([0.0, 0.0, 2.5]).unwrap().alt_mm, 10_000 - 2_500);
    }

    #[test]
    fn global_and_local_round_trip_within_a_centimetre_in_a_cave() {
        for o in [
            origin(-35.36, 149.17),
            origin(20.21, -87.46),
            origin(78.2, 15.6),
        ] {
            for p in [[0.0, 0.0, 0.0], [12.3, -45.6, 7.8], [-250.0, 300.0, -20.0]] {
                let back = o.to_local(o.to_global(p).unwrap()).unwrap();
                for (a, b) in p.iter().zip(back) {
                    // A unit of latitude is 11 mm: rounding to it bounds the error.
                    assert!((a - b).abs() < 0.006, "{p:?} -> {back:?}");
                }
            }
        }
    }

    #[test]
    fn longitude_wraps_at_the_antimeridian() {
        let o = origin(0.0, 179.9999);
        let east = o.to_global([100.0, 100.0, 0.0]).unwrap();
        assert!(east.lon_e7 < -1_799_990_000, "{east:?}");
        let back = o.to_local(east).unwrap();
        assert!((back[1] - 100.0).abs() < 0.02, "{back:?}");
    }

    #[test]
    fn bad_origins_and_points_are_refused_by_reason() {
        let bad = GlobalPosition {
            lat_e7: 900_000_001,
            lon_e7: 0,
            alt_mm: 0,
        };
        assert_eq!(GeoOrigin::new(bad), Err(GeoError::OutOfRange));
        let o = origin(10.0, 10.0);
        assert_eq!(o.to_local(bad), Err(GeoError::OutOfRange));
        assert_eq!(o.to_global([f32::NAN, 0.0, 0.0]), Err(GeoError::NotFinite));
        assert_eq!(o.to_global([2e5, 0.0, 0.0]), Err(GeoError::TooFar));
        // A mission goal 200 km away (issue 13's case) cannot become a local target.
        let far = GlobalPosition {
            lat_e7: 100_000_000 + 18_000_000,
            lon_e7: 100_000_000,
            alt_mm: 10_000,
        };
        assert_eq!(o.to_local(far), Err(GeoError::TooFar));
    }
}
