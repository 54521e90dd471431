#!/usr/bin/env bash
# One device command: flat-ground training from scratch (MLP encoder) under a wall-clock limit
# (compilation included), then exports of the final checkpoint and of two earlier ones (half and
# three quarters of the run) for evaluation. Run from the repo root on the GPU machine with the
# wheels in .whl/ (BENCHMARKS.md). Logs and one tarball per exported policy go to $OUT.
source bench/gpu_setup.sh
FLAT_S=${FLAT_S:-520}
python3 examples/train.py --preset flat --encoder mlp --run-dir runs/flat --iterations 100000 \
  --set checkpoint_every=250 --set keep_checkpoints=40 --set log_every=50 --no-progress --time-limit "$FLAT_S" \
  2>&1 | tee "$OUT/train_flat.log"
python3 - <<'PY' 2>&1 | tee "$OUT/export.log"
import sys, tarfile, os
from pathlib import Path
sys.path.insert(0, "examples")
from export_policy import export
steps = sorted(int(p.name) for p in Path("runs/flat/checkpoints").iterdir() if p.name.isdigit())
last = steps[-1]
picks = {"final": last}
for name, frac in (("half", 0.5), ("three_quarters", 0.75)):
    picks[name] = min(steps, key=lambda s: abs(s - frac * last))
for name, step in picks.items():
    out = Path(f"policies/flat-mlp-{step}")
    export(Path("runs/flat"), out, step)
    with tarfile.open(f"{os.environ['OUT']}/flat_{name}.tgz", "w:gz") as tar:
        tar.add(out)
    print("exported", name, step)
PY
