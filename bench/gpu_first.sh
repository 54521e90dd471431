#!/usr/bin/env bash
# The first device command of a session when later ones may not come (about 20 + UPDATES_S +
# OURS_S + MLP_S + EVAL_S + 30 s): the whole-update profile (bench/gpu_profile.sh without its
# components: the default float32 encoder with its kernel trace, then TF32 and bfloat16, XLA's
# convolution and im2col, as many as start within $UPDATES_S - 25 s; UPDATES_S=0 skips it), then
# bench/gpu_one_shot.sh (ours resumed from $FROM for $OURS_S s, the MLP baseline on as many
# iterations within $MLP_S s, the reduced protocol of both within $EVAL_S s).
# Back under $OUT: gpu.txt, log, updates.json, paper.tgz, paper-mlp.tgz, eval.tgz.
source bench/gpu_setup.sh
[ "${UPDATES_S:-75}" -gt 0 ] && UPDATES_S=${UPDATES_S:-75} COMPONENTS_S=0 \
  VARIANTS="folded_f32 folded_tf32 im2col_tf32 folded_bf16 im2col_bf16" bash bench/gpu_profile.sh
bash bench/gpu_one_shot.sh
