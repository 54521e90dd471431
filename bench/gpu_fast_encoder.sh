#!/usr/bin/env bash
# One device command, everything on one card one after the other, each part bounded by `timeout`:
# 1. bench/profile_update.py: the update's components, whole updates per variant (the encoders
#    as they were, attention_impl=flax, and as they are now), two profiler traces;
# 2. the paper's method (paper preset, seed 0, every robot starting at level 0) for a wall-clock
#    limit, exported to $OUT/paper.tgz (parameters, optimiser, normaliser: --resume continues it);
# 3. the paper's protocol on the six training terrains, levels 0-9, $EVAL_N robots each;
# 4. the peer's brax PPO (bench/peer_ppo.py) for the throughput ratio.
source bench/gpu_setup.sh
T="--preset paper --set log_every=5 --no-progress --set env.terrain.max_init_level=0"
timeout "${PROFILE_S:-95}" python3 bench/profile_update.py --repeats 2 --variants flax_f32 \
  folded_f32 attention_flax_f32 attention_folded_f32 folded_bf16 --out "$OUT/profile.json" \
  2>&1 | tee "$OUT/profile.log"
timeout "${TRAIN_S:-245}" python3 examples/train.py $T --iterations 100000 --run-dir runs/paper \
  --set checkpoint_every=100 --time-limit $(( ${TRAIN_S:-245} - 12 )) 2>&1 | tee "$OUT/train_paper.log"
python3 examples/export_policy.py runs/paper policies/paper 2>&1 | tee "$OUT/export.log"
tar czf "$OUT/paper.tgz" policies/paper
[ "${EVAL_S:-55}" -gt 0 ] && timeout "${EVAL_S:-55}" python3 examples/evaluate.py --run policies/paper --name ours \
  --terrains training --num-robots "${EVAL_N:-100}" --no-sweep --out "$OUT/eval" \
  2>&1 | tee "$OUT/eval.log"
[ "${PEER_S:-135}" -gt 0 ] && timeout "${PEER_S:-135}" python3 bench/peer_ppo.py Go1JoystickRoughTerrain 8192 655360 \
  2>&1 | tee "$OUT/peer.log"
