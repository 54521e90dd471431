"""Sim-to-sim: a policy's success on the same robots in MJX and in C MuJoCo
(``jaxloco.evaluation.compare_with_mjx``, the player's ``jaxloco.play.Simulation``).

    python examples/sim2sim.py policies/flat-mlp                         # flat, 32 robots, 20 s
    python examples/sim2sim.py policies/flat-mlp --onnx exported/flat-mlp --json out.json
    python examples/sim2sim.py runs/paper --terrain stones --level 3
    python examples/sim2sim.py policies/paper-footmap-attention \\
        --terrains stairs_up stairs_down discrete stones --levels 0 3 6 9 --num-robots 50 \\
        --csv sim2sim.csv                                                # a grid: one table

MJX runs the evaluation protocol (``jaxloco.evaluation``); C MuJoCo starts each robot from the
state MJX spawned it in, with the same command, on the same compiled model, with the player's
collision setting (``jaxloco.play.player_model``: MuJoCo's native CCD off; ``--native-ccd``
keeps MuJoCo's default). A fall in C MuJoCo is the environment's termination (base contact or
tilt); hip and thigh touches are counted apart. With ``--terrains`` or ``--levels`` every
(terrain, level) cell runs in one MJX evaluation (one compilation), then cell by cell in C
MuJoCo; a line is printed per cell as it finishes, then a table (MJX beside C MuJoCo:
success, falls, mean distance), and ``--csv`` writes its rows.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from jaxloco import evaluation
from jaxloco.policy import load_policy

CSV_COLUMNS = (
    "terrain", "level", "robots", "seed", "duration_s", "velocity", "native_ccd",
    "c_policy_backend", "mjx_success", "mjx_fell", "mjx_distance_m", "mujoco_success",
    "mujoco_fell", "mujoco_distance_m", "mujoco_fall_reasons", "mujoco_leg_touches",
    "mujoco_wall_s",
)
"""The columns of ``--csv`` (fractions for success and falls, m for distances)."""


def _counts(d: dict) -> str:
    return ";".join(f"{k}:{v}" for k, v in sorted(d.items()))


def csv_row(r: dict) -> dict:
    """One :data:`CSV_COLUMNS` row of a :func:`jaxloco.evaluation.compare_grid` cell."""
    x, c = r["mjx"], r["mujoco"]
    return {
        "terrain": r["terrain"], "level": r["level"], "robots": r["num_robots"],
        "seed": r["seed"], "duration_s": r["duration_s"], "velocity": r["velocity"],
        "native_ccd": r["native_ccd"], "c_policy_backend": r["c_policy_backend"],
        "mjx_success": round(x["success"], 4), "mjx_fell": round(x["fell"], 4),
        "mjx_distance_m": round(x["distance_m"], 3), "mujoco_success": round(c["success"], 4),
        "mujoco_fell": round(c["fell"], 4), "mujoco_distance_m": round(c["distance_m"], 3),
        "mujoco_fall_reasons": _counts(c["fall_reasons"]),
        "mujoco_leg_touches": _counts(c["leg_touches"]), "mujoco_wall_s": round(c["wall_s"], 1),
    }


def markdown_table(rows: list[dict]) -> str:
    """The grid as a Markdown table: MJX beside C MuJoCo per cell."""
    lines = [
        "| terrain | level | robots | MJX success % | MJX falls % | MJX distance m "
        "| C MuJoCo success % | C MuJoCo falls % | C MuJoCo distance m | C MuJoCo falls by |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        x, c = r["mjx"], r["mujoco"]
        lines.append(
            f"| {r['terrain']} | {r['level']} | {r['num_robots']} | {100 * x['success']:.1f} "
            f"| {100 * x['fell']:.1f} | {x['distance_m']:.2f} | {100 * c['success']:.1f} "
            f"| {100 * c['fell']:.1f} | {c['distance_m']:.2f} "
            f"| {_counts(c['fall_reasons']) or '-'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("run", type=Path, help="a training run directory")
    p.add_argument("--onnx", type=Path, help="run C MuJoCo with this exported policy instead")
    p.add_argument("--terrain", default="flat", help="one tile's terrain (default flat)")
    p.add_argument("--level", type=int, default=0, help="one tile's level (default 0)")
    p.add_argument("--terrains", nargs="+", help="a grid: these terrains (x --levels)")
    p.add_argument("--levels", nargs="+", type=int, help="a grid: these levels (x --terrains)")
    p.add_argument("--num-robots", type=int, default=32, help="robots per cell (default 32)")
    p.add_argument("--duration", type=float, default=20.0, help="s")
    p.add_argument("--velocity", type=float, default=1.0, help="m/s, straight ahead")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--native-ccd", action="store_true",
                   help="C MuJoCo with its native CCD (MuJoCo's default collision)")
    p.add_argument("--json", type=Path, help="write the result (a grid: the list) here")
    p.add_argument("--csv", type=Path, help="write one row per cell here (CSV_COLUMNS)")
    args = p.parse_args(argv)
    c_policy = None if args.onnx is None else load_policy(args.onnx, prefer="onnx")
    settings = dict(num_robots=args.num_robots, duration_s=args.duration,
                    velocity=args.velocity, seed=args.seed, native_ccd=args.native_ccd)
    grid = args.terrains is not None or args.levels is not None
    if grid:
        def on_cell(r):
            x, c = r["mjx"], r["mujoco"]
            print(f"{r['terrain']} {r['level']}: MJX success {100 * x['success']:.1f} % falls "
                  f"{100 * x['fell']:.1f} %; C MuJoCo success {100 * c['success']:.1f} % falls "
                  f"{100 * c['fell']:.1f} % ({c['wall_s']:.0f} s)", flush=True)

        result = evaluation.compare_grid(args.run, c_policy,
                                         terrains=args.terrains or [args.terrain],
                                         levels=args.levels or [args.level], on_cell=on_cell,
                                         **settings)
        rows = result
        print(markdown_table(rows))
        text = json.dumps(result, indent=1)
    else:
        result = evaluation.compare_with_mjx(args.run, c_policy, terrain=args.terrain,
                                             level=args.level, **settings)
        rows = [result]
        text = json.dumps(result, indent=1)
        print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    if args.csv is not None:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        with args.csv.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
            w.writeheader()
            w.writerows(csv_row(r) for r in rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
