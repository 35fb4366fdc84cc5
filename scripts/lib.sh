# Shared by scripts/main.sh and the table scripts (sourced, not run).
# table_script_args "$@": the arguments of a script called as `SCRIPT [DATA_DIR] [RUNS_DIR]`:
# DATA (default data/mini-humanml3d) and RUNS (default runs), the arguments kept in SCRIPT_ARGS
# for `invocation`, CONFIG (configs/tiny.toml, what the tables train with), then the binary
# (use_s2a).
table_script_args() {
  DATA="${1:-data/mini-humanml3d}"
  RUNS="${2:-runs}"
  CONFIG=configs/tiny.toml
  SCRIPT_ARGS=("$@")
  use_s2a
}
# use_s2a: S2A is the binary the caller named, or a release build of this tree.
use_s2a() {
  if [[ -z "${S2A:-}" ]]; then
    cargo build --release --locked -p s2a
    S2A=./target/release/s2a
  fi
  export S2A
}
# scaled_control_config STEPS OUT: configs/tiny.toml with [train_control] steps = STEPS and
# the ControlNet-first phase scaled with it (the same share of the steps), written to OUT.
scaled_control_config() {
  awk -v n="$1" '
    FNR == 1 { section = "" }
    /^\[/ { section = $0 }
    # first reading: the step count and the phase
    FNR == NR && section == "[train_control]" && /^steps = / { steps = $3 }
    FNR == NR && section == "[control]" && /^controlnet_first_steps = / { first = $3 }
    FNR == NR { next }
    section == "[train_control]" && /^steps = / { print "steps = " n; next }
    section == "[control]" && /^controlnet_first_steps = / { print "controlnet_first_steps = " int(n * first / steps); next }
    { print }' configs/tiny.toml configs/tiny.toml > "$2"
}
# tiny_tmr DATA RUNS: the tiny TMR in RUNS/tiny-tmr, trained (or resumed) unless it has finished.
tiny_tmr() {
  [[ -f "$2/tiny-tmr/retrieval_test.json" ]] ||
    "$S2A" train-tmr --config configs/tiny.toml --data "$1" --run "$2/tiny-tmr" --resume
}
# config_value CONFIG SECTION KEY DEFAULT: KEY's value in CONFIG's [SECTION] (SECTION empty:
# the top level, before any section), or DEFAULT.
config_value() {
  awk -v section="[$2]" -v key="$3" -v fallback="$4" '
    BEGIN { inside = (section == "[]") }
    /^\[/ { inside = ($0 == section) }
    inside && $1 == key { value = $3 }
    END { print (value == "" ? fallback : value) }' "$1"
}
# invocation VAR...: the command line that ran this script, as it would be typed again: the
# named environment settings that are set, the script, and its arguments (SCRIPT_ARGS, or none).
invocation() {
  local words=() var
  for var in "$@"; do
    [[ -n "${!var:-}" ]] && words+=("$var=${!var}")
  done
  words+=("scripts/$(basename "$0")" ${SCRIPT_ARGS[@]+"${SCRIPT_ARGS[@]}"})
  echo "${words[*]}"
}
# provenance COMMAND CONFIG REPLICATIONS: the header block every results page in docs/results/
# starts with: the command that wrote it (and the scripts/tables.sh invocation it is a stage of,
# from PROVENANCE_PARENT), the commit (+dirty when the tree has uncommitted changes outside
# docs/results/, which the table scripts themselves rewrite), the config,
# the replications and the machine (cores and CPU model).
provenance() {
  local commit cpu parent=""
  commit=$(git rev-parse --short HEAD 2>/dev/null || echo "unknown")
  [[ -n "$(git status --porcelain -- . ':!docs/results' 2>/dev/null)" ]] && commit+="+dirty"
  cpu=$(awk -F': *' '/^model name/ { print $2; exit }' /proc/cpuinfo 2>/dev/null || true)
  [[ -n "$cpu" ]] || cpu=$(lscpu 2>/dev/null | awk -F': *' '/^Model name/ { print $2; exit }' || true)
  [[ -n "${PROVENANCE_PARENT:-}" ]] && parent=" (a stage of \`$PROVENANCE_PARENT\`)"
  echo "> Produced by \`$1\`$parent at commit $commit with $2, $3, on $(nproc) cores of ${cpu:-an unknown CPU} ($(uname -m))."
}
# reference_venv MODULES PACKAGES...: VENV is a Python venv (TORCH_VENV, default
# target/torch-venv) whose python imports every module of the comma-separated MODULES, made
# and filled with PACKAGES from PyPI when it does not. The reference generators run in it; no
# test needs it.
reference_venv() {
  local modules="$1"
  shift
  VENV="${TORCH_VENV:-target/torch-venv}"
  if [[ ! -x "$VENV/bin/python" ]] || ! "$VENV/bin/python" -c "import $modules" 2>/dev/null; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check "$@"
  fi
}
