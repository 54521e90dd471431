"""The policies an evaluation runs: every one a :class:`jaxloco.policy.Policy` (a pure ``apply``
and its parameters), constant ones made here, a run's read by the one loader
(``jaxloco.policy.load_policy``)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import policy as policy_lib
from jaxloco.env import LocomotionEnv
from jaxloco.policy import Policy

__all__ = ["DUMMY_ACTIONS", "constant_policy"]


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
      A :class:`~jaxloco.policy.Policy` (backend ``"constant"``) whose ``apply`` broadcasts the
      action over the observation's batch axes, and whose ``act`` does so in numpy.

    Raises:
      ValueError: an unknown name without an action.
    """
    if action is None:
        if name not in DUMMY_ACTIONS:
            raise ValueError(f"constant_policy: unknown policy {name!r}; known: "
                             f"{sorted(DUMMY_ACTIONS)}")
        action = DUMMY_ACTIONS[name]
    host = np.asarray(action, np.float32)

    def act(proprio, scan_xyz, footmap):
        return np.broadcast_to(host, (*np.shape(proprio)[:-1], host.shape[-1])).copy()

    return Policy(name, _constant_apply, jnp.asarray(action, jnp.float32), act, "constant")


def load_policy(run_dir: str | Path, obs_example=None, step: int | None = None,
                name: str | None = None) -> Policy:
    """Deprecated: ``jaxloco.policy.load_policy(run_dir, step, obs_example=..., name=...)``, the
    one loader, which this calls."""
    warnings.warn("jaxloco.evaluation.load_policy moved to jaxloco.policy.load_policy(path, step, "
                  "*, obs_example, name)", DeprecationWarning, stacklevel=2)
    return policy_lib.load_policy(run_dir, step, obs_example=obs_example, name=name)


@jax.jit
def _reset_one(env: LocomotionEnv, key: jax.Array):
    return env.reset(key)


def _resolve(policy: Policy | Callable[[Any], Policy], env) -> Policy:
    """A :class:`~jaxloco.policy.Policy` with an ``apply``, loading it with an observation of
    ``env`` if it is a loader ``obs_example -> Policy``."""
    if not isinstance(policy, Policy):
        policy = policy(_reset_one(env, jax.random.PRNGKey(0)).obs)
    if policy.apply is None:
        raise ValueError(f"the evaluation runs a policy's JAX apply; policy {policy.name!r} "
                         f"({policy.backend}, {policy.directory}) has none: evaluate the run or "
                         "policy directory it was exported from")
    return policy
