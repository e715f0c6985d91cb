#!/usr/bin/env bash
# The whole test suite of the AQWUA flight stack: the README's test command and what CI runs.
#
# It installs what the tests need through the project's own files:
#   - the thumbv7em-none-eabihf target, named in rust-toolchain.toml;
# then builds the firmware for the Cortex-M4F and runs every host test.
set -euo pipefail
cd "$(dirname "$0")"

step() { printf '\n== %s\n' "$*"; }

step "toolchain (rust-toolchain.toml)"
if ! rustup target list --installed 2>/dev/null | grep -qx thumbv7em-none-eabihf; then
  rustup target add thumbv7em-none-eabihf
fi
rustc --version

step "firmware for the Cortex-M4F (thumbv7em-none-eabihf)"
cargo build -p firmware --release --target thumbv7em-none-eabihf

step "host tests (every crate of the workspace)"
cargo test --workspace
