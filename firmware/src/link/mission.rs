//! MAVLink mission protocol: upload (MISSION_COUNT -> MISSION_REQUEST_INT per item ->
//! MISSION_ITEM_INT -> MISSION_ACK), download (MISSION_REQUEST_LIST -> MISSION_COUNT ->
//! MISSION_REQUEST_INT -> MISSION_ITEM_INT -> MISSION_ACK from the ground) and clear.
//!
//! A mission is a list of goals, each a MAV_CMD_NAV_WAYPOINT; the onboard planner (paper
//! Section III) finds the path to each. In MAV_FRAME_LOCAL_NED the int32 `x`, `y` of
//! MISSION_ITEM_INT are metres * 1e4 and `z` is metres (positive down); in the global frames
//! (MAV_FRAME_GLOBAL(_INT), altitude above mean sea level, and
//! MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT), altitude above home) they are latitude and longitude
//! in 1e-7 degree, placed on the local frame by the geodetic origin ([`super::global`]), as
//! QGroundControl plans. Other frames end the upload with MAV_MISSION_UNSUPPORTED_FRAME.
//! Only the MISSION mission type is stored; fence and rally requests get an empty list,
//! uploads of them MAV_MISSION_UNSUPPORTED. A goal coordinate beyond
//! [`crate::flight::MAX_GOAL_COORDINATE_M`] (or not finite) ends the upload with
//! MAV_MISSION_INVALID_PARAM5_X, PARAM6_Y or PARAM7.
//!
//! Each item is kept as it was uploaded (frame, `x`, `y`, `z`) beside its local goal: a
//! download returns it in that frame, to the unit it was sent in, as ArduPilot and PX4 do
//! (QGroundControl and MAVSDK read a mission back in the frame they planned it in), and when
//! the origin or home moves (the vehicle arms: MAV_FRAME_GLOBAL_RELATIVE_ALT is above home)
//! the global items' local goals are read again against them.

use super::global::{self, Home, ItemFrameError};
use crate::geo::GeoOrigin;
use heapless::Vec;
use shared::mavlink::aqwua::{
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MavCmd,
    MavFrame, MavMissionResult, MavMissionType,
};

/// Most goals a mission holds.
pub const MISSION_CAPACITY: usize = 16;
/// Time without the requested item after which the request is repeated, microseconds.
pub const ITEM_TIMEOUT_US: u64 = 1_500_000;
/// Repeated requests before an upload is cancelled.
pub const MAX_RETRIES: u8 = 4;
pub use super::global::LOCAL_POSITION_SCALE;

/// One goal: a position in the local NED frame, metres (x north, y east, z = h down).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalWaypoint {
    /// x, y, z in metres.
    pub position: [f32; 3],
}

/// An item as it was uploaded: its frame and coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
struct UploadedItem {
    frame: MavFrame,
    x: i32,
    y: i32,
    z: f32,
}

impl UploadedItem {
    fn of(item: &MISSION_ITEM_INT_DATA) -> Self {
        Self {
            frame: item.frame,
            x: item.x,
            y: item.y,
            z: item.z,
        }
    }
}

/// A message for the ground station.
#[derive(Debug, Clone, PartialEq)]
pub enum MissionReply {
    /// Ask for an item.
    Request(MISSION_REQUEST_INT_DATA),
    /// Announce the stored list length.
    Count(MISSION_COUNT_DATA),
    /// Send a stored item.
    Item(MISSION_ITEM_INT_DATA),
    /// End of an upload or a clear.
    Ack(MISSION_ACK_DATA),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Upload {
    partner: (u8, u8),
    count: u16,
    last_request_us: u64,
    retries: u8,
}

/// Mission protocol state machine. Time comes in as an argument; nothing here does IO.
#[derive(Debug, Default)]
pub struct MissionServer {
    mission: Vec<LocalWaypoint, MISSION_CAPACITY>,
    staging: Vec<LocalWaypoint, MISSION_CAPACITY>,
    /// The mission's items as uploaded, index for index with `mission`.
    uploaded: Vec<UploadedItem, MISSION_CAPACITY>,
    staging_uploaded: Vec<UploadedItem, MISSION_CAPACITY>,
    upload: Option<Upload>,
    /// Sender and item count of the last upload accepted, until another upload or a clear:
    /// its final item sent again (the sender missed the MISSION_ACK) is acknowledged again.
    completed: Option<((u8, u8), u16)>,
    /// Where global-frame items land: the origin and home.
    geodetic: Geodetic,
}

/// The geodetic origin and the home position global-frame items are read against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// The local frame's origin on the earth.
    pub origin: GeoOrigin,
    /// Home (MAV_FRAME_GLOBAL_RELATIVE_ALT altitudes are above it).
    pub home: Home,
}

impl Default for Geodetic {
    fn default() -> Self {
        Self {
            origin: GeoOrigin::DEFAULT,
            home: Home::origin(&GeoOrigin::DEFAULT),
        }
    }
}

/// The local goal of an upload's item, or the MISSION_ACK result that refuses it.
fn goal_of(
    item: &MISSION_ITEM_INT_DATA,
    geodetic: &Geodetic,
) -> Result<LocalWaypoint, MavMissionResult> {
    if item.command != MavCmd::MAV_CMD_NAV_WAYPOINT {
        return Err(MavMissionResult::MAV_MISSION_UNSUPPORTED);
    }
    if !item.z.is_finite() {
        return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM7);
    }
    local_goal(&UploadedItem::of(item), geodetic)
}

/// The local goal of an uploaded item's coordinates, or the result that refuses them.
fn local_goal(item: &UploadedItem, geodetic: &Geodetic) -> Result<LocalWaypoint, MavMissionResult> {
    let position = global::item_target(
        &geodetic.origin,
        &geodetic.home,
        item.frame,
        item.x,
        item.y,
        item.z,
    )
    .map_err(|e| match e {
        ItemFrameError::Unsupported => MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
        // Off the map's earth (out of range, too far): the latitude is named.
        ItemFrameError::Geo(_) => MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
    })?;
    let [x, y, z] = position;
    if !within_range(x) {
        Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X)
    } else if !within_range(y) {
        Err(MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y)
    } else if !within_range(z) {
        Err(MavMissionResult::MAV_MISSION_INVALID_PARAM7)
    } else {
        Ok(LocalWaypoint { position })
    }
}

/// Whether a goal coordinate, m, is finite and within
/// [`crate::flight::MAX_GOAL_COORDINATE_M`].
fn within_range(metres: f32) -> bool {
    metres.is_finite() && metres.abs() <= crate::flight::MAX_GOAL_COORDINATE_M
}

fn request(seq: u16, partner: (u8, u8)) -> MissionReply {
    MissionReply::Request(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: partner.0,
        target_component: partner.1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

fn ack(result: MavMissionResult, mission_type: MavMissionType, partner: (u8, u8)) -> MissionReply {
    MissionReply::Ack(MISSION_ACK_DATA {
        target_system: partner.0,
        target_component: partner.1,
        mavtype: result,
        mission_type,
        opaque_id: 0,
    })
}

impl MissionServer {
    /// Sets the origin and home that global-frame items are read against (the vehicle's, on
    /// every change), and reads the stored global items' goals again against them (a goal
    /// that would leave the documented range keeps its last one).
    pub fn set_geodetic(&mut self, geodetic: Geodetic) {
        self.geodetic = geodetic;
        for (goal, item) in self.mission.iter_mut().zip(&self.uploaded) {
            if item.frame != MavFrame::MAV_FRAME_LOCAL_NED
                && let Ok(moved) = local_goal(item, &geodetic)
            {
                *goal = moved;
            }
        }
    }

    /// The stored mission.
    pub fn mission(&self) -> &[LocalWaypoint] {
        &self.mission
    }

    /// True while an upload is in progress.
    pub fn is_receiving(&self) -> bool {
        self.upload.is_some()
    }

    /// MISSION_COUNT: starts an upload (or restarts one), or refuses it.
    pub fn count(
        &mut self,
        message: &MISSION_COUNT_DATA,
        partner: (u8, u8),
        now_us: u64,
    ) -> MissionReply {
        let mission_type = message.mission_type;
        if mission_type != MavMissionType::MAV_MISSION_TYPE_MISSION {
            return ack(
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                mission_type,
                partner,
            );
        }
        if usize::from(message.count) > MISSION_CAPACITY {
            self.upload = None;
            return ack(
                MavMissionResult::MAV_MISSION_NO_SPACE,
                mission_type,
                partner,
            );
        }
        self.staging.clear();
        self.staging_uploaded.clear();
        self.completed = None;
        if message.count == 0 {
            self.upload = None;
            self.mission.clear();
            self.uploaded.clear();
            return ack(
                MavMissionResult::MAV_MISSION_ACCEPTED,
                mission_type,
                partner,
            );
        }
        self.upload = Some(Upload {
            partner,
            count: message.count,
            last_request_us: now_us,
            retries: 0,
        });
        request(0, partner)
    }

    /// MISSION_ITEM_INT during an upload. The second value is true when this item completed
    /// the upload and the new mission replaced the stored one.
    pub fn item(
        &mut self,
        item: &MISSION_ITEM_INT_DATA,
        partner: (u8, u8),
        now_us: u64,
    ) -> (Option<MissionReply>, bool) {
        let mission_type = MavMissionType::MAV_MISSION_TYPE_MISSION;
        let Some(mut upload) = self.upload.filter(|upload| upload.partner == partner) else {
            // The final item again after the upload completed: the MISSION_ACK was lost, and
            // the sender is retrying; it is acknowledged again (the mission is not stored
            // twice).
            let repeat = self.upload.is_none()
                && self.completed == Some((partner, item.seq.wrapping_add(1)));
            let reply = repeat.then(|| {
                ack(
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                    mission_type,
                    partner,
                )
            });
            return (reply, false);
        };
        let expected = self.staging.len() as u16;
        if item.seq < expected {
            // A repeat of an item already stored: our request crossed it; ask again.
            return (Some(request(expected, partner)), false);
        }
        let goal = if item.seq > expected || item.mission_type != mission_type {
            Err(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)
        } else {
            goal_of(item, &self.geodetic)
        };
        let waypoint = match goal {
            Ok(waypoint) => waypoint,
            Err(result) => {
                self.upload = None;
                return (Some(ack(result, mission_type, partner)), false);
            }
        };
        if self.staging.push(waypoint).is_err()
            || self.staging_uploaded.push(UploadedItem::of(item)).is_err()
        {
            self.upload = None;
            return (
                Some(ack(
                    MavMissionResult::MAV_MISSION_NO_SPACE,
                    mission_type,
                    partner,
                )),
                false,
            );
        }
        let received = self.staging.len() as u16;
        if received == upload.count {
            self.upload = None;
            self.completed = Some((partner, upload.count));
            core::mem::swap(&mut self.mission, &mut self.staging);
            core::mem::swap(&mut self.uploaded, &mut self.staging_uploaded);
            self.staging.clear();
            self.staging_uploaded.clear();
            return (
                Some(ack(
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                    mission_type,
                    partner,
                )),
                true,
            );
        }
        upload.last_request_us = now_us;
        upload.retries = 0;
        self.upload = Some(upload);
        (Some(request(received, partner)), false)
    }

    /// Repeats a request that timed out, or cancels the upload after [`MAX_RETRIES`].
    pub fn tick(&mut self, now_us: u64) -> Option<MissionReply> {
        let mut upload = self.upload?;
        if now_us.saturating_sub(upload.last_request_us) < ITEM_TIMEOUT_US {
            return None;
        }
        if upload.retries >= MAX_RETRIES {
            self.upload = None;
            return Some(ack(
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
                upload.partner,
            ));
        }
        upload.retries += 1;
        upload.last_request_us = now_us;
        self.upload = Some(upload);
        Some(request(self.staging.len() as u16, upload.partner))
    }

    /// MISSION_REQUEST_LIST: the stored count (0 for fence and rally, which are not kept).
    pub fn request_list(&self, mission_type: MavMissionType, partner: (u8, u8)) -> MissionReply {
        let count = if mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION {
            self.mission.len() as u16
        } else {
            0
        };
        MissionReply::Count(MISSION_COUNT_DATA {
            count,
            target_system: partner.0,
            target_component: partner.1,
            mission_type,
            opaque_id: 0,
        })
    }

    /// MISSION_REQUEST_INT during a download: the stored item, or an error ack.
    pub fn request_item(
        &self,
        message: &MISSION_REQUEST_INT_DATA,
        partner: (u8, u8),
    ) -> MissionReply {
        let stored = (message.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION)
            .then(|| self.uploaded.get(usize::from(message.seq)))
            .flatten();
        let Some(uploaded) = stored else {
            return ack(
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                message.mission_type,
                partner,
            );
        };
        MissionReply::Item(MISSION_ITEM_INT_DATA {
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: f32::NAN,
            x: uploaded.x,
            y: uploaded.y,
            z: uploaded.z,
            seq: message.seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: partner.0,
            target_component: partner.1,
            frame: uploaded.frame,
            current: u8::from(message.seq == 0),
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    }

    /// MISSION_CLEAR_ALL: forgets the mission.
    pub fn clear(&mut self, mission_type: MavMissionType, partner: (u8, u8)) -> MissionReply {
        if matches!(
            mission_type,
            MavMissionType::MAV_MISSION_TYPE_MISSION | MavMissionType::MAV_MISSION_TYPE_ALL
        ) {
            self.mission.clear();
            self.uploaded.clear();
            self.upload = None;
            self.completed = None;
        }
        ack(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type,
            partner,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GCS: (u8, u8) = (255, 190);
    const OTHER: (u8, u8) = (254, 190);

    fn count(n: u16) -> MISSION_COUNT_DATA {
        MISSION_COUNT_DATA {
            count: n,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_COUNT_DATA::DEFAULT
        }
    }

    fn item(seq: u16, x_m: f32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            seq,
            x: (x_m * LOCAL_POSITION_SCALE) as i32,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_ITEM_INT_DATA::DEFAULT
        }
    }

    fn requested(reply: Option<MissionReply>) -> Option<u16> {
        match reply {
            Some(MissionReply::Request(r)) => Some(r.seq),
            _ => None,
        }
    }

    fn acked(reply: Option<MissionReply>) -> Option<MavMissionResult> {
        match reply {
            Some(MissionReply::Ack(a)) => Some(a.mavtype),
            _ => None,
        }
    }

    /// A waypoint at `ned` placed on the earth by the default origin, in `frame`.
    #[allow(deprecated)]
    fn global_item(seq: u16, ned: [f32; 3], frame: MavFrame, home: &Home) -> MISSION_ITEM_INT_DATA {
        let g = GeoOrigin::DEFAULT.to_global(ned).unwrap();
        let z = match frame {
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
                (g.alt_mm - home.global.alt_mm) as f32 / 1000.0
            }
            _ => g.alt_mm as f32 / 1000.0,
        };
        MISSION_ITEM_INT_DATA {
            x: g.lat_e7,
            y: g.lon_e7,
            z,
            frame,
            ..item(seq, 0.0)
        }
    }

    #[test]
    #[allow(deprecated)]
    fn global_frame_items_land_on_their_local_points_and_other_frames_are_refused() {
        let mut server = MissionServer::default();
        let home = Home::at(&GeoOrigin::DEFAULT, [1.0, 1.0, -2.0]).unwrap();
        server.set_geodetic(Geodetic {
            origin: GeoOrigin::DEFAULT,
            home,
        });
        let goals = [[10.0, -4.0, -1.0], [20.0, 3.0, 2.0]];
        let _ = server.count(&count(2), GCS, 0);
        let first = global_item(0, goals[0], MavFrame::MAV_FRAME_GLOBAL_INT, &home);
        assert_eq!(requested(server.item(&first, GCS, 10).0), Some(1));
        let second = global_item(
            1,
            goals[1],
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            &home,
        );
        let (reply, complete) = server.item(&second, GCS, 20);
        assert_eq!(acked(reply), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        assert!(complete);
        for (stored, goal) in server.mission().iter().zip(goals) {
            for (a, b) in stored.position.iter().zip(goal) {
                assert!((a - b).abs() < 0.01, "{stored:?} vs {goal:?}");
            }
        }
        // A body frame has no fixed point: refused. A goal 200 km away: refused by latitude.
        for (frame, x, expected) in [
            (
                MavFrame::MAV_FRAME_BODY_FRD,
                0,
                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            ),
            (
                MavFrame::MAV_FRAME_GLOBAL_INT,
                GeoOrigin::DEFAULT.position().lat_e7 + 18_000_000,
                MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
            ),
        ] {
            let _ = server.count(&count(1), GCS, 30);
            let bad = MISSION_ITEM_INT_DATA {
                frame,
                x,
                y: GeoOrigin::DEFAULT.position().lon_e7,
                ..item(0, 0.0)
            };
            assert_eq!(
                acked(server.item(&bad, GCS, 40).0),
                Some(expected),
                "{frame:?}"
            );
        }
        // The refused uploads left the stored mission as it was.
        assert_eq!(server.mission().len(), 2);
    }

    /// Uploads `items` whole, one item per 10 ms from the ground station.
    fn upload(server: &mut MissionServer, items: &[MISSION_ITEM_INT_DATA]) {
        let _ = server.count(&count(items.len() as u16), GCS, 0);
        for (k, it) in items.iter().enumerate() {
            let _ = server.item(it, GCS, 10 * k as u64);
        }
    }

    fn downloaded(server: &MissionServer, seq: u16) -> MISSION_ITEM_INT_DATA {
        let request = MISSION_REQUEST_INT_DATA {
            seq,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..MISSION_REQUEST_INT_DATA::DEFAULT
        };
        match server.request_item(&request, GCS) {
            MissionReply::Item(item) => item,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    #[allow(deprecated)]
    fn a_download_returns_each_item_in_the_frame_and_units_it_was_uploaded_in() {
        let mut server = MissionServer::default();
        let home = Home::origin(&GeoOrigin::DEFAULT);
        let items = [
            global_item(0, [10.0, -4.0, -1.0], MavFrame::MAV_FRAME_GLOBAL_INT, &home),
            item(1, 3.25),
            global_item(
                2,
                [20.0, 3.0, 2.0],
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                &home,
            ),
        ];
        upload(&mut server, &items);
        assert_eq!(server.mission().len(), 3);
        for it in &items {
            let back = downloaded(&server, it.seq);
            assert_eq!(
                (back.frame, back.x, back.y, back.z),
                (it.frame, it.x, it.y, it.z)
            );
        }
    }

    #[test]
    #[allow(deprecated)]
    fn when_home_moves_the_relative_altitude_goals_follow_and_the_others_stay() {
        let mut server = MissionServer::default();
        let home = Home::origin(&GeoOrigin::DEFAULT);
        let items = [
            global_item(0, [10.0, -4.0, -1.0], MavFrame::MAV_FRAME_GLOBAL_INT, &home),
            global_item(
                1,
                [20.0, 3.0, -2.0],
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                &home,
            ),
            item(2, 3.25),
        ];
        upload(&mut server, &items);
        let positions = |s: &MissionServer| -> [[f32; 3]; 3] {
            core::array::from_fn(|i| s.mission()[i].position)
        };
        let before = positions(&server);
        // Armed 1.5 m below the origin: the relative item is 1.5 m lower, the others are not.
        let armed = Home::at(&GeoOrigin::DEFAULT, [0.0, 0.0, 1.5]).unwrap();
        server.set_geodetic(Geodetic {
            origin: GeoOrigin::DEFAULT,
            home: armed,
        });
        let after = positions(&server);
        assert_eq!(after[0], before[0]);
        assert_eq!(after[2], before[2]);
        assert!(
            (after[1][2] - before[1][2] - 1.5).abs() < 0.002,
            "{before:?} {after:?}"
        );
        assert!((after[1][0] - before[1][0]).abs() < 1e-6);
    }

    #[test]
    fn a_repeated_count_restarts_the_upload_from_item_zero() {
        let mut server = MissionServer::default();
        assert_eq!(requested(Some(server.count(&count(2), GCS, 0))), Some(0));
        assert_eq!(requested(server.item(&item(0, 1.0), GCS, 10).0), Some(1));
        // The sender missed the request and sent MISSION_COUNT again: the upload restarts.
        assert_eq!(requested(Some(server.count(&count(2), GCS, 20))), Some(0));
        assert_eq!(requested(server.item(&item(0, 3.0), GCS, 30).0), Some(1));
        let (reply, complete) = server.item(&item(1, 4.0), GCS, 40);
        assert_eq!(acked(reply), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        assert!(complete);
        let xs = server.mission().iter().map(|w| w.position[0]);
        assert!(xs.eq([3.0, 4.0]));
    }

    #[test]
    fn a_repeated_item_is_stored_once_and_the_next_one_requested_again() {
        let mut server = MissionServer::default();
        let _ = server.count(&count(3), GCS, 0);
        assert_eq!(requested(server.item(&item(0, 1.0), GCS, 10).0), Some(1));
        assert_eq!(requested(server.item(&item(0, 1.0), GCS, 20).0), Some(1));
        assert_eq!(requested(server.item(&item(1, 2.0), GCS, 30).0), Some(2));
        let (reply, complete) = server.item(&item(2, 5.0), GCS, 40);
        assert_eq!(acked(reply), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        assert!(complete);
        assert_eq!(server.mission().len(), 3);
    }

    /// The shrunk case of `link::tests::stored_mission_is_always_the_last_complete_upload`
    /// (Count 2, Item 0, Item 0 with a NaN height, Item 1): a repeat of a stored item is not
    /// looked at, whatever it carries; the upload goes on and stores the items as first sent.
    #[test]
    fn a_repeated_item_with_a_nan_height_is_ignored_like_any_repeat() {
        let mut server = MissionServer::default();
        let _ = server.count(&count(2), GCS, 0);
        assert_eq!(requested(server.item(&item(0, 1.0), GCS, 10).0), Some(1));
        let repeat = MISSION_ITEM_INT_DATA {
            z: f32::NAN,
            ..item(0, 1.0)
        };
        assert_eq!(requested(server.item(&repeat, GCS, 20).0), Some(1));
        assert!(server.is_receiving(), "the upload goes on");
        let (reply, complete) = server.item(&item(1, 2.0), GCS, 30);
        assert_eq!(acked(reply), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        assert!(complete);
        let goal = |x| LocalWaypoint {
            position: [x, 0.0, 0.0],
        };
        assert_eq!(server.mission(), [goal(1.0), goal(2.0)]);
        // The requested item with a NaN height still ends the upload (PARAM7).
        let _ = server.count(&count(2), GCS, 40);
        let _ = server.item(&item(0, 1.0), GCS, 50);
        let bad = MISSION_ITEM_INT_DATA {
            z: f32::NAN,
            ..item(1, 2.0)
        };
        let (reply, complete) = server.item(&bad, GCS, 60);
        assert_eq!(
            acked(reply),
            Some(MavMissionResult::MAV_MISSION_INVALID_PARAM7)
        );
        assert!(!complete && !server.is_receiving());
        assert_eq!(server.mission().len(), 2, "the stored mission is kept");
    }

    #[test]
    fn the_final_item_again_after_a_lost_ack_is_acknowledged_again_not_stored_again() {
        let mut server = MissionServer::default();
        let _ = server.count(&count(2), GCS, 0);
        let _ = server.item(&item(0, 1.0), GCS, 10);
        let (_, complete) = server.item(&item(1, 2.0), GCS, 20);
        assert!(complete);
        let (reply, complete) = server.item(&item(1, 2.0), GCS, 30);
        assert_eq!(acked(reply), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        assert!(!complete, "the mission was not replaced a second time");
        assert_eq!(server.mission().len(), 2);
        // Only the final item of that upload, only from its sender.
        assert_eq!(server.item(&item(0, 1.0), GCS, 40).0, None);
        assert_eq!(server.item(&item(1, 2.0), OTHER, 40).0, None);
        // A clear or a new upload forgets it.
        let _ = server.clear(MavMissionType::MAV_MISSION_TYPE_MISSION, GCS);
        assert_eq!(server.item(&item(1, 2.0), GCS, 50).0, None);
    }

    #[test]
    fn a_goal_beyond_the_documented_range_ends_the_upload_with_the_axis_named() {
        let far = crate::flight::MAX_GOAL_COORDINATE_M + 1.0;
        // 200 km north: the goal that was accepted and started.
        for (bad, result) in [
            (
                item(0, 200_000.0),
                MavMissionResult::MAV_MISSION_INVALID_PARAM5_X,
            ),
            (
                MISSION_ITEM_INT_DATA {
                    y: (far * LOCAL_POSITION_SCALE) as i32,
                    ..item(0, 1.0)
                },
                MavMissionResult::MAV_MISSION_INVALID_PARAM6_Y,
            ),
            (
                MISSION_ITEM_INT_DATA {
                    z: -far,
                    ..item(0, 1.0)
                },
                MavMissionResult::MAV_MISSION_INVALID_PARAM7,
            ),
        ] {
            let mut server = MissionServer::default();
            let _ = server.count(&count(1), GCS, 0);
            let (reply, complete) = server.item(&bad, GCS, 10);
            assert_eq!(acked(reply), Some(result));
            assert!(!complete && server.mission().is_empty());
            assert!(!server.is_receiving(), "the upload ended");
        }
        // The bound itself is inside.
        let mut server = MissionServer::default();
        let _ = server.count(&count(1), GCS, 0);
        let edge = item(0, crate::flight::MAX_GOAL_COORDINATE_M);
        let (reply, complete) = server.item(&edge, GCS, 10);
        assert_eq!(acked(reply), Some(MavMissionResult::MAV_MISSION_ACCEPTED));
        assert!(complete);
    }
}
