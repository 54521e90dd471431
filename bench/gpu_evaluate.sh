#!/usr/bin/env bash
# One device command: the paper's protocol for the committed curriculum policies, then the update
# profile. Each part bounded by `timeout`; back under $OUT: gpu.txt, log, eval.tgz, updates.json,
# components.json.
# 1. the paper's method and the MLP baseline, every terrain (15) x levels 0-9 x $EVAL_N robots,
#    20 s at 1 m/s, and the stones velocity sweep (one results.csv, the tables, the figure);
# 2. the paper's method at random spawn headings (commanded along world +x), training terrains;
# 3. bench/gpu_profile.sh (whole updates and one trace, then the components), about $PROFILE_S s.
source bench/gpu_setup.sh
N=${EVAL_N:-200}
OURS=${OURS:-policies/paper-footmap-attention}
MLP=${MLP:-policies/paper-mlp}
JAX_COMPILATION_CACHE_DIR=$JAX_CACHE \
  timeout "${EVAL_S:-330}" python3 examples/evaluate.py --run "$OURS" --name ours --run "$MLP" \
  --name mlp --num-robots "$N" --batch-size 8192 --out eval/protocol 2>&1 | tee -a "$OUT/log"
JAX_COMPILATION_CACHE_DIR=$JAX_CACHE \
  timeout "${HEADING_S:-80}" python3 examples/evaluate.py --run "$OURS" --name ours-random-heading \
  --random-heading --terrains training --no-sweep --num-robots "$N" --batch-size 8192 \
  --out eval/heading 2>&1 | tee -a "$OUT/log"
tar czf "$OUT/eval.tgz" eval
[ "${PROFILE_S:-100}" -gt 0 ] && UPDATES_S=$(( ${PROFILE_S:-100} / 2 + 15 )) \
  COMPONENTS_S=$(( ${PROFILE_S:-100} / 2 - 15 )) bash bench/gpu_profile.sh
