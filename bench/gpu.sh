#!/usr/bin/env bash
# The one runner for GPU work: bash bench/gpu.sh TASK [TASK ...] (bench/README.md).
#
#   check       (on this machine, before a device command) the size of what travels: the
#               tracked tree, untracked files git does not ignore and the carried folders named
#               as arguments (default .whl), against the device's 64 MiB; fails when over
#   profile     whole PPO updates of the paper's encoder per variant (bench/profile_update.py),
#               $OUT/updates.json ($VARIANTS; $TRACE: the variants to trace); a later `train`
#               in the same command trains with the fastest variant that keeps float32
#               arithmetic (bench/pick_variant.py)
#   curve       new runs of --preset paper, the float32 reference and the profile's fastest
#               variant (bfloat16 allowed), side by side on the card from one seed, for
#               $CURVE_ITERATIONS (200); both metrics.jsonl to $OUT (bench/plot_curves.py)
#   train       the paper's run resumed from its committed state (policies/paper-footmap-attention,
#               or $FROM) until the time left less the export margin, exported to $OUT/<run>.tgz;
#               ENCODER=mlp trains the MLP baseline (policies/paper-mlp) up to the paper's
#               method's iterations (the same env steps); no state (FROM=none): a new run of
#               the preset; $ITERATIONS caps the run's iterations (counted from its start);
#               $TRAIN_SETS: more --set words for the run (a new run's, or changes on resume)
#   evaluate    the paper's full protocol in parts (bench/protocol.py) for the committed state of
#               $EVAL_RUNS (default policies/paper-footmap-attention), going on from the parts
#               committed under docs/results/protocol/ (and those an earlier command on the same
#               warm machine ran, kept under runs/protocol/); new part CSVs in $OUT/protocol.tgz
#   brax        brax's PPO beside ours on the same jaxloco environment (bench/brax_vs_jaxloco.py,
#               flat preset, MLP): env alone, training env steps/s, reward; $OUT/brax_vs_jaxloco.json
#               (carry .whl-peer as well as .whl)
#   go1         MuJoCo Playground's Go1 trained by brax PPO with and without the CoP stability
#               term (examples/playground_cop.py, $GO1_STEPS per arm, default 50 M; $GO1_ARMS);
#               $OUT/go1.tgz (curves.csv, curves.png, summary.json; carry .whl-peer)
#   throughput  ours (footmap_attention, attention, mlp on the paper preset; $THROUGHPUT_SETS:
#               more --set words for all three) and the peer
#               (bench/peer_ppo.py, MuJoCo Playground's brax PPO) one after the other, records
#               with the ratio appended to bench/results/train_throughput.json, copied to $OUT
#               (carry .whl-peer as well as .whl)
#
# Time: the command's limit is $LIMIT_S (default 590 s, for a 600 s timeout); each task but the
# last gets its own budget ($PROFILE_S 90, $TRAIN_S 300, $EVALUATE_S 300, $THROUGHPUT_S 330,
# $BRAX_S 240, $GO1_S 330), the last one all that is left. Everything a task prints goes to
# $OUT/log too.
set -o pipefail
cd "$(dirname "$0")/.." || exit 1
LIMIT_S=${LIMIT_S:-590}
LIMIT_BYTES=67108864  # the device's 64 MiB for the tree plus carried folders
EXPORT_MARGIN_S=${EXPORT_MARGIN_S:-45}

check() {  # check [CARRY...]
  local carry=("$@") tracked untracked carried=0 total d
  [ ${#carry[@]} -gt 0 ] || carry=(.whl)
  tracked=$(git ls-files -z | xargs -0 du -cb 2>/dev/null | tail -1 | cut -f1)
  untracked=$(git ls-files -z --others --exclude-standard | xargs -0 -r du -cb | tail -1 | cut -f1)
  for d in "${carry[@]}"; do
    [ -e "$d" ] || { echo "check: carried path $d does not exist"; return 1; }
    carried=$(( carried + $(du -sb "$d" | cut -f1) ))
  done
  total=$(( tracked + ${untracked:-0} + carried ))
  printf 'travels: tracked %s + untracked %s + carried (%s) %s = %s bytes of %s\n' \
    "$tracked" "${untracked:-0}" "${carry[*]}" "$carried" "$total" "$LIMIT_BYTES"
  [ "$total" -le "$LIMIT_BYTES" ] || { echo "check: over the limit by $(( total - LIMIT_BYTES )) bytes"; return 1; }
}

setup() {  # install the carried wheels (where MuJoCo is missing), record the card
  local wheels
  export PYTHONUNBUFFERED=1 OUT=${OUT:-/tmp/out}
  mkdir -p "$OUT"
  if ! python3 -c "import mujoco, mujoco.mjx, tyro, tensorboardX" 2>/dev/null; then
    wheels=$(ls .whl*/*.whl 2>/dev/null | awk -F/ '!seen[$NF]++')
    [ -n "$wheels" ] || { echo "gpu.sh: no wheels under .whl*/ (bash bench/make_wheels.sh; carry .whl)"; exit 1; }
    # shellcheck disable=SC2086
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
      --target /tmp/site $wheels || exit 1
    export PYTHONPATH=/tmp/site:$PWD
  else
    export PYTHONPATH=$PWD${PYTHONPATH:+:$PYTHONPATH}
  fi
  if command -v nvidia-smi >/dev/null; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
  else
    python3 -c "import jax; print(jax.devices()[0].device_kind)" 2>/dev/null | tee "$OUT/gpu.txt"
  fi
  # JAX's persistent compilation cache (git-ignored: it stays on a warm machine between commands,
  # so a second command there skips most of the compile; a fresh machine starts without it)
  export JAX_COMPILATION_CACHE_DIR=$PWD/.jax-cache
  mkdir -p "$JAX_COMPILATION_CACHE_DIR"
  echo "compilation cache: $(ls "$JAX_COMPILATION_CACHE_DIR" | wc -l) entries" | tee -a "$OUT/log"
}

iterations_done() {  # iterations_done RUN_DIR: the last logged iteration + 1 (0: no metrics)
  python3 - "$1" <<'PY'
import json, sys
try:
    print(json.loads(open(sys.argv[1] + "/metrics.jsonl").read().splitlines()[-1])["iteration"] + 1)
except (OSError, IndexError, ValueError, KeyError):
    print(0)
PY
}

task_profile() {  # task_profile BUDGET_S
  timeout "$1" python3 bench/profile_update.py --skip-components --repeats 3 \
    --variants ${VARIANTS:-folded_f32 folded_tf32 banded_tf32 banded_f32} \
    --trace ${TRACE:-} --time-budget $(( $1 - 30 )) --out "$OUT/updates.json" 2>&1 |
    tee -a "$OUT/log"
}


task_train() {  # task_train BUDGET_S
  local budget=$1 name from run args=() sets=() rc start=$SECONDS cap=
  if [ "${ENCODER:-footmap_attention}" = mlp ]; then
    name=paper-mlp; from=${FROM:-policies/paper-mlp}
    cap=$(iterations_done policies/paper-footmap-attention)
    [ "$cap" -gt 0 ] && args+=(--iterations "$cap")
  else
    name=paper-footmap-attention; from=${FROM:-policies/paper-footmap-attention}
  fi
  [ -n "${ITERATIONS:-}" ] && cap=$ITERATIONS && args=(--iterations "$cap")
  run=runs/$name
  mkdir -p runs
  # a warm machine may hold a newer state of the same run from an earlier command: keep it
  if [ -d "$run" ] && [ "$(iterations_done "$run")" -gt "$(iterations_done "$from")" ]; then
    echo "train: $run (iteration $(iterations_done "$run")) is newer than $from; resuming it" | tee -a "$OUT/log"
  elif [ -d "$from/checkpoints" ]; then
    rm -rf "$run" && cp -r "$from" "$run"
  else
    rm -rf "$run"
    args+=(--preset paper); [ "${ENCODER:-}" = mlp ] && args+=(--encoder mlp)
    [ -n "$cap" ] || args+=(--iterations 100000)
  fi
  [ -d "$run/checkpoints" ] && args+=(--resume)
  if [ -s "$OUT/updates.json" ]; then
    for s in $(python3 bench/pick_variant.py "$OUT/updates.json" 2> >(tee -a "$OUT/log" >&2)); do
      sets+=(--set "$s")
    done
  fi
  train_once() {
    local limit=$(( budget - (SECONDS - start) - EXPORT_MARGIN_S ))
    [ "$limit" -gt 60 ] || { echo "train: only ${limit} s left; not started" | tee -a "$OUT/log"; return 1; }
    timeout $(( limit + 30 )) python3 examples/train.py "${args[@]}" --run-dir "$run" \
      --set checkpoint_every=50 --set log_every=10 ${TRAIN_SETS:-} "$@" --no-progress --time-limit "$limit" \
      2>&1 | tee -a "$OUT/log"
  }
  train_once "${sets[@]}"; rc=$?
  if [ "$rc" -eq 2 ] && [ ${#sets[@]} -gt 0 ]; then
    echo "train: the run refused the profile's settings (${sets[*]}); training without them" | tee -a "$OUT/log"
    train_once; rc=$?
  fi
  python3 examples/export_policy.py "$run" "runs/export/$name" 2>&1 | tee -a "$OUT/log" &&
    tar czf "$OUT/$name.tgz" -C runs/export "$name" && cp "$run/metrics.jsonl" "$OUT/$name-metrics.jsonl"
  return "$rc"
}

task_curve() {  # task_curve BUDGET_S
  # the float32 reference and the fastest update variant of $OUT/updates.json (bfloat16 allowed;
  # the preset's own form when none was measured) trained side by side on one card from one seed, new
  # runs of --preset paper, each on its share of the memory, until $CURVE_ITERATIONS or the
  # budget; metrics.jsonl of both to $OUT
  local budget=$1 fast=() s
  if [ -s "$OUT/updates.json" ]; then
    for s in $(python3 bench/pick_variant.py --allow-bf16 "$OUT/updates.json" 2> >(tee -a "$OUT/log" >&2)); do
      fast+=(--set "$s")
    done
  fi
  rm -rf runs/curve-f32 runs/curve-fast
  for arm in f32 fast; do
    local sets=(--set network.compute_dtype=float32)
    [ "$arm" = fast ] && sets=("${fast[@]}")
    XLA_PYTHON_CLIENT_MEM_FRACTION=0.45 timeout $(( budget - 5 )) python3 examples/train.py \
      --preset paper --run-dir runs/curve-$arm --iterations "${CURVE_ITERATIONS:-200}" \
      --set log_every=10 --set checkpoint_every=100 "${sets[@]}" --no-progress \
      --time-limit $(( budget - 25 )) > "$OUT/curve-$arm.log" 2>&1 &
  done
  wait
  for arm in f32 fast; do
    sed "s/^/[$arm] /" "$OUT/curve-$arm.log" >> "$OUT/log"; tail -3 "$OUT/curve-$arm.log"
    cp runs/curve-$arm/metrics.jsonl "$OUT/curve-$arm-metrics.jsonl" 2>/dev/null
  done
  rm -f "$OUT"/curve-*.log
}

task_evaluate() {  # task_evaluate BUDGET_S
  local budget=$1 start=$SECONDS spec left
  # parts an earlier command on this (warm) machine ran but this tree lacks: runs/ is git-ignored,
  # so it stays on the machine between commands, where untracked CSVs do not
  [ -d runs/protocol ] && cp -rn runs/protocol/. docs/results/protocol/
  for spec in ${EVAL_RUNS:-policies/paper-footmap-attention}; do
    left=$(( budget - (SECONDS - start) - 20 ))
    [ "$left" -gt 60 ] || break
    timeout "$left" python3 bench/protocol.py run "$spec" --time-limit $(( left - 10 )) \
      ${EVAL_N:+--num-robots $EVAL_N} 2>&1 | tee -a "$OUT/log"
  done
  mkdir -p runs/protocol && cp -r docs/results/protocol/. runs/protocol/
  find docs/results/protocol -name '*.csv' -newer "$OUT/gpu.txt" -print0 |
    tar czf "$OUT/protocol.tgz" --null -T -
}

task_throughput() {  # task_throughput BUDGET_S
  local budget=$1 start=$SECONDS each=${OURS_S:-70} enc runs=() left
  for enc in footmap_attention attention mlp; do
    timeout $(( each + 30 )) python3 examples/train.py --preset paper --encoder "$enc" \
      --run-dir runs/tp_"$enc" --iterations 100000 --set log_every=10 --no-progress ${THROUGHPUT_SETS:-} \
      --time-limit "$each" 2>&1 | tee "$OUT/tp_$enc.log" | tee -a "$OUT/log"
    runs+=(--run "paper:$enc:4096:$OUT/tp_$enc.log")
  done
  left=$(( budget - (SECONDS - start) - 10 ))
  [ "$left" -gt 60 ] && timeout "$left" python3 bench/peer_ppo.py \
    Go1JoystickRoughTerrain 8192 655360 2>&1 | tee "$OUT/peer.log" | tee -a "$OUT/log"
  python3 bench/throughput_record.py --card "$(cut -d, -f1 "$OUT/gpu.txt")" --peer "$OUT/peer.log" \
    "${runs[@]}" 2>&1 | tee -a "$OUT/log"
  cp bench/results/train_throughput.json "$OUT/"
  rm -f "$OUT"/tp_*.log "$OUT/peer.log"  # all in $OUT/log; at most 8 files come back
}

task_brax() {  # task_brax BUDGET_S
  timeout $(( $1 - 5 )) python3 bench/brax_vs_jaxloco.py --preset flat --set network.encoder=mlp \
    --iterations "${BRAX_ITERATIONS:-60}" --eval-envs 1024 --eval-steps 500 \
    --json "$OUT/brax_vs_jaxloco.json" 2>&1 | tee -a "$OUT/log"
}

task_go1() {  # task_go1 BUDGET_S
  # shellcheck disable=SC2086
  timeout $(( $1 - 15 )) python3 examples/playground_cop.py --preset playground \
    --num-timesteps "${GO1_STEPS:-50000000}" --arms ${GO1_ARMS:-baseline stability} \
    --out runs/go1 2>&1 | tee -a "$OUT/log"
  tar czf "$OUT/go1.tgz" runs/go1
}

[ $# -gt 0 ] || { sed -n '2,32p' "$0"; exit 2; }
if [ "$1" = check ]; then shift; check "$@"; exit; fi
for t in "$@"; do
  case $t in profile|curve|train|evaluate|throughput|brax|go1) ;;
    *) echo "gpu.sh: unknown task '$t'"; exit 2;; esac
done
setup
status=0
while [ $# -gt 0 ]; do
  t=$1; shift
  if [ $# -eq 0 ]; then
    budget=$(( LIMIT_S - SECONDS ))
  else
    var=${t^^}_S; defaults=(profile=90 curve=330 train=300 evaluate=300 throughput=330 brax=240 go1=330)
    budget=${!var:-$(printf '%s\n' "${defaults[@]}" | sed -n "s/^$t=//p")}
  fi
  echo "== $t: ${budget} s ($(( LIMIT_S - SECONDS )) s left)" | tee -a "$OUT/log"
  "task_$t" "$budget" || status=$?
done
exit "$status"
