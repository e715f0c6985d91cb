//! `tools trajectory` end to end: the JSON summary of the paper's 1D pre-filter example and
//! the bad-input convention (exit 2, one line on stderr).

use std::process::{Command, Output};

use anyhow::{Context, Result};
use serde_json::Value;

fn tools(args: &[&str]) -> Result<Output> {
    Command::new(env!("CARGO_BIN_EXE_tools"))
        .args(args)
        .output()
        .context("run tools")
}

/// Runs `tools trajectory ARGS --json` and parses the last stdout line.
fn summary(args: &[&str]) -> Result<Value> {
    let mut all = vec!["trajectory", "--json"];
    all.extend_from_slice(args);
    let output = tools(&all)?;
    assert!(
        output.status.success(),
        "{all:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(last).with_context(|| format!("last line is not JSON: {last}"))
}

fn number(summary: &Value, key: &str) -> Result<f64> {
    summary
        .get(key)
        .and_then(Value::as_f64)
        .with_context(|| format!("missing number '{key}' in {summary}"))
}

#[test]
fn prefilter_removes_the_overshoot_for_both_costs() -> Result<()> {
    for cost in ["quadratic", "arc-length"] {
        for speed in [0.5, 2.0] {
            let speed_text = speed.to_string();
            let run = |prefilter| {
                summary(&[
                    "--prefilter",
                    prefilter,
                    "--cost",
                    cost,
                    "--cruise-speed",
                    &speed_text,
                ])
            };
            let (off, on) = (run("off")?, run("on")?);
            assert_eq!(off.get("prefilter"), Some(&Value::Bool(false)));
            assert_eq!(on.get("prefilter"), Some(&Value::Bool(true)));
            assert_eq!(number(&off, "cruise_speed")?, speed);
            let overshoot = number(&off, "overshoot_pct")?;
            assert!(overshoot > 0.1, "{cost} at {speed}: {off}");
            assert!(
                number(&on, "overshoot_pct")?.abs() <= 1e-9,
                "{cost} at {speed}: {on}"
            );
            // Without overshoot the path covers exactly the two 1 m legs; an overshoot of
            // p % adds 2 p / 100 m (out past the node and back).
            assert!((number(&on, "travel_m")? - 2.0).abs() < 1e-6, "{on}");
            let excess = number(&off, "travel_m")? - 2.0;
            assert!((excess - 2.0 * overshoot / 100.0).abs() < 1e-6, "{off}");
            assert!(number(&on, "arc_length")? < number(&off, "arc_length")?);
            // Both legs last 1 m / v_c.
            assert!((number(&off, "duration_s")? - 2.0 / speed).abs() < 1e-12);
        }
    }
    Ok(())
}

/// Each minimiser is best at its own cost: a cross-check of the closed form against the
/// numerical arc-length minimiser over the same feasible set.
#[test]
fn each_cost_is_lowest_for_its_own_minimiser() -> Result<()> {
    for prefilter in ["off", "on"] {
        let quadratic = summary(&["--prefilter", prefilter, "--cost", "quadratic"])?;
        let arc = summary(&["--prefilter", prefilter, "--cost", "arc-length"])?;
        assert!(number(&arc, "arc_length")? <= number(&quadratic, "arc_length")?);
        assert!(number(&quadratic, "velocity_cost")? <= number(&arc, "velocity_cost")?);
    }
    Ok(())
}

#[test]
fn plot_writes_a_png() -> Result<()> {
    let path = std::env::temp_dir().join(format!("trajectory_cli_{}.png", std::process::id()));
    let path_text = path.to_string_lossy().into_owned();
    let output = tools(&["trajectory", "--prefilter", "off", "--plot", &path_text])?;
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let bytes = std::fs::read(&path).context("read plot")?;
    std::fs::remove_file(&path).context("remove plot")?;
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    Ok(())
}

#[test]
fn bad_input_exits_2_with_one_line() -> Result<()> {
    for args in [
        &["trajectory", "--prefilter", "maybe"][..],
        &["trajectory", "--prefilter", "on", "--cruise-speed", "0"],
        &["trajectory", "--prefilter", "on", "--cruise-speed", "-1"],
        &["trajectory", "--prefilter", "on", "--cruise-speed", "nan"],
        &["trajectory", "--prefilter", "on", "--cruise-speed", "inf"],
        // Outside the documented range (1e-300 printed NaN integrals).
        &[
            "trajectory",
            "--prefilter",
            "on",
            "--cruise-speed",
            "1e-300",
        ],
        &["trajectory", "--prefilter", "on", "--cruise-speed", "1e300"],
        &["trajectory", "--prefilter", "on", "--cost", "energy"],
        &["trajectory"],
    ] {
        let output = tools(args)?;
        assert_eq!(output.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(output.stdout.is_empty(), "{args:?}");
    }
    Ok(())
}
