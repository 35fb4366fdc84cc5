#!/usr/bin/env bash
# The project's test command: every test of the workspace, with the wgpu backend compiled in so
# that its test runs on Mesa's lavapipe (Flex stays the default device everywhere else).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
cargo test --workspace --locked --features model/wgpu
