//! The range array's sweeps to the ground station as DISTANCE_SENSOR (a child of `vehicle`;
//! `crate::link::distance` builds each message): 26 per sweep, too many for one tick's
//! transmit buffer beside the streams, so [`DISTANCE_SENSORS_PER_TICK`] go out per tick
//! (a sweep takes 7 ms; sweeps come once per node reached, seconds apart). A newer sweep
//! replaces one not yet sent out.

use super::*;
use crate::hal::RangeScan;
use crate::link::distance::distance_sensor;

/// DISTANCE_SENSOR messages sent per tick.
pub const DISTANCE_SENSORS_PER_TICK: usize = 4;

/// A sweep being sent: the readings, the attitude and time of the sweep, the next ray.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct PendingSweep {
    scan: Option<RangeScan>,
    attitude: [f32; 4],
    time_boot_ms: u32,
    next: usize,
}

impl<P: FlightProgram> Vehicle<P> {
    /// Takes the tick's sweep, if any, and sends the next rays of the one being sent.
    pub(super) fn send_distance_sensors(&mut self, frame: &SensorFrame) {
        if let Some(scan) = frame.range {
            let snapshot = self.snapshot();
            self.sweep = PendingSweep {
                scan: Some(scan),
                attitude: snapshot.attitude,
                time_boot_ms: snapshot.time_boot_ms,
                next: 0,
            };
        }
        let Some(scan) = self.sweep.scan else {
            return;
        };
        for _ in 0..DISTANCE_SENSORS_PER_TICK {
            let ray = self.sweep.next;
            let Some(reading) = scan.rays.get(ray) else {
                self.sweep.scan = None;
                return;
            };
            let Some(message) =
                distance_sensor(ray, reading, self.sweep.attitude, self.sweep.time_boot_ms)
            else {
                self.sweep.scan = None;
                return;
            };
            if self.endpoint.send(&message).is_err() {
                // Full: the same ray next tick.
                return;
            }
            self.sweep.next += 1;
        }
    }
}
