#!/usr/bin/env bash
# One device command: the environment benchmark beside MuJoCo Playground's raw env, same card.
# Run from the repo root on the GPU machine with the wheels in .whl/ and the anchor script in
# .devcarry/ (see BENCHMARKS.md). Logs go to $OUT.
source bench/gpu_setup.sh
python3 bench/bench_primitives.py --batch 4096 --repeats 100 2>&1 | tee "$OUT/primitives.log"
python3 .devcarry/anchor_playground.py Go1JoystickRoughTerrain 8192 0 2>&1 | tee "$OUT/anchor.log"
python3 bench/bench_env.py --num-envs 4096 8192 --collision feet 2>&1 | tee "$OUT/env.log"
python3 bench/bench_env.py --num-envs 4096 --collision feet+knees 2>&1 | tee -a "$OUT/env.log"
python3 .devcarry/anchor_playground.py Go1JoystickRoughTerrain 8192 0 2>&1 | tee -a "$OUT/anchor.log"
