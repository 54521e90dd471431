#!/usr/bin/env bash
# One short device command (about 430 s) when a session has one call left: the whole-update
# profile (default float32 with its kernel trace, TF32, im2col at TF32, bfloat16: as many as start
# within $UPDATES_S - 28 s), the MLP baseline trained from scratch for as many iterations as the
# committed paper policy ($OURS, default policies/paper-footmap-attention: the same env-step
# budget), then the paper's protocol (15 terrains x levels 0-9 x $EVAL_N robots, the stones sweep)
# for each of the two, one evaluate.py call each so that one stopped by its limit keeps the other.
# Back under $OUT: gpu.txt, log, updates.json, paper-mlp.tgz, eval.tgz.
source bench/gpu_setup.sh
U=${UPDATES_S:-85}
OURS=${OURS:-policies/paper-footmap-attention}
N=${EVAL_N:-100}
[ "$U" -gt 0 ] && timeout "$U" python3 bench/profile_update.py --skip-components --repeats 3 \
  --variants folded_f32 folded_tf32 im2col_tf32 folded_bf16 --trace folded_f32 \
  --time-budget $(( U - 28 )) --out "$OUT/updates.json" 2>&1 | tee -a "$OUT/log"
it=$(python3 -c "import json; print(json.loads(open('$OURS/metrics.jsonl').read().splitlines()[-1])['iteration'] + 1)")
echo "the committed policy has run $it iterations; the MLP baseline gets as many" | tee -a "$OUT/log"
FROM= RUN=paper-mlp ENCODER=mlp ITERATIONS=$it PAPER_S=${MLP_S:-80} \
  SETS="env.terrain.max_init_level=0" bash bench/gpu_curriculum.sh
timeout "${OURS_EVAL_S:-130}" python3 examples/evaluate.py --run "$OURS" --name ours \
  --num-robots "$N" --batch-size 8192 --out eval/ours 2>&1 | tee -a "$OUT/log"
timeout "${MLP_EVAL_S:-100}" python3 examples/evaluate.py --run policies/paper-mlp --name mlp \
  --num-robots "$N" --batch-size 8192 --out eval/mlp 2>&1 | tee -a "$OUT/log"
tar czf "$OUT/eval.tgz" eval
