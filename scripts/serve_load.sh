#!/usr/bin/env bash
# The editor server's load test, loopback only, bounded in count and time
# (scripts/serve_load.py): 8 clients, 200 requests of a fixed seeded mix.
#   scripts/serve_load.sh                 the official micro fixture imported (seconds), its demo
#                                         storyboard three frames long
#   ALIGN=runs/tiny-align STORYBOARD=examples/storyboards/walk_jump_sit.json scripts/serve_load.sh
#   CLIENTS=8 REQUESTS=200 DEADLINE_S=600 MAX_QUEUED=8 SEED=1   the knobs
#   S2A=PATH                              the binary (default: a release build of this tree)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
use_s2a
work="$(mktemp -d)"
trap 'kill "${server:-}" 2>/dev/null || true; rm -rf "$work"' EXIT
args=()
if [[ -z "${ALIGN:-}" ]]; then
  gunzip -c tests/fixtures/official/official.ckpt.gz > "$work/official.ckpt"
  "$S2A" import-official --ckpt "$work/official.ckpt" --stats tests/fixtures/official \
    --config tests/fixtures/official-micro.toml --out "$work/official" > /dev/null
  ALIGN="$work/official"
  python3 - "$work" <<'PY'
import json, sys, struct
work = sys.argv[1]
board = json.load(open("examples/official/kick_demo.json"))
board["frames"] = board["frames"] * 3
json.dump(board, open(f"{work}/board.json", "w"))
# random embeddings at the fixture's text width 24 for the texts the storyboard needs
texts = ["a person kicks", "", "a person kicks and then kicks"]
header = "{'descr': '<f4', 'fortran_order': False, 'shape': (%d, 24), }" % len(texts)
header += " " * (127 - len(header) - 10) + "\n"
rows = [0.2 * __import__("math").sin(0.37 * i) for i in range(24 * len(texts))]
with open(f"{work}/texts.npy", "wb") as f:
    f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode())
    f.write(struct.pack("<%df" % len(rows), *rows))
open(f"{work}/texts.txt", "w").write("\n".join(texts) + "\n")
PY
  STORYBOARD="$work/board.json"
  args+=(--text-embeddings "$work/texts.npy")
fi
STORYBOARD="${STORYBOARD:-examples/storyboards/walk_jump_sit.json}"
MAX_QUEUED="${MAX_QUEUED:-8}"
"$S2A" serve --align "$ALIGN" --port 0 --jobs "$work/jobs" --max-queued "$MAX_QUEUED" \
  ${args[@]+"${args[@]}"} > "$work/serve.out" 2> "$work/serve.err" &
server=$!
for _ in $(seq 600); do
  grep -q "http://" "$work/serve.out" 2>/dev/null && break
  kill -0 "$server" 2>/dev/null || { cat "$work/serve.err" >&2; exit 1; }
  sleep 0.1
done
addr="$(sed -n 's|.*http://\([^/]*\)/.*|\1|p' "$work/serve.out" | head -1)"
[[ -n "$addr" ]] || { echo "serve_load: the server printed no address" >&2; cat "$work/serve.err" >&2; exit 1; }
python3 scripts/serve_load.py "$addr" "$server" "$STORYBOARD" "$MAX_QUEUED" \
  "${CLIENTS:-8}" "${REQUESTS:-200}" "${DEADLINE_S:-600}" "${SEED:-1}"
