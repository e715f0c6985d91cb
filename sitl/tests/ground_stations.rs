//! Real ground stations against `sitl maneuver --wait-for-gcs` (issue 15): a MAVSDK session
//! (tests/python/mavsdk_session.py, the PyPI `mavsdk` 4.1.0) and a MAVProxy session
//! (tests/python/mavproxy_session.py, MAVProxy 1.8.75), both from the venv of
//! `common::python`. Each connects out to the port the simulator listens on
//! (`--gcs listen:127.0.0.1:0`: bound by `sitl`, kept for the run and printed), so no port is
//! handed from one process to another after being closed; each test has its own directory.

mod common;

use common::python::{lines_of, python, text_of, workspace};
use common::{READY_TIMEOUT, TestDir};
use firmware::link::frame::FrameHeader;
use shared::mavlink::aqwua::{MavCmd, MavMessage, MavResult};
use sitl::link::{TlogReader, frame_message};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// Longest a session may take: a failure bound (the scripts' own waits are bounded, 20 s
/// each, and the MAVSDK script ends itself after 100 s).
const SESSION_TIMEOUT: Duration = Duration::from_secs(150);
/// MAVSDK's system id as a ground station.
const MAVSDK_SYSTEM: u8 = 245;
/// MAVProxy's system id (its default `--source-system`).
const MAVPROXY_SYSTEM: u8 = 255;

/// `sitl maneuver` in air, paced at real time, waiting on its stand for a ground station that
/// connects to the address it listens on; returns it, its stdout lines and the port.
fn listening_sitl(dir: &TestDir, tlog: &Path) -> (Child, Receiver<String>, u16) {
    let mut sitl = Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args([
            "maneuver",
            "--medium",
            "air",
            "--to",
            "0.2,0,0",
            "--speed",
            "1",
            "--wait-for-gcs",
            "--gcs",
            "listen:127.0.0.1:0",
            "--tlog",
        ])
        .arg(tlog)
        .current_dir(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let lines = lines_of(sitl.stdout.take().unwrap());
    let port = loop {
        match lines.recv_timeout(READY_TIMEOUT) {
            Ok(line) => {
                if let Some(address) = line.strip_prefix("gcs: listening on ") {
                    let address: std::net::SocketAddr = address.parse().unwrap();
                    break address.port();
                }
            }
            Err(e) => {
                sitl.kill().ok();
                sitl.wait().ok();
                panic!("sitl did not say where it listens ({e})");
            }
        }
    };
    (sitl, lines, port)
}

/// Runs `tests/python/<script> PORT <args(dir)>` against [`listening_sitl`] and returns what
/// the script printed (asserting that it ended with `OK`) and the run's tlog.
fn session(script: &str, args: impl Fn(&Path) -> Vec<String>) -> (String, Vec<u8>) {
    let dir = TestDir::new(&format!("ground-stations-{script}"));
    let tlog = dir.join("run.tlog");
    let (mut sitl, _sitl_lines, port) = listening_sitl(&dir, &tlog);
    // HOME (and the XDG directories) in the test's directory: MAVSDK keeps a cache in
    // ~/.cache/mavsdk, MAVProxy ~/.mavproxy, ~/.tilecache and matplotlib's ~/.config.
    let mut client = Command::new(python())
        .arg(workspace().join("tests/python").join(script))
        .arg(port.to_string())
        .args(args(dir.path()))
        .current_dir(dir.path())
        .env("HOME", dir.path())
        .env("XDG_CACHE_HOME", dir.join(".cache"))
        .env("XDG_CONFIG_HOME", dir.join(".config"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = lines_of(client.stdout.take().unwrap());
    let errors = text_of(client.stderr.take().unwrap());
    let deadline = Instant::now() + SESSION_TIMEOUT;
    let mut text = String::new();
    loop {
        match lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            Ok(line) => {
                text.push_str(&line);
                text.push('\n');
            }
            Err(RecvTimeoutError::Disconnected) => break,
            Err(RecvTimeoutError::Timeout) => {
                client.kill().ok();
                sitl.kill().ok();
                panic!("{script} did not finish within {SESSION_TIMEOUT:?}: {text}");
            }
        }
    }
    let status = client.wait().unwrap();
    // The simulator flew until now, so its ground link was up for the whole session.
    let sitl_ran = sitl.try_wait().unwrap().is_none();
    sitl.kill().ok();
    sitl.wait().ok();
    println!("{text}");
    assert!(
        status.success() && text.lines().any(|l| l == "OK"),
        "{script}: {status}\n{text}\n{}",
        errors.join().unwrap()
    );
    assert!(sitl_ran, "sitl ended before {script} did");
    (text, std::fs::read(&tlog).unwrap())
}

/// Every whole frame of a tlog (its writer was killed, so its tail may be cut): the sender's
/// system id and the message.
fn tlog_messages(bytes: &[u8]) -> Vec<(u8, MavMessage)> {
    let mut log = TlogReader::new(bytes);
    let mut messages = Vec::new();
    while let Ok(Some(record)) = log.next_record() {
        if let (Some(header), Some(message)) =
            (FrameHeader::read(record.frame), frame_message(record.frame))
        {
            messages.push((header.system_id, message));
        }
    }
    messages
}

/// The vehicle's COMMAND_ACKs to the ground station `system` in a tlog: command and result.
fn acks_to(tlog: &[u8], system: u8) -> Vec<(MavCmd, MavResult)> {
    tlog_messages(tlog)
        .into_iter()
        .filter_map(|(from, m)| match m {
            MavMessage::COMMAND_ACK(a) if from == 1 && a.target_system == system => {
                Some((a.command, a.result))
            }
            _ => None,
        })
        .collect()
}

/// The line of `text` that starts with `prefix`, without it.
fn line_after<'a>(text: &'a str, prefix: &str) -> &'a str {
    text.lines()
        .find_map(|l| l.strip_prefix(prefix))
        .unwrap_or_else(|| panic!("no line '{prefix}...' in {text}"))
}

/// MAVSDK connects out to the simulator, sees a global position, home and the health this
/// vehicle's sensors support (no GPS: no global-position health), uploads a two-waypoint
/// global mission with the `mission` plugin and reads it back, flies it to 2/2, holds and
/// returns to launch, through the flight modes in order; the vehicle accepted every command
/// MAVSDK sent (none UNSUPPORTED: REQUEST_MESSAGE of HOME_POSITION among them).
#[test]
fn mavsdk_flies_a_global_mission_and_returns() {
    let (text, tlog) = session("mavsdk_session.py", |_| Vec::new());
    assert!(
        line_after(&text, "connected: MAVSDK v4.1.0 to udpout://127.0.0.1:")
            .ends_with("autopilot GENERIC"),
        "{text}"
    );
    assert!(
        text.contains(
            "health: local position ok, global position not (no GPS), home ok, armable, \
             no magnetometer"
        ),
        "{text}"
    );
    assert!(
        line_after(&text, "mission: -35.36325")
            .ends_with("(2 waypoints, global, uploaded and read back)"),
        "{text}"
    );
    assert_eq!(line_after(&text, "progress: "), "0/2 1/2 2/2");
    assert_eq!(
        line_after(&text, "modes: "),
        "READY HOLD MISSION HOLD RETURN_TO_LAUNCH HOLD"
    );
    let acks = acks_to(&tlog, MAVSDK_SYSTEM);
    for command in [
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        MavCmd::MAV_CMD_DO_SET_MODE,
    ] {
        assert!(
            acks.iter().any(|(c, _)| *c == command),
            "{command:?}: {acks:?}"
        );
    }
    assert!(
        acks.iter()
            .all(|(_, r)| *r == MavResult::MAV_RESULT_ACCEPTED),
        "{acks:?}"
    );
}

/// MAVProxy, given its commands one at a time: the whole parameter list through the
/// parameter protocol right after the vehicle NAKed its MAVFTP requests (each answered, none
/// repeated), a global mission loaded from a file and listed back in degrees, arming and the
/// modes by name (aliases of the custom-mode numbers) accepted, and `link` without loss.
#[test]
fn mavproxy_lists_parameters_and_waypoints_changes_modes_and_loses_nothing() {
    let (text, tlog) = session("mavproxy_session.py", |dir| vec![dir.display().to_string()]);
    assert_eq!(
        line_after(&text, "parameters: "),
        format!(
            "{} received; AIR_VC 1.0",
            firmware::link::flight_params::FLIGHT_PARAM_COUNT
        )
    );
    assert_eq!(
        line_after(&text, "wp list: "),
        "-35.3632585 149.1652374, -35.3632549 149.1652374 (degrees)"
    );
    assert!(
        line_after(&text, "modes: ").starts_with("Ready Hold Mission Hold Return"),
        "{text}"
    );
    assert!(
        line_after(&text, "link: ").ends_with(" packets, 0 lost, 0.0% loss"),
        "{text}"
    );
    // Arming and the three mode changes, all accepted.
    let acks = acks_to(&tlog, MAVPROXY_SYSTEM);
    assert_eq!(
        acks.iter().map(|(c, _)| *c).collect::<Vec<_>>(),
        [
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavCmd::MAV_CMD_DO_SET_MODE
        ]
    );
    assert!(
        acks.iter()
            .all(|(_, r)| *r == MavResult::MAV_RESULT_ACCEPTED),
        "{acks:?}"
    );
    // Up to its PARAM_REQUEST_LIST: MAVProxy's FTP requests, each NAKed before the next.
    let mut ftp = Vec::new();
    let mut listed = false;
    for (from, message) in tlog_messages(&tlog) {
        match message {
            MavMessage::FILE_TRANSFER_PROTOCOL(_) if from == MAVPROXY_SYSTEM => ftp.push(None),
            MavMessage::FILE_TRANSFER_PROTOCOL(f) if from == 1 => ftp.push(Some(f.payload[3])),
            MavMessage::PARAM_REQUEST_LIST(_) if from == MAVPROXY_SYSTEM => {
                listed = true;
                break;
            }
            _ => {}
        }
    }
    assert!(listed, "no PARAM_REQUEST_LIST from MAVProxy");
    assert!(!ftp.is_empty(), "MAVProxy tried no MAVFTP");
    let nak = Some(firmware::link::discovery::FTP_OPCODE_NAK);
    assert!(
        ftp.chunks(2).all(|pair| pair == [None, nak]),
        "requests and answers {ftp:?}"
    );
}
