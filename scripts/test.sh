#!/usr/bin/env bash
# The project's test command: every test of the workspace, with the wgpu backend compiled in so
# that its test runs on Mesa's lavapipe (Flex stays the default device everywhere else).
# Formatting (cargo fmt --check), the import-circle check (scripts/import_circles.py), lints
# (clippy on every target, warnings denied) and a type check of the `cuda` feature come first. Ends with one line totalling all test binaries: "total: N passed, N failed".
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
cargo fmt --all --check
# no module imports itself through a loop, and experiments' shared/ imports no stage
python3 scripts/import_circles.py experiments/src crates/*/src data_prep/src src
cargo clippy --workspace --all-targets --locked --features model/wgpu -- -D warnings
# The CUDA backend compiles (no GPU needed). DOCS_RS is tracel-llvm-bundler's own switch to skip
# downloading its LLVM bundle, which a type check does not use; a real CUDA build fetches it once.
DOCS_RS=1 cargo check --locked -p s2a --features model/cuda
status=0
cargo test --workspace --locked --features model/wgpu --no-fail-fast 2>&1 | tee "$log" || status=$?
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "total: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
