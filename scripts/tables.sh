#!/usr/bin/env bash
# Every table of the paper on the embedded dataset, from one command: the main job's runs
# (scripts/main.sh, if missing), Tables 2 and A1 (scripts/table2.sh), Table A2
# (scripts/table_a2.sh), Table A3 (scripts/table_a3.sh), and Table 1: the Motion Retrieval
# baseline (train-retrieval from the tiny TMR and mapper), the Lift-and-Control
# baseline (train-lift on the tiny control run), the Direct 2D-to-Motion baseline (from
# Table A2) and the mapper with second-order inference guidance (from Table A3), Average and
# Cross protocols, every column, with the paper's values beside ours. Writes
# docs/results/tables_tiny.md (or $DOC) with the time each stage took, and Table 1's own page,
# docs/results/table_1_tiny.md; every page starts with its provenance (scripts/lib.sh).
# Resumable: training resumes from the last checkpoint and finished reports are kept, so the
# command can be stopped and started again; a stage that is already done takes seconds.
#   scripts/tables.sh [DATA_DIR] [RUNS_DIR]
# Environment:
#   S2A=PATH        the binary (default: a release build of this tree)
#   REPS=N          replications of the guided Table A3 evaluations (scripts/table_a3.sh)
#   CONTROL_STEPS=N train Table 2's five generators for N steps (scripts/table2.sh)
#   SEEDS=N         train Table 2's generators and Table A2's mappers with N seeds each, and
#                   evaluate Table A3 on the full mapper's seeds; the tables then across the
#                   seeds with Student-t intervals, the runs' own sampling intervals apart, and
#                   verdicts (scripts/table2.sh, scripts/table_a2.sh, scripts/table_a3.sh;
#                   default 1); Table 1's competitors (train-lift, train-retrieval, the
#                   Direct run of table_a2.sh) train with the N seeds too; Table A4 trains
#                   nothing per row
#   MAX_CASES=N     Tables A3 and 1 on the first N cases of each protocol: they then evaluate
#                   fresh copies of the mapper, retrieval, lift and Direct runs in RUNS/first-N/
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
table_script_args "$@"
# this invocation, as its pages' provenance lines give it; the pages its stages write name it too
TABLES_COMMAND="$(invocation CONTROL_STEPS MAX_CASES REPS SEEDS)"
# guided evaluations are replicated REPS times (default 5), here and in scripts/table_a3.sh
REPS="${REPS:-5}"
export REPS
export PROVENANCE_PARENT="$TABLES_COMMAND"
STATE="$RUNS/tables_state.txt"
mkdir -p "$RUNS"
touch "$STATE"
TIMES=()
stage() { # NAME COMMAND...: runs COMMAND unless STATE records NAME as done
  local name="$1"; shift
  local prior
  prior=$(awk -F'\t' -v n="$name" '$1 == "done" && $2 == n { t = $3 } END { print t }' "$STATE")
  if [[ -n "$prior" ]]; then
    TIMES+=("$name: $prior (an earlier invocation)")
    echo "tables: $name already done ($prior)"
    return
  fi
  echo "tables: $name ..."
  local start took
  start=$(date +%s)
  "$@"
  took="$(( ($(date +%s) - start) / 60 )) min $(( ($(date +%s) - start) % 60 )) s"
  printf 'done\t%s\t%s\n' "$name" "$took" >> "$STATE"
  TIMES+=("$name: $took")
  echo "tables: $name done in $took"
}
main_job() {
  [[ -f "$RUNS/tiny-align/eval_average_test.json" ]] || scripts/main.sh "$DATA" 400 0 "$RUNS"
}
MAX_CASES="${MAX_CASES:-0}"
export MAX_CASES
# where Tables A3 and 1 evaluate: RUNS, or copies of its runs without their reports
FIRST="$RUNS"
(( MAX_CASES > 0 )) && FIRST="$RUNS/first-$MAX_CASES"
copy() { # NAME: RUNS/NAME into FIRST without its reports and pictures, once
  [[ "$FIRST" == "$RUNS" || -d "$FIRST/$1" ]] && return
  mkdir -p "$FIRST"
  ln -sfn "$(realpath "$RUNS/tiny-evaluator")" "$FIRST/tiny-evaluator"
  cp -r "$RUNS/$1" "$FIRST/$1.partial"
  rm -f "$FIRST/$1.partial"/eval_*.json "$FIRST/$1.partial"/overlay_*.png "$FIRST/$1.partial/lock"
  mv "$FIRST/$1.partial" "$FIRST/$1"
}
a3() {
  local k
  copy tiny-align
  for k in $(seq 2 "${SEEDS:-1}"); do copy "tiny-align-seed$k"; done
  scripts/table_a3.sh "$FIRST"
}
# the run NAME of seed number K (1: the config's seed, NAME itself; then NAME-seedK)
seeded() { # NAME K
  if (( $2 == 1 )); then echo "$1"; else echo "$1-seed$2"; fi
}
BASE_SEED=$(config_value configs/tiny.toml "" seed 1)
lift() {
  local k name
  for k in $(seq 1 "${SEEDS:-1}"); do
    name="$(seeded tiny-lift "$k")"
    $S2A train-lift --config configs/tiny.toml --data "$DATA" --control "$RUNS/tiny-control-full" \
      --run "$RUNS/$name" --seed $((BASE_SEED + k - 1)) --resume
    copy "$name"
    copy "$(seeded tiny-control-direct "$k")"
    # Table 1's baselines are unguided (the Direct run would otherwise take its [guidance])
    for run in "$FIRST/$name" "$FIRST/$(seeded tiny-control-direct "$k")"; do
      for protocol in average cross; do
        [[ -f "$run/eval_${protocol}_test.json" ]] ||
          $S2A evaluate --run "$run" --protocol "$protocol" --evaluator "$RUNS/tiny-evaluator" \
            --max-cases "$MAX_CASES" --inference-guidance none --pictures 0 > /dev/null
      done
    done
  done
}
retrieval() {
  local k name
  tiny_tmr "$DATA" "$RUNS"
  for k in $(seq 1 "${SEEDS:-1}"); do
    name="$(seeded tiny-retrieval "$k")"
    $S2A train-retrieval --config configs/tiny.toml --data "$DATA" --tmr "$RUNS/tiny-tmr" \
      --align "$RUNS/tiny-align" --run "$RUNS/$name" --seed $((BASE_SEED + k - 1)) --resume
    copy "$name"
    for protocol in average cross; do
      [[ -f "$FIRST/$name/eval_${protocol}_test.json" ]] ||
        $S2A evaluate --run "$FIRST/$name" --protocol "$protocol" \
          --evaluator "$RUNS/tiny-evaluator" --max-cases "$MAX_CASES" --pictures 0 > /dev/null
    done
  done
}
stage "main job (scripts/main.sh)" main_job
stage "Tables 2 and A1 (scripts/table2.sh)" env DOC=docs/results/table2_columns_tiny.md scripts/table2.sh "$DATA" "$RUNS"
stage "Table A2 (scripts/table_a2.sh)" scripts/table_a2.sh "$DATA" "$RUNS"
stage "Table A3 (scripts/table_a3.sh)" a3
stage "Lift-and-Control (train-lift, evaluate)" lift
stage "Motion Retrieval (train-tmr, train-retrieval, evaluate)" retrieval
blending() {
  $S2A blending --align "$RUNS/tiny-align" --evaluator "$RUNS/tiny-evaluator" --out "$RUNS/table-a4" > /dev/null
  {
    provenance "s2a blending --align $RUNS/tiny-align --evaluator $RUNS/tiny-evaluator --out $RUNS/table-a4" \
      "the configs/tiny.toml runs" "no replications (one pass; 95 % bootstrap intervals over the cases)"
    echo
    cat "$RUNS/table-a4/table_a4.md"
  } > docs/results/table_a4_tiny.md
}
stage "Table A4 (s2a blending)" blending
table1_page() { # Table 1's own page, docs/results/table_1_tiny.md, from the report tables writes below
  local CASES="every test case of each protocol"
  (( MAX_CASES > 0 )) && CASES="the first $MAX_CASES cases of each protocol (all of a protocol with fewer)"
  {
    PROVENANCE_PARENT="" provenance "$TABLES_COMMAND" configs/tiny.toml "$REPS replications (guided rows) / $(config_value configs/tiny.toml evaluation replications 20) (others)"
    echo
    echo "# Table 1 on the embedded data, every column"
    echo
    echo "Written by \`s2a tables --table 1 $FIRST/tiny-retrieval $FIRST/tiny-lift $FIRST/tiny-control-direct $FIRST/tiny-align\` (the last stage of \`scripts/tables.sh\`): Motion Retrieval (the tiny TMR of \`train-tmr\` with the sketch query of \`train-retrieval\`, its 2D encoders started from the tiny mapper's; each case gets the nearest 40-frame window of the training split, among every fifth start and each segment's last window), Lift-and-Control (the tiny DSTformer lifter of \`configs/tiny.toml\` feeding the tiny 3D-conditioned generator of \`scripts/main.sh\`), Direct 2D-to-Motion (the same generator trained on the 2D views) and the tiny mapper with second-order inference guidance (\`configs/tiny.toml [guidance]\`: one L-BFGS per case, Table A3's row), all from the 2D views of the test cases (each case's evaluation camera), scored with \`$RUNS/tiny-evaluator\`: mean ± 95 % CI over the replications ($REPS for the guided rows, the config's for the others), $CASES. Retrieval is deterministic, so its columns that do not draw a real set or pairs have a CI of 0 over replications; that says nothing about the spread over cases. 2D errors are in picture-plane metres. The MLD without control and real motion come from the first report. The paper's rows are its HumanML3D values (no CI)."
    echo
    sed 's/^### /## /' "$FIRST/table_1.md"
  } > docs/results/table_1_tiny.md
}
DOC="${DOC:-docs/results/tables_tiny.md}"
{
  PROVENANCE_PARENT="" provenance "$TABLES_COMMAND" configs/tiny.toml "$REPS replications (guided rows) / $(config_value configs/tiny.toml evaluation replications 20) (others)"
  echo
  echo "# Every table on the embedded data"
  echo
  echo "Written by \`scripts/tables.sh\` on the tiny runs of \`scripts/main.sh\` (\`configs/tiny.toml\`), test split, scored with \`$RUNS/tiny-evaluator\`: mean ± 95 % CI over each evaluation's replications. Our numbers are on the procedural mini-HumanML3D, so they sit beside the paper's HumanML3D values for the ordering, not the values. 2D errors are in picture-plane metres, 3D errors in metres."
  echo
  echo "Settings of this invocation: Table 2's generators trained for ${CONTROL_STEPS:-the tiny.toml number of} steps (CONTROL_STEPS), Tables A3 and 1 on $( (( MAX_CASES > 0 )) && echo "the first $MAX_CASES cases of each protocol (MAX_CASES, in $FIRST)" || echo "every test case"), guided evaluations replicated $REPS times (REPS)."
  echo
  TABLE1_RUNS=()
  for k in $(seq 1 "${SEEDS:-1}"); do
    for name in tiny-retrieval tiny-lift tiny-control-direct tiny-align; do
      TABLE1_RUNS+=("$FIRST/$(seeded "$name" "$k")")
    done
  done
  $S2A tables --table 1 --out "$FIRST/table_1.md" "${TABLE1_RUNS[@]}" | sed 's/^### /## /'
  echo
  # each table's own page, its headings one level down
  for page in docs/results/table2_columns_tiny.md docs/results/table_a2_tiny.md docs/results/table_a3_tiny.md docs/results/table_a4_tiny.md; do
    sed 's/^#/##/' "$page"
    echo
  done
  echo
  echo "## Time on this machine (2 cores)"
  echo
  for t in "${TIMES[@]}"; do echo "- $t"; done
} > "$DOC"
table1_page
cat "$DOC"
