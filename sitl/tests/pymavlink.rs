//! Interoperability with pymavlink: the `.tlog` reads back with `mavutil`, and a pymavlink
//! ground station (tests/python/gcs_session.py) flies a session against `sitl maneuver`.
//! The Python environment is made under `target/pyenv` on first use (`common::python`).

mod common;

use common::python::{lines_of, python, text_of, workspace};
use common::{READY_TIMEOUT, TestDir};
use shared::mavlink::Message;
use sitl::link::{TLOG_EPOCH_US, TlogReader, frame_message};
use std::process::{Command, Stdio};
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

/// Message names in a tlog, read by this crate: (timestamps, names), the AQWUA messages
/// named `UNKNOWN_<id>` as pymavlink's common set names them.
fn read_tlog(bytes: &[u8]) -> (Vec<u64>, Vec<String>) {
    read_tlog_as(bytes, false)
}

/// [`read_tlog`], the AQWUA messages by their own names when `aqwua_names`.
fn read_tlog_as(bytes: &[u8], aqwua_names: bool) -> (Vec<u64>, Vec<String>) {
    let mut log = TlogReader::new(bytes);
    let mut stamps = Vec::new();
    let mut names = Vec::new();
    while let Some(record) = log.next_record().unwrap() {
        stamps.push(record.stamp_us);
        let message = frame_message(record.frame).unwrap();
        // pymavlink's common set names the project's own messages by id.
        names.push(
            if !aqwua_names
                && (message.message_name().starts_with("AQWUA_")
                    || NOT_IN_PYMAVLINK_COMMON.contains(&message.message_name()))
            {
                format!("UNKNOWN_{}", message.message_id())
            } else {
                message.message_name().to_string()
            },
        );
    }
    (stamps, names)
}

/// Messages of the crate's common set that pymavlink 2.4.50's `common` dialect does not define
/// (its default ardupilotmega dialect does): read with `common`, pymavlink names them by id.
const NOT_IN_PYMAVLINK_COMMON: [&str; 2] = ["CURRENT_MODE", "AVAILABLE_MODES"];

#[test]
fn tlog_reads_back_with_pymavlink() {
    let dir = TestDir::new("pymavlink-tlog");
    let tlog = dir.join("run.tlog");
    let out = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args([
            "maneuver", "--medium", "air", "--to", "0.3,0,0", "--gcs", "none", "--tlog",
        ])
        .arg(&tlog)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&tlog).unwrap();
    let (stamps, names) = read_tlog(&bytes);
    assert!(stamps.windows(2).all(|w| w[0] <= w[1]));
    assert!(stamps[0] >= TLOG_EPOCH_US);
    let mut expected: Vec<&str> = names.iter().map(String::as_str).collect();
    expected.sort_unstable();
    expected.dedup();
    for must in [
        "HIL_SENSOR",
        "HIL_ACTUATOR_CONTROLS",
        "HIL_STATE_QUATERNION",
        "HEARTBEAT",
        "COMMAND_ACK",
        "MISSION_ACK",
    ] {
        assert!(expected.contains(&must), "{must} missing from {expected:?}");
    }
    // pymavlink reads with the common set; the AQWUA messages come back as UNKNOWN_<id>.
    let script = r#"
import sys
from pymavlink import mavutil
log = mavutil.mavlink_connection(sys.argv[1], dialect='common')
last, types, n = 0.0, set(), 0
while True:
    m = log.recv_match()
    if m is None:
        break
    t = m._timestamp
    assert t >= last, (t, last)
    last = t
    types.add(m.get_type())
    n += 1
print(n)
print(' '.join(sorted(types)))
"#;
    let out = Command::new(python())
        .args(["-c", script])
        .arg(&tlog)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    let count: usize = lines.next().unwrap().parse().unwrap();
    let types: Vec<&str> = lines.next().unwrap().split(' ').collect();
    assert_eq!(types, expected);
    assert_eq!(count, names.len());
}

/// Longest a ground station session may take (its own waits are bounded, 20 s each).
const SESSION_TIMEOUT: Duration = Duration::from_secs(120);

/// Runs `tests/python/<script> 0 <script_args>` (the script binds a port the system picks and
/// prints `LISTENING <port>`), then `sitl maneuver --wait-for-gcs` in air (plus `sitl_args`)
/// with that ground station, and asserts that the script ends with `OK` and that the tlog is
/// stamped with the wall clock; returns the script's output.
fn ground_station_session(script: &str, sitl_args: &[&str], script_args: &[&str]) -> String {
    ground_station_session_in("air", script, sitl_args, script_args)
}

/// [`ground_station_session`] with `sitl maneuver --medium medium`.
fn ground_station_session_in(
    medium: &str,
    script: &str,
    sitl_args: &[&str],
    script_args: &[&str],
) -> String {
    let dir = TestDir::new(&format!("pymavlink-{script}-{medium}"));
    let mut session = Command::new(python())
        .arg(workspace().join("tests/python").join(script))
        .arg("0")
        .args(script_args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = lines_of(session.stdout.take().unwrap());
    let errors = text_of(session.stderr.take().unwrap());
    let mut text = String::new();
    let port = loop {
        match lines.recv_timeout(READY_TIMEOUT) {
            Ok(line) => match line.strip_prefix("LISTENING ") {
                Some(port) => break port.parse::<u16>().unwrap(),
                None => text.push_str(&line),
            },
            Err(e) => {
                session.kill().ok();
                session.wait().ok();
                panic!(
                    "the GCS script did not listen ({e}): {text} {}",
                    errors.join().unwrap()
                );
            }
        }
    };
    let gcs = format!("127.0.0.1:{port}");
    let tlog = dir.join(&format!("{script}.tlog"));
    // The run reads the wall clock for its tlog epoch after this.
    let before = sitl::link::wall_clock_unix_us();
    let mut sitl = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args([
            "maneuver",
            "--medium",
            medium,
            "--to",
            "0.2,0,0",
            "--speed",
            "1",
            "--wait-for-gcs",
            "--gcs",
            &gcs,
            "--tlog",
        ])
        .arg(&tlog)
        .args(sitl_args)
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let sim_errors = text_of(sitl.stderr.take().unwrap());
    // The script's output ends when it exits.
    let deadline = Instant::now() + SESSION_TIMEOUT;
    loop {
        match lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(line) => {
                text.push_str(&line);
                text.push('\n');
            }
            Err(RecvTimeoutError::Disconnected) => break,
            Err(RecvTimeoutError::Timeout) => {
                session.kill().ok();
                sitl.kill().ok();
                panic!("the GCS session did not finish within {SESSION_TIMEOUT:?}: {text}");
            }
        }
    }
    let status = session.wait().unwrap();
    sitl.kill().ok();
    sitl.wait().ok();
    let after = sitl::link::wall_clock_unix_us();
    assert!(
        status.success() && text.contains("OK"),
        "session: {text} {} / sitl: {}",
        errors.join().unwrap(),
        sim_errors.join().unwrap()
    );
    // At --speed 1 the tlog is stamped with the wall clock (the run's start plus the paced
    // simulated time): the first stamp is no earlier than the run's start and the last no
    // later than its end. Bounds a slow machine cannot break (it makes the simulated time lag
    // the wall clock, never lead it); the second allows the one tick a frame's stamp may lead
    // the pacing by, with margin for the wall clock being slewed.
    const LEAD_US: u64 = 1_000_000;
    let stamps = flushed_stamps(&std::fs::read(&tlog).unwrap());
    assert!(stamps.len() > 100, "{} stamps", stamps.len());
    assert!(stamps.windows(2).all(|w| w[0] <= w[1]));
    assert!(
        stamps[0] >= before && stamps[stamps.len() - 1] <= after + LEAD_US,
        "stamps {}..{} outside the run {before}..{after}",
        stamps[0],
        stamps[stamps.len() - 1]
    );
    text
}

/// The stamps of the whole frames of a tlog whose writer was killed (its tail may be cut).
fn flushed_stamps(bytes: &[u8]) -> Vec<u64> {
    let mut log = TlogReader::new(bytes);
    let mut stamps = Vec::new();
    while let Ok(Some(record)) = log.next_record() {
        stamps.push(record.stamp_us);
    }
    stamps
}

/// The session in air: parameters, mission, arming, a disarm in flight refused unless
/// forced, and no packet lost on the ground link.
#[test]
fn pymavlink_ground_station_session() {
    let text = ground_station_session("gcs_session.py", &[], &["air"]);
    assert!(text.contains(", 0 lost"), "{text}");
    // On the map: the default origin (ArduPilot SITL's CMAC), the vehicle on the stand there.
    assert!(text.contains("at -35.36"), "{text}");
}

/// The same session under water: the disarm refusal says so.
#[test]
fn pymavlink_ground_station_session_in_water() {
    let text = ground_station_session_in("water", "gcs_session.py", &[], &["water"]);
    assert!(text.contains("denied (disarm refused: in water"), "{text}");
}

/// MAVLink 2 signing end to end (docs/reliability.md, "Signing"): unsigned and wrongly
/// signed requests are refused and counted, signed ones obeyed, a replay refused, and
/// pymavlink verifies the vehicle's signed telemetry.
#[test]
fn pymavlink_signed_session() {
    let key = "5f1d3a0c9b2e4f6a8c7d1e0b3a5c7e9f00112233445566778899aabbccddeeff";
    let text = ground_station_session("signed_session.py", &["--signing-key", key], &[key]);
    println!("{text}");
    for line in ["unsigned: refused", "wrong key: refused", "replay: refused"] {
        assert!(text.contains(line), "{line} missing from {text}");
    }
}

/// A cave mission flown by the firmware behind its MAVLink endpoint leaves its `.tlog` in
/// the mission folder, and pymavlink reads it back: monotonic timestamps, the range requests
/// and answers, the planner status and the mission's STATUSTEXT events.
#[test]
fn mission_tlog_reads_back_with_pymavlink() {
    let work = TestDir::new("pymavlink-mission");
    let dir = work.join("mission-2-air-air");
    let out = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args([
            "mission",
            "--seed",
            "2",
            "--problem",
            "air",
            "--vehicle",
            "air",
            "--gcs",
            "none",
            "--json",
            "--out",
        ])
        .arg(&dir)
        .current_dir(work.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let json: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(json["solved"], true, "{json}");
    assert_eq!(json["link"]["kind"], "inproc");
    assert_eq!(json["link"]["lost"], 0);
    let tlog = dir.join("run.tlog");
    let bytes = std::fs::read(&tlog).unwrap();
    let (stamps, names) = read_tlog(&bytes);
    assert!(stamps.windows(2).all(|w| w[0] <= w[1]));
    let count = |name: &str| names.iter().filter(|n| *n == name).count();
    // One lockstep exchange per simulated millisecond, from the stand to the rest at the goal.
    let duration_s = json["duration_s"].as_f64().unwrap();
    assert!(count("HIL_SENSOR") as f64 >= duration_s * 1000.0);
    assert_eq!(count("HIL_SENSOR"), count("HIL_ACTUATOR_CONTROLS"));
    // Every range request (44007) was answered: a sweep by AQWUA_RANGE_SCAN (44000), a probe
    // by AQWUA_RANGE_PROBE (44008).
    let requests = count("UNKNOWN_44007");
    assert_eq!(
        json["link"]["range_requests"].as_u64().unwrap() as usize,
        requests
    );
    assert_eq!(requests, count("UNKNOWN_44000") + count("UNKNOWN_44008"));
    assert!(
        count("UNKNOWN_44002") as f64 >= duration_s - 1.0,
        "planner status at 1 Hz"
    );
    let script = r#"
import sys
from pymavlink import mavutil
log = mavutil.mavlink_connection(sys.argv[1], dialect='common')
last, n, texts = 0.0, 0, []
while True:
    m = log.recv_match()
    if m is None:
        break
    assert m._timestamp >= last, (m._timestamp, last)
    last = m._timestamp
    n += 1
    if m.get_type() == 'STATUSTEXT':
        texts.append(m.text)
print(n)
print('|'.join(texts))
"#;
    let out = Command::new(python())
        .args(["-c", script])
        .arg(&tlog)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let mut lines = text.lines();
    let n: usize = lines.next().unwrap().parse().unwrap();
    assert_eq!(n, names.len());
    let texts: Vec<&str> = lines.next().unwrap().split('|').collect();
    let replans = json["replans"].as_u64().unwrap();
    assert!(texts.contains(&"armed"), "{texts:?}");
    assert!(texts.contains(&"mission started"), "{texts:?}");
    assert!(
        texts.contains(&format!("re-plan {replans}").as_str()),
        "{texts:?}"
    );
    assert_eq!(texts.last(), Some(&"mission complete"), "{texts:?}");
}

/// The dialect generates for pymavlink (issue 15, item 7: no field named after a Python
/// keyword): `mavgen` builds a Python module from `shared/mavlink/aqwua.xml`, the module
/// imports, and it decodes every frame of a cave mission's tlog, the AQWUA messages by name
/// (none UNKNOWN, none BAD_DATA), each as often as this crate's reader counts it.
#[test]
fn pymavlink_mavgen_output_of_the_dialect_decodes_a_mission_tlog() {
    let work = TestDir::new("pymavlink-mavgen");
    let dir = work.path();
    let module = dir.join("aqwua");
    let out = Command::new(python())
        .args([
            "-m",
            "pymavlink.tools.mavgen",
            "--lang=Python3",
            "--wire-protocol=2.0",
        ])
        .arg(format!("--output={}", module.display()))
        .arg(workspace().join("shared/mavlink/aqwua.xml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "mavgen: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let run = dir.join("mission-2-air-air");
    let out = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args([
            "mission",
            "--seed",
            "2",
            "--problem",
            "air",
            "--vehicle",
            "air",
            "--gcs",
            "none",
            "--out",
        ])
        .arg(&run)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tlog = run.join("run.tlog");
    let (_, names) = read_tlog_as(&std::fs::read(&tlog).unwrap(), true);
    let script = r#"
import importlib.util, json, struct, sys
spec = importlib.util.spec_from_file_location('aqwua', sys.argv[1])
aqwua = importlib.util.module_from_spec(spec)
spec.loader.exec_module(aqwua)
mav = aqwua.MAVLink(None)
mav.robust_parsing = True
data = open(sys.argv[2], 'rb').read()
i, counts, sweeps, sweeps_at_origin = 0, {}, 0, 0
while i + 8 < len(data):
    i += 8
    magic, length = data[i], data[i + 1]
    n = length + (12 + (13 if data[i + 2] & 1 else 0) if magic == 0xFD else 8)
    for m in mav.parse_buffer(data[i:i + n]) or []:
        name = m.get_type()
        counts[name] = counts.get(name, 0) + 1
        if name == 'AQWUA_RANGE_REQUEST' and m.kind == aqwua.AQWUA_RANGE_REQUEST_SWEEP:
            sweeps += 1
            sweeps_at_origin += list(m.origin) == list(m.to)
    i += n
print(json.dumps({'counts': counts, 'sweeps': sweeps, 'sweeps_at_origin': sweeps_at_origin}))
"#;
    let out = Command::new(python())
        .args(["-c", script])
        .arg(module.with_extension("py"))
        .arg(&tlog)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    let counts = json["counts"].as_object().unwrap();
    assert!(
        counts
            .keys()
            .all(|k| !k.starts_with("UNKNOWN") && k != "BAD_DATA"),
        "{counts:?}"
    );
    let ours = |name: &str| names.iter().filter(|n| *n == name).count() as u64;
    let total: u64 = counts.values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(total, names.len() as u64);
    for name in [
        "AQWUA_RANGE_REQUEST",
        "AQWUA_RANGE_SCAN",
        "AQWUA_RANGE_PROBE",
        "AQWUA_PLANNER_STATUS",
        "AQWUA_DEPTH",
        "AQWUA_POWER",
    ] {
        assert!(ours(name) > 0, "{name} not in the mission's tlog");
        assert_eq!(counts[name].as_u64(), Some(ours(name)), "{name}");
    }
    // The renamed field decodes: a sweep is taken at its origin (`to` equal to `origin`).
    let sweeps = json["sweeps"].as_u64().unwrap();
    assert!(sweeps > 0);
    assert_eq!(json["sweeps_at_origin"].as_u64(), Some(sweeps));
}
