#!/usr/bin/env bash
# The shortest useful device command for the update profile: whole updates first (the $VARIANTS
# of bench/profile_update.py, default the default encoder with its kernel trace, then TF32 /
# full-float32 / bfloat16, as many as start within $UPDATES_S - 25 s), then the components
# (precision, layout, fused actor+critic, im2col rows) for $COMPONENTS_S s (0: skipped).
# Back under $OUT: gpu.txt, log, updates.json, components.json.
[ -z "$JAXLOCO_SETUP" ] && source bench/gpu_setup.sh
U=${UPDATES_S:-60}
C=${COMPONENTS_S:-60}
timeout "$U" python3 bench/profile_update.py --skip-components --repeats 3 \
  --variants ${VARIANTS:-folded_f32 folded_tf32 folded_bf16 folded_highest} --trace folded_f32 \
  --time-budget $(( U - 25 )) --out "$OUT/updates.json" 2>&1 | tee -a "$OUT/log"
if [ "$C" -gt 0 ]; then
  timeout "$C" python3 bench/profile_update.py --repeats 3 --variants folded_f32 \
    --time-budget 0 --out "$OUT/components.json" 2>&1 | tee -a "$OUT/log"
fi
