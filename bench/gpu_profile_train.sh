#!/usr/bin/env bash
# One short device command: the update profile (bench/profile_update.py: the components with the
# precision / layout / fusion / im2col rows, whole updates of the default, TF32 and bfloat16
# encoders, one kernel trace) within $PROFILE_S s, then the paper's method continued from the
# committed policy for $OURS_S s (bench/gpu_curriculum.sh). Back under $OUT: gpu.txt, log,
# profile.json, paper.tgz.
source bench/gpu_setup.sh
timeout "${PROFILE_S:-90}" python3 bench/profile_update.py --repeats 3 \
  --variants folded_f32 folded_bf16 folded_tf32 --trace folded_f32 \
  --time-budget $(( ${PROFILE_S:-90} - 30 )) --out "$OUT/profile.json" 2>&1 | tee -a "$OUT/log"
FROM=${FROM:-policies/paper-footmap-attention} RUN=paper PAPER_S=${OURS_S:-230} \
  SETS="env.terrain.max_init_level=0" bash bench/gpu_curriculum.sh
