#!/usr/bin/env bash
# One device command that trains and measures: the paper's method continued from $FROM (default
# the committed policies/paper-footmap-attention) for $OURS_S seconds (bench/gpu_curriculum.sh,
# exported to $OUT/paper.tgz; its log line gives our env steps/s excluding compilation), then the
# peer's brax PPO on Go1JoystickRoughTerrain at 8192 robots for at most $PEER_S seconds
# (bench/peer_ppo.py, its PEER_TRAIN_SPS line), on the same card: the ratio issue 12 asks for.
# Carry .whl-peer (bench/make_peer_carry.sh), not .whl. About 20 + OURS_S + 50 + PEER_S seconds
# (OURS_S=180 PEER_S=330 fits one 600 s command). $OURS_SETS: extra `--set` overrides of ours,
# e.g. the variant bench/pick_variant.py chose in an earlier command ("network.conv_impl=banded
# network.matmul_precision=tensorfloat32").
source bench/gpu_setup.sh
FROM=${FROM:-policies/paper-footmap-attention} RUN=paper PAPER_S=${OURS_S:-180} \
  SETS="env.terrain.max_init_level=0 $OURS_SETS" bash bench/gpu_curriculum.sh
timeout "${PEER_S:-330}" python3 bench/peer_ppo.py Go1JoystickRoughTerrain 8192 655360 \
  2>&1 | tee -a "$OUT/log"
