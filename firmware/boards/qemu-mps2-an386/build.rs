//! Puts `memory.x` on the linker search path and links with cortex-m-rt's `link.x`.
//!
//! The `-Tlink.x` argument is given here, for this crate's binary on a bare-metal target only,
//! rather than in a `.cargo/config.toml`: host builds of the workspace and the firmware
//! library's own `--target thumbv7em-none-eabihf` build stay untouched.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let Some(out_dir) = std::env::var_os("OUT_DIR").map(PathBuf::from) else {
        eprintln!("OUT_DIR is not set");
        return ExitCode::FAILURE;
    };
    if let Err(error) = std::fs::write(out_dir.join("memory.x"), include_bytes!("memory.x")) {
        eprintln!("writing memory.x failed: {error}");
        return ExitCode::FAILURE;
    }
    println!("cargo:rustc-link-search={}", out_dir.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "none") {
        println!("cargo:rustc-link-arg-bins=-Tlink.x");
    }
    ExitCode::SUCCESS
}
