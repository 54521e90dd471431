#!/usr/bin/env bash
# One device command: flat-ground training (MLP encoder), its evaluation, then the paper's
# curriculum preset (footmap-attention encoder), each under a wall-clock limit. Writes a tarball
# of the exported policies and evaluation results to $OUT.
source bench/gpu_setup.sh
FLAT_S=${FLAT_S:-200}; PAPER_S=${PAPER_S:-200}
python3 examples/train.py --preset flat --encoder mlp --run-dir runs/flat --iterations 5000 \
  --set checkpoint_every=25 --no-progress --time-limit "$FLAT_S" 2>&1 | tee "$OUT/train_flat.log"
python3 examples/export_policy.py runs/flat policies/flat
python3 examples/evaluate.py --run policies/flat --name flat-mlp --terrains smooth --levels 0 \
  --num-robots 1000 --duration 20 --no-sweep --out eval/flat 2>&1 | tee "$OUT/eval_flat.log"
python3 examples/train.py --preset paper --run-dir runs/paper --iterations 5000 \
  --set checkpoint_every=10 --no-progress --time-limit "$PAPER_S" 2>&1 | tee "$OUT/train_paper.log"
python3 examples/export_policy.py runs/paper policies/paper
tar czf "$OUT/results.tgz" policies eval
