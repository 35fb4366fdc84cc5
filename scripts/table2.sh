#!/usr/bin/env bash
# The paper's Table 2 shape on the embedded dataset with configs/tiny.toml: trains the full
# generator, its three variants and the full generator without condition losses on the frozen
# tiny MLD of scripts/main.sh, evaluates each on the test split (Average protocol) against the
# MLD without control, and writes docs/table2_tiny.md. Resumable: finished runs are kept.
#   scripts/table2.sh [DATA_DIR] [RUNS_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${1:-data/mini-humanml3d}"
RUNS="${2:-runs}"
S2A=./target/release/s2a
cargo build --release --locked -p s2a
train() { # NAME ARGS...
  local name="$1"; shift
  $S2A train-control --config configs/tiny.toml --data "$DATA" --mld "$RUNS/tiny-mld" \
    --run "$RUNS/tiny-control-$name" --resume "$@"
  $S2A evaluate --run "$RUNS/tiny-control-$name"
}
train full
train single --variant single_controlnet
train double --variant double_controlnet
train global --variant global_keypose
train no-losses --without-condition-losses
$S2A tables --out docs/table2_tiny.md "$RUNS"/tiny-control-{full,single,double,global,no-losses}
