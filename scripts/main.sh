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
#   scripts/main.sh [OUT_DIR] [CLIPS] [SEED] [RUNS_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-data/mini-humanml3d}"
CLIPS="${2:-400}"
SEED="${3:-0}"
RUNS="${4:-runs}"
scripts/fetch_models.sh
cargo build --release --locked -p s2a
./target/release/s2a synth --out "$OUT" --clips "$CLIPS" --seed "$SEED"
./target/release/s2a prepare "$OUT" --mirror
./target/release/s2a dataset "$OUT" --split test --samples 6
./target/release/s2a embed --dataset "$OUT"
./target/release/s2a train-vae --config configs/tiny.toml --data "$OUT" --run "$RUNS/tiny-vae" --resume
./target/release/s2a train-mld --config configs/tiny.toml --data "$OUT" --run "$RUNS/tiny-mld" --vae "$RUNS/tiny-vae" --resume
./target/release/s2a sample --run "$RUNS/tiny-mld" --frames 40 --count 2 --out "$RUNS/tiny-samples" kick jump walk sit
./target/release/s2a train-control --config configs/tiny.toml --data "$OUT" --mld "$RUNS/tiny-mld" --run "$RUNS/tiny-control-full" --resume
./target/release/s2a train-evaluator --config configs/tiny.toml --data "$OUT" --run "$RUNS/tiny-evaluator" --resume
./target/release/s2a diagnose --run "$RUNS/tiny-mld" --split test --evaluator "$RUNS/tiny-evaluator"
./target/release/s2a evaluate --run "$RUNS/tiny-control-full" --evaluator "$RUNS/tiny-evaluator"
./target/release/s2a train-align --config configs/tiny.toml --data "$OUT" --control "$RUNS/tiny-control-full" --run "$RUNS/tiny-align" --resume
./target/release/s2a evaluate --run "$RUNS/tiny-align" --conditions 2d --evaluator "$RUNS/tiny-evaluator" --inference-guidance none
# a three-frame storyboard animated end to end (README, "Storyboards to animation")
./target/release/s2a animate examples/storyboards/walk_jump_sit.json --align "$RUNS/tiny-align" --out "$RUNS/animate-walk_jump_sit"
