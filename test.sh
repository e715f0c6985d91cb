#!/usr/bin/env bash
# The whole test suite of the AQWUA flight stack: the README's test command and what CI runs.
#
# It installs what the tests need through the project's own files:
#   - the thumbv7em-none-eabihf target, named in rust-toolchain.toml;
#   - qemu-system-arm and socat from Debian's packages (when root or in CI);
#   - Slurm (slurmctld, slurmd, slurm-client) and munge from Debian's packages (when root or in
#     CI) for the test of deploy/slurm/ (tools/tests/slurm.rs), which starts a one-node cluster;
#   - pymavlink, MAVSDK and MAVProxy (pinned, from PyPI) in a venv under target/pyenv (created
#     by the tests that use them, sitl/tests/common/python.rs);
#   - cargo-fuzz (cargo install) for the bounded fuzz runs;
# then builds the firmware for the Cortex-M4F, the QEMU board binaries, runs every host test and
# a short run of each fuzz target (cargo-fuzz, installed when missing).
set -euo pipefail
cd "$(dirname "$0")"

step() { printf '\n== %s\n' "$*"; }

step "toolchain (rust-toolchain.toml)"
if ! rustup target list --installed 2>/dev/null | grep -qx thumbv7em-none-eabihf; then
  rustup target add thumbv7em-none-eabihf
fi
rustc --version

step "system tools the tests use (qemu-system-arm for processor-in-the-loop, socat for the serial link, Slurm and munge for the campaign on a cluster)"
missing=()
command -v qemu-system-arm >/dev/null 2>&1 || missing+=(qemu-system-arm)
command -v socat >/dev/null 2>&1 || missing+=(socat)
command -v slurmctld >/dev/null 2>&1 || missing+=(slurmctld)
command -v slurmd >/dev/null 2>&1 || missing+=(slurmd)
command -v sbatch >/dev/null 2>&1 || missing+=(slurm-client)
command -v munged >/dev/null 2>&1 || missing+=(munge)
if [ "${#missing[@]}" -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update
    apt-get install -y "${missing[@]}"
  elif [ "${CI:-}" = true ]; then
    sudo apt-get update
    sudo apt-get install -y "${missing[@]}"
  else
    echo "missing ${missing[*]}: the tests that need them will fail (apt-get install -y ${missing[*]})"
  fi
fi
if command -v qemu-system-arm >/dev/null 2>&1; then qemu-system-arm --version | head -1; fi
if command -v slurmctld >/dev/null 2>&1; then slurmctld -V; fi  # sbatch --version needs a slurm.conf
# tools/tests/slurm.rs starts munged, slurmctld and slurmd as root (private configuration and
# ports, stopped at the end) only when allowed: as root this script allows it, as CI=true does.
if [ "$(id -u)" = 0 ]; then export AQWUA_SLURM_AS_ROOT=1; fi

step "firmware for the Cortex-M4F (thumbv7em-none-eabihf)"
cargo build -p firmware --release --target thumbv7em-none-eabihf

step "QEMU board binary (firmware/boards/qemu-stm32f405, docs/qemu.md)"
cargo build -p board-qemu --release --target thumbv7em-none-eabihf --target-dir target/board

step "QEMU measurement board (firmware/boards/qemu-mps2-an386: the planner's stack, docs/qemu.md)"
cargo build -p board-measure --release --target thumbv7em-none-eabihf --target-dir target/board

step "host tests (every host crate of the workspace)"
# board-qemu and board-measure are bare metal only; they were built above.
cargo test --workspace --exclude board-qemu --exclude board-measure

step "fuzz targets (fuzz/, docs/reliability.md): a short bounded run of each from its seed corpus"
# cargo-fuzz drives libFuzzer; `--sanitizer none` lets the pinned stable toolchain build the
# targets (the firmware has no unsafe code for AddressSanitizer to watch). New inputs go to a
# scratch folder under target/, the committed seed corpora stay as they are.
if ! cargo fuzz --version >/dev/null 2>&1; then
  cargo install cargo-fuzz --locked
fi
fuzz_seconds="${AQWUA_FUZZ_SECONDS:-15}"
for target in mavlink_endpoint mission_upload planner_inputs; do
  scratch="target/fuzz-corpus/$target"
  mkdir -p "$scratch"
  (cd fuzz && cargo fuzz run --sanitizer none -O "$target" "../$scratch" "corpus/$target" -- \
    -max_total_time="$fuzz_seconds" -print_final_stats=1 2>&1 | grep -E "^(Done|stat::number_of_executed_units)|SUMMARY|panicked")
done
