//! Issue 4 item 6: processor-in-the-loop. The `board-qemu` ELF runs on QEMU's emulated
//! STM32F405 (Cortex-M4F) and flies the appendix maneuver through its USART1 in lockstep.
//!
//! Needs `qemu-system-arm` (`apt-get install qemu-system-arm`; `./test.sh` installs it when
//! run as root or in CI). Without it these tests fail with that hint: they never pass
//! silently. They build the ELF themselves, into `target/board` (a separate target directory,
//! so the nested cargo does not wait on the lock of the one running the tests).

use shared::Medium;
use sitl::maneuver::{ManeuverSpec, fly};
use sitl::qemu::{QEMU_PROGRAM, QemuConfig, fly_qemu, qemu_available};
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Builds the board ELF once per test run; panics with the reason when QEMU or the build is
/// missing.
fn board_elf() -> PathBuf {
    static BUILT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    let built = BUILT.get_or_init(|| {
        if !qemu_available() {
            let context = if std::env::var_os("CI").is_some() {
                "CI must provide it"
            } else {
                "install it to run the processor-in-the-loop tests"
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
                "board-qemu",
                "--release",
                "--target",
                "thumbv7em-none-eabihf",
                "--target-dir",
                "target/board",
            ])
            .status()
            .map_err(|e| format!("running cargo: {e}"))?;
        if !status.success() {
            return Err(format!("building board-qemu failed ({status})"));
        }
        Ok(workspace_root().join(sitl::qemu::BOARD_ELF))
    });
    match built {
        Ok(elf) => elf.clone(),
        Err(why) => panic!("{why}"),
    }
}

#[test]
fn appendix_maneuver_settles_with_the_firmware_under_qemu() {
    let config = QemuConfig {
        elf: board_elf(),
        ..QemuConfig::default()
    };
    for medium in Medium::ALL {
        let spec = ManeuverSpec::new(medium, [0.0; 3], [1.0, 2.0, 3.0]);
        let (result, stats) = fly_qemu(&spec, &config).expect("PIL maneuver");
        assert!(
            result.settled,
            "{medium:?}: not settled, final position {:?}",
            result.final_position
        );
        for (got, want) in result.final_position.iter().zip(spec.to) {
            assert!((got - want).abs() < 0.06, "{medium:?}: {got} vs {want}");
        }
        // Every simulated tick went through the link, one sample per exchange (the last
        // exchange's rows flown up to the settling tick).
        let ticks = (result.sim_time_s * 1000.0).round() as u64;
        assert_eq!(
            stats.exchanges,
            ticks.div_ceil(u64::from(config.ticks_per_exchange))
        );
        // 50-byte samples plus four 29-byte commands (start, arm, hold, fly_to): 12 bytes of
        // MAVLink 2 framing around 38- and 17-byte payloads.
        assert_eq!(stats.bytes_to_firmware, 50 * stats.exchanges + 4 * 29);
    }
}

#[test]
fn one_tick_per_exchange_reproduces_the_in_process_simulator() {
    // With a fresh sample every tick the only differences left are the link's quantisation
    // (0.5 mrad/s, 2 mm/s^2, 1 mm, 0.02 rad/s) and the M4F's own float arithmetic.
    let config = QemuConfig {
        elf: board_elf(),
        ticks_per_exchange: 1,
    };
    let spec = ManeuverSpec::new(Medium::Air, [0.0; 3], [1.0, 2.0, 3.0]);
    let (emulated, _) = fly_qemu(&spec, &config).expect("PIL maneuver");
    let native = fly(&spec).expect("in-process maneuver");
    assert!(emulated.settled && native.settled);
    assert!(
        (emulated.settling_time_s - native.settling_time_s).abs() < 0.05,
        "settling {} s vs {} s",
        emulated.settling_time_s,
        native.settling_time_s
    );
    assert!(
        (emulated.energy_j - native.energy_j).abs() < 0.01 * native.energy_j,
        "energy {} J vs {} J",
        emulated.energy_j,
        native.energy_j
    );
    for (a, b) in emulated.final_position.iter().zip(native.final_position) {
        assert!((a - b).abs() < 0.005, "final position {a} vs {b}");
    }
}

#[test]
fn control_chain_timing_on_the_emulated_mcu_is_deterministic_and_meets_the_tick() {
    // Under `-icount shift=0` the board's SysTick counts instructions, so the figures are a
    // property of the code, not of the host: two runs must agree exactly.
    use firmware::timing::{TICK_INSTRUCTIONS, cycles};
    let config = QemuConfig {
        elf: board_elf(),
        ..QemuConfig::default()
    };
    for medium in Medium::ALL {
        let spec = ManeuverSpec::new(medium, [0.0; 3], [1.0, 2.0, 3.0]);
        let (first, stats) = fly_qemu(&spec, &config).expect("PIL maneuver");
        let (second, again) = fly_qemu(&spec, &config).expect("PIL maneuver, again");
        let timing = stats.timing;
        println!("{medium:?}: {}", sitl::qemu::timing_line(&timing));
        assert_eq!(
            timing, again.timing,
            "{medium:?}: two runs measured differently"
        );
        assert_eq!(first.settling_time_s, second.settling_time_s);
        // Every base tick the board ran was timed (the last batch is run whole).
        assert_eq!(
            u64::from(timing.ticks),
            stats.exchanges * u64::from(config.ticks_per_exchange)
        );
        assert!(timing.p99 <= timing.worst && timing.mean() <= f64::from(timing.worst));
        // The hard 1 kHz deadline holds at the fixed conversion (docs/qemu.md, "Timing the
        // control chain"). Issue 14's 250 us goal for the control chain does not yet hold in
        // trajectory flight (the f64 trajectory sample); docs/performance.md has the figures.
        assert_eq!(timing.missed, 0, "{medium:?}: missed 1 kHz deadlines");
        assert!(
            u64::from(timing.worst) < TICK_INSTRUCTIONS,
            "{medium:?}: worst tick {} cycles",
            cycles(u64::from(timing.worst))
        );
    }
}
