#!/usr/bin/env bash
# The whole test suite of the AQWUA flight stack: the README's test command and what CI runs.
#
# It installs what the tests need through the project's own files:
#   - the thumbv7em-none-eabihf target, named in rust-toolchain.toml;
#   - qemu-system-arm for the processor-in-the-loop tests, through apt-get, when it is missing
#     and this runs as root or in CI (CI=true); otherwise those tests fail with the hint;
# then builds the firmware for the Cortex-M4F, the QEMU board binary, and runs every host test.
set -euo pipefail
cd "$(dirname "$0")"

step() { printf '\n== %s\n' "$*"; }

step "toolchain (rust-toolchain.toml)"
if ! rustup target list --installed 2>/dev/null | grep -qx thumbv7em-none-eabihf; then
  rustup target add thumbv7em-none-eabihf
fi
rustc --version

step "emulator (qemu-system-arm)"
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] || [ "${CI:-}" = true ]; then
    sudo_if_needed=""
    [ "$(id -u)" = 0 ] || sudo_if_needed="sudo"
    $sudo_if_needed apt-get update
    $sudo_if_needed apt-get install -y qemu-system-arm
  else
    echo "qemu-system-arm is missing: the processor-in-the-loop tests will fail" \
         "(apt-get install -y qemu-system-arm)"
  fi
fi
if command -v qemu-system-arm >/dev/null 2>&1; then qemu-system-arm --version | head -1; fi

step "firmware for the Cortex-M4F (thumbv7em-none-eabihf)"
cargo build -p firmware --release --target thumbv7em-none-eabihf

step "QEMU board binary (firmware/boards/qemu-stm32f405, docs/qemu.md)"
cargo build -p board-qemu --release --target thumbv7em-none-eabihf --target-dir target/board

step "host tests (every host crate of the workspace)"
# board-qemu is bare metal only; it was built above.
cargo test --workspace --exclude board-qemu
