"""Export a training run's policy: a small run directory that ``evaluate.py --run`` can read,
and with ``--onnx`` the deployable policy (``jaxloco.export``).

A training checkpoint holds the whole carry (every robot's ``mjx.Data`` too: tens of MB at 4096
robots). The export keeps what a user needs to run and study the policy: ``config.json``,
``metrics.jsonl``, ``learning_curve.png`` and a checkpoint with the ``TrainState`` alone
(parameters, optimiser state, observation normaliser).

    python examples/export_policy.py runs/flat policies/flat
    python examples/export_policy.py policies/flat-mlp exported/flat-mlp --onnx --no-checkpoint

``--onnx`` adds ``policy.onnx`` (observation normaliser + actor mean; inputs proprio (B, 48),
scan_xyz (B, 17, 11, 3), footmap (B, 17, 11, 4); output action (B, 12)), ``policy.json`` (the
observation layout, scales, action scale, default joint angles, PD gains, control rate, ...) and
``flat_world.mjb`` (the robot on flat ground, for ``examples/play.py`` without JAX).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import jax.numpy as jnp

from jaxloco import checkpoint
from jaxloco.env import NUM_PRIVILEGED
from jaxloco.observation import PROPRIO_DIM, SCAN_SHAPE, Observation


def export(run_dir: Path, out_dir: Path, step: int | None = None) -> int:
    """Write the policy of ``run_dir`` (newest checkpoint unless ``step``) into ``out_dir``."""
    obs = Observation(
        proprio=jnp.zeros(PROPRIO_DIM),
        scan_xyz=jnp.zeros((*SCAN_SHAPE, 3)),
        footmap=jnp.zeros((*SCAN_SHAPE, 4)),
        privileged=jnp.zeros(NUM_PRIVILEGED),
    )
    policy = checkpoint.load_policy(run_dir, step, obs_example=obs)  # the one loader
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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument("out_dir", type=Path)
    p.add_argument("--step", type=int, default=None)
    p.add_argument("--onnx", action="store_true", help="also write policy.onnx and policy.json")
    p.add_argument("--no-checkpoint", action="store_true",
                   help="skip the run-directory copy (config, metrics, checkpoint)")
    args = p.parse_args()
    if not args.no_checkpoint:
        step = export(args.run_dir, args.out_dir, args.step)
        print(f"exported {args.run_dir} step {step} -> {args.out_dir}")
    if args.onnx:
        from jaxloco import export as export_lib

        for kind, path in export_lib.export_onnx(args.run_dir, args.out_dir, args.step).items():
            print(f"wrote {kind}: {path}")


if __name__ == "__main__":
    main()
