#!/usr/bin/env bash
# One device command, everything on one card one after the other, each part bounded by `timeout`:
# 1. bench/profile_update.py: the update's components, whole updates per variant, two traces;
# 2. a short curriculum run (paper preset, seed 0) with the encoder as it was
#    (network.attention_impl=flax): learning curve and training throughput;
# 3. the paper's method with the encoder as it is now (same preset and seed): the first
#    iterations are the side-by-side learning curve, the run goes on as the training run
#    (exported to $OUT/paper.tgz: parameters, optimiser and normaliser; --resume continues it);
# 4. the peer's brax PPO (bench/peer_ppo.py) for the throughput ratio.
source bench/gpu_setup.sh
T="--preset paper --set log_every=5 --no-progress --set env.terrain.max_init_level=0"
timeout "${PROFILE_S:-130}" python3 bench/profile_update.py --repeats 3 --variants flax_f32 \
  folded_f32 folded_bf16 attention_flax_f32 attention_folded_f32 --out "$OUT/profile.json" \
  2>&1 | tee "$OUT/profile.log"
timeout "${OLD_S:-90}" python3 examples/train.py $T --iterations 40 --run-dir runs/old \
  --set network.attention_impl=flax --time-limit $(( ${OLD_S:-90} - 10 )) 2>&1 | tee "$OUT/train_old.log"
cp runs/old/metrics.jsonl "$OUT/old_metrics.jsonl"
timeout "${TRAIN_S:-200}" python3 examples/train.py $T --iterations 100000 --run-dir runs/paper \
  --set checkpoint_every=100 --time-limit $(( ${TRAIN_S:-200} - 10 )) 2>&1 | tee "$OUT/train_paper.log"
python3 examples/export_policy.py runs/paper policies/paper 2>&1 | tee "$OUT/export.log"
tar czf "$OUT/paper.tgz" policies/paper
timeout "${PEER_S:-140}" python3 bench/peer_ppo.py Go1JoystickRoughTerrain 8192 655360 \
  2>&1 | tee "$OUT/peer.log"
