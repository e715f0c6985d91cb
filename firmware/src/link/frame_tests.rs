//! Tests of the frame layout helpers ([`FrameLayout`], [`frame_len`], [`FrameHeader::read`])
//! against frames of the `mavlink` crate's own (std) encoder and of [`FrameEncoder`].
//! Test code only: the parent declares this module under #[cfg(test)].

extern crate std;

use std::vec::Vec;

use shared::mavlink::aqwua::{HEARTBEAT_DATA, HIL_SENSOR_DATA};
use shared::mavlink::mavlink_core::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw};
use shared::mavlink::{MavHeader, MavlinkVersion, MessageData};

use super::frame::*;
use super::signing::{SecretKey, Signer};

const SENDER: MavHeader = MavHeader {
    system_id: 42,
    component_id: 7,
    sequence: 9,
};

fn v2_frame<M: MessageData>(message: &M) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(SENDER, message);
    raw.raw_bytes().to_vec()
}

fn v1_frame<M: MessageData>(message: &M) -> Vec<u8> {
    let mut raw = MAVLinkV1MessageRaw::new();
    raw.serialize_message_data(SENDER, message);
    raw.raw_bytes().to_vec()
}

fn sensor() -> HIL_SENSOR_DATA {
    HIL_SENSOR_DATA {
        time_usec: 1234,
        xacc: 0.5,
        abs_pressure: 1013.0,
        ..HIL_SENSOR_DATA::DEFAULT
    }
}

#[test]
fn the_length_of_a_frame_comes_from_its_first_three_bytes() {
    for frame in [
        v2_frame(&sensor()),
        v1_frame(&sensor()),
        v2_frame(&HEARTBEAT_DATA::DEFAULT),
    ] {
        assert_eq!(frame_len(&frame[..LAYOUT_PREFIX_LEN]), Some(frame.len()));
        assert_eq!(frame_len(&frame), Some(frame.len()));
        let layout = FrameLayout::of_prefix(&frame).unwrap();
        assert_eq!(layout.total_len(), frame.len());
        assert_eq!(layout.checksum_offset() + CHECKSUM_LEN, frame.len());
        assert!(!layout.signed());
    }
    // A MAVLink 1 frame needs no flags byte; a MAVLink 2 one does; other bytes are no frame.
    let v1 = v1_frame(&sensor());
    assert_eq!(frame_len(&v1[..2]), Some(v1.len()));
    let v2 = v2_frame(&sensor());
    assert_eq!(frame_len(&v2[..2]), None);
    assert_eq!(frame_len(&[]), None);
    assert_eq!(frame_len(&[0x00, 20, 0]), None);
}

#[test]
fn a_signed_frame_counts_its_signature() {
    let mut encoder = FrameEncoder::new(1, 1);
    encoder.set_signer(Some(Signer::new(SecretKey::new([3; 32]), 1, 1000)));
    encoder.send(&sensor()).unwrap();
    let frame = encoder.pending();
    let layout = FrameLayout::of_prefix(frame).unwrap();
    assert!(layout.signed());
    assert_eq!(layout.signature_len(), SIGNATURE_LEN);
    assert_eq!(frame_len(frame), Some(frame.len()));
    assert_eq!(
        layout,
        FrameLayout::v2(layout.payload_len, true),
        "the encoder's layout"
    );
    assert_eq!(
        layout.checksum_matches(frame, HIL_SENSOR_DATA::EXTRA_CRC),
        Some(true)
    );
}

#[test]
fn the_header_and_payload_are_where_the_layout_says() {
    for (frame, version) in [
        (v2_frame(&sensor()), MavlinkVersion::V2),
        (v1_frame(&sensor()), MavlinkVersion::V1),
    ] {
        let layout = FrameLayout::of_prefix(&frame).unwrap();
        let header = FrameHeader::read(&frame).unwrap();
        assert_eq!(layout.version, version);
        assert_eq!(header.version, version);
        assert_eq!(
            (header.sequence, header.system_id, header.component_id),
            (9, 42, 7)
        );
        assert_eq!(header.message_id, HIL_SENSOR_DATA::ID);
        assert!(!header.signed);
        let payload = &frame[layout.payload()];
        let decoded = HIL_SENSOR_DATA::deser(version, payload).unwrap();
        assert_eq!(decoded.time_usec, 1234);
        // Incomplete headers read as nothing.
        assert_eq!(FrameHeader::read(&frame[..layout.header_len() - 1]), None);
        assert!(FrameHeader::read(&frame[..layout.header_len()]).is_some());
    }
}

#[test]
fn the_checksum_is_checked_only_on_a_whole_frame() {
    let frame = v2_frame(&sensor());
    let layout = FrameLayout::of_prefix(&frame).unwrap();
    let extra = HIL_SENSOR_DATA::EXTRA_CRC;
    assert_eq!(layout.checksum_matches(&frame, extra), Some(true));
    assert_eq!(
        layout.checksum_matches(&frame[..frame.len() - 1], extra),
        None
    );
    assert_eq!(
        layout.checksum_matches(&frame, extra.wrapping_add(1)),
        Some(false)
    );
    let mut damaged = frame.clone();
    damaged[layout.payload().start] ^= 0x40;
    assert_eq!(layout.checksum_matches(&damaged, extra), Some(false));
    // Bytes after the frame are not the frame's.
    let mut longer = frame.clone();
    longer.extend_from_slice(&[0xFD, 1, 2]);
    assert_eq!(layout.checksum_matches(&longer, extra), Some(true));
}
