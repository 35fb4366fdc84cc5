#!/usr/bin/env bash
# The paper's Tables 2 and A1 on the embedded dataset with configs/tiny.toml: trains the full
# generator, its three variants and the full generator without condition losses on the frozen
# tiny MLD of scripts/main.sh, evaluates each on the test split (Average and Cross protocols,
# every column, with the tiny evaluator of scripts/main.sh) against the MLD without control,
# and writes docs/results/table2_columns_tiny.md (or $DOC). Resumable: finished runs are kept.
#   scripts/table2.sh [DATA_DIR] [RUNS_DIR]
# Environment:
#   S2A=PATH            the binary (default: a release build of this tree)
#   CONTROL_STEPS=N     train-control steps instead of tiny's 4,000 (the ControlNet-first phase
#                       is scaled with it); the runs then go to RUNS/table2-N/
#   SAMPLERS=all        also evaluate under the official sampler (w_c = w = 7.5) and with the
#                       control in both halves of guidance (default: the config's sampler only)
#   SEEDS=N             train every generator with N training seeds: the config's seed, then the
#                       next N − 1 (runs tiny-control-NAME, then tiny-control-NAME-seedK); the
#                       tables then report each row's mean over its seeds with a Student-t interval
#                       over them, and whether each ordering holds, ties or fails (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
table_script_args "$@"
OUT="$RUNS"
if [[ -n "${CONTROL_STEPS:-}" ]]; then
  OUT="$RUNS/table2-$CONTROL_STEPS"
  mkdir -p "$OUT"
  CONFIG="$OUT/tiny.toml"
  scaled_control_config "$CONTROL_STEPS" "$CONFIG"
fi
NAMES=(full single double global no-losses)
SEEDS="${SEEDS:-1}"
# the config's top-level seed (1 where it sets none)
BASE_SEED=$(config_value "$CONFIG" "" seed 1)
# the run of generator NAME for seed number K (1: the config's seed)
run_dir() { # NAME K
  if (( $2 == 1 )); then echo "$OUT/tiny-control-$1"; else echo "$OUT/tiny-control-$1-seed$2"; fi
}
evaluate() { # RUN PROTOCOL ARGS...
  local run="$1" protocol="$2"; shift 2
  $S2A evaluate --run "$run" --protocol "$protocol" --evaluator "$RUNS/tiny-evaluator" "$@"
}
train() { # NAME ARGS...
  local name="$1"; shift
  local k run
  for k in $(seq 1 "$SEEDS"); do
    run="$(run_dir "$name" "$k")"
    $S2A train-control --config "$CONFIG" --data "$DATA" --mld "$RUNS/tiny-mld" --run "$run" \
      --seed $((BASE_SEED + k - 1)) --resume "$@"
    for protocol in average cross; do
      evaluate "$run" $protocol
      if [[ "${SAMPLERS:-}" == all ]]; then
        evaluate "$run" $protocol --condition-guidance 7.5 --pictures 0
        evaluate "$run" $protocol --control-in-uncond --pictures 0
      fi
    done
  done
}
train full
train single --variant single_controlnet
train double --variant double_controlnet
train global --variant global_keypose
train no-losses --without-condition-losses
RUNLIST=()
for k in $(seq 1 "$SEEDS"); do
  for name in "${NAMES[@]}"; do RUNLIST+=("$(run_dir "$name" "$k")"); done
done
DOC="${DOC:-docs/results/table2_columns_tiny.md}"
# the sampler's scales as the config sets them (the paper's w = 7.5 and w_c = w where it does not)
W=$(config_value "$CONFIG" diffusion guidance 7.5)
W_C=$(config_value "$CONFIG" control condition_guidance "$W")
{
  provenance "$(invocation CONTROL_STEPS SAMPLERS SEEDS)" "$CONFIG${CONTROL_STEPS:+ (configs/tiny.toml with $CONTROL_STEPS control steps)}" "$(config_value "$CONFIG" evaluation replications 20) replications"
  echo
  echo "# Tables 2 and A1 on the embedded data, every column"
  echo
  echo "Written by \`scripts/table2.sh\` (CONTROL_STEPS=${CONTROL_STEPS:-the tiny default}): the five generators trained alike on the frozen tiny MLD of \`scripts/main.sh\`, scored with \`$RUNS/tiny-evaluator\` on the test split (mean ± 95 % CI over the config's replications), text guided by w = $W and conditions by w_c = $W_C. The MLD without control, real motion and the VAE floor come from the full method's report."
  for protocol in average cross; do
    echo
    echo "## ${protocol^} protocol"
    echo
    $S2A tables --out "$OUT/table2_${protocol}.md" --report "eval_${protocol}_test.json" "${RUNLIST[@]}" | sed 's/^### /#### /'
    if [[ "${SAMPLERS:-}" == all ]]; then
      for variant in c7.5 both; do
        echo
        echo "### Sampler variant \`$variant\`"
        echo
        $S2A tables --out "$OUT/table2_${protocol}_$variant.md" --report "eval_${protocol}_test_$variant.json" "${RUNLIST[@]}" | sed 's/^### /#### /'
      done
    fi
  done
} > "$DOC"
cat "$DOC"
