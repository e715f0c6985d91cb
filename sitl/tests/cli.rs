//! The `sitl` command line: JSON output and bad-input handling.

use std::process::Command;

fn sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args(args)
        .output()
        .expect("run sitl")
}

fn last_json(out: &std::process::Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().expect("some output");
    serde_json::from_str(line).expect("last line is JSON")
}

#[test]
fn maneuver_prints_the_documented_json_and_writes_the_figure() {
    let dir = std::env::temp_dir().join(format!("aqwua-sitl-cli-{}", std::process::id()));
    let csv = dir.join("trace.csv");
    let out = sitl(&[
        "maneuver",
        "--medium",
        "water",
        "--to",
        "1,2,3",
        "--json",
        "--plot",
        dir.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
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
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn crossing_reports_both_legs() {
    let out = sitl(&["crossing", "--json", "--ideal-sensors"]);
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
    let dir = std::env::temp_dir().join(format!("aqwua-sitl-mission-{}", std::process::id()));
    let out = sitl(&[
        "mission",
        "--seed",
        "2",
        "--problem",
        "air",
        "--vehicle",
        "air",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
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
    std::fs::remove_dir_all(&dir).ok();
}
