#!/usr/bin/env bash
# The first device command of a session when later ones may not come (timing at the end of
# this comment): the whole-update profile (bench/gpu_profile.sh without its
# components: the default float32 encoder with its kernel trace, then the banded convolution at
# TF32 and float32, TF32 convolutions and the bfloat16 forms, as many as start within
# $UPDATES_S - 25 s; UPDATES_S=0 skips it), then bench/gpu_one_shot.sh (ours resumed from $FROM
# for $OURS_S s with the fastest float32/TF32 variant measured, bench/pick_variant.py; the MLP
# baseline resumed up to as many iterations within $MLP_S s, the reduced protocol of both
# within $EVAL_S s), then, with SPLIT_S > 0, the compile split (bench/compile_split.py: rollout,
# update, both in parallel at 4096 robots) within $SPLIT_S s (about 20 + UPDATES_S + OURS_S +
# MLP_S + EVAL_S + SPLIT_S + 40 s). Back under $OUT: gpu.txt, log, updates.json, paper.tgz,
# paper-mlp.tgz, eval.tgz, compile_split.json.
source bench/gpu_setup.sh
[ "${UPDATES_S:-75}" -gt 0 ] && UPDATES_S=${UPDATES_S:-75} COMPONENTS_S=0 \
  VARIANTS="folded_f32 banded_tf32 banded_f32 folded_tf32 banded_bf16 folded_bf16" \
  bash bench/gpu_profile.sh
OURS_SETS=$(ours_sets "$OUT/updates.json")
OURS_SETS=$OURS_SETS bash bench/gpu_one_shot.sh
[ "${SPLIT_S:-0}" -gt 0 ] && timeout "$SPLIT_S" python3 bench/compile_split.py --num-envs 4096 \
  --parts rollout update parallel --out "$OUT/compile_split.json" 2>&1 | tee -a "$OUT/log"
exit 0
