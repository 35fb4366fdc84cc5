#!/usr/bin/env bash
# The paper's Table A2 on the embedded dataset with configs/tiny.toml: the mapper's 2D encoders
# trained on the frozen tiny control run of scripts/main.sh with the whole L_align and without
# each of its terms, the Direct 2D-to-Motion baseline (the same generator trained on the 2D
# views), each evaluated from 2D input on the test split (Average and Cross protocols, every
# column, the tiny evaluator of scripts/main.sh), beside the 3D-conditioned generator, and
# writes docs/results/table_a2_tiny.md (or $DOC) and docs/results/align_overlay.png. Resumable: finished runs
# are kept.
#   scripts/table_a2.sh [DATA_DIR] [RUNS_DIR]
# Environment:
#   S2A=PATH   the binary (default: a release build of this tree)
#   SEEDS=N    train each of the four mappers and the Direct baseline with N training seeds:
#              the config's seed, then the next N − 1 (runs tiny-align-NAME and
#              tiny-control-direct, then NAME-seedK); the table then
#              reports each row's mean over its seeds with a Student-t interval over them, the
#              runs' own sampling intervals apart, and whether each ordering holds, ties or
#              fails (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
table_script_args "$@"
CONTROL="$RUNS/tiny-control-full"
evaluate() { # RUN PROTOCOL ARGS...
  local run="$1" protocol="$2"; shift 2
  if [[ ! -f "$run/eval_${protocol}_test.json" ]]; then
    # Table A2 is without inference guidance, as in the paper
    $S2A evaluate --run "$run" --protocol "$protocol" --evaluator "$RUNS/tiny-evaluator" --inference-guidance none "$@"
  fi
}
SEEDS="${SEEDS:-1}"
# the config's top-level seed (1 where it sets none)
BASE_SEED=$(config_value "$CONFIG" "" seed 1)
# the run of mapper NAME for seed number K (1: the config's seed)
run_dir() { # NAME K
  if (( $2 == 1 )); then echo "$RUNS/tiny-align$1"; else echo "$RUNS/tiny-align$1-seed$2"; fi
}
align() { # NAME [--without TERM | --picture-baseline RUN]
  local name="$1"; shift
  local train=() eval=() k run
  case "${1:-}" in
    --without) train=("$@") ;;
    --picture-baseline) eval=("$@") ;;
  esac
  for k in $(seq 1 "$SEEDS"); do
    run="$(run_dir "$name" "$k")"
    $S2A train-align --config "$CONFIG" --data "$DATA" --control "$CONTROL" --run "$run" \
      --seed $((BASE_SEED + k - 1)) --resume "${train[@]}"
    for protocol in average cross; do evaluate "$run" $protocol "${eval[@]}"; done
  done
}
DIRECT="$RUNS/tiny-control-direct"
DIRECTS=()
for k in $(seq 1 "$SEEDS"); do
  if (( k == 1 )); then run="$DIRECT"; else run="$DIRECT-seed$k"; fi
  DIRECTS+=("$run")
  $S2A train-control --config "$CONFIG" --data "$DATA" --mld "$RUNS/tiny-mld" --run "$run" \
    --seed $((BASE_SEED + k - 1)) --resume --conditions 2d
  for protocol in average cross; do evaluate "$run" $protocol; done
done
for protocol in average cross; do evaluate "$CONTROL" $protocol; done
# the full mapper's picture shows the Direct baseline's motions beside its own
align "" --picture-baseline "$DIRECT"
cp "$RUNS/tiny-align/overlay_average_test.png" docs/results/align_overlay.png
align -no-recon --without recon
align -no-contrast --without contrast
align -no-match --without match
DOC="${DOC:-docs/results/table_a2_tiny.md}"
{
  provenance "$(invocation SEEDS)" "$CONFIG" "$(config_value "$CONFIG" evaluation replications 20) replications"
  echo
  echo "# Table A2 on the embedded data, every column"
  echo
  echo "Written by \`scripts/table_a2.sh\`: the mapper's 2D encoders trained on the frozen tiny control run of \`scripts/main.sh\` with the whole \`L_align\` and without each term, and the Direct 2D-to-Motion baseline, all generating from the 2D views of the test cases (each case's evaluation camera, pitch U(15°, 30°), yaw U(30°, 45°)), scored with \`$RUNS/tiny-evaluator\` (mean ± 95 % CI over the config's replications). The 3D-conditioned generator is the reference row; the MLD without control, real motion and the VAE floor come from the first 2D report. 2D errors are in picture-plane metres."
  echo
  MAPPERS=()
  for k in $(seq 1 "$SEEDS"); do
    for name in "" -no-recon -no-contrast -no-match; do MAPPERS+=("$(run_dir "$name" "$k")"); done
  done
  $S2A tables --table a2 --out "$RUNS/table_a2.md" "${MAPPERS[@]}" "${DIRECTS[@]}" "$CONTROL" | sed 's/^### /## /'
} > "$DOC"
cat "$DOC"
