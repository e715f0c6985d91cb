//! Feeds arbitrary bytes into the firmware's MAVLink endpoint in chunks whose sizes come from
//! the input, ticking it in between; it must never panic and must account for every byte.
#![no_main]

use firmware::link::{Endpoint, ParamError, ParameterTable};
use libfuzzer_sys::fuzz_target;

/// Two parameters, enough to exercise the parameter protocol.
struct Table([f32; 2]);

impl ParameterTable for Table {
    fn count(&self) -> u16 {
        2
    }
    fn name(&self, index: u16) -> Option<&str> {
        ["GAIN_A", "GAIN_B"].get(usize::from(index)).copied()
    }
    fn get(&self, index: u16) -> Option<f32> {
        self.0.get(usize::from(index)).copied()
    }
    fn index_of(&self, name: &str) -> Option<u16> {
        ["GAIN_A", "GAIN_B"]
            .iter()
            .position(|n| *n == name)
            .map(|i| i as u16)
    }
    fn set(&mut self, index: u16, value: f32) -> Result<f32, ParamError> {
        let slot = self
            .0
            .get_mut(usize::from(index))
            .ok_or(ParamError::UnknownIndex)?;
        if !(0.0..=10.0).contains(&value) {
            return Err(ParamError::OutOfRange);
        }
        *slot = value;
        Ok(value)
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, bytes)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);
    let mut endpoint = Endpoint::new(1, 1);
    let mut table = Table([1.0, 2.0]);
    let mut now_us = 0u64;
    for part in bytes.chunks(chunk) {
        let mut input = part;
        while let Some(event) = endpoint.receive(&mut input, now_us, &mut table) {
            if let firmware::link::LinkEvent::Command(pending) = event {
                let _ = endpoint.acknowledge(pending, firmware::link::CommandDecision::Accepted);
            }
        }
        now_us += 400_000;
        endpoint.tick(now_us, &table);
        let sent = endpoint.pending_tx().len();
        endpoint.consume_tx(sent);
    }
    let stats = endpoint.stats().parser;
    assert!(stats.bytes_in_frames as usize + stats.bytes_discarded as usize <= bytes.len());
});
