#!/usr/bin/env bash
# The paper's Table 2 shape on the embedded dataset with configs/tiny.toml: trains the full
# generator, its three variants and the full generator without condition losses on the frozen
# tiny MLD of scripts/main.sh, evaluates each on the test split (Average and Cross protocols)
# against the MLD without control under three guidance settings (the config's condition scale
# w_c = 2.5, the official sampler's w_c = w = 7.5, and the control in both halves), and writes
# docs/table2_tiny.md. Resumable: finished runs are kept.
#   scripts/table2.sh [DATA_DIR] [RUNS_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${1:-data/mini-humanml3d}"
RUNS="${2:-runs}"
S2A=./target/release/s2a
cargo build --release --locked -p s2a
NAMES=(full single double global no-losses)
train() { # NAME ARGS...
  local name="$1"; shift
  $S2A train-control --config configs/tiny.toml --data "$DATA" --mld "$RUNS/tiny-mld" \
    --run "$RUNS/tiny-control-$name" --resume "$@"
  for protocol in average cross; do
    $S2A evaluate --run "$RUNS/tiny-control-$name" --protocol $protocol
    $S2A evaluate --run "$RUNS/tiny-control-$name" --protocol $protocol --condition-guidance 7.5 --pictures 0
    $S2A evaluate --run "$RUNS/tiny-control-$name" --protocol $protocol --control-in-uncond --pictures 0
  done
}
train full
train single --variant single_controlnet
train double --variant double_controlnet
train global --variant global_keypose
train no-losses --without-condition-losses
RUNLIST=("${NAMES[@]/#/$RUNS/tiny-control-}")
{
  for protocol in average cross; do
    echo "## ${protocol^} protocol"
    echo
    echo "### Text guided by w = 7.5, conditions by w_c = 2.5 (configs/tiny.toml)"
    echo
    $S2A tables --out "$RUNS/table2_${protocol}.md" --report "eval_${protocol}_test.json" "${RUNLIST[@]}"
    echo
    echo "### The official sampler: w_c = w = 7.5 (\`s2a evaluate --condition-guidance 7.5\`)"
    echo
    $S2A tables --out "$RUNS/table2_${protocol}_official.md" --report "eval_${protocol}_test_c7.5.json" "${RUNLIST[@]}"
    echo
    echo "### Control in both halves of guidance (\`s2a evaluate --control-in-uncond\`)"
    echo
    $S2A tables --out "$RUNS/table2_${protocol}_both.md" --report "eval_${protocol}_test_both.json" "${RUNLIST[@]}"
    echo
  done
} > docs/table2_tiny.md
cat docs/table2_tiny.md
