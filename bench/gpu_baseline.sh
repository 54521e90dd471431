#!/usr/bin/env bash
# One short device command (about 430 s) when a session has one call left: the whole-update
# profile (bench/gpu_profile.sh without its components: default float32 with its kernel trace,
# TF32, im2col at TF32, bfloat16, as many as start within $UPDATES_S - 25 s), the MLP baseline
# trained from scratch for as many iterations as the committed paper policy ($OURS, default
# policies/paper-footmap-attention: the same env-step budget), then the paper's protocol (15
# terrains x levels 0-9 x $EVAL_N robots, the stones sweep) for each of the two, one evaluate.py
# call each so that one stopped by its limit keeps the other.
# policies/paper-mlp (111 iterations, trained on the CPU) is committed; this retrains it on the card,
# so that the pair's training throughput and curves come from one GPU.
# Back under $OUT: gpu.txt, log, updates.json, paper-mlp.tgz, eval.tgz.
source bench/gpu_setup.sh
OURS=${OURS:-policies/paper-footmap-attention}
N=${EVAL_N:-100}
[ "${UPDATES_S:-85}" -gt 0 ] && UPDATES_S=${UPDATES_S:-85} COMPONENTS_S=0 \
  VARIANTS="folded_f32 folded_tf32 im2col_tf32 folded_bf16" bash bench/gpu_profile.sh
it=$(iterations_done "$OURS")
echo "the committed policy has run $it iterations; the MLP baseline gets as many" | tee -a "$OUT/log"
FROM= RUN=paper-mlp ENCODER=mlp ITERATIONS=$it PAPER_S=${MLP_S:-80} \
  SETS="env.terrain.max_init_level=0" bash bench/gpu_curriculum.sh
JAX_COMPILATION_CACHE_DIR=$JAX_CACHE \
  timeout "${OURS_EVAL_S:-130}" python3 examples/evaluate.py --run "$OURS" --name ours \
  --num-robots "$N" --batch-size 8192 --out eval/ours 2>&1 | tee -a "$OUT/log"
JAX_COMPILATION_CACHE_DIR=$JAX_CACHE \
  timeout "${MLP_EVAL_S:-100}" python3 examples/evaluate.py --run policies/paper-mlp --name mlp \
  --num-robots "$N" --batch-size 8192 --out eval/mlp 2>&1 | tee -a "$OUT/log"
tar czf "$OUT/eval.tgz" eval
