#!/usr/bin/env bash
# Regenerates crates/model/tests/fixtures/lcm_diffusers.json, the reference of the LCM parity test:
# diffusers' LCMScheduler and the official guidance-scale embedding (scripts/lcm_reference.py).
# OFFICIAL_SRC names a checkout of zhongleilz/Sketch2Animation (its code is imported from there,
# never copied); diffusers and torch come from PyPI into a venv (TORCH_VENV, default
# target/torch-venv). The test reads the checked-in file.
#   OFFICIAL_SRC=/path/to/Sketch2Animation scripts/lcm_reference.sh
set -euo pipefail
cd "$(dirname "$0")/.."
: "${OFFICIAL_SRC:?set OFFICIAL_SRC to a checkout of zhongleilz/Sketch2Animation}"
source scripts/lib.sh
reference_venv "torch, diffusers, rich" torch numpy diffusers rich
"$VENV/bin/python" scripts/lcm_reference.py crates/model/tests/fixtures/lcm_diffusers.json
echo "lcm_reference: wrote crates/model/tests/fixtures/lcm_diffusers.json"
