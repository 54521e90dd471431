"""``jaxloco-train``: train a locomotion policy, a thin command line over ``jaxloco.training``
(``python examples/train.py`` in a checkout runs the same).

    jaxloco-train                                  # the "cpu" preset, a few minutes
    jaxloco-train --preset flat --run-dir runs/flat
    jaxloco-train --preset paper --encoder attention --stability com --seed 1
    jaxloco-train --preset paper --set ppo.learning_rate=3e-4 --set env.terrain=TEST
    jaxloco-train --preset paper --ppo.learning-rate 3e-4 --network.policy-hidden 256 128
    jaxloco-train --run-dir runs/flat --resume --iterations 2000   # continue a run
    jaxloco-train --run-dir runs/flat --resume 1500   # continue from checkpoint 1500

Config fields are flags by their dotted names, typed and checked by tyro (``--help`` lists the
config's sections, ``--help-section ppo`` one section's fields, ``--help-all`` every field, each
with its value in the ``--preset`` named beside it, or in the resumed run's ``config.json``);
``--set dotted.name=value`` (repeatable, applied last) is the same with Python literals, and
also sets a whole section: ``env.terrain=TEST``, ``env.noise=None``, ``env.noise=NoiseConfig``.
A bad value is one line and exit status 2.

A run directory gets ``config.json``, ``metrics.jsonl``, ``tb/`` (TensorBoard), ``checkpoints/``
(orbax) and ``learning_curve.png``. ``--resume [STEP]`` reads the run's ``config.json`` (the preset
is ignored; flags and ``--set`` still override it, e.g. more iterations or a new learning rate)
and continues from its newest intact checkpoint, or from checkpoint STEP. Multi-host: start the
same command on every host with ``--distributed`` (and, outside a cluster JAX detects by itself,
``--coordinator host:port --num-processes N --process-id I``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from jaxloco import checkpoint, cli, rundir, training
from jaxloco import config as config_lib
from jaxloco.scripts import _help as help_lib

__all__ = ["main"]

# Short flags kept from before tyro: each is the config field it names.
SHORTHANDS = {"encoder": "network.encoder", "stability": "env.stability",
              "command_mode": "env.commands.mode"}


DEFAULT_PRESET = "cpu"
"""The preset a command line without ``--preset`` starts from."""


def run_parser() -> argparse.ArgumentParser:
    """The options of the run itself; everything else is a config field (tyro)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] + "\n\n" +
                                __doc__.split("\n\n")[1], add_help=False,
                                formatter_class=help_lib.HelpFormatter, prog="train.py")
    p.add_argument("-h", "--help", action="store_true",
                   help="this help: the run's flags, then the config's sections")
    p.add_argument("--help-section", metavar="NAME",
                   help="the fields of one config section (ppo, env.terrain, top, ...) with "
                        "their values in --preset (default: none)")
    p.add_argument("--help-all", action="store_true",
                   help="every config field with its value in --preset")
    p.add_argument("--preset", default=DEFAULT_PRESET, choices=sorted(config_lib.PRESETS),
                   help="the config to start from (jaxloco.config.PRESETS)")
    p.add_argument("--run-dir", type=Path,
                   help="output directory (default: runs/<preset>-<time>)")
    p.add_argument("--resume", nargs="?", const=-1, type=int, metavar="STEP",
                   help="continue the run in --run-dir, from its newest checkpoint or from STEP "
                        "(default: a new run)")
    p.add_argument("--encoder", help="short for --network.encoder (default: the preset's)")
    p.add_argument("--stability", help="short for --env.stability (default: the preset's)")
    p.add_argument("--command-mode",
                   help="short for --env.commands.mode (default: the preset's)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field by dotted name, e.g. env.terrain=TEST "
                        "(repeatable; applied after the flags) (default: none)")
    p.add_argument("--logger", action="append", choices=config_lib.LOGGERS, default=None,
                   help="also log to this (repeatable): wandb = Weights & Biases beside "
                        "TensorBoard (default: the config's loggers)")
    p.add_argument("--no-progress", action="store_true", help="print lines, no progress bar")
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="stop (checkpointed, resumable) once this much wall time has passed "
                        "(default: none)")
    p.add_argument("--distributed", action="store_true",
                   help="multi-host: call jax.distributed.initialize() first")
    p.add_argument("--coordinator", help="host:port of process 0 (with --distributed) "
                                         "(default: what JAX detects)")
    p.add_argument("--num-processes", type=int,
                   help="hosts in the run (with --distributed) (default: what JAX detects)")
    p.add_argument("--process-id", type=int,
                   help="this host's index (with --distributed) (default: what JAX detects)")
    return p


def parse_args(argv=None) -> tuple[argparse.Namespace, list[str]]:
    """The run options and the remaining (config field) arguments."""
    return run_parser().parse_known_args(argv)


def build_config(args: argparse.Namespace, fields: list[str]) -> config_lib.TrainConfig:
    """The preset (or the resumed run's config.json), then the field flags, then ``--set``."""
    if args.resume is not None:
        if args.run_dir is None:
            raise config_lib.ConfigError("--resume needs --run-dir")
        config = config_lib.load_config(args.run_dir)
    else:
        config = config_lib.PRESETS[args.preset]
    short = [f"--{field}={getattr(args, name)}" for name, field in SHORTHANDS.items()
             if getattr(args, name) is not None]
    config = cli.parse_cli(fields + short, config, prog="train.py")
    if args.logger:  # beside the config's own (TensorBoard by default)
        loggers = tuple(dict.fromkeys((*config.loggers, *args.logger)))
        config = dataclasses.replace(config, loggers=loggers)
    return cli.apply_overrides(config, args.overrides)


def main(argv: list[str] | None = None) -> int:
    """Run ``jaxloco-train`` with ``argv`` (default: the process's arguments).

    Args:
      argv: the arguments after the program name.

    Returns:
      The exit status: 0 done, 1 stopped by the NaN guard, 2 a bad argument, config or
      checkpoint, a run directory another process trains, or a full disk (one line on
      stderr), ``128 + N`` stopped by signal ``N`` (SIGTERM 143, SIGINT 130) after a
      checkpoint.
    """
    args, fields = parse_args(argv)
    if args.help or args.help_all or args.help_section is not None:
        return _help(args)
    if args.resume is not None and args.resume < -1:
        print(f"error: --resume STEP must be >= 0; got {args.resume}", file=sys.stderr)
        return 2
    run_dir = args.run_dir or Path("runs") / f"{args.preset}-{time.strftime('%Y%m%d-%H%M%S')}"
    dist = {k: v for k, v in (("coordinator_address", args.coordinator),
                              ("num_processes", args.num_processes),
                              ("process_id", args.process_id)) if v is not None}
    try:
        config = build_config(args, fields)
        result = training.train(
            config, run_dir, resume=args.resume is not None,
            resume_from=args.resume if args.resume is not None and args.resume >= 0 else None,
            progress=not args.no_progress, time_limit_s=args.time_limit,
            distributed=args.distributed, distributed_args=dist)
    except (config_lib.ConfigError, checkpoint.CheckpointError, MemoryError,
            rundir.DiskFullError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if result.signal is not None:
        return 128 + result.signal
    return 1 if result.stopped and result.stopped.startswith("NaN") else 0


def _help(args: argparse.Namespace) -> int:
    """``--help``: the run's flags, then the config's sections; ``--help-section NAME`` and
    ``--help-all``: config fields. Values are those of the preset on the command line, or with
    ``--resume --run-dir RUN`` those of the run's ``config.json``."""
    config = config_lib.PRESETS[args.preset]
    source = f"preset {args.preset!r}" + (" (the default; --preset NAME for another)"
                                          if args.preset == DEFAULT_PRESET else "")
    try:
        if args.resume is not None and args.run_dir is not None:
            config = config_lib.load_config(args.run_dir)
            source = f"the run's {args.run_dir / 'config.json'}"
    except config_lib.ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.help_all or args.help_section is not None:
        try:
            print(help_lib.format_fields(config, source, args.help_section, prog="train.py"))
        except config_lib.ConfigError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        return 0
    print(run_parser().format_help().rstrip())
    print()
    print(help_lib.format_sections(config, source))
    return 0


if __name__ == "__main__":
    sys.exit(main())
