//! The telemetry streams and their rates: a fixed table of the messages the vehicle streams,
//! each with its default interval and the one a ground station set with
//! MAV_CMD_SET_MESSAGE_INTERVAL (read back with MAV_CMD_GET_MESSAGE_INTERVAL or
//! MAV_CMD_REQUEST_MESSAGE of MESSAGE_INTERVAL, answered with MESSAGE_INTERVAL).
//!
//! A ground station may lower any rate, turn a stream off (interval -1; not HEARTBEAT, which
//! tells it the vehicle is alive: denied), restore the default (0), and raise a rate up to
//! [`MAX_STREAM_HZ`]: a shorter interval is accepted and set to [`MIN_INTERVAL_US`] (the
//! MESSAGE_INTERVAL answer says what is in force). A message that is not streamed, or an
//! interval that is not a whole number of microseconds, is denied. The intervals are not
//! persisted: each boot starts at the defaults. Any streamed message can also be asked for once
//! ([`StreamTable::request_once`]: MAV_CMD_REQUEST_MESSAGE, or the vehicle when home moves):
//! it is then due at the next round, even while its stream is off. Pure and heap-free.

use shared::mavlink::MessageData;
use shared::mavlink::aqwua::{
    AQWUA_PLANNER_STATUS_DATA, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, BATTERY_STATUS_DATA,
    CURRENT_MODE_DATA, EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_GLOBAL_ORIGIN_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MESSAGE_INTERVAL_DATA,
    MISSION_CURRENT_DATA, POSITION_TARGET_LOCAL_NED_DATA, SCALED_PRESSURE_DATA, SYS_STATUS_DATA,
};

/// MAV_CMD_GET_MESSAGE_INTERVAL (510): superseded by MAV_CMD_REQUEST_MESSAGE of
/// MESSAGE_INTERVAL in the common set since 2022, but still sent by ground stations, so both
/// are answered.
#[allow(deprecated)]
pub const GET_MESSAGE_INTERVAL: u16 =
    shared::mavlink::aqwua::MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL as u16;

/// HEARTBEAT and CURRENT_MODE rate, Hz.
pub const HEARTBEAT_HZ: u32 = 1;
/// Attitude, position and setpoint rate, Hz.
pub const STATE_HZ: u32 = 50;
/// System status, battery, mission progress, origin, home and pressure rate, Hz.
pub const SYSTEM_HZ: u32 = 2;
/// AQWUA_PLANNER_STATUS rate, Hz.
pub const PLANNER_HZ: u32 = 1;
/// The fastest any stream may be set to, Hz: the state rate, which the 1 kHz control tick
/// and the ground link's budget carry.
pub const MAX_STREAM_HZ: u32 = STATE_HZ;
/// The shortest interval a ground station may set, us.
pub const MIN_INTERVAL_US: u32 = 1_000_000 / MAX_STREAM_HZ;

/// One streamed message: its id and default rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamSpec {
    /// Message id.
    pub id: u32,
    /// Default rate, Hz.
    pub default_hz: u32,
}

const fn spec<M: MessageData>(default_hz: u32) -> StreamSpec {
    StreamSpec {
        id: M::ID,
        default_hz,
    }
}

/// Every stream, in the order sent within one tick.
pub const STREAMS: [StreamSpec; STREAM_COUNT] = [
    spec::<HEARTBEAT_DATA>(HEARTBEAT_HZ),
    spec::<CURRENT_MODE_DATA>(HEARTBEAT_HZ),
    spec::<ATTITUDE_QUATERNION_DATA>(STATE_HZ),
    spec::<ATTITUDE_DATA>(STATE_HZ),
    spec::<LOCAL_POSITION_NED_DATA>(STATE_HZ),
    spec::<POSITION_TARGET_LOCAL_NED_DATA>(STATE_HZ),
    spec::<GLOBAL_POSITION_INT_DATA>(STATE_HZ),
    spec::<SYS_STATUS_DATA>(SYSTEM_HZ),
    spec::<BATTERY_STATUS_DATA>(SYSTEM_HZ),
    spec::<EXTENDED_SYS_STATE_DATA>(SYSTEM_HZ),
    spec::<MISSION_CURRENT_DATA>(SYSTEM_HZ),
    spec::<GPS_GLOBAL_ORIGIN_DATA>(SYSTEM_HZ),
    spec::<HOME_POSITION_DATA>(SYSTEM_HZ),
    spec::<SCALED_PRESSURE_DATA>(SYSTEM_HZ),
    spec::<AQWUA_PLANNER_STATUS_DATA>(PLANNER_HZ),
];

/// Streams in [`STREAMS`].
pub const STREAM_COUNT: usize = 15;

/// Why an interval was not set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalRefusal {
    /// The message is not streamed here.
    NotStreamed,
    /// Not -1, 0 or a positive whole number of microseconds.
    BadInterval,
    /// HEARTBEAT cannot be turned off.
    HeartbeatOff,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Entry {
    /// Interval in force, us; `None` off.
    interval_us: Option<u32>,
    /// When next due, us of sensor time.
    next_us: u64,
    /// Asked for once (MAV_CMD_REQUEST_MESSAGE): due at the next round whatever the interval.
    once: bool,
}

/// The rates in force and when each stream is next due.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamTable {
    entries: [Entry; STREAM_COUNT],
}

impl Default for StreamTable {
    fn default() -> Self {
        Self::new()
    }
}

fn default_interval_us(spec: &StreamSpec) -> u32 {
    1_000_000 / spec.default_hz.max(1)
}

fn index_of(id: u32) -> Option<usize> {
    STREAMS.iter().position(|s| s.id == id)
}

impl StreamTable {
    /// Every stream at its default rate, all due at once.
    pub fn new() -> Self {
        let mut entries = [Entry {
            interval_us: None,
            next_us: 0,
            once: false,
        }; STREAM_COUNT];
        for (entry, spec) in entries.iter_mut().zip(STREAMS.iter()) {
            entry.interval_us = Some(default_interval_us(spec));
        }
        Self { entries }
    }

    /// True when stream `id` is due at `now_us` (or was asked for once since the last
    /// round); schedules its next time (missed periods are skipped). An unknown stream is
    /// never due, a disabled one only when asked for.
    pub fn due(&mut self, id: u32, now_us: u64) -> bool {
        let Some(entry) = index_of(id).and_then(|i| self.entries.get_mut(i)) else {
            return false;
        };
        let once = core::mem::take(&mut entry.once);
        let Some(period) = entry.interval_us.map(u64::from) else {
            return once;
        };
        if now_us < entry.next_us {
            return once;
        }
        let periods = (now_us - entry.next_us) / period + 1;
        entry.next_us += periods * period;
        true
    }

    /// Sets stream `id` to `interval_us` (MAV_CMD_SET_MESSAGE_INTERVAL param2: -1 off, 0 the
    /// default, else the interval, raised to [`MIN_INTERVAL_US`]). The new interval starts
    /// from `now_us`.
    pub fn set(&mut self, id: f32, interval_us: f32, now_us: u64) -> Result<(), IntervalRefusal> {
        let index = crate::math::whole_number(id, u32::MAX)
            .and_then(index_of)
            .ok_or(IntervalRefusal::NotStreamed)?;
        let spec = STREAMS.get(index).ok_or(IntervalRefusal::NotStreamed)?;
        let interval = if interval_us == -1.0 {
            if spec.id == HEARTBEAT_DATA::ID {
                return Err(IntervalRefusal::HeartbeatOff);
            }
            None
        } else {
            match crate::math::whole_number(interval_us, i32::MAX as u32) {
                Some(0) => Some(default_interval_us(spec)),
                Some(us) => Some(us.max(MIN_INTERVAL_US)),
                None => return Err(IntervalRefusal::BadInterval),
            }
        };
        if let Some(entry) = self.entries.get_mut(index) {
            *entry = Entry {
                interval_us: interval,
                next_us: now_us,
                once: entry.once,
            };
        }
        Ok(())
    }

    /// Asks for one message of stream `id` at the next round, whatever its interval (off
    /// too); false when `id` is not streamed.
    pub fn request_once(&mut self, id: u32) -> bool {
        match index_of(id).and_then(|i| self.entries.get_mut(i)) {
            Some(entry) => {
                entry.once = true;
                true
            }
            None => false,
        }
    }

    /// True when message `id` is one of [`STREAMS`].
    pub fn is_streamed(id: u32) -> bool {
        index_of(id).is_some()
    }

    /// MESSAGE_INTERVAL of message `id`: the interval in force, -1 off, 0 not streamed.
    pub fn interval(&self, id: f32) -> MESSAGE_INTERVAL_DATA {
        let whole = crate::math::whole_number(id, u32::MAX);
        let entry = whole.and_then(index_of).and_then(|i| self.entries.get(i));
        MESSAGE_INTERVAL_DATA {
            interval_us: entry.map_or(0, |e| e.interval_us.map_or(-1, |us| us as i32)),
            message_id: whole.unwrap_or(0) as u16,
        }
    }
}
