#!/usr/bin/env bash
# The shortest useful device command for the update profile: whole updates first (the default
# encoder with its kernel trace, then TF32 / full-float32 / bfloat16 while $UPDATES_S allows),
# then the components (precision, layout, fused actor+critic, im2col rows) for $COMPONENTS_S s.
# Back under $OUT: gpu.txt, log, updates.json, components.json.
[ -z "$JAXLOCO_SETUP" ] && source bench/gpu_setup.sh
timeout "${UPDATES_S:-60}" python3 bench/profile_update.py --skip-components --repeats 3 \
  --variants folded_f32 folded_tf32 folded_bf16 folded_highest --trace folded_f32 \
  --time-budget $(( ${UPDATES_S:-60} - 25 )) --out "$OUT/updates.json" 2>&1 | tee -a "$OUT/log"
timeout "${COMPONENTS_S:-60}" python3 bench/profile_update.py --repeats 3 --variants folded_f32 \
  --time-budget 0 --out "$OUT/components.json" 2>&1 | tee -a "$OUT/log"
