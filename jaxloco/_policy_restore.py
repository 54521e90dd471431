"""The checkpoint side of ``jaxloco.policy``: a run's (or a policy directory's) train state restored
and its deterministic policy as JAX functions.

``jaxloco.policy.load_policy`` imports this module only for a checkpoint (it needs JAX and the
``train`` extra: flax, optax, orbax, mujoco-mjx), so that an exported policy loads with numpy and
onnxruntime alone. Import the names from ``jaxloco.policy``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxloco import checkpoint, rundir
from jaxloco.config import TrainConfig, load_config
from jaxloco.env import NUM_PRIVILEGED
from jaxloco.learner import make_stage_ppo
from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE, Observation


class Restored(NamedTuple):
    """What a checkpoint gives a :class:`jaxloco.policy.Policy` (see there)."""

    apply: Callable[[Any, Any], jax.Array]
    params: Any
    act: Callable[..., jax.Array]  # three_input_actor's, jitted
    config: TrainConfig
    step: int


def standard_observation() -> Observation:
    """One robot's observation of zeros in the environment's default shapes: proprio ``(48,)``,
    scan ``(17, 11, 3)``, foot map ``(17, 11, 4)``, privileged ``(12,)`` (for a checkpoint that
    records no observation spec)."""
    return Observation(proprio=jnp.zeros(PROPRIO_DIM), scan_xyz=jnp.zeros((*SCAN_SHAPE, 3)),
                       footmap=jnp.zeros((*SCAN_SHAPE, NUM_FEET)),
                       privileged=jnp.zeros(NUM_PRIVILEGED))


def _default_observation(run_dir: Path, step: int | None) -> Observation | None:
    """``None`` where the checkpoint to read records its observation spec (restore reads it),
    else :func:`standard_observation`."""
    steps = checkpoint.checkpoint_steps(run_dir)
    target = step if step is not None else (steps[-1] if steps else None)
    if target is None or target not in steps:
        return None  # the restore names what is missing
    try:
        recorded = checkpoint.read_meta(run_dir, target).get("observation")
    except checkpoint.CheckpointError:
        return None  # a damaged meta item: the restore skips or reports it
    return None if recorded else standard_observation()


def three_input_actor(apply: Callable[[Any, Any], jax.Array], params: Any
                      ) -> Callable[..., jax.Array]:
    """The policy on the three inputs a robot has (what ``jaxloco.export`` converts to ONNX).

    Args:
      apply: ``apply(params, obs) -> (..., 12)``, the action means of batched observations.
      params: its parameters (closed over).

    Returns:
      ``act(proprio (B, 48), scan_xyz (B, 17, 11, 3) m, footmap (B, 17, 11, 4)) -> (B, 12)``:
      pure and jit-able, inputs cast to float32, the critic's privileged inputs fed zeros (the
      actor never reads them).
    """

    def act(proprio, scan_xyz, footmap):
        proprio, scan_xyz, footmap = (jnp.asarray(x, jnp.float32)
                                      for x in (proprio, scan_xyz, footmap))
        privileged = jnp.zeros(proprio.shape[:-1] + (NUM_PRIVILEGED,), proprio.dtype)
        return apply(params, Observation(proprio, scan_xyz, footmap, privileged))

    return act


def restore(run_dir: Path, step: int | None, obs_example: Any, on_skip: Any) -> Restored:
    """The deterministic policy of a checkpoint (``jaxloco.policy.load_policy``'s arguments).

    Returns:
      The :class:`Restored` parts, on the default device.
    """
    config = load_config(run_dir)
    ppo = make_stage_ppo(config)
    if obs_example is None:
        obs_example = _default_observation(run_dir, step)
    state, got = checkpoint.restore_train_state(run_dir, ppo, obs_example, step, on_skip=on_skip)
    who = rundir.holder(run_dir)
    if who is not None:  # a run being trained: what was read may be superseded in minutes
        print(f"{run_dir} is being trained now by {who.describe()}; read its "
              f"{'newest complete ' if step is None else ''}checkpoint {got}",
              file=sys.stderr, flush=True)
    return Restored(ppo.mode, state, jax.jit(three_input_actor(ppo.mode, state)), config, got)
