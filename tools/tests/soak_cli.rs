//! `tools soak` through the binary: a small soak over the in-process MAVLink link (its report,
//! its logs), determinism, and the refusal of bad arguments.
// A test reports failure by panicking.

use std::path::PathBuf;
use std::process::{Command, Output};

use tools::soak::{SoakLink, check_tlog_file, plan_mission};

fn tools(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tools"))
        .args(args)
        .output()
        .unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("aqwua-soak-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The JSON object of the last stdout line.
fn report(output: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {last}"))
}

/// Seed 4's first three missions are short (a few seconds of CPU) and fly both problems, the
/// hybrid and single-medium vehicles, sensor, physical and link faults (loss, corruption,
/// reordering).
#[test]
fn a_small_inproc_soak_has_no_panic_no_non_finite_value_and_readable_logs() {
    let out = scratch("inproc");
    let output = tools(&[
        "soak",
        "--missions",
        "3",
        "--faults",
        "random",
        "--seed",
        "4",
        "--jobs",
        "2",
        "--keep-logs",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    let r = report(&output);
    assert_eq!(r["missions"], 3);
    assert_eq!(r["panics"], 0);
    assert_eq!(r["non_finite"], 0);
    assert_eq!(r["logs_checked"], 3);
    assert_eq!(r["logs_bad"], 0);
    assert_eq!(r["flown"], 3);
    let runs = r["runs"].as_array().unwrap();
    let mut problems = std::collections::BTreeSet::new();
    let mut vehicles = std::collections::BTreeSet::new();
    for (i, run) in runs.iter().enumerate() {
        // The report holds the plan this library draws for the seed: the same in every process.
        let plan = plan_mission(4, i as u32, SoakLink::Inproc);
        let faults: Vec<String> = run["faults"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_str().unwrap().to_string())
            .collect();
        assert_eq!(faults, plan.faults);
        assert_eq!(run["cave"], plan.spec.seed);
        assert_eq!(run["command"], plan.command(SoakLink::Inproc));
        problems.insert(run["problem"].as_str().unwrap().to_string());
        vehicles.insert(run["vehicle"].as_str().unwrap().to_string());
        assert!(run["log"]["Ok"]["frames"].as_u64().unwrap() > 1000, "{run}");
        // The log kept is the one checked; it reads back here too.
        let tlog = out.join(format!("mission-{i}.tlog"));
        let summary = check_tlog_file(&tlog).unwrap();
        assert_eq!(run["log"]["Ok"]["frames"], summary.frames);
    }
    assert_eq!(problems.len(), 2, "{problems:?}");
    assert!(
        vehicles.contains("hybrid") && vehicles.len() >= 2,
        "{vehicles:?}"
    );
    let link_faults = ["loss", "duplicate", "reorder", "corrupt"];
    assert!(
        runs.iter()
            .flat_map(|r| r["faults"].as_array().unwrap())
            .any(|f| link_faults
                .iter()
                .any(|k| f.as_str().unwrap().starts_with(k))),
        "no link fault flown"
    );
    let table = String::from_utf8_lossy(&output.stdout);
    assert!(table.contains("| panics | 0 |"), "{table}");
    assert!(table.contains("| logs readable | 3 of 3"), "{table}");

    // A damaged real log is found: its first frame's payload altered, or its end cut off.
    let tlog = out.join("mission-0.tlog");
    let mut bytes = std::fs::read(&tlog).unwrap();
    bytes[8 + 10] ^= 0x5a;
    std::fs::write(&tlog, &bytes).unwrap();
    let e = check_tlog_file(&tlog).unwrap_err();
    assert!(e.contains("record 0 at byte 0: frame checksum"), "{e}");
    bytes[8 + 10] ^= 0x5a;
    bytes.truncate(bytes.len() - 4);
    std::fs::write(&tlog, &bytes).unwrap();
    let e = check_tlog_file(&tlog).unwrap_err();
    assert!(e.contains("truncated frame"), "{e}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_same_seed_flies_the_same_soak_and_logs_are_removed_by_default() {
    let out = scratch("direct");
    let fly = |seed: &str| {
        let output = tools(&[
            "soak",
            "--missions",
            "3",
            "--faults",
            "random",
            "--seed",
            seed,
            "--link",
            "direct",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let r = report(&output);
        let runs: Vec<(String, String, String)> = r["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|run| {
                (
                    run["faults"].to_string(),
                    run["reason"].to_string(),
                    run["duration_s"].to_string(),
                )
            })
            .collect();
        (r, runs)
    };
    let (first, a) = fly("7");
    let (_, b) = fly("7");
    let (_, other) = fly("8");
    assert_eq!(a, b);
    assert_ne!(a, other);
    assert_eq!(first["logs_checked"], 0, "direct flies without a log");
    assert!(!out.exists(), "direct writes nothing");

    let out = scratch("removed");
    let output = tools(&[
        "soak",
        "--missions",
        "1",
        "--faults",
        "random",
        "--seed",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success());
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0, "tlog removed");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn bad_arguments_exit_2_with_one_line() {
    let cases: [&[&str]; 5] = [
        &["soak", "--missions", "0", "--faults", "random"],
        &["soak", "--missions", "3"],
        &["soak", "--missions", "3", "--faults", "sometimes"],
        &[
            "soak",
            "--missions",
            "3",
            "--faults",
            "random",
            "--link",
            "udp",
        ],
        &[
            "soak",
            "--missions",
            "3",
            "--faults",
            "random",
            "--jobs",
            "0",
        ],
    ];
    for args in cases {
        let output = tools(args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.starts_with("error:"), "{stderr}");
        assert!(output.stdout.is_empty());
    }
}
