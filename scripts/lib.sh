# Shared by the table scripts (sourced, not run).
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
    /^\[/ { section = $0 }
    section == "[train_control]" && /^steps = / { steps = $3 }
    section == "[control]" && /^controlnet_first_steps = / { first = $3 }
    { lines[NR] = $0; sections[NR] = section }
    END {
      for (i = 1; i <= NR; i++) {
        if (sections[i] == "[train_control]" && lines[i] ~ /^steps = /) print "steps = " n
        else if (sections[i] == "[control]" && lines[i] ~ /^controlnet_first_steps = /)
          print "controlnet_first_steps = " int(n * first / steps)
        else print lines[i]
      }
    }' configs/tiny.toml > "$2"
}
# tiny_tmr DATA RUNS: the tiny TMR in RUNS/tiny-tmr, trained (or resumed) unless it has finished.
tiny_tmr() {
  [[ -f "$2/tiny-tmr/retrieval_test.json" ]] ||
    "$S2A" train-tmr --config configs/tiny.toml --data "$1" --run "$2/tiny-tmr" --resume
}
