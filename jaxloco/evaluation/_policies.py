"""The policies an evaluation runs: :class:`Policy` (a pure ``apply`` and its parameters), constant
ones, and a run's, read by the one loader (``jaxloco.checkpoint.load_policy``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import checkpoint
from jaxloco.env import LocomotionEnv

__all__ = ["Policy", "DUMMY_ACTIONS", "constant_policy", "load_policy"]


class Policy(NamedTuple):
    """A deterministic policy: ``apply(params, obs) -> (..., 12)`` actions for batched obs.

    Attributes:
      name: the method's name in tables and plots.
      apply: pure, jit-able; the same function object for two policies lets them share one
        compiled rollout.
      params: its parameters (a pytree; a :class:`~jaxloco.ppo.TrainState` for trained ones).
    """

    name: str
    apply: Callable[[Any, Any], jnp.ndarray]
    params: Any


def _constant_apply(action: jnp.ndarray, obs) -> jnp.ndarray:
    return jnp.broadcast_to(action, (*obs.proprio.shape[:-1], action.shape[-1]))


# Leg (hip, thigh, calf) actions; q_target = q_default + 0.25 * action. "fold": thighs 3 rad
# beyond default, calves folded 1.25 rad, hips spread: the trunk drops onto the ground.
DUMMY_ACTIONS: dict[str, np.ndarray] = {
    "zero": np.zeros(12, np.float32),
    "fold": np.tile(np.asarray([0.0, 12.0, -5.0], np.float32), 4),
}
"""Named constant policies: ``"zero"`` stands still (default pose), ``"fold"`` collapses."""


def constant_policy(name: str, action: Sequence[float] | None = None) -> Policy:
    """A policy that always outputs one action (``DUMMY_ACTIONS[name]`` if ``action`` is None).

    Args:
      name: the method's name; a key of :data:`DUMMY_ACTIONS` when ``action`` is None.
      action: ``(12,)`` the action to output (``q_target = q_default + 0.25 * action``, rad).

    Returns:
      A :class:`Policy` whose ``apply`` broadcasts the action over the observation's batch axes.

    Raises:
      ValueError: an unknown name without an action.
    """
    if action is None:
        if name not in DUMMY_ACTIONS:
            raise ValueError(f"constant_policy: unknown policy {name!r}; known: "
                             f"{sorted(DUMMY_ACTIONS)}")
        action = DUMMY_ACTIONS[name]
    return Policy(name, _constant_apply, jnp.asarray(action, jnp.float32))


def load_policy(run_dir: str | Path, obs_example=None, step: int | None = None,
                name: str | None = None) -> Policy:
    """The deterministic policy (``ppo.mode``) of a training run's checkpoint, read by the one
    loader, :func:`jaxloco.checkpoint.load_policy`.

    Args:
      run_dir: a ``jaxloco.training.train`` run directory (``config.json``, ``checkpoints/``)
        or a policy directory (``jaxloco.checkpoint.save_policy``).
      obs_example: one observation, which fixes the parameter shapes (default: the observation
        spec the checkpoint records; checkpoints written before it did need one).
      step: checkpoint step (default the newest).
      name: method name (default ``<run dir name>`` or ``<name>@<step>`` when ``step`` is given).

    Returns:
      The :class:`Policy`.
    """
    loaded = checkpoint.load_policy(run_dir, step, obs_example=obs_example)
    name = name or (Path(run_dir).name + (f"@{loaded.step}" if step is not None else ""))
    return Policy(name, loaded.apply, loaded.params)


@jax.jit
def _reset_one(env: LocomotionEnv, key: jax.Array):
    return env.reset(key)


def _resolve(policy: Policy | Callable[[Any], Policy], env) -> Policy:
    """A :class:`Policy`, loading it with an observation of ``env`` if it is a loader."""
    if isinstance(policy, Policy):
        return policy
    return policy(_reset_one(env, jax.random.PRNGKey(0)).obs)
