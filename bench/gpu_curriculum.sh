#!/usr/bin/env bash
# One device command: the paper preset (footmap-attention encoder, six-terrain curriculum) for one
# wall-clock-limited run, then an export of its policy. Extra `--set` overrides come from $SETS.
# Run from the repo root on the GPU machine with the wheels in .whl/. Logs and the policy go to $OUT.
source bench/gpu_setup.sh
PAPER_S=${PAPER_S:-540}
args=()
for s in $SETS; do args+=(--set "$s"); done
python3 examples/train.py --preset paper --run-dir runs/paper --iterations 100000 \
  --set checkpoint_every=50 --set log_every=5 "${args[@]}" --no-progress --time-limit "$PAPER_S" \
  2>&1 | tee "$OUT/train_paper.log"
python3 examples/export_policy.py runs/paper policies/paper 2>&1 | tee "$OUT/export.log"
tar czf "$OUT/paper.tgz" policies/paper
