"""``jaxloco-export``: export a training run's policy, a small run directory that
``jaxloco-evaluate --run`` and ``jaxloco-play`` read, and with ``--onnx`` the deployable policy
(``jaxloco.export``); ``python examples/export_policy.py`` in a checkout runs the same.

    jaxloco-export runs/flat policies/flat
    jaxloco-export runs/paper policies/paper --step 1274
    jaxloco-export policies/flat-mlp exported/flat-mlp --onnx --no-checkpoint

A training checkpoint holds the whole carry (every robot's ``mjx.Data`` too: tens of MB at 4096
robots). The export keeps what a user needs to run and study the policy: ``config.json``,
``metrics.jsonl``, ``learning_curve.png`` and a checkpoint with the ``TrainState`` alone
(parameters, optimiser state, observation normaliser) and, where the run saved them, every
robot's curriculum tile, so that ``--resume`` on a copy goes on from the levels reached.

``--onnx`` adds ``policy.onnx`` (observation normaliser + actor mean; inputs proprio (B, 48),
scan_xyz (B, 17, 11, 3), footmap (B, 17, 11, 4); output action (B, 12)), ``policy.json`` (the
observation layout, scales, action scale, default joint angles, PD gains, control rate, ...) and
``flat_world.mjb`` (the robot on flat ground, for ``jaxloco-play`` without JAX); it needs the
``deploy`` extra.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import jax.numpy as jnp

from jaxloco import checkpoint
from jaxloco import config as config_lib
from jaxloco import export as export_lib
from jaxloco.env import NUM_PRIVILEGED
from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE, Observation
from jaxloco.policy import load_policy

__all__ = ["export", "main"]


def export(run_dir: str | Path, out_dir: str | Path, step: int | None = None) -> int:
    """Write the policy of ``run_dir`` (its newest checkpoint unless ``step``) into ``out_dir``.

    Args:
      run_dir: a training run directory (or an exported one).
      out_dir: the policy directory to write (created; an earlier export there is replaced).
      step: the checkpoint step (default: the newest intact one).

    Returns:
      The step exported.

    Raises:
      FileNotFoundError: ``run_dir`` is not a run directory (``config.json``, ``checkpoints/``).
      jaxloco.config.ConfigError: ``config.json`` is invalid.
      jaxloco.checkpoint.CheckpointError: no usable checkpoint (or not ``step``).
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    obs = Observation(
        proprio=jnp.zeros(PROPRIO_DIM),
        scan_xyz=jnp.zeros((*SCAN_SHAPE, 3)),
        footmap=jnp.zeros((*SCAN_SHAPE, NUM_FEET)),
        privileged=jnp.zeros(NUM_PRIVILEGED),
    )
    policy = load_policy(run_dir, step, obs_example=obs)  # the one loader
    state, got = policy.params, policy.step
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("config.json", "metrics.jsonl", "learning_curve.png"):
        if (run_dir / name).exists():
            shutil.copy(run_dir / name, out_dir / name)
    meta = {"exported_from": str(run_dir)}
    curriculum = checkpoint.read_meta(run_dir, got).get("curriculum")
    if curriculum:  # each robot's tile, so that a resumed run goes on from the levels reached
        meta["curriculum"] = curriculum
    checkpoint.save_policy(out_dir, state, got, obs_example=obs,  # replaces an earlier export,
                           meta=meta, overwrite=True)  # as the config
    return got


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="jaxloco-export", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path, help="a training run directory (or an exported one)")
    p.add_argument("out_dir", type=Path, help="the directory to write")
    p.add_argument("--step", type=int, default=None, help="checkpoint step (default: newest)")
    p.add_argument("--onnx", action="store_true",
                   help="also write policy.onnx, policy.json and flat_world.mjb (deploy extra)")
    p.add_argument("--no-checkpoint", action="store_true",
                   help="skip the run-directory copy (config, metrics, checkpoint)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """Run ``jaxloco-export`` with ``argv`` (default: the process's arguments).

    Args:
      argv: the arguments after the program name.

    Returns:
      The exit status: 0 done, 2 a bad argument, path, config or checkpoint (one line on
      stderr).
    """
    args = parse_args(argv)
    if args.no_checkpoint and not args.onnx:
        print("error: --no-checkpoint without --onnx writes nothing", file=sys.stderr)
        return 2
    try:
        if not args.no_checkpoint:
            step = export(args.run_dir, args.out_dir, args.step)
            print(f"exported {args.run_dir} step {step} -> {args.out_dir}")
        if args.onnx:
            for kind, path in export_lib.export_onnx(args.run_dir, args.out_dir,
                                                     args.step).items():
                print(f"wrote {kind}: {path}")
    except (config_lib.ConfigError, checkpoint.CheckpointError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
