#!/usr/bin/env bash
# One device command, the two methods of the paper's comparison on one card one after the other:
# 1. the paper's method continued from $FROM (default the committed policies/paper-footmap-attention)
#    for $OURS_S seconds (bench/gpu_curriculum.sh; exported to $OUT/paper.tgz), with the extra
#    `--set` overrides of $OURS_SETS (e.g. network.conv_impl=banded);
# 2. the MLP baseline (same preset, encoder mlp, every robot starting at level 0) continued from
#    $MLP_FROM (default the committed policies/paper-mlp; MLP_FROM= starts it from scratch) up to
#    as many iterations as the paper's method has now run (the same env-step budget), or for
#    $MLP_S seconds, whichever ends first (exported to $OUT/paper-mlp.tgz).
[ -z "$JAXLOCO_SETUP" ] && source bench/gpu_setup.sh
FROM=${FROM:-policies/paper-footmap-attention} RUN=paper PAPER_S=${OURS_S:-380} \
  SETS="env.terrain.max_init_level=0 $OURS_SETS" bash bench/gpu_curriculum.sh
it=$(iterations_done runs/paper)
echo "the paper's method has run $it iterations; the MLP baseline gets as many" | tee -a "$OUT/log"
FROM=${MLP_FROM-policies/paper-mlp} RUN=paper-mlp ENCODER=mlp ITERATIONS=$it PAPER_S=${MLP_S:-150} \
  SETS="env.terrain.max_init_level=0" bash bench/gpu_curriculum.sh
