#!/usr/bin/env bash
# Ours beside PyTorch on this CPU, one after the other: `s2a bench mld` and `s2a bench control`,
# each followed by the same paper-configuration shapes in PyTorch
# (scripts/torch_reference/bench_{mld,control}.py) on THREADS threads (default 2). PyTorch
# comes from PyPI into a venv (VENV, default .venv-torch) on the first run; it is never a test
# dependency. Prints every measurement of both sides and, per
# shared name, `<name>_ours_over_pytorch`: PyTorch's time over ours (above 1: we are faster),
# or our GFLOP/s over PyTorch's, all as JSON lines {"name", "value", "unit"}. PyTorch runs with the
# glibc heap settings that `s2a` gives itself (src/heap.rs: no mmap, no trimming), so both sides
# reuse freed memory alike.
#   scripts/bench_vs_pytorch.sh
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
use_s2a
VENV="${VENV:-.venv-torch}"
if [[ ! -x "$VENV/bin/python" ]] || ! "$VENV/bin/python" -c "import torch" 2>/dev/null; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet torch
fi
ours="$(mktemp)"
theirs="$(mktemp)"
trap 'rm -f "$ours" "$theirs"' EXIT
for bench in mld control; do
  "$S2A" bench "$bench" >> "$ours"
  MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=2147483647 MALLOC_TOP_PAD_=268435456 \
    "$VENV/bin/python" "scripts/torch_reference/bench_$bench.py" --threads "${THREADS:-2}" >> "$theirs"
done
python3 - "$ours" "$theirs" <<'PY'
import json
import sys

ours = {m["name"]: m for m in map(json.loads, open(sys.argv[1]))}
theirs = {m["name"]: m for m in map(json.loads, open(sys.argv[2]))}
for side, table in (("ours", ours), ("pytorch", theirs)):
    for m in table.values():
        print(json.dumps({**m, "name": f"{side}_{m['name']}"}))
for name, t in theirs.items():
    if name not in ours:
        continue
    o = ours[name]["value"]
    # times: theirs over ours; throughputs: ours over theirs
    ratio = o / t["value"] if t["unit"].endswith("/s") else t["value"] / o
    print(json.dumps({"name": f"{name}_ours_over_pytorch", "value": ratio, "unit": "x"}))
PY
