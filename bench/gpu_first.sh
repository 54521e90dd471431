#!/usr/bin/env bash
# The first device command of a session when later ones may not come: the whole-update profile
# (default float32 with its kernel trace, then TF32 and bfloat16, XLA's convolution and im2col,
# as many as start within $UPDATES_S - 28 s), the paired
# training (bench/gpu_train_pair.sh: ours resumed for $OURS_S s, the MLP baseline on as many
# iterations within $MLP_S s), then a reduced paper protocol of both fresh policies ($EVAL_N robots
# per terrain and level, the stones sweep) within $EVAL_S s. About 20 + UPDATES_S + OURS_S + MLP_S
# + EVAL_S + 30 s; UPDATES_S=0 skips the profile, FROM=policies/paper continues the last run.
# Back under $OUT: gpu.txt, log, updates.json, paper.tgz, paper-mlp.tgz, eval.tgz.
source bench/gpu_setup.sh
U=${UPDATES_S:-75}
[ "$U" -gt 0 ] && timeout "$U" python3 bench/profile_update.py --skip-components --repeats 3 \
  --variants folded_f32 folded_tf32 im2col_tf32 folded_bf16 im2col_bf16 --trace folded_f32 \
  --time-budget $(( U - 28 )) \
  --out "$OUT/updates.json" 2>&1 | tee -a "$OUT/log"
bash bench/gpu_train_pair.sh
[ "${EVAL_S:-120}" -gt 0 ] && timeout "${EVAL_S:-120}" python3 examples/evaluate.py \
  --run policies/paper --name ours --run policies/paper-mlp --name mlp \
  --num-robots "${EVAL_N:-50}" --batch-size 8192 --out eval/first 2>&1 | tee -a "$OUT/log"
tar czf "$OUT/eval.tgz" eval/first
