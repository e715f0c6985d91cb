//! Tests of the flight modes over MAVLink ([`super::super::modes`]): the custom-mode table,
//! DO_SET_MODE, SET_MODE, DO_SET_STANDARD_MODE, DO_SET_MISSION_CURRENT, AVAILABLE_MODES and
//! CURRENT_MODE against a vehicle on the link.
//! Test code only: the parent declares this module under #[cfg(test)].
#![allow(deprecated)]

use super::*;
use crate::link::modes::{self, MODES, available_mode, main_sub};

fn command3(id: MavCmd, params: [f32; 3]) -> Vec<u8> {
    let [param1, param2, param3] = params;
    frame_bytes(
        &COMMAND_LONG_DATA {
            param1,
            param2,
            param3,
            command: id,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            ..COMMAND_LONG_DATA::DEFAULT
        },
        GCS,
    )
}

/// DO_SET_MODE with the custom-mode flag, main mode AUTO and `sub`.
fn set_mode(sub: u8) -> Vec<u8> {
    command3(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, f32::from(modes::MAIN_MODE_AUTO), f32::from(sub)],
    )
}

fn answer(v: &mut Vehicle, request: &[u8]) -> (Vec<(MavCmd, MavResult)>, Vec<MavMessage>) {
    v.receive(request);
    let m = drain(v);
    (acks(&m), m)
}

fn one_ack(v: &mut Vehicle, request: &[u8], id: MavCmd) -> MavResult {
    let (acks, _) = answer(v, request);
    assert_eq!(acks.len(), 1, "{acks:?}");
    assert_eq!(acks[0].0, id);
    acks[0].1
}

fn current_modes(m: &[MavMessage]) -> Vec<CURRENT_MODE_DATA> {
    m.iter()
        .filter_map(|x| match x {
            MavMessage::CURRENT_MODE(c) => Some(c.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn the_custom_modes_are_laid_out_as_px4_lays_them_out() {
    assert_eq!(FlightState::Standby as u32, 0x0104_0000);
    assert_eq!(FlightState::Hold as u32, 0x0304_0000);
    assert_eq!(FlightState::Mission as u32, 0x0404_0000);
    assert_eq!(FlightState::ReturnToStart as u32, 0x0504_0000);
    assert_eq!(main_sub(FlightState::Hold as u32), (4, 3));
    assert_eq!(available_mode(0), None);
    assert_eq!(available_mode(MODES.len() as u8 + 1), None);
    for index in 1..=MODES.len() as u8 {
        let m = available_mode(index).unwrap();
        assert_eq!((m.mode_index, m.number_modes), (index, 4));
        let info = &MODES[usize::from(index) - 1];
        assert_eq!(m.custom_mode, info.state as u32);
        assert_eq!(
            m.properties
                .contains(MavModeProperty::MAV_MODE_PROPERTY_NOT_USER_SELECTABLE),
            !info.selectable
        );
        assert_eq!(m.mode_name.to_str().unwrap(), info.name);
    }
    assert_eq!(
        available_mode(3).unwrap().standard_mode,
        MavStandardMode::MAV_STANDARD_MODE_MISSION
    );
}

/// Every mode request of a ground station, disarmed and armed: refused where the commander
/// says so, unknown modes unsupported, and the mode flown in HEARTBEAT and CURRENT_MODE.
#[test]
fn modes_are_set_by_custom_and_standard_mode_and_refused_honestly() {
    let mut v = vehicle();
    let m = run(&mut v, 0, 500);
    assert!(
        heartbeats(&m)
            .iter()
            .all(|b| b.custom_mode == FlightState::Standby as u32)
    );
    let set = MavCmd::MAV_CMD_DO_SET_MODE;
    let standard = MavCmd::MAV_CMD_DO_SET_STANDARD_MODE;
    let denied = MavResult::MAV_RESULT_DENIED;
    let unsupported = MavResult::MAV_RESULT_UNSUPPORTED;
    // Disarmed: Hold and Mission need arming; Ready is not selectable.
    assert_eq!(
        one_ack(&mut v, &set_mode(modes::SUB_MODE_MISSION), set),
        denied
    );
    assert_eq!(
        one_ack(&mut v, &set_mode(modes::SUB_MODE_LOITER), set),
        denied
    );
    assert_eq!(
        one_ack(&mut v, &set_mode(modes::SUB_MODE_READY), set),
        denied
    );
    assert_eq!(
        v.link_stats().commands_refused,
        1,
        "Ready, refused by the link"
    );
    // Unknown modes, a base-mode-only request and garbage are unsupported.
    assert_eq!(one_ack(&mut v, &set_mode(7), set), unsupported);
    assert_eq!(
        one_ack(&mut v, &command3(set, [1.0, 1.0, 0.0]), set),
        unsupported
    );
    assert_eq!(
        one_ack(&mut v, &command3(set, [0.0, 4.0, 3.0]), set),
        unsupported
    );
    assert_eq!(
        one_ack(&mut v, &command3(set, [f32::NAN, 4.0, 3.0]), set),
        unsupported
    );
    let position_hold = command3(standard, [1.0, 0.0, 0.0]);
    assert_eq!(
        one_ack(&mut v, &position_hold, standard),
        MavResult::MAV_RESULT_FAILED,
        "a standard mode the vehicle lacks fails (the spec)"
    );
    assert_eq!(v.state(), FlightState::Standby);

    let arm = command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
    let (_, m) = answer(&mut v, &arm);
    let mode = current_modes(&m);
    assert_eq!(mode.len(), 1, "CURRENT_MODE on the change");
    assert_eq!(
        (mode[0].custom_mode, mode[0].standard_mode),
        (
            FlightState::Hold as u32,
            MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD
        )
    );
    assert_eq!(
        one_ack(&mut v, &set_mode(modes::SUB_MODE_MISSION), set),
        denied,
        "no mission uploaded"
    );
    upload_one_goal(&mut v, 3000);

    // SET_MODE (the message) is answered as DO_SET_MODE.
    let set_mode_message = frame_bytes(
        &SET_MODE_DATA {
            custom_mode: FlightState::Mission as u32,
            target_system: VEHICLE_SYSTEM_ID,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        },
        GCS,
    );
    let (acks, m) = answer(&mut v, &set_mode_message);
    assert_eq!(acks, [(set, MavResult::MAV_RESULT_ACCEPTED)]);
    assert_eq!(v.state(), FlightState::Mission);
    assert_eq!(heartbeats(&m)[0].custom_mode, FlightState::Mission as u32);
    let mode = current_modes(&m)[0].clone();
    assert_eq!(
        (
            mode.custom_mode,
            mode.intended_custom_mode,
            mode.standard_mode
        ),
        (
            FlightState::Mission as u32,
            FlightState::Mission as u32,
            MavStandardMode::MAV_STANDARD_MODE_MISSION
        )
    );
    let accepted = MavResult::MAV_RESULT_ACCEPTED;
    assert_eq!(
        one_ack(&mut v, &set_mode(modes::SUB_MODE_LOITER), set),
        accepted
    );
    assert_eq!(v.state(), FlightState::Hold);
    assert_eq!(
        one_ack(&mut v, &set_mode(modes::SUB_MODE_LOITER), set),
        accepted,
        "again"
    );
    let mission = command3(standard, [6.0, 0.0, 0.0]);
    assert_eq!(one_ack(&mut v, &mission, standard), accepted);
    assert_eq!(v.state(), FlightState::Mission);
    let recovery = command3(standard, [5.0, 0.0, 0.0]);
    assert_eq!(one_ack(&mut v, &recovery, standard), accepted);
    assert_eq!(v.state(), FlightState::ReturnToStart);
    assert_eq!(
        one_ack(&mut v, &set_mode(modes::SUB_MODE_RTL), set),
        accepted
    );
    assert_eq!(v.state(), FlightState::ReturnToStart);
}

/// DO_SET_MODE with the whole `custom_mode` in param2 (param3 0), as pymavlink's `set_mode`
/// and MAVProxy's `mode NUMBER` send it for an autopilot that is not PX4: the same modes as
/// main/sub, the same refusals; a number with reserved low bits, a sub mode beside it, or a
/// number that is no mode is unsupported.
#[test]
fn the_whole_custom_mode_in_param2_selects_the_mode_too() {
    let mut v = vehicle();
    run(&mut v, 0, 500);
    let set = MavCmd::MAV_CMD_DO_SET_MODE;
    let whole = |state: FlightState| command3(set, [1.0, state as u32 as f32, 0.0]);
    assert_eq!(
        one_ack(&mut v, &whole(FlightState::Hold), set),
        MavResult::MAV_RESULT_DENIED,
        "disarmed"
    );
    let arm = command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
    answer(&mut v, &arm);
    upload_one_goal(&mut v, 3000);
    for state in [
        FlightState::Mission,
        FlightState::Hold,
        FlightState::ReturnToStart,
    ] {
        let (acks, m) = answer(&mut v, &whole(state));
        assert_eq!(acks, [(set, MavResult::MAV_RESULT_ACCEPTED)], "{state:?}");
        assert_eq!(v.state(), state);
        assert_eq!(heartbeats(&m)[0].custom_mode, state as u32);
    }
    for params in [
        [1.0, (FlightState::Hold as u32 | 0x100) as f32, 0.0],
        [1.0, FlightState::Hold as u32 as f32, 3.0],
        [1.0, 0x0904_0000 as f32, 0.0],
        [0.0, FlightState::Hold as u32 as f32, 0.0],
    ] {
        assert_eq!(
            one_ack(&mut v, &command3(set, params), set),
            MavResult::MAV_RESULT_UNSUPPORTED,
            "{params:?}"
        );
    }
    assert_eq!(v.state(), FlightState::ReturnToStart);
}

/// MAV_CMD_DO_SET_MISSION_CURRENT: an item of the mission is accepted and followed by
/// MISSION_CURRENT; one outside fails; -1 (reset jump counters) is unsupported; garbage is
/// denied and counted.
#[test]
fn the_current_item_is_set_and_reported() {
    let mut v = vehicle();
    run(&mut v, 0, 500);
    let id = MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT;
    let set = |item: f32| command(id, item, 0.0);
    assert_eq!(
        one_ack(&mut v, &set(0.0), id),
        MavResult::MAV_RESULT_FAILED,
        "no mission"
    );
    upload_one_goal(&mut v, 3000);
    let (acks, m) = answer(&mut v, &set(0.0));
    assert_eq!(acks, [(id, MavResult::MAV_RESULT_ACCEPTED)]);
    let current: Vec<_> = m
        .iter()
        .filter_map(|x| match x {
            MavMessage::MISSION_CURRENT(c) => Some((c.seq, c.total)),
            _ => None,
        })
        .collect();
    assert_eq!(current, [(0, 1)]);
    assert_eq!(one_ack(&mut v, &set(1.0), id), MavResult::MAV_RESULT_FAILED);
    assert_eq!(
        one_ack(&mut v, &set(-1.0), id),
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    let refused = v.link_stats().commands_refused;
    assert_eq!(one_ack(&mut v, &set(0.5), id), MavResult::MAV_RESULT_DENIED);
    assert_eq!(
        one_ack(&mut v, &set(f32::NAN), id),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(v.link_stats().commands_refused, refused + 2);
}

/// AVAILABLE_MODES (all, or one by index) and CURRENT_MODE on MAV_CMD_REQUEST_MESSAGE.
#[test]
fn modes_are_listed_and_the_current_one_sent_on_request() {
    let mut v = vehicle();
    run(&mut v, 0, 10);
    let request = MavCmd::MAV_CMD_REQUEST_MESSAGE;
    let ask = |id: u32, index: f32| command(request, id as f32, index);
    let listed = |m: &[MavMessage]| -> Vec<(u8, u32)> {
        m.iter()
            .filter_map(|x| match x {
                MavMessage::AVAILABLE_MODES(a) => Some((a.mode_index, a.custom_mode)),
                _ => None,
            })
            .collect()
    };
    let (acks, m) = answer(&mut v, &ask(AVAILABLE_MODES_DATA::ID, 0.0));
    assert_eq!(acks, [(request, MavResult::MAV_RESULT_ACCEPTED)]);
    assert_eq!(
        listed(&m),
        MODES
            .iter()
            .zip(1..)
            .map(|(mode, i)| (i, mode.state as u32))
            .collect::<Vec<_>>()
    );
    let (_, m) = answer(&mut v, &ask(AVAILABLE_MODES_DATA::ID, 2.0));
    assert_eq!(listed(&m), [(2, FlightState::Hold as u32)]);
    let (acks, m) = answer(&mut v, &ask(AVAILABLE_MODES_DATA::ID, 9.0));
    assert_eq!(acks, [(request, MavResult::MAV_RESULT_DENIED)]);
    assert!(listed(&m).is_empty());
    let (acks, m) = answer(&mut v, &ask(CURRENT_MODE_DATA::ID, 0.0));
    assert_eq!(acks, [(request, MavResult::MAV_RESULT_ACCEPTED)]);
    let mode = current_modes(&m);
    assert_eq!(mode.len(), 1);
    assert_eq!(mode[0].custom_mode, FlightState::Standby as u32);
}
