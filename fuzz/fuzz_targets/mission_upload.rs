//! Drives the firmware's mission protocol server (MISSION_COUNT / MISSION_ITEM_INT /
//! MISSION_REQUEST_LIST / MISSION_CLEAR_ALL and the retry clock) with operations whose kinds,
//! senders and payloads come from the input. It must never panic, never store more than
//! [`MISSION_CAPACITY`] goals, and only ever hold goals that came from a completed upload:
//! finite heights, in the local frame.
#![no_main]

use firmware::link::mission::{MISSION_CAPACITY, MissionReply, MissionServer};
use libfuzzer_sys::fuzz_target;
use shared::mavlink::aqwua::{
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MavMissionType,
};
use shared::mavlink::{MavlinkVersion, MessageData};

/// Two possible ground stations, so uploads from a second sender interleave.
const PARTNERS: [(u8, u8); 2] = [(255, 190), (254, 1)];

fn mission_type(byte: u8) -> MavMissionType {
    match byte % 4 {
        0 | 1 => MavMissionType::MAV_MISSION_TYPE_MISSION,
        2 => MavMissionType::MAV_MISSION_TYPE_FENCE,
        _ => MavMissionType::MAV_MISSION_TYPE_ALL,
    }
}

fuzz_target!(|data: &[u8]| {
    let mut server = MissionServer::default();
    let mut now_us = 0u64;
    let mut accepted = 0u32;
    let mut input = data;
    // Each operation: kind, sender and mission type, payload length, payload.
    while let [op, selector, len, rest @ ..] = input {
        let partner = PARTNERS[usize::from(selector & 1)];
        let kind = mission_type(selector >> 1);
        let (payload, after) = rest.split_at(rest.len().min(usize::from(*len)));
        input = after;
        let reply = match op % 8 {
            0 => match MISSION_COUNT_DATA::deser(MavlinkVersion::V2, payload) {
                Ok(count) => Some(server.count(&count, partner, now_us)),
                Err(_) => None,
            },
            1 | 2 => match MISSION_ITEM_INT_DATA::deser(MavlinkVersion::V2, payload) {
                Ok(item) => {
                    let (reply, complete) = server.item(&item, partner, now_us);
                    accepted += u32::from(complete);
                    reply
                }
                Err(_) => None,
            },
            3 => Some(server.request_list(kind, partner)),
            4 => match MISSION_REQUEST_INT_DATA::deser(MavlinkVersion::V2, payload) {
                Ok(request) => Some(server.request_item(&request, partner)),
                Err(_) => None,
            },
            5 => Some(server.clear(kind, partner)),
            _ => {
                now_us += 250_000 * u64::from(payload.first().copied().unwrap_or(1));
                server.tick(now_us)
            }
        };
        // Every reply goes back to the sender of the operation.
        let target = match &reply {
            Some(MissionReply::Request(m)) => Some((m.target_system, m.target_component)),
            Some(MissionReply::Count(m)) => Some((m.target_system, m.target_component)),
            Some(MissionReply::Item(m)) => Some((m.target_system, m.target_component)),
            Some(MissionReply::Ack(m)) => Some((m.target_system, m.target_component)),
            None => None,
        };
        assert!(target.is_none() || target == Some(partner) || op % 8 >= 6);
        let mission = server.mission();
        assert!(mission.len() <= MISSION_CAPACITY);
        assert!(mission.iter().all(|goal| goal.position[2].is_finite()));
        assert!(accepted > 0 || mission.is_empty());
    }
});
