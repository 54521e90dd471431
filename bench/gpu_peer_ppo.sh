#!/usr/bin/env bash
# One device command: training throughput of jaxloco beside the peer's, same card, one after the
# other. Ours: examples/train.py on the paper preset (footmap-attention encoder, then the MLP
# baseline encoder), each under a wall-clock limit; steps/s exclude compilation. The peer: MuJoCo
# Playground's brax PPO on Go1JoystickRoughTerrain with its own tuned settings at 8192 robots
# (bench/peer_ppo.py: env steps between its last two evaluations over brax's own training
# walltime, which excludes compilation and evaluation).
source bench/gpu_setup.sh
python3 examples/train.py --preset paper --run-dir runs/tp_fa --iterations 100000 \
  --set log_every=10 --no-progress --time-limit "${OURS_S:-110}" 2>&1 | tee "$OUT/ours.log"
python3 examples/train.py --preset paper --encoder mlp --run-dir runs/tp_mlp --iterations 100000 \
  --set log_every=10 --no-progress --time-limit "${OURS_MLP_S:-75}" 2>&1 | tee -a "$OUT/ours.log"
timeout "${PEER_S:-330}" python3 bench/peer_ppo.py Go1JoystickRoughTerrain 8192 655360 \
  2>&1 | tee "$OUT/peer.log"
