#!/usr/bin/env bash
# Regenerates crates/model/tests/fixtures/lbfgs_torch.json, the reference of the L-BFGS parity
# test: PyTorch's torch.optim.LBFGS on an 8-D Rosenbrock function and a masked quadratic.
# PyTorch goes into a venv (TORCH_VENV, default target/torch-venv) from PyPI; it is never a
# test dependency: the test reads the checked-in file.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
reference_venv "torch" torch
"$VENV/bin/python" scripts/lbfgs_reference.py crates/model/tests/fixtures/lbfgs_torch.json
echo "lbfgs_reference: wrote crates/model/tests/fixtures/lbfgs_torch.json"
