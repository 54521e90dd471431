#!/usr/bin/env bash
# One device command when only one may come: the paired training (bench/gpu_train_pair.sh, ours
# resumed for $OURS_S s, the MLP baseline on as many iterations within $MLP_S s), then a reduced
# paper protocol of both fresh policies (every terrain x levels 0-9 x $EVAL_N robots, the stones
# sweep) within $EVAL_S s. Back under $OUT (at most 8 files come back): gpu.txt, log (every
# part's output), paper.tgz, paper-mlp.tgz, eval.tgz.
[ -z "$JAXLOCO_SETUP" ] && source bench/gpu_setup.sh
bash bench/gpu_train_pair.sh
[ "${EVAL_S:-150}" -gt 0 ] && JAX_COMPILATION_CACHE_DIR=$JAX_CACHE \
  timeout "${EVAL_S:-150}" python3 examples/evaluate.py \
  --run policies/paper --name ours --run policies/paper-mlp --name mlp \
  --num-robots "${EVAL_N:-50}" --batch-size 8192 --out eval/one_shot 2>&1 | tee -a "$OUT/log"
tar czf "$OUT/eval.tgz" eval/one_shot
