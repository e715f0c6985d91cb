//! Signing on the simulator's side: keys from the command line and the wall clock that
//! stamps signed frames (`firmware::link::signing` holds the scheme itself).

use firmware::link::signing::{SECRET_KEY_LEN, SecretKey, timestamp_from_unix_us};

/// The wall clock now, microseconds since the Unix epoch.
pub fn wall_clock_unix_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// The MAVLink signing timestamp of the wall clock now.
pub fn wall_clock_timestamp() -> u64 {
    timestamp_from_unix_us(wall_clock_unix_us())
}

/// A signing key from 64 hexadecimal digits (e.g. `sha256(passphrase)` as MAVProxy and
/// QGroundControl derive it).
pub fn parse_signing_key(text: &str) -> Result<SecretKey, String> {
    let text = text.trim();
    let digits = text.as_bytes();
    if digits.len() != 2 * SECRET_KEY_LEN {
        return Err(format!(
            "signing key must be {} hexadecimal digits, got {}",
            2 * SECRET_KEY_LEN,
            digits.len()
        ));
    }
    let mut key = [0u8; SECRET_KEY_LEN];
    for (byte, pair) in key.iter_mut().zip(digits.chunks_exact(2)) {
        let pair = std::str::from_utf8(pair).map_err(|_| "signing key is not ASCII".to_string())?;
        *byte = u8::from_str_radix(pair, 16)
            .map_err(|_| format!("'{pair}' in the signing key is not hexadecimal"))?;
    }
    Ok(SecretKey::new(key))
}
