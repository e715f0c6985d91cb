//! Tests of the vehicle's persistent record at run time: a parameter and a signing key
//! survive a reboot, nothing is written while armed, a failed write is tried again.
//! Test code only: the parent declares this module under #[cfg(test)].

use super::*;
use crate::link::vehicle::RestoreError;
use crate::storage::{RecordError, RecordSink, RecordSource, StoreError};

/// A store in memory: what a flash sector or the simulator's file holds.
#[derive(Default)]
struct Memory {
    bytes: Vec<u8>,
    writes: u32,
    fail: bool,
}

impl RecordSource for Memory {
    fn read_record(&mut self, out: &mut [u8]) -> Result<usize, StoreError> {
        let n = self.bytes.len().min(out.len());
        out[..n].copy_from_slice(&self.bytes[..n]);
        Ok(n)
    }
}

impl RecordSink for Memory {
    fn write_record(&mut self, bytes: &[u8]) -> Result<(), StoreError> {
        if self.fail {
            return Err(StoreError::Io);
        }
        self.bytes = bytes.to_vec();
        self.writes += 1;
        Ok(())
    }
}

fn param_set(value: f32) -> Vec<u8> {
    param_set_frame("AIR_POS_KP_Z", value)
}

fn setup_signing(key: [u8; 32]) -> Vec<u8> {
    frame_bytes(
        &SETUP_SIGNING_DATA {
            initial_timestamp: 1_000_000,
            target_system: VEHICLE_SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            secret_key: key,
        },
        GCS,
    )
}

#[test]
fn an_empty_store_restores_nothing_and_the_defaults_stay() {
    let mut v = vehicle();
    let defaults = *v.stack().params();
    assert_eq!(
        v.restore(&mut Memory::default()),
        Err(RestoreError::Record(RecordError::Erased))
    );
    assert_eq!(*v.stack().params(), defaults);
}

#[test]
fn a_parameter_and_a_key_survive_a_reboot() {
    let mut store = Memory::default();
    let mut v = vehicle();
    v.set_link_trusted(true);
    v.persist(&mut store);
    assert_eq!(store.writes, 0, "nothing changed, nothing written");
    v.receive(&param_set(2.5));
    v.receive(&setup_signing([7; 32]));
    drain(&mut v);
    v.persist(&mut store);
    assert_eq!(store.writes, 1);
    v.persist(&mut store);
    assert_eq!(store.writes, 1, "written once per change");

    let mut rebooted = vehicle();
    let restored = rebooted.restore(&mut store).unwrap();
    assert!(restored.key);
    assert!(restored.params.is_some());
    assert_eq!(rebooted.stack().params().air.position.kp[2], 2.5);
    // The restored key is in force: an unsigned command is refused.
    rebooted.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0));
    assert!(acks(&drain(&mut rebooted)).is_empty());
    assert!(rebooted.link_stats().signing.unsigned >= 1);
}

#[test]
fn a_change_in_flight_is_written_at_the_disarm_and_a_failed_write_is_tried_again() {
    let mut store = Memory {
        fail: true,
        ..Memory::default()
    };
    let mut v = vehicle();
    armed_at(&mut v, [0.0, 0.0, -1.0], None);
    v.receive(&param_set(2.0));
    drain(&mut v);
    v.persist(&mut store);
    assert_eq!(v.persist_stats().deferred, 1, "armed: waits");
    v.receive(&command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0));
    drain(&mut v);
    v.persist(&mut store);
    assert_eq!(v.persist_stats().failures, 1);
    store.fail = false;
    v.persist(&mut store);
    assert_eq!((store.writes, v.persist_stats().writes), (1, 1));
}
