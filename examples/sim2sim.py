"""Sim-to-sim: a policy's success on the same robots in MJX and in C MuJoCo (``jaxloco.play``).

    python examples/sim2sim.py policies/flat-mlp                         # flat, 32 robots, 20 s
    python examples/sim2sim.py policies/flat-mlp --onnx exported/flat-mlp --json out.json
    python examples/sim2sim.py runs/paper --terrain stones --level 3

MJX runs the evaluation protocol (``jaxloco.evaluation``); C MuJoCo starts each robot from the
state MJX spawned it in, with the same command, on the same compiled model.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jaxloco import play


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("run", type=Path, help="a training run directory")
    p.add_argument("--onnx", type=Path, help="run C MuJoCo with this exported policy instead")
    p.add_argument("--terrain", default="flat")
    p.add_argument("--level", type=int, default=0)
    p.add_argument("--num-robots", type=int, default=32)
    p.add_argument("--duration", type=float, default=20.0, help="s")
    p.add_argument("--velocity", type=float, default=1.0, help="m/s, straight ahead")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, help="write the result here")
    args = p.parse_args(argv)
    c_policy = None if args.onnx is None else play.load_policy(args.onnx)[0]
    result = play.compare_with_mjx(args.run, c_policy, terrain=args.terrain, level=args.level,
                                   num_robots=args.num_robots, duration_s=args.duration,
                                   velocity=args.velocity, seed=args.seed)
    text = json.dumps(result, indent=1)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
