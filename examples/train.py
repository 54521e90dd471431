"""Train a locomotion policy: a thin command line over ``jaxloco.training``.

    python examples/train.py                                  # the "cpu" preset, a few minutes
    python examples/train.py --preset flat --run-dir runs/flat
    python examples/train.py --preset paper --encoder attention --stability com --seed 1
    python examples/train.py --preset paper --set ppo.learning_rate=3e-4 --set env.terrain=TEST
    python examples/train.py --run-dir runs/flat --resume --iterations 2000   # continue a run

A run directory gets ``config.json``, ``metrics.jsonl``, ``tb/`` (TensorBoard), ``checkpoints/``
(orbax) and ``learning_curve.png``. ``--resume`` reads the run's ``config.json`` (the preset is
ignored; flags and ``--set`` still override it, e.g. more iterations) and continues from its newest
checkpoint. Multi-host: start the same command on every host with ``--distributed`` (and, outside
a cluster JAX detects by itself, ``--coordinator host:port --num-processes N --process-id I``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from jaxloco import training
from jaxloco.commands import MODES
from jaxloco.env import STABILITY_CRITERIA
from jaxloco.networks import ENCODERS


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--preset", default="cpu", choices=sorted(training.PRESETS))
    p.add_argument("--run-dir", type=Path, help="output directory (default runs/<preset>-<time>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument("--encoder", choices=ENCODERS, help="network.encoder")
    p.add_argument("--stability", choices=STABILITY_CRITERIA, help="env.stability")
    p.add_argument("--command-mode", choices=MODES, help="env.commands.mode")
    p.add_argument("--seed", type=int, help="seed")
    p.add_argument("--num-envs", type=int, help="num_envs (robots)")
    p.add_argument("--iterations", type=int, help="iterations")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field by dotted name, e.g. env.terrain=TEST "
                        "(repeatable; applied after the flags above)")
    p.add_argument("--no-progress", action="store_true", help="print lines, no progress bar")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="stop (checkpointed, resumable) once this much wall time has passed")
    p.add_argument("--distributed", action="store_true",
                   help="multi-host: call jax.distributed.initialize() first")
    p.add_argument("--coordinator", help="host:port of process 0 (with --distributed)")
    p.add_argument("--num-processes", type=int)
    p.add_argument("--process-id", type=int)
    return p.parse_args(argv)


def build_config(args: argparse.Namespace) -> training.TrainConfig:
    """The preset (or the resumed run's config.json), then the flags, then ``--set``."""
    if args.resume:
        if args.run_dir is None:
            raise SystemExit("--resume needs --run-dir")
        config = training.load_config(args.run_dir)
    else:
        config = training.PRESETS[args.preset]
    flags = {
        "network.encoder": args.encoder,
        "env.stability": args.stability,
        "env.commands.mode": args.command_mode,
        "seed": args.seed,
        "num_envs": args.num_envs,
        "iterations": args.iterations,
    }
    overrides = [f"{k}={v}" for k, v in flags.items() if v is not None] + args.overrides
    return training.apply_overrides(config, overrides)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        config = build_config(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    run_dir = args.run_dir or Path("runs") / f"{args.preset}-{time.strftime('%Y%m%d-%H%M%S')}"
    dist = {k: v for k, v in (("coordinator_address", args.coordinator),
                              ("num_processes", args.num_processes),
                              ("process_id", args.process_id)) if v is not None}
    result = training.train(config, run_dir, resume=args.resume, progress=not args.no_progress,
                            time_limit_s=args.time_limit,
                            distributed=args.distributed, distributed_args=dist)
    return 1 if result.stopped and result.stopped.startswith("NaN") else 0


if __name__ == "__main__":
    sys.exit(main())
