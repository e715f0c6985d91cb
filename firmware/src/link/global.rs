//! The global-frame messages ground stations need to put the vehicle on a map (issue 15):
//! GLOBAL_POSITION_INT from the estimate, GPS_GLOBAL_ORIGIN and HOME_POSITION, built from
//! the geodetic origin ([`crate::geo`]) as ArduPilot does without GPS; and the local target of
//! a global-frame mission item.

use crate::geo::{GeoError, GeoOrigin, GlobalPosition};
use shared::mavlink::aqwua::{
    GLOBAL_POSITION_INT_DATA, GPS_GLOBAL_ORIGIN_DATA, HOME_POSITION_DATA, MavFrame,
};

/// Scale of local-frame x, y in MISSION_ITEM_INT and COMMAND_INT: int32 = metres * 1e4.
pub const LOCAL_POSITION_SCALE: f32 = 1.0e4;
/// GLOBAL_POSITION_INT's `hdg` when the heading is unknown.
pub const HEADING_UNKNOWN: u16 = u16::MAX;

/// Where the vehicle was armed: the local point and its global position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    /// Local NED position, m.
    pub ned_m: [f32; 3],
    /// The same point on the earth.
    pub global: GlobalPosition,
}

impl Home {
    /// Home at the local point `ned_m` (the position at arming), or why not.
    pub fn at(origin: &GeoOrigin, ned_m: [f32; 3]) -> Result<Self, GeoError> {
        Ok(Self {
            ned_m,
            global: origin.to_global(ned_m)?,
        })
    }

    /// Home at the origin itself (before the first arming).
    pub fn origin(origin: &GeoOrigin) -> Self {
        Self {
            ned_m: [0.0; 3],
            global: origin.position(),
        }
    }
}

/// Heading of a body-to-NED quaternion (Hamilton, scalar first), centidegrees in [0, 36000).
pub fn heading_cdeg(attitude: [f32; 4]) -> u16 {
    let [w, x, y, z] = attitude;
    let yaw = libm::atan2f(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
    if !yaw.is_finite() {
        return HEADING_UNKNOWN;
    }
    let cdeg = libm::roundf(yaw.to_degrees() * 100.0) as i32;
    cdeg.rem_euclid(36_000) as u16
}

/// Centimetres per second of a velocity component, saturated to `i16`.
fn cm_per_s(v: f32) -> i16 {
    if v.is_finite() {
        libm::roundf(v * 100.0).clamp(f32::from(i16::MIN), f32::from(i16::MAX)) as i16
    } else {
        0
    }
}

/// GLOBAL_POSITION_INT of the estimate (`position_ned_m`, `velocity_ned_mps`, `attitude`),
/// with `relative_alt` above `home`; `None` when the position has no global form (not
/// finite, or beyond [`crate::geo::MAX_OFFSET_M`]).
pub fn global_position_int(
    time_boot_ms: u32,
    origin: &GeoOrigin,
    home: &Home,
    position_ned_m: [f32; 3],
    velocity_ned_mps: [f32; 3],
    attitude: [f32; 4],
) -> Option<GLOBAL_POSITION_INT_DATA> {
    let global = origin.to_global(position_ned_m).ok()?;
    let [vx, vy, vz] = velocity_ned_mps;
    Some(GLOBAL_POSITION_INT_DATA {
        time_boot_ms,
        lat: global.lat_e7,
        lon: global.lon_e7,
        alt: global.alt_mm,
        relative_alt: global.alt_mm.saturating_sub(home.global.alt_mm),
        vx: cm_per_s(vx),
        vy: cm_per_s(vy),
        vz: cm_per_s(vz),
        hdg: heading_cdeg(attitude),
    })
}

/// GPS_GLOBAL_ORIGIN of `origin`.
pub fn gps_global_origin(origin: &GeoOrigin, time_usec: u64) -> GPS_GLOBAL_ORIGIN_DATA {
    let p = origin.position();
    GPS_GLOBAL_ORIGIN_DATA {
        latitude: p.lat_e7,
        longitude: p.lon_e7,
        altitude: p.alt_mm,
        time_usec,
    }
}

/// HOME_POSITION of `home` (no approach vector, level attitude).
pub fn home_position(home: &Home, time_usec: u64) -> HOME_POSITION_DATA {
    let [x, y, z] = home.ned_m;
    HOME_POSITION_DATA {
        latitude: home.global.lat_e7,
        longitude: home.global.lon_e7,
        altitude: home.global.alt_mm,
        x,
        y,
        z,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec,
    }
}

/// Why a mission item's coordinates have no local target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemFrameError {
    /// A frame other than the local and the global ones below.
    Unsupported,
    /// The point is not on the map's earth ([`GeoError`]).
    Geo(GeoError),
}

impl core::fmt::Display for ItemFrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ItemFrameError::Unsupported => f.write_str("unsupported coordinate frame"),
            ItemFrameError::Geo(e) => write!(f, "{e}"),
        }
    }
}

/// The local NED target of a MISSION_ITEM_INT / COMMAND_INT position: `x`, `y` as sent (1e-7
/// degree in the global frames, 1e-4 m in MAV_FRAME_LOCAL_NED), `z` in metres (altitude above
/// mean sea level in MAV_FRAME_GLOBAL_INT, above home in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, down
/// in MAV_FRAME_LOCAL_NED). The `_INT` frames are deprecated synonyms that ground stations
/// still send, so both spellings are read.
#[allow(deprecated)]
pub fn item_target(
    origin: &GeoOrigin,
    home: &Home,
    frame: MavFrame,
    x: i32,
    y: i32,
    z: f32,
) -> Result<[f32; 3], ItemFrameError> {
    if !z.is_finite() {
        return Err(ItemFrameError::Geo(GeoError::NotFinite));
    }
    let altitude_mm = |metres: f32| libm::roundf(metres * 1000.0) as i32;
    let global = |alt_mm: i32| GlobalPosition {
        lat_e7: x,
        lon_e7: y,
        alt_mm,
    };
    match frame {
        MavFrame::MAV_FRAME_LOCAL_NED => Ok([
            x as f32 / LOCAL_POSITION_SCALE,
            y as f32 / LOCAL_POSITION_SCALE,
            z,
        ]),
        MavFrame::MAV_FRAME_GLOBAL_INT | MavFrame::MAV_FRAME_GLOBAL => origin
            .to_local(global(altitude_mm(z)))
            .map_err(ItemFrameError::Geo),
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT => {
            let alt = home.global.alt_mm.saturating_add(altitude_mm(z));
            origin.to_local(global(alt)).map_err(ItemFrameError::Geo)
        }
        _ => Err(ItemFrameError::Unsupported),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn yaw(deg: f32) -> [f32; 4] {
        let half = deg.to_radians() / 2.0;
        [libm::cosf(half), 0.0, 0.0, libm::sinf(half)]
    }

    #[test]
    fn heading_is_the_yaw_in_centidegrees_from_north() {
        assert_eq!(heading_cdeg(yaw(0.0)), 0);
        assert_eq!(heading_cdeg(yaw(90.0)), 9_000);
        assert_eq!(heading_cdeg(yaw(-90.0)), 27_000);
        assert_eq!(heading_cdeg(yaw(179.99)), 17_999);
        assert_eq!(heading_cdeg([f32::NAN; 4]), HEADING_UNKNOWN);
    }

    #[test]
    fn the_global_position_follows_the_estimate_and_is_relative_to_home() {
        let origin = GeoOrigin::default();
        let home = Home::at(&origin, [1.0, 2.0, -3.0]).unwrap();
        let m = global_position_int(
            500,
            &origin,
            &home,
            [1.0, 2.0, -5.0],
            [0.5, -0.25, 1.0],
            yaw(45.0),
        )
        .unwrap();
        assert_eq!(m.time_boot_ms, 500);
        assert_eq!((m.lat, m.lon), (home.global.lat_e7, home.global.lon_e7));
        assert_eq!(m.alt, origin.position().alt_mm + 5_000);
        assert_eq!(m.relative_alt, 2_000);
        assert_eq!((m.vx, m.vy, m.vz), (50, -25, 100));
        assert_eq!(m.hdg, 4_500);
        assert!(
            global_position_int(0, &origin, &home, [f32::NAN; 3], [0.0; 3], yaw(0.0)).is_none()
        );
    }

    #[test]
    fn origin_and_home_messages_carry_their_points() {
        let origin = GeoOrigin::default();
        let o = gps_global_origin(&origin, 7);
        assert_eq!(
            (o.latitude, o.longitude, o.altitude, o.time_usec),
            (-353_632_621, 1_491_652_374, 584_000, 7)
        );
        let home = Home::at(&origin, [0.0, 0.0, 1.5]).unwrap();
        let h = home_position(&home, 9);
        assert_eq!(h.altitude, 584_000 - 1_500);
        assert_eq!((h.x, h.y, h.z), (0.0, 0.0, 1.5));
        assert_eq!(h.q, [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(Home::origin(&origin).global, origin.position());
    }

    #[test]
    #[allow(deprecated)]
    fn global_mission_items_land_on_their_local_points() {
        let origin = GeoOrigin::default();
        let home = Home::at(&origin, [0.0, 0.0, -2.0]).unwrap();
        let target = [12.0, -7.5, -1.0];
        let g = origin.to_global(target).unwrap();
        let amsl = g.alt_mm as f32 / 1000.0;
        let local = item_target(
            &origin,
            &home,
            MavFrame::MAV_FRAME_GLOBAL_INT,
            g.lat_e7,
            g.lon_e7,
            amsl,
        )
        .unwrap();
        let relative = item_target(
            &origin,
            &home,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            g.lat_e7,
            g.lon_e7,
            // 1 m above the origin is 1 m below home (2 m above the origin).
            -1.0,
        )
        .unwrap();
        for got in [local, relative] {
            for (a, b) in got.iter().zip(target) {
                assert!((a - b).abs() < 0.01, "{got:?}");
            }
        }
        let local = item_target(
            &origin,
            &home,
            MavFrame::MAV_FRAME_LOCAL_NED,
            12_000,
            -75_000,
            -1.0,
        )
        .unwrap();
        for (a, b) in local.iter().zip([1.2, -7.5, -1.0]) {
            assert!((a - b).abs() < 1e-5, "{local:?}");
        }
        assert_eq!(
            item_target(&origin, &home, MavFrame::MAV_FRAME_BODY_FRD, 0, 0, 0.0),
            Err(ItemFrameError::Unsupported)
        );
        assert_eq!(
            item_target(&origin, &home, MavFrame::MAV_FRAME_GLOBAL_INT, 0, 0, 0.0),
            Err(ItemFrameError::Geo(GeoError::TooFar))
        );
    }
}
