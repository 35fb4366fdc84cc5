#!/usr/bin/env bash
# Checks that Blender imports an `s2a animate` output's animation.bvh and poses it as
# animation.joints.npy says (every bone head, every frame). Skips with a message where Blender
# is not installed (Debian: `apt-get install blender`).
#   scripts/blender_check.sh runs/animate-walk_jump_sit
set -euo pipefail
cd "$(dirname "$0")/.."
dir="${1:?usage: scripts/blender_check.sh ANIMATION_DIR}"
if ! command -v blender >/dev/null; then
  echo "SKIPPED: blender is not installed"
  exit 0
fi
blender --background --factory-startup --python scripts/blender_bvh_check.py -- "$dir" 2>&1 |
  grep '^{' || { echo "blender_check: no result (the import failed)"; exit 1; }
