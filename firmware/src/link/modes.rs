//! Flight modes over MAVLink: the custom modes of HEARTBEAT.custom_mode, the standard modes
//! (AVAILABLE_MODES, CURRENT_MODE, MAV_CMD_DO_SET_STANDARD_MODE) and the mode requests
//! (MAV_CMD_DO_SET_MODE, SET_MODE) turned into the commander's commands. Which changes are
//! possible is the commander's decision (`crate::commander`); here modes are only named and
//! numbered.
//!
//! `custom_mode` is laid out as PX4 lays it out (`px4_custom_mode.h`: bits 16-23 the main
//! mode, 24-31 the sub mode, 0-15 reserved), which MAVSDK reads for every autopilot that is not
//! ArduPilot; HEARTBEAT.autopilot stays MAV_AUTOPILOT_GENERIC. Every mode of this vehicle is
//! autonomous, so all sit under the main mode AUTO (4):
//!
//! | mode    | main/sub       | custom_mode   | standard mode        | selectable |
//! |---------|----------------|---------------|----------------------|------------|
//! | Ready   | AUTO 4/READY 1 | `0x0104_0000` | NON_STANDARD (0)     | no (disarmed on the stand) |
//! | Hold    | AUTO 4/LOITER 3| `0x0304_0000` | NON_STANDARD (0)     | yes |
//! | Mission | AUTO 4/MISSION 4 | `0x0404_0000` | MISSION (6)        | yes |
//! | Return  | AUTO 4/RTL 5   | `0x0504_0000` | SAFE_RECOVERY (5)    | yes |
//!
//! Hold is not MAV_STANDARD_MODE_POSITION_HOLD: that one is a manual (stick) mode, and this
//! vehicle has no sticks. Before its first tick the vehicle reports `custom_mode` 0 (booting).

use crate::commander::Command;
use shared::mavlink::aqwua::{
    AVAILABLE_MODES_DATA, CURRENT_MODE_DATA, MavModeFlag, MavModeProperty, MavStandardMode,
    MavState,
};
use shared::mavlink::mavlink_core::types::CharArray;

/// PX4's main mode AUTO (`PX4_CUSTOM_MAIN_MODE_AUTO`, px4_custom_mode.h).
pub const MAIN_MODE_AUTO: u8 = 4;
/// PX4's AUTO sub mode READY (`PX4_CUSTOM_SUB_MODE_AUTO_READY`).
pub const SUB_MODE_READY: u8 = 1;
/// PX4's AUTO sub mode LOITER (`PX4_CUSTOM_SUB_MODE_AUTO_LOITER`): MAVSDK's Hold.
pub const SUB_MODE_LOITER: u8 = 3;
/// PX4's AUTO sub mode MISSION (`PX4_CUSTOM_SUB_MODE_AUTO_MISSION`).
pub const SUB_MODE_MISSION: u8 = 4;
/// PX4's AUTO sub mode RTL (`PX4_CUSTOM_SUB_MODE_AUTO_RTL`): MAVSDK's ReturnToLaunch.
pub const SUB_MODE_RTL: u8 = 5;

/// `custom_mode` of a main and a sub mode: main in bits 16-23, sub in bits 24-31.
pub const fn custom_mode(main: u8, sub: u8) -> u32 {
    ((main as u32) << 16) | ((sub as u32) << 24)
}

/// The main and sub mode of a `custom_mode` (the reserved low 16 bits are ignored).
pub const fn main_sub(custom_mode: u32) -> (u8, u8) {
    ((custom_mode >> 16) as u8, (custom_mode >> 24) as u8)
}

/// Flight state as reported to the ground station: the discriminant is the `custom_mode`,
/// in PX4's main/sub-mode layout (the table above).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum FlightState {
    /// Initialising (no mode yet).
    #[default]
    Boot = 0,
    /// Disarmed, ready to arm: the mode Ready (AUTO.READY).
    Standby = custom_mode(MAIN_MODE_AUTO, SUB_MODE_READY),
    /// Armed, holding position: the mode Hold (AUTO.LOITER).
    Hold = custom_mode(MAIN_MODE_AUTO, SUB_MODE_LOITER),
    /// Flying the uploaded mission: the mode Mission (AUTO.MISSION).
    Mission = custom_mode(MAIN_MODE_AUTO, SUB_MODE_MISSION),
    /// Returning to the start position: the mode Return (AUTO.RTL).
    ReturnToStart = custom_mode(MAIN_MODE_AUTO, SUB_MODE_RTL),
}

impl FlightState {
    /// True when the rotors may spin.
    pub fn is_armed(self) -> bool {
        matches!(self, Self::Hold | Self::Mission | Self::ReturnToStart)
    }

    /// `base_mode` flags of the state.
    pub fn base_mode(self) -> MavModeFlag {
        let mut mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.is_armed() {
            mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        }
        if matches!(self, Self::Hold | Self::Mission | Self::ReturnToStart) {
            mode |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        }
        if matches!(self, Self::Mission | Self::ReturnToStart) {
            mode |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
        }
        mode
    }

    /// `system_status` of the state.
    pub fn system_status(self) -> MavState {
        match self {
            Self::Boot => MavState::MAV_STATE_BOOT,
            Self::Standby => MavState::MAV_STATE_STANDBY,
            Self::Hold | Self::Mission | Self::ReturnToStart => MavState::MAV_STATE_ACTIVE,
        }
    }
}

/// One flight mode as AVAILABLE_MODES describes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeInfo {
    /// The flight state of the mode (its number is the `custom_mode`).
    pub state: FlightState,
    /// The standard mode it is, or NON_STANDARD.
    pub standard: MavStandardMode,
    /// Name, for the modes that are not standard (the spec omits it for standard ones).
    pub name: &'static str,
    /// A ground station may select it.
    pub selectable: bool,
}

/// Every mode of the vehicle, in AVAILABLE_MODES order (`mode_index` = position + 1).
pub const MODES: [ModeInfo; 4] = [
    ModeInfo {
        state: FlightState::Standby,
        standard: MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
        name: "Ready",
        selectable: false,
    },
    ModeInfo {
        state: FlightState::Hold,
        standard: MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
        name: "Hold",
        selectable: true,
    },
    ModeInfo {
        state: FlightState::Mission,
        standard: MavStandardMode::MAV_STANDARD_MODE_MISSION,
        name: "",
        selectable: true,
    },
    ModeInfo {
        state: FlightState::ReturnToStart,
        standard: MavStandardMode::MAV_STANDARD_MODE_SAFE_RECOVERY,
        name: "",
        selectable: true,
    },
];

/// The mode of `state` (Boot has none).
pub fn mode_of(state: FlightState) -> Option<&'static ModeInfo> {
    MODES.iter().find(|m| m.state == state)
}

/// AVAILABLE_MODES for the mode at `index` (1-based), `None` outside the table.
pub fn available_mode(index: u8) -> Option<AVAILABLE_MODES_DATA> {
    let mode = MODES.get(usize::from(index).checked_sub(1)?)?;
    let mut properties = MavModeProperty::empty();
    if mode.selectable {
        properties |= MavModeProperty::MAV_MODE_PROPERTY_AUTO_MODE;
    } else {
        properties |= MavModeProperty::MAV_MODE_PROPERTY_NOT_USER_SELECTABLE;
    }
    let mut name = [0u8; 35];
    for (slot, byte) in name.iter_mut().zip(mode.name.bytes()) {
        *slot = byte;
    }
    Some(AVAILABLE_MODES_DATA {
        custom_mode: mode.state as u32,
        properties,
        number_modes: MODES.len() as u8,
        mode_index: index,
        standard_mode: mode.standard,
        mode_name: CharArray::new(name),
    })
}

/// CURRENT_MODE: the mode flown and the one last commanded (`intended`, 0 unknown).
pub fn current_mode(state: FlightState, intended: FlightState) -> CURRENT_MODE_DATA {
    CURRENT_MODE_DATA {
        custom_mode: state as u32,
        intended_custom_mode: intended as u32,
        standard_mode: mode_of(state)
            .map_or(MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD, |m| {
                m.standard
            }),
    }
}

/// Why a mode request was refused before the commander saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeRefusal {
    /// No such mode (or a base-mode-only request): UNSUPPORTED (DO_SET_STANDARD_MODE: FAILED,
    /// as its spec says).
    Unknown,
    /// A mode the ground station may not select (Ready: disarm instead): DENIED.
    NotSelectable,
}

/// The commander's command of a selectable mode.
pub fn command_of(state: FlightState) -> Result<Command, ModeRefusal> {
    match state {
        FlightState::Hold => Ok(Command::HoldPosition),
        FlightState::Mission => Ok(Command::FlyMission),
        FlightState::ReturnToStart => Ok(Command::ReturnToStart),
        FlightState::Standby => Err(ModeRefusal::NotSelectable),
        FlightState::Boot => Err(ModeRefusal::Unknown),
    }
}

fn state_of_custom(custom_mode: u32) -> Option<FlightState> {
    let wanted = main_sub(custom_mode);
    MODES
        .iter()
        .find(|m| main_sub(m.state as u32) == wanted)
        .map(|m| m.state)
}

/// A whole number 0..=255 of a float parameter.
fn small_whole(value: f32) -> Option<u8> {
    crate::math::whole_number(value, u32::from(u8::MAX)).map(|v| v as u8)
}

/// Smallest whole `custom_mode` DO_SET_MODE's param2 may carry: a main mode is below 256.
const WHOLE_CUSTOM_MODE_MIN: u32 = 1 << 16;

/// MAV_CMD_DO_SET_MODE: param1 the base mode (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED must be
/// set: only custom modes are selected here), then either param2 the main mode and param3
/// the sub mode (PX4's way, what MAVSDK sends), or param2 the whole `custom_mode` as
/// HEARTBEAT reports it and param3 0 (what pymavlink's `set_mode` and MAVProxy's
/// `mode NUMBER` send for an autopilot that is not PX4). A main mode is below 256 and every
/// whole `custom_mode` of this vehicle at least 2^16 with its reserved low 16 bits clear, so
/// the two readings never meet.
pub fn requested_mode(params: &[f32; 7]) -> Result<Command, ModeRefusal> {
    let [base, main, sub, ..] = *params;
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits();
    let (Some(base), Some(sub)) = (small_whole(base), small_whole(sub)) else {
        return Err(ModeRefusal::Unknown);
    };
    if base & custom == 0 {
        return Err(ModeRefusal::Unknown);
    }
    let wanted = match (small_whole(main), crate::math::whole_number(main, u32::MAX)) {
        (Some(main), _) => custom_mode(main, sub),
        (None, Some(whole))
            if sub == 0 && whole >= WHOLE_CUSTOM_MODE_MIN && whole & 0xFFFF == 0 =>
        {
            whole
        }
        _ => return Err(ModeRefusal::Unknown),
    };
    state_of_custom(wanted)
        .ok_or(ModeRefusal::Unknown)
        .and_then(command_of)
}

/// MAV_CMD_DO_SET_STANDARD_MODE: param1 the standard mode.
pub fn requested_standard_mode(params: &[f32; 7]) -> Result<Command, ModeRefusal> {
    let [standard, ..] = *params;
    let standard = small_whole(standard).ok_or(ModeRefusal::Unknown)?;
    MODES
        .iter()
        .find(|m| {
            m.standard != MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD
                && m.standard as u8 == standard
        })
        .ok_or(ModeRefusal::Unknown)
        .and_then(|m| command_of(m.state))
}
