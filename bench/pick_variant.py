"""Print the ``--set`` overrides of the fastest measured update variant that computes in float32.

Reads ``bench/profile_update.py``'s JSON (``--out``) and picks, among the whole-update variants
it timed without an error, the one with the shortest update whose overrides keep float32
arithmetic (``compute_dtype`` float32: XLA's default, TF32 or full float32 products; bfloat16 is
left out until a training run shows it learns the same). Prints ``network.KEY=VALUE`` words for
``bench/gpu_curriculum.sh``'s ``$SETS``, the chosen variant and its time on stderr; nothing when
no such variant was measured (the defaults then train).

Usage: ``SETS="$SETS $(python3 bench/pick_variant.py $OUT/updates.json)"``;
``--allow-bf16`` picks among every variant (``bench/gpu.sh curve`` compares its learning curve
with float32's).
"""

from __future__ import annotations

import json
import sys


def pick(result: dict, allow_bf16: bool = False) -> tuple[str, dict, float] | None:
    """``(variant, overrides, update s)`` of the fastest float32 variant in ``result`` (any
    dtype with ``allow_bf16``: for a learning-curve comparison against float32)."""
    def float32(row: dict) -> bool:
        return allow_bf16 or row["overrides"].get("compute_dtype", "float32") == "float32"

    rows = [r for r in result.get("updates", []) if "error" not in r and float32(r)]
    best = min(rows, key=lambda r: r["update_s"], default=None)
    return None if best is None else (best["variant"], best["overrides"], best["update_s"])


def main(argv: list[str]) -> int:
    allow_bf16 = "--allow-bf16" in argv
    argv = [a for a in argv if a != "--allow-bf16"]
    if len(argv) != 1:
        print("usage: pick_variant.py [--allow-bf16] UPDATES_JSON", file=sys.stderr)
        return 2
    try:
        with open(argv[0]) as f:
            chosen = pick(json.load(f), allow_bf16)
    except (OSError, json.JSONDecodeError) as e:
        print(f"pick_variant.py: no variant chosen ({e})", file=sys.stderr)
        return 0
    if chosen is None:
        print("pick_variant.py: no float32 variant measured; the defaults train", file=sys.stderr)
        return 0
    name, overrides, update_s = chosen
    print(f"pick_variant.py: {name} ({update_s:.3f} s per update)", file=sys.stderr)
    # the dtype always spelled out: the preset's own (bfloat16 for --preset paper) must not
    # leak into a variant measured in float32
    overrides = {"compute_dtype": "float32", **overrides}
    print(" ".join(f"network.{k}={v}" for k, v in sorted(overrides.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
