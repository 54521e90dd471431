#!/usr/bin/env bash
# One device command: the paper preset (footmap-attention encoder, six-terrain curriculum) for one
# wall-clock-limited run, then an export of its policy. Extra `--set` overrides come from $SETS.
# $FROM (a committed policy directory, e.g. policies/paper-footmap-attention) continues that run
# (`--resume`: parameters, optimiser, normaliser, iteration count; fresh robots on the saved
# curriculum's tiles where the export recorded them) instead of
# starting a new one; $ENCODER (e.g. mlp) trains another encoder on the same preset, $ITERATIONS
# caps the run's iterations, resumed or new, counted from its start (default: a new run's time
# limit alone stops it; a resumed one's config.json says).
# Run from the repo root on the GPU machine with the wheels in .whl/. Logs and the policy go to $OUT.
[ -z "$JAXLOCO_SETUP" ] && source bench/gpu_setup.sh
PAPER_S=${PAPER_S:-540}
RUN=${RUN:-paper}
args=()
for s in $SETS; do args+=(--set "$s"); done
[ -n "$ENCODER" ] && args+=(--set "network.encoder=$ENCODER")
mkdir -p runs
if [ -n "$FROM" ]; then
  rm -rf "runs/$RUN" && cp -r "$FROM" "runs/$RUN"
  start=(--resume)
  [ -n "$ITERATIONS" ] && start+=(--iterations "$ITERATIONS")
else
  start=(--preset paper --iterations "${ITERATIONS:-100000}")
fi
JAX_COMPILATION_CACHE_DIR=$JAX_CACHE \
  timeout $(( PAPER_S + 40 )) python3 examples/train.py "${start[@]}" --run-dir runs/"$RUN" \
  --set checkpoint_every=50 --set log_every=5 "${args[@]}" --no-progress --time-limit "$PAPER_S" \
  2>&1 | tee -a "$OUT/log"
python3 examples/export_policy.py "runs/$RUN" "policies/$RUN" 2>&1 | tee -a "$OUT/log"
tar czf "$OUT/$RUN.tgz" "policies/$RUN"
