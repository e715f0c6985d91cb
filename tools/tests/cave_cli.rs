//! `tools cave` from the outside: outputs, JSON, determinism and exit codes.
// A test reports failure by panicking.

use std::path::PathBuf;
use std::process::{Command, Output};

fn tools(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_tools"))
        .args(args)
        .output()
    {
        Ok(out) => out,
        Err(e) => panic!("running tools: {e}"),
    }
}

fn last_json_line(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).unwrap_or_else(|e| panic!("last line '{last}' is not JSON: {e}"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("aqwua-cave-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    dir
}

#[test]
fn writes_mesh_and_slices_and_reports_json() {
    let dir = scratch("outputs");
    let (ply, png) = (dir.join("cave.ply"), dir.join("cave.png"));
    let (ply_arg, png_arg) = (ply.to_string_lossy(), png.to_string_lossy());
    let out = tools(&[
        "cave", "--seed", "11", "--out", &ply_arg, "--slices", &png_arg, "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json = last_json_line(&out);
    assert_eq!(json["seed"], 11);
    assert_eq!(json["dims"], serde_json::json!([48, 24, 16]));
    assert_eq!(json["water_level"], 7.5);
    let free = json["free_air"].as_u64().unwrap_or(0) + json["free_water"].as_u64().unwrap_or(0);
    assert!(free > 0 && free < 48 * 24 * 16);
    for problem in ["air", "water"] {
        let single = json[problem]["single_medium"].as_bool();
        let hybrid = json[problem]["hybrid"].as_bool();
        assert!(single.is_some() && hybrid.is_some());
        assert!(
            hybrid == Some(true) || single == Some(false),
            "hybrid connects a superset"
        );
    }
    let mesh = std::fs::read_to_string(&ply).unwrap_or_else(|e| panic!("{e}"));
    assert!(mesh.starts_with("ply\nformat ascii 1.0\n"));
    let picture = std::fs::read(&png).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(&picture[..8], b"\x89PNG\r\n\x1a\n");
    std::fs::remove_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn same_seed_same_hash_and_different_seed_different_hash() {
    let hash = |seed: &str| {
        last_json_line(&tools(&["cave", "--seed", seed, "--json"]))["content_hash"].clone()
    };
    assert_eq!(hash("5"), hash("5"));
    assert_ne!(hash("5"), hash("6"));
}

#[test]
fn bad_input_exits_2_with_one_line() {
    for args in [
        &["cave"][..],
        &["cave", "--seed", "minus-one"],
        &[
            "cave",
            "--seed",
            "1",
            "--out",
            "same.file",
            "--slices",
            "same.file",
        ],
    ] {
        let out = tools(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert_eq!(
            String::from_utf8_lossy(&out.stderr).trim().lines().count(),
            1,
            "{args:?}"
        );
    }
}

#[test]
fn unwritable_paths_fail_with_one_line() {
    let dir = scratch("unwritable");
    let missing = dir.join("no-such-dir");
    for flag in ["--out", "--slices"] {
        let target = missing.join("x").to_string_lossy().into_owned();
        let out = tools(&["cave", "--seed", "1", flag, &target]);
        assert!(
            !out.status.success() && out.status.code() != Some(2),
            "{flag}"
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains("no-such-dir"), "{stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
}
