#!/usr/bin/env bash
# The short device command, for a session with little device time left (about 20 + UPDATES_S +
# OURS_S + 50 s): the whole-update profile ($VARIANTS, default the default encoder with its
# kernel trace, then the banded convolution at TF32, float32 and bfloat16, then TF32
# convolutions; as many as start within $UPDATES_S - 25 s), then ours resumed from $FROM for
# $OURS_S s with the fastest float32/TF32 variant measured (bench/pick_variant.py).
# Back under $OUT: gpu.txt, log, updates.json, paper.tgz.
source bench/gpu_setup.sh
UPDATES_S=${UPDATES_S:-90} COMPONENTS_S=0 \
  VARIANTS=${VARIANTS:-folded_f32 banded_tf32 banded_f32 banded_bf16 folded_tf32} \
  bash bench/gpu_profile.sh
OURS_SETS=$(ours_sets "$OUT/updates.json")
FROM=${FROM:-policies/paper-footmap-attention} RUN=paper PAPER_S=${OURS_S:-150} \
  SETS="env.terrain.max_init_level=0 $OURS_SETS" bash bench/gpu_curriculum.sh
exit 0
