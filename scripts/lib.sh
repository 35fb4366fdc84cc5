# Shared by scripts/main.sh and the table scripts (sourced, not run).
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
