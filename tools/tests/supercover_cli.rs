//! `tools supercover` end to end.
#![allow(clippy::panic)] // a failed set-up aborts the test run

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tools"))
        .arg("supercover")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("runs: {e}"))
}

fn json_voxels(out: &std::process::Output) -> Vec<[i32; 3]> {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).unwrap_or_else(|e| panic!("last line is JSON: {e}: {last}"))
}

#[test]
fn paper_examples_as_json() {
    for (to, count) in [("1,0,0", 2), ("1,1,0", 4), ("1,1,1", 8)] {
        let out = run(&["--from", "0,0,0", "--to", to, "--json"]);
        assert!(out.status.success());
        let voxels = json_voxels(&out);
        assert_eq!(voxels.len(), count);
        // Every voxel of the unit box spanned by the segment, sorted.
        let mut expected = Vec::new();
        let end: Vec<i32> = to.split(',').map(|c| c.parse().unwrap_or(0)).collect();
        for i in 0..=end[0] {
            for j in 0..=end[1] {
                for k in 0..=end[2] {
                    expected.push([i, j, k]);
                }
            }
        }
        assert_eq!(voxels, expected);
    }
}

#[test]
fn negative_coordinates_and_text_output() {
    let out = run(&["--from", "-2,0,1", "--to", "-2,0,-1"]);
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(&lines[1..], ["-2,0,-1", "-2,0,0", "-2,0,1"]);
}

#[test]
fn bad_input_exits_2_with_one_line() {
    for args in [
        vec!["--from", "0,0", "--to", "1,1,1"],
        vec!["--from", "0,0,x", "--to", "1,1,1"],
        vec!["--from", "0,0,0.5", "--to", "1,1,1"],
        vec!["--from", "0,0,0"],
    ] {
        let out = run(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    }
}
