//! The planner's worst stack use, measured on an emulated Cortex-M4F: the `planner_stack`
//! ELF of the measurement board (`firmware/boards/qemu-mps2-an386`, package `board-measure`)
//! flies two missions under QEMU's `mps2-an386` with the stack painted around every planning
//! step, and reports the deepest stack each kind of step reached (docs/qemu.md, "The
//! measurement board"; docs/performance.md, "Memory").
//!
//! Needs `qemu-system-arm` (`apt-get install qemu-system-arm`; `./test.sh` installs it when
//! run as root or in CI). Without it, or without the ELF, the test fails with the reason: it
//! never passes silently. It builds the ELF itself into `target/board`, as `./test.sh` does
//! (a separate target directory, so the nested cargo does not wait on the lock of the one
//! running the tests).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use sitl::qemu::{QEMU_PROGRAM, qemu_available};

/// The measurement ELF under the workspace root.
const PLANNER_STACK_ELF: &str = "target/board/thumbv7em-none-eabihf/release/planner_stack";

/// The planner's stack budget on the STM32F405: 16 KiB of its 64 KiB CCM, which also holds the
/// flight stack's state (1,704 B), the 1 kHz loop's and the interrupts' stacks and the
/// autopilot's own frames around the planner calls. Measured worst: 14,284 B (a scan update);
/// the budget leaves 2,100 B (13 %) for changes that do not add a buffer.
const PLANNER_STACK_BUDGET_BYTES: usize = 16 * 1024;

/// Longest the emulated run may take (about 3.5 s on this machine's 2 shared cores).
const RUN_TIMEOUT: Duration = Duration::from_secs(120);

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Builds the measurement ELF (a no-op after `./test.sh`) and checks it is there.
fn planner_stack_elf() -> Result<PathBuf, String> {
    if !qemu_available() {
        let context = if std::env::var_os("CI").is_some() {
            "CI must provide it"
        } else {
            "install it to run the stack measurement"
        };
        return Err(format!(
            "{QEMU_PROGRAM} not found ({context}): apt-get install -y qemu-system-arm"
        ));
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let status = Command::new(cargo)
        .current_dir(workspace_root())
        .args([
            "build",
            "-p",
            "board-measure",
            "--release",
            "--target",
            "thumbv7em-none-eabihf",
            "--target-dir",
            "target/board",
        ])
        .status()
        .map_err(|e| format!("running cargo: {e}"))?;
    if !status.success() {
        return Err(format!("building board-measure failed ({status})"));
    }
    let elf = workspace_root().join(PLANNER_STACK_ELF);
    if !elf.is_file() {
        return Err(format!(
            "{} is missing after the build (cargo build -p board-measure --release --target \
             thumbv7em-none-eabihf --target-dir target/board)",
            elf.display()
        ));
    }
    Ok(elf)
}

/// Runs `elf` on QEMU's mps2-an386 with semihosting and `-icount shift=0` (one virtual ns per
/// instruction, so the whole report repeats exactly); its stdout once QEMU exited with success.
fn run_on_qemu(elf: &Path) -> Result<String, String> {
    let mut child = Command::new(QEMU_PROGRAM)
        .args([
            "-machine",
            "mps2-an386",
            "-nographic",
            "-monitor",
            "none",
            "-serial",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            "shift=0",
            "-kernel",
        ])
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            format!("{QEMU_PROGRAM}: {e} (install it: apt-get install qemu-system-arm)")
        })?;
    let (Some(mut stdout), Some(mut stderr)) = (child.stdout.take(), child.stderr.take()) else {
        let _ = child.kill();
        let _ = child.wait();
        return Err("QEMU's output pipes were not set up".to_string());
    };
    // The readers end when QEMU closes its output, that is when it exits.
    let (sender, receiver) = mpsc::channel();
    std::thread::spawn(move || {
        let mut text = String::new();
        let read = stdout.read_to_string(&mut text).map(|_| text);
        let _ = sender.send(read);
    });
    let errors = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    });
    let output = match receiver.recv_timeout(RUN_TIMEOUT) {
        Ok(read) => read.map_err(|e| format!("reading QEMU's output: {e}")),
        Err(_) => Err(format!("QEMU did not finish within {RUN_TIMEOUT:?}")),
    };
    if output.is_err() {
        let _ = child.kill();
    }
    let status = child.wait().map_err(|e| format!("waiting for QEMU: {e}"))?;
    let errors = errors.join().unwrap_or_default();
    let output = output.map_err(|why| format!("{why}\nstderr:\n{errors}"))?;
    if !status.success() {
        return Err(format!(
            "QEMU exited with {status}\nstdout:\n{output}\nstderr:\n{errors}"
        ));
    }
    Ok(output)
}

/// What one run reported.
#[derive(Debug, Default)]
struct Run {
    /// `counters` and the other `key=value` fields of the run's lines.
    fields: BTreeMap<String, usize>,
    /// Per step: `stack_bytes`, `calls`, ...
    steps: BTreeMap<String, BTreeMap<String, u64>>,
    outcome: Option<String>,
}

impl Run {
    fn field(&self, key: &str) -> Result<usize, String> {
        self.fields
            .get(key)
            .copied()
            .ok_or_else(|| format!("no {key} in the report"))
    }
}

/// The report's runs by name, and the overall line's fields.
#[derive(Debug, Default)]
struct Report {
    runs: BTreeMap<String, Run>,
    overall: BTreeMap<String, usize>,
    /// The virtual clock's yardstick: `instructions` executed, `ns` measured.
    calibration: BTreeMap<String, usize>,
}

fn parse(output: &str) -> Result<Report, String> {
    let mut report = Report::default();
    for line in output.lines() {
        let Some(line) = line.strip_prefix("planner_stack: ") else {
            continue;
        };
        if let Some(why) = line.strip_prefix("FAILED ") {
            return Err(format!("the board failed: {why}"));
        }
        // The outcome's words contain spaces: they are the rest of the line.
        let (line, outcome) = match line.split_once(" outcome=") {
            Some((fields, outcome)) => (fields, Some(outcome.to_string())),
            None => (line, None),
        };
        let fields: BTreeMap<&str, &str> = line
            .split_whitespace()
            .filter_map(|token| token.split_once('='))
            .collect();
        let numbers = || {
            fields
                .iter()
                .filter_map(|(k, v)| Some((k.to_string(), v.parse::<u64>().ok()?)))
        };
        if line.starts_with("overall ") {
            report.overall = numbers().map(|(k, v)| (k, v as usize)).collect();
            continue;
        }
        if line.starts_with("calibration ") {
            report.calibration = numbers().map(|(k, v)| (k, v as usize)).collect();
            continue;
        }
        let Some(&name) = fields.get("run") else {
            continue;
        };
        let run = report.runs.entry(name.to_string()).or_default();
        if outcome.is_some() {
            run.outcome = outcome;
        }
        match fields.get("step") {
            Some(&step) => {
                run.steps
                    .entry(step.to_string())
                    .or_default()
                    .extend(numbers());
            }
            None => run.fields.extend(numbers().map(|(k, v)| (k, v as usize))),
        }
    }
    Ok(report)
}

/// Every kind of planning step the board books.
const STEPS: [&str; 6] = [
    "initial-search",
    "scan-update",
    "obstacle-report",
    "replan",
    "edge-case",
    "path-extraction",
];

#[test]
fn planner_worst_stack_on_the_emulated_m4f_is_within_its_ccm_budget() -> Result<(), String> {
    let elf = planner_stack_elf()?;
    let output = run_on_qemu(&elf)?;
    println!("{output}");
    let report = parse(&output)?;
    let run = |name: &str| {
        report
            .runs
            .get(name)
            .ok_or_else(|| format!("no run {name} in the report:\n{output}"))
    };

    // The default mission reaches the goal through every kind of planning step.
    let default = run("default")?;
    assert_eq!(default.outcome.as_deref(), Some("goal reached"), "{output}");
    for counter in [
        "replans",
        "path_changes",
        "nodes_added_on_the_go",
        "nodes_added_by_edge_case",
        "obstacles_reported",
        "edge_case_ticks",
        "edge_case_runs",
        "paths_extracted",
        "expansions_initial",
    ] {
        assert!(default.field(counter)? > 0, "default: {counter} is 0");
    }
    // The full roadmap's edge case recycles nodes inside confirmed rock.
    let full = run("full-roadmap")?;
    assert!(full.outcome.is_some(), "full-roadmap: no outcome");
    assert!(
        full.field("nodes_recycled")? > 0,
        "full-roadmap: nothing recycled"
    );
    assert!(
        full.field("edge_case_ticks")? > 0,
        "full-roadmap: no edge case"
    );

    // Every step ran and was measured; the worst is within the budget.
    let mut worst = 0;
    for (name, run) in &report.runs {
        for step in STEPS {
            let mark = run
                .steps
                .get(step)
                .ok_or_else(|| format!("{name}: no {step} line"))?;
            let calls = mark.get("calls").copied().unwrap_or(0);
            let bytes = mark.get("stack_bytes").copied().unwrap_or(0) as usize;
            assert!(calls > 0, "{name}: {step} never ran");
            assert!(bytes > 0, "{name}: {step} measured no stack");
            assert!(mark.contains_key("max_ns"), "{name}: {step} not timed");
            worst = worst.max(bytes);
        }
        let run_worst = run
            .steps
            .values()
            .filter_map(|mark| mark.get("stack_bytes"))
            .max()
            .copied()
            .unwrap_or(0) as usize;
        assert_eq!(
            run.field("stack_bytes")?,
            run_worst,
            "{name}: its worst step"
        );
    }
    let overall = report
        .overall
        .get("stack_bytes")
        .copied()
        .ok_or_else(|| format!("no overall line in the report:\n{output}"))?;
    assert_eq!(overall, worst, "overall is the worst step");
    // Under `-icount shift=0` a virtual ns is one instruction: the step times count them.
    let calibration = |key: &str| {
        report
            .calibration
            .get(key)
            .copied()
            .ok_or_else(|| format!("no calibration {key} in the report:\n{output}"))
    };
    let (instructions, ns) = (calibration("instructions")?, calibration("ns")?);
    assert!(
        instructions.abs_diff(ns) <= instructions / 100,
        "{instructions} instructions took {ns} virtual ns"
    );
    assert!(
        overall <= PLANNER_STACK_BUDGET_BYTES,
        "the planner's worst stack use {overall} B exceeds its budget of \
         {PLANNER_STACK_BUDGET_BYTES} B"
    );
    Ok(())
}
