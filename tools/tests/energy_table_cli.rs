//! `tools energy-table` from the command line: a quick build and one-line usage errors.

use firmware::planning::energy::EnergyTable;
use std::process::Command;

fn tools() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tools"))
}

#[test]
fn extent_one_builds_a_table_that_parses() {
    let dir = std::env::temp_dir().join(format!("aqwua-etab-{}", std::process::id()));
    let out = dir.join("x.bin");
    let run = tools()
        .args(["energy-table", "--extent", "1", "--jobs", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        stdout.contains("unsettled entries (stored as NaN): "),
        "{stdout}"
    );
    let bytes = std::fs::read(&out).unwrap();
    let table = EnergyTable::parse(&bytes).unwrap();
    assert_eq!(table.extent(), 1);
    let check = tools()
        .args(["energy-table", "--check", "5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_arguments_exit_2_with_one_line() {
    for args in [
        &["energy-table", "--extent", "0"][..],
        &["energy-table", "--extent", "65"],
        &["energy-table", "--extent", "x"],
        &["energy-table", "--jobs", "0"],
        &["energy-table", "--check", "0"],
        &["energy-table", "--bogus"],
    ] {
        let run = tools().args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    }
}

#[test]
fn checking_a_corrupt_table_fails_with_one_line() {
    let dir = std::env::temp_dir().join(format!("aqwua-etab-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("bad.bin");
    std::fs::write(&out, b"AQWUAETB not a table").unwrap();
    let run = tools()
        .args(["energy-table", "--check", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("energy table"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
