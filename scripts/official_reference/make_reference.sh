#!/usr/bin/env bash
# Regenerates tests/fixtures/official/ (scripts/official_reference/make_reference.py): the
# official Sketch2Anim modules, imported from OFFICIAL_SRC (a checkout of
# zhongleilz/Sketch2Animation; its code is never copied), run on fixed inputs at micro sizes.
# torch and diffusers come from PyPI into a venv (TORCH_VENV, default target/torch-venv); the
# tests read the checked-in files.
#   OFFICIAL_SRC=/path/to/Sketch2Animation scripts/official_reference/make_reference.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
: "${OFFICIAL_SRC:?set OFFICIAL_SRC to a checkout of zhongleilz/Sketch2Animation}"
source scripts/lib.sh
reference_venv "torch, diffusers, rich, omegaconf, tqdm, torchmetrics, scipy" torch numpy diffusers rich omegaconf tqdm torchmetrics scipy
# written beside the fixtures and swapped in only once the generator has succeeded
staging="$(mktemp -d tests/fixtures/.official-XXXXXX)"
trap 'rm -rf "$staging"' EXIT
"$VENV/bin/python" scripts/official_reference/make_reference.py "$staging"
rm -rf tests/fixtures/official
mv "$staging" tests/fixtures/official
echo "make_reference: wrote tests/fixtures/official/"
