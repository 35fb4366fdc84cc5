#!/usr/bin/env bash
# The paper's Table A3 on the embedded dataset: the tiny mapper of scripts/main.sh generating
# from the test cases' 2D views without inference guidance, with first-order and with
# second-order guidance (K = 4 per denoising step, the [guidance] section of configs/tiny.toml),
# Average and Cross protocols, every column, scored with the tiny evaluator; writes
# docs/results/table_a3_tiny.md (or $DOC) and docs/results/guidance_overlay.png. Resumable: finished reports
# are kept.
#   scripts/table_a3.sh [RUNS_DIR]
# Environment:
#   S2A=PATH   the binary (default: a release build of this tree)
#   REPS=N       replications per evaluation (default 5; guidance costs about 15× an unguided
#                sample on this 2-core machine, so REPS=2 is the quick setting)
#   MAX_CASES=N  score the first N cases of each protocol only (default: all)
#                (a finished report is kept whatever its cases, and the unguided report has
#                the name scripts/main.sh gives its own: point MAX_CASES runs at a copy of
#                the runs folder holding a fresh copy of tiny-align)
#   SEEDS=N      evaluate the full mapper's N training seeds (tiny-align, then
#                tiny-align-seedK, which scripts/table_a2.sh SEEDS=N trains); the table then
#                reports each row's mean over the seeds with a Student-t interval over them and
#                whether each ordering holds, ties or fails (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS="${1:-runs}"
SCRIPT_ARGS=("$@")
REPS="${REPS:-5}"
MAX_CASES="${MAX_CASES:-0}"
source scripts/lib.sh
use_s2a
RUN="$RUNS/tiny-align"
SEEDS="${SEEDS:-1}"
MAPPERS=("$RUN")
for k in $(seq 2 "$SEEDS"); do MAPPERS+=("$RUN-seed$k"); done
for run in "${MAPPERS[@]}"; do
  if [[ ! -f "$run/config.toml" ]]; then
    echo "table_a3: $run is missing: scripts/table_a2.sh SEEDS=$SEEDS trains the mapper's seeds" >&2
    exit 1
  fi
  for protocol in average cross; do
    for order in none first second; do
      suffix=""
      [[ "$order" != none ]] && suffix="_ig$order"
      pictures=0
      [[ "$run" == "$RUN" && "$protocol" == average && "$order" == second ]] && pictures=4
      if [[ ! -f "$run/eval_${protocol}_test${suffix}.json" ]]; then
        start=$(date +%s)
        $S2A evaluate --run "$run" --protocol "$protocol" --evaluator "$RUNS/tiny-evaluator" \
          --guidance-config configs/tiny.toml --inference-guidance "$order" \
          --replications "$REPS" --max-cases "$MAX_CASES" --pictures "$pictures" > /dev/null
        echo "table_a3: $run, $protocol, $order order: $(( $(date +%s) - start )) s"
      fi
    done
  done
done
cp "$RUN/overlay_average_test_igsecond.png" docs/results/guidance_overlay.png
DOC="${DOC:-docs/results/table_a3_tiny.md}"
{
  provenance "$(invocation REPS MAX_CASES SEEDS)" "configs/tiny.toml" "$REPS replications"
  echo
  echo "# Table A3 on the embedded data, every column"
  echo
  echo "Written by \`scripts/table_a3.sh\`: the tiny mapper of \`scripts/main.sh\` generating from the 2D views of the test cases (each case's evaluation camera), without inference guidance and with first- and second-order guidance at K = 4 (\`configs/tiny.toml [guidance]\`), scored with \`$RUNS/tiny-evaluator\` (mean ± 95 % CI over $REPS replications; the first $MAX_CASES cases of each protocol where MAX_CASES is set, 0 meaning all). 2D errors are in picture-plane metres. The paper's rows are its HumanML3D values (no CI)."
  echo
  $S2A tables --table a3 --out "$RUNS/table_a3.md" "${MAPPERS[@]}" | sed 's/^### /## /'
} > "$DOC"
cat "$DOC"
