//! `sitl` argument bounds: every out-of-range or malformed argument exits 2 with one line on
//! stderr naming the flag (or fault) and nothing on stdout, before anything flies or is sent
//! (docs/reliability.md, "Bounds"). Every case passes `--gcs none` or a bad `--gcs` itself.

use std::process::Command;

fn sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sitl"))
        .args(args)
        .output()
        .expect("run sitl")
}

/// Runs `args` and checks exit 2, one stderr line containing every needle, empty stdout.
fn refused(args: &[&str], needles: &[&str]) {
    let out = sitl(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    for needle in needles {
        assert!(err.contains(needle), "{args:?}: '{needle}' not in {err}");
    }
    assert!(out.stdout.is_empty(), "{args:?} printed to stdout");
}

const MANEUVER: [&str; 7] = [
    "maneuver", "--medium", "air", "--to", "0.3,0,0", "--gcs", "none",
];

fn maneuver_with(extra: &[&str]) -> Vec<String> {
    MANEUVER
        .iter()
        .chain(extra)
        .map(|s| (*s).to_string())
        .collect()
}

#[test]
fn speed_outside_its_documented_range_is_refused() {
    // 1e-300 panicked on an unrepresentable duration, 1e-20 waited forever.
    for speed in [
        "1e-300", "1e-20", "0.001", "0", "-1", "1001", "inf", "nan", "fast",
    ] {
        let flag = format!("--speed={speed}");
        let args = maneuver_with(&[&flag]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, &["--speed", "0.01..=1000"]);
        refused(&["mission", "--gcs", "none", &flag], &["--speed"]);
    }
}

#[test]
fn malformed_addresses_are_refused() {
    for gcs in ["notanaddr", "1.2.3.4", "127.0.0.1:99999", "localhost"] {
        refused(
            &["maneuver", "--medium", "air", "--to", "1,0,0", "--gcs", gcs],
            &["--gcs"],
        );
        refused(&["mission", "--gcs", gcs], &["--gcs"]);
    }
    for link in [
        "udp:nonsense",
        "tcp:1.2.3.4",
        "udp:",
        "serial:/dev/null:0",
        "serial:/dev/null:x",
    ] {
        let args = maneuver_with(&["--link", link]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, &["--link"]);
    }
}

#[test]
fn faults_beyond_their_physical_bounds_are_refused() {
    for (fault, needle) in [
        ("buoyancy:1e300", "37.9 N"),
        ("imu-bias:gx=100", "full scale"),
        ("imu-noise:1e9", "1000"),
        ("current:10,0,0", "5 m/s"),
        ("gust:40,0,0", "32.7 m/s"),
        ("loss:0.1@1e300", "86400"),
    ] {
        let args = maneuver_with(&["--fault", fault]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, &[fault, needle]);
        refused(
            &["mission", "--gcs", "none", "--fault", fault],
            &[fault, needle],
        );
    }
}

#[test]
fn out_of_range_numbers_are_refused() {
    for (extra, needle) in [
        (&["--seed", "99999999999999999999"][..], "--seed"),
        (&["--exchange-ticks", "0"], "--exchange-ticks"),
        (&["--signing-key", "abc"], "--signing-key"),
    ] {
        let args = maneuver_with(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, &[needle]);
    }
    refused(&["mission", "--gcs", "none", "--seed", "x"], &["--seed"]);
    refused(
        &["mission", "--gcs", "none", "--edge-cost", "fast"],
        &["--edge-cost"],
    );
}
