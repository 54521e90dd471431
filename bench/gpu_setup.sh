# Sourced by every bench/gpu_*.sh device script: installs the carried wheels (.whl/) into
# /tmp/site, puts them and the repo on PYTHONPATH, and records the card in $OUT/gpu.txt.
# bench/make_wheels.sh downloads them, pinned: ours (.whl/) and the peer's extra ones for
# gpu_peer_ppo.sh, gpu_env.sh and gpu_train_peer.sh (runs/peer-whl/). The working tree plus the
# carried wheels must stay under the device's 64 MiB. bench/make_peer_carry.sh builds
# .whl-peer/: ours without mujoco-studio(-wasm), pyopengl, glfw and websockets, which no
# training, evaluation or peer run imports, plus the peer's. Since policies/heading-mlp
# (2026-12-21) the tracked tree is 39.3 MB, so .whl (32 MB) no longer fits beside it: carry
# .whl-peer for every device run (66.1 MB together, under the limit of 67.1 MB). Every carried
# .whl*/ folder is installed, each wheel once.
set -o pipefail
wheels=$(ls .whl*/*.whl 2>/dev/null | awk -F/ '!seen[$NF]++')
[ -n "$wheels" ] || { echo "gpu_setup.sh: no wheels under .whl*/ (carry .whl or .whl-peer; bash bench/make_wheels.sh builds both)"; exit 1; }
# shellcheck disable=SC2086
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
  --target /tmp/site $wheels || exit 1
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1 OUT=${OUT:-/tmp/out} JAXLOCO_SETUP=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
# JAX's persistent compilation cache for training and evaluation (gpu_curriculum.sh, the
# evaluate.py calls; not the profiles, which time compiles): a later command on the same warm
# machine skips their ~45 s compiles (the folder is git-ignored, so it stays there between calls
# and a fresh machine starts without it). A compile_s in the logs is a cold one only where
# this line counted 0 entries.
export JAX_CACHE=$PWD/.jax-cache
mkdir -p "$JAX_CACHE"
echo "persistent compilation cache $JAX_CACHE: $(ls "$JAX_CACHE" | wc -l) files" | tee -a "$OUT/log"
# iterations_done RUN_DIR: how many iterations RUN_DIR's metrics.jsonl records (its last + 1)
iterations_done() {
  python3 -c "import json, sys; print(json.loads(open(sys.argv[1] + '/metrics.jsonl')
    .read().splitlines()[-1])['iteration'] + 1)" "$1"
}
export -f iterations_done
# ours_sets UPDATES_JSON: the `--set` overrides of the fastest float32/TF32 update variant that
# file measured (bench/pick_variant.py; empty: the defaults), its choice logged to $OUT/log
ours_sets() {
  local sets
  sets=$(python3 bench/pick_variant.py "$1" 2> >(tee -a "$OUT/log" >&2))
  echo "ours trains with: ${sets:-the defaults}" | tee -a "$OUT/log" >&2
  echo "$sets"
}
export -f ours_sets
