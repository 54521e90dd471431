#!/usr/bin/env bash
# One short device command: the update profile (bench/gpu_profile.sh: whole updates and one
# kernel trace, then the components) within about $PROFILE_S s, then the paper's method
# continued from the committed policy for $OURS_S s (bench/gpu_curriculum.sh). Back under $OUT:
# gpu.txt, log, updates.json, components.json, paper.tgz.
source bench/gpu_setup.sh
UPDATES_S=$(( ${PROFILE_S:-90} / 2 + 15 )) COMPONENTS_S=$(( ${PROFILE_S:-90} / 2 - 15 )) \
  bash bench/gpu_profile.sh
FROM=${FROM:-policies/paper-footmap-attention} RUN=paper PAPER_S=${OURS_S:-230} \
  SETS="env.terrain.max_init_level=0" bash bench/gpu_curriculum.sh
