#!/usr/bin/env bash
# The main job on the embedded default data: build the CLI, generate the procedural
# mini-HumanML3D, prepare it (features, new_joints, Mean/Std, mirrored clips), and load its
# test split as training does (manifest, skips, a picture of the 2D conditions), then fill its
# text-embedding cache with the default encoder (all-MiniLM-L6-v2, fetched once).
#   scripts/main.sh [OUT_DIR] [CLIPS] [SEED]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-data/mini-humanml3d}"
CLIPS="${2:-400}"
SEED="${3:-0}"
scripts/fetch_models.sh
cargo build --release --locked -p s2a
./target/release/s2a synth --out "$OUT" --clips "$CLIPS" --seed "$SEED"
./target/release/s2a prepare "$OUT" --mirror
./target/release/s2a dataset "$OUT" --split test --samples 6
./target/release/s2a embed --dataset "$OUT"
