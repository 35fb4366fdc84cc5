#!/usr/bin/env bash
# The main job on the embedded default data: build the CLI, generate the procedural
# mini-HumanML3D, prepare it (features, new_joints, Mean/Std, mirrored clips), and load its
# test split as training does (manifest, skips, a picture of the 2D conditions), fill its
# text-embedding cache with the default encoder (all-MiniLM-L6-v2, fetched once), then train
# the motion VAE and the MLD denoiser with configs/tiny.toml and sample a few action words,
# then train the 3D-conditioned generator (trajectory ControlNet + keypose adapter) on the frozen
# MLD, train the T2M evaluator, diagnose where the MLD's motion goes (s2a diagnose, test split),
# and score the generator on the test split (Average protocol) with its trajectory-overlay picture;
# then train the mapper's 2D encoders against the frozen generator (train-align) and score the
# generation from the test cases' 2D views (without inference guidance: scripts/table_a3.sh
# scores it with), with the sketch-overlay picture; and animate the example storyboard
# walk → jump → sit (s2a animate: npy, BVH, GIF, contact sheet).
# The stages that nothing on the main line waits for run beside it, one process each: the
# evaluator beside the VAE, the MLD's samples and diagnosis beside train-control, the 3D scoring
# beside train-align. A training stage keeps only about 1.2 of the two cores busy (tiny matmuls),
# so the second process mostly fills the idle one. Each one's output goes to RUNS/logs/NAME.log
# and is printed when the main line reaches it; a failure stops the job with that log.
# Every stage is seeded, so its reports do not depend on what runs beside it.
#   scripts/main.sh [OUT_DIR] [CLIPS] [SEED] [RUNS_DIR]   (S2A=BINARY skips the release build)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-data/mini-humanml3d}"
CLIPS="${2:-400}"
SEED="${3:-0}"
RUNS="${4:-runs}"
LOGS="$RUNS/logs"
source scripts/lib.sh

# beside NAME CMD...: starts CMD in the background, its output in $LOGS/NAME.log
declare -A BESIDE=()
beside() {
  local name=$1
  shift
  mkdir -p "$LOGS"
  "$@" >"$LOGS/$name.log" 2>&1 &
  BESIDE[$name]=$!
}
# wait_for NAME: waits for the stage started by `beside NAME`, prints its log, stops on its failure
wait_for() {
  local name=$1 status=0
  wait "${BESIDE[$name]}" || status=$?
  unset "BESIDE[$name]"
  cat "$LOGS/$name.log"
  if [ "$status" -ne 0 ]; then
    echo "main.sh: $name failed (exit $status); its log: $LOGS/$name.log" >&2
    exit "$status"
  fi
}
# a failure on the main line stops what runs beside it
trap 'for p in "${BESIDE[@]}"; do kill "$p" 2>/dev/null || true; done' EXIT
# at WHAT: the time since the build
at() { printf 'main.sh: %s at %d min %02d s\n' "$1" $(((SECONDS - START) / 60)) $(((SECONDS - START) % 60)); }

scripts/fetch_models.sh
use_s2a
START=$SECONDS
"$S2A" synth --out "$OUT" --clips "$CLIPS" --seed "$SEED"
"$S2A" prepare "$OUT" --mirror
"$S2A" dataset "$OUT" --split test --samples 6
"$S2A" embed --dataset "$OUT"
beside evaluator "$S2A" train-evaluator --config configs/tiny.toml --data "$OUT" --run "$RUNS/tiny-evaluator" --resume
"$S2A" train-vae --config configs/tiny.toml --data "$OUT" --run "$RUNS/tiny-vae" --resume
at "train-vae done"
"$S2A" train-mld --config configs/tiny.toml --data "$OUT" --run "$RUNS/tiny-mld" --vae "$RUNS/tiny-vae" --resume
at "train-mld done"
wait_for evaluator
mld_checks() {
  "$S2A" sample --run "$RUNS/tiny-mld" --frames 40 --count 2 --out "$RUNS/tiny-samples" kick jump walk sit
  "$S2A" diagnose --run "$RUNS/tiny-mld" --split test --evaluator "$RUNS/tiny-evaluator"
}
beside mld-checks mld_checks
"$S2A" train-control --config configs/tiny.toml --data "$OUT" --mld "$RUNS/tiny-mld" --run "$RUNS/tiny-control-full" --resume
at "train-control done"
wait_for mld-checks
beside evaluate-3d "$S2A" evaluate --run "$RUNS/tiny-control-full" --evaluator "$RUNS/tiny-evaluator"
"$S2A" train-align --config configs/tiny.toml --data "$OUT" --control "$RUNS/tiny-control-full" --run "$RUNS/tiny-align" --resume
at "train-align done"
"$S2A" evaluate --run "$RUNS/tiny-align" --conditions 2d --evaluator "$RUNS/tiny-evaluator" --inference-guidance none
# a three-frame storyboard animated end to end (docs/animation.md)
"$S2A" animate examples/storyboards/walk_jump_sit.json --align "$RUNS/tiny-align" --out "$RUNS/animate-walk_jump_sit"
wait_for evaluate-3d
at "done"
