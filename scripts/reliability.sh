#!/usr/bin/env bash
# The longer variants of the reliability tests: every training stage killed at ten seeded
# moments (S2A_KILLS), and 20,000 corruptions per parser (S2A_FUZZ_CASES), beside the exact
# crash, full-disk, read-only and NaN cases that CI runs too. CI runs the same tests with 4
# kills and 1,000 corruptions through scripts/test.sh.
#   scripts/reliability.sh [KILLS] [FUZZ_CASES]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
S2A_KILLS="${1:-10}" S2A_FUZZ_CASES="${2:-20000}" \
  cargo test --workspace --locked --features model/wgpu --test kill --test fuzz -- --nocapture
