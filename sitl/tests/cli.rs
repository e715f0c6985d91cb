//! The `sitl` command line: JSON output and bad-input handling.

mod common;

use common::{TestDir, ground_station, received_messages};
use std::path::Path;
use std::process::Command;

/// Runs `sitl` in `dir` (its default `out/` folder goes there).
fn sitl_in(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run sitl")
}

/// Runs `sitl` on input it must refuse, in a directory of its own.
fn sitl(args: &[&str]) -> std::process::Output {
    static RUNS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let run = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = TestDir::new(&format!("cli-refused-{run}"));
    sitl_in(dir.path(), args)
}

/// The ground station's telemetry a run sent to `gcs`: a HEARTBEAT of the vehicle at least.
fn assert_telemetry_arrived(gcs: &std::net::UdpSocket) {
    let names = received_messages(gcs);
    for must in ["HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED"] {
        assert!(
            names.iter().any(|n| n == must),
            "no {must} among the {} messages at the ground station",
            names.len()
        );
    }
}

fn last_json(out: &std::process::Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().expect("some output");
    serde_json::from_str(line).expect("last line is JSON")
}

#[test]
fn maneuver_prints_the_documented_json_and_writes_the_figure() {
    let dir = TestDir::new("cli-maneuver");
    let csv = dir.join("trace.csv");
    let (gcs, gcs_addr) = ground_station();
    let out = sitl_in(
        dir.path(),
        &[
            "maneuver",
            "--medium",
            "water",
            "--to",
            "1,2,3",
            "--json",
            "--gcs",
            &gcs_addr,
            "--plot",
            dir.path().to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j = last_json(&out);
    for key in [
        "medium",
        "target",
        "settled",
        "settling_time_s",
        "overshoot_pct",
        "final_position",
        "energy_j",
        "rotor_rpm",
        "max_tilt_deg",
        "sim_time_s",
        "real_time_factor",
    ] {
        assert!(j.get(key).is_some(), "missing {key} in {j}");
    }
    assert_eq!(j["medium"], "water");
    assert_eq!(j["settled"], true);
    assert_eq!(j["rotor_rpm"].as_array().map(Vec::len), Some(4));
    let png = std::fs::read(dir.join("maneuver-water.png")).expect("figure written");
    assert_eq!(&png[1..4], b"PNG");
    let rows = std::fs::read_to_string(&csv).expect("csv written");
    assert!(rows.lines().count() > 100);
    // The run's log went to its default folder under the working directory.
    assert!(dir.join("out/maneuver-water/run.tlog").exists());
    assert_telemetry_arrived(&gcs);
}

#[test]
fn crossing_reports_both_legs() {
    let dir = TestDir::new("cli-crossing");
    let (gcs, gcs_addr) = ground_station();
    let out = sitl_in(
        dir.path(),
        &["crossing", "--json", "--ideal-sensors", "--gcs", &gcs_addr],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j = last_json(&out);
    let legs = j["legs"].as_array().expect("legs");
    assert_eq!(legs.len(), 2);
    assert_eq!(legs[0]["direction"], "down");
    assert_eq!(legs[1]["direction"], "up");
    for leg in legs {
        assert!(
            leg["max_height_error_m"]
                .as_f64()
                .is_some_and(f64::is_finite)
        );
        assert!(leg["max_tilt_deg"].as_f64().is_some_and(|t| t < 10.0));
    }
    assert_telemetry_arrived(&gcs);
}

#[test]
fn bad_input_exits_2_with_one_line() {
    for args in [
        &["maneuver", "--medium", "lava", "--to", "1,2,3"][..],
        &["maneuver", "--medium", "air", "--to", "1,2"],
        &["maneuver", "--medium", "air", "--to", "1,x,3"],
        &["maneuver", "--medium", "air", "--to", "1,NaN,3"],
        &["maneuver", "--medium", "air", "--to", "1,2,inf"],
        &["maneuver", "--medium", "air", "--to", "1000,0,0"],
        &[
            "maneuver", "--medium", "air", "--from", "0,0,-500", "--to", "0,0,0",
        ],
        &["maneuver", "--medium", "air"],
        &["fly-to-the-moon"],
        &[
            "maneuver",
            "--medium",
            "air",
            "--to",
            "1,2,3",
            "--link",
            "direct",
            "--storage",
            "x.record",
        ],
        &[
            "maneuver",
            "--medium",
            "air",
            "--to",
            "1,2,3",
            "--link",
            "qemu",
            "--trusted-link",
        ],
    ] {
        let out = sitl(args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?} printed to stdout");
    }
}

#[test]
fn bad_mission_input_exits_2_with_one_line() {
    for args in [
        &["mission", "--vehicle", "submarine"][..],
        &["mission", "--problem", "lava"],
        &["mission", "--problem", "air", "--vehicle", "water"],
        &["mission", "--problem", "water", "--vehicle", "air"],
        &["mission", "--link", "direct", "--storage", "x.record"],
        &["mission", "--link", "direct", "--trusted-link"],
    ] {
        let out = sitl(args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(
            String::from_utf8_lossy(&out.stderr).trim().lines().count(),
            1,
            "{args:?}"
        );
    }
}

#[test]
fn mission_over_qemu_is_refused_with_the_reason() {
    let out = sitl(&["mission", "--link", "qemu"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("127 KiB"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn mission_prints_the_documented_json_and_writes_its_folder() {
    let work = TestDir::new("cli-mission");
    let dir = work.join("mission");
    let (gcs, gcs_addr) = ground_station();
    let out = sitl_in(
        work.path(),
        &[
            "mission",
            "--seed",
            "2",
            "--problem",
            "air",
            "--vehicle",
            "air",
            "--json",
            "--gcs",
            &gcs_addr,
            "--out",
            dir.to_str().unwrap(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j = last_json(&out);
    for key in [
        "solved",
        "reason",
        "graph_cost_j",
        "actual_energy_j",
        "duration_s",
        "path_length_m",
        "graph_length_m",
        "mean_speed_mps",
        "replans",
        "medium_changes",
        "nodes_final",
        "real_time_factor",
    ] {
        assert!(j.get(key).is_some(), "missing {key} in {j}");
    }
    assert_eq!(j["link"]["kind"], "inproc", "{j}");
    for file in [
        "run.tlog",
        "state.csv",
        "cave.ply",
        "route-slices.png",
        "trajectory-3d.png",
    ] {
        assert!(dir.join(file).exists(), "{file} not written");
    }
    assert_telemetry_arrived(&gcs);
}
