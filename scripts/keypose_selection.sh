#!/usr/bin/env bash
# TMR-style keypose selection on the embedded dataset, against synth's ground truth: trains the
# tiny TMR (train-tmr, if missing), scores select-keyposes on the test split against the true
# key frames (beside a random window and the middle frame), then retrains the full generator
# on TMR-selected training keyposes (train and val splits; the test cases keep their true
# keyposes) and evaluates it beside the same generator trained on the ground truth
# (scripts/table2.sh's run of CONTROL_STEPS steps). Resumable: finished runs are kept.
#   scripts/keypose_selection.sh [DATA_DIR] [RUNS_DIR]
# Environment:
#   S2A=PATH          the binary (default: a release build of this tree)
#   CONTROL_STEPS=N   the generators' steps (default 1200, Table 2's runs of scripts/tables.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
table_script_args "$@"
STEPS="${CONTROL_STEPS:-1200}"
TMR="$RUNS/tiny-tmr"
tiny_tmr "$DATA" "$RUNS"
$S2A select-keyposes "$DATA" --tmr "$TMR" --split test --out "$TMR/keyposes_test.csv" --force \
  --truth "$DATA/keyposes.csv"
$S2A select-keyposes "$DATA" --tmr "$TMR" --split train_val --out "$TMR/keyposes_train_val.csv" \
  --force
# a copy of the dataset (links) whose table is TMR's for train and val, the truth for test
COPY="$RUNS/kp-selected/mini"
mkdir -p "$COPY"
for f in "$DATA"/*; do
  [[ "$(basename "$f")" == keyposes.csv ]] || ln -sfn "$(realpath "$f")" "$COPY/$(basename "$f")"
done
awk -F, 'NR == FNR { test[$1] = 1; next } FNR == 1 || ($1 in test)' "$DATA/test.txt" \
  "$DATA/keyposes.csv" > "$COPY/keyposes.truth_test.csv"
{ cat "$TMR/keyposes_train_val.csv"; tail -n +2 "$COPY/keyposes.truth_test.csv"; } > "$COPY/keyposes.csv.tmp"
mv "$COPY/keyposes.csv.tmp" "$COPY/keyposes.csv"
rm "$COPY/keyposes.truth_test.csv"
CONFIG="$RUNS/kp-selected/tiny-$STEPS.toml"
scaled_control_config "$STEPS" "$CONFIG"
train() { # RUN DATA: trains and evaluates RUN on DATA unless both its reports exist
  [[ -f "$1/eval_average_test.json" && -f "$1/eval_cross_test.json" ]] && return
  $S2A train-control --config "$CONFIG" --data "$2" --mld "$RUNS/tiny-mld" --run "$1" --resume
  for protocol in average cross; do
    [[ -f "$1/eval_${protocol}_test.json" ]] ||
      $S2A evaluate --run "$1" --protocol "$protocol" --evaluator "$RUNS/tiny-evaluator" --pictures 0 > /dev/null
  done
}
TRUTH_RUN="$RUNS/table2-$STEPS/tiny-control-full"
train "$TRUTH_RUN" "$DATA"
train "$RUNS/kp-selected/tiny-control-full-selected" "$COPY"
for protocol in average cross; do
  echo "keypose_selection: $protocol protocol (ground truth, then TMR's keyposes in training)"
  $S2A tables --out "$RUNS/kp-selected/table_$protocol.md" --report "eval_${protocol}_test.json" \
    "$TRUTH_RUN" "$RUNS/kp-selected/tiny-control-full-selected"
done
