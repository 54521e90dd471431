"""The paper's protocol: one masked rollout per robot (its first episode only), chunked over many
robots, summarised per terrain, level and velocity."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import frames
from jaxloco.config import EnvConfig
from jaxloco.evaluation._policies import Policy, _resolve
from jaxloco.evaluation._setup import EvalConfig, Task, make_eval_env, set_commands

__all__ = ["RobotOutcome", "make_rollout", "run_robots", "summarize", "evaluate_policy"]


class RobotOutcome(NamedTuple):
    """Per robot, first episode only; each ``(N,)``.

    Attributes:
      terminated: the episode ended by failure (base contact or tilt) within the duration.
      base_contact: the base touched the terrain.
      distance: m, horizontal distance from the start at the episode's end (or the last step).
      tracking_error_sum: sum of ``EnvMetrics.tracking_error`` over the episode's steps, m/s.
      power_sum: sum of ``EnvMetrics.power`` over the episode's steps, W.
      steps: control steps in the episode (within the duration).
    """

    terminated: jnp.ndarray
    base_contact: jnp.ndarray
    distance: jnp.ndarray
    tracking_error_sum: jnp.ndarray
    power_sum: jnp.ndarray
    steps: jnp.ndarray


def _first_episode_scan(env, apply, params, state, num_steps: int, accumulate, acc):
    """The one masked rollout of both protocols: ``num_steps`` control steps of ``apply`` from
    the batched ``state`` (leaves ``(N, ...)``), each robot followed through its first episode.

    ``accumulate(acc, t, state, action, active) -> (acc, out)`` sees the state after step ``t``
    and ``active (N,)``, the robots still in their first episode when step ``t`` began (a robot
    drops out after the step its episode ends, by termination or time-out). Returns the final
    ``acc`` and the ``out`` of every step stacked along a leading ``(num_steps,)`` axis.
    """
    step = jax.vmap(env.step)

    def body(carry, t):
        state, active, acc = carry
        action = apply(params, state.obs)
        state = step(state, action)
        acc, out = accumulate(acc, t, state, action, active)
        ended = (state.termination > 0) | (state.truncation > 0)
        return (state, active & ~ended, acc), out

    n = state.termination.shape[0]
    (_, _, acc), outs = jax.lax.scan(body, (state, jnp.ones(n, bool), acc), jnp.arange(num_steps))
    return acc, outs


def _walking(state, active):
    """``(N,)`` bool: the robots of ``active`` whose state after this step still belongs to their
    first episode (after the step that ends an episode the state is the next episode's spawn)."""
    return active & (state.termination == 0) & (state.truncation == 0)


def _accumulate_outcome(acc: RobotOutcome, t, state, action, active):
    del t, action
    m = state.metrics
    term = state.termination > 0
    acc = RobotOutcome(
        terminated=acc.terminated | (active & term),
        base_contact=acc.base_contact | (active & (m.base_contact > 0)),
        distance=jnp.where(active, m.distance, acc.distance),
        tracking_error_sum=acc.tracking_error_sum + jnp.where(active, m.tracking_error, 0.0),
        power_sum=acc.power_sum + jnp.where(active, m.power, 0.0),
        steps=acc.steps + active.astype(jnp.int32),
    )
    return acc, None


def _protocol_commands(env, state, velocity: jnp.ndarray):
    """The protocol's commands for freshly reset robots: ``velocity (N,)`` m/s along world +x
    (the column's walking direction) whatever the spawn heading, holding that heading (no yaw
    rate while it is held): straight ahead for robots facing +x, at an angle with
    ``EvalConfig.random_heading``. The spawn yaw is read
    only when headings vary or are turned (``spawn_yaw_range``, ``spawn_yaw``; the tests' toy
    environments have no MuJoCo state)."""
    if not (getattr(env.config, "spawn_yaw_range", 0.0) or getattr(env.config, "spawn_yaw", 0.0)):
        return set_commands(env, state, velocity)
    yaw0 = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
    return set_commands(env, state, velocity, -yaw0, yaw0)


@functools.partial(jax.jit, static_argnames=("apply", "num_steps"))
def _protocol_rollout(env, params, keys, column, velocity, *, apply, num_steps) -> RobotOutcome:
    """:func:`make_rollout`'s rollout; ``env`` is an argument (a pytree), not a closure."""
    state = _protocol_commands(env, jax.vmap(env.reset_at)(keys, column, jnp.zeros_like(column)),
                               velocity)
    acc, _ = _first_episode_scan(env, apply, params, state, num_steps, _accumulate_outcome,
                                 _no_outcome(column.shape[0]))
    return acc


def _no_outcome(n: int) -> RobotOutcome:
    """The :class:`RobotOutcome` of ``n`` robots before their first step."""
    f0, b0 = jnp.zeros(n, jnp.float32), jnp.zeros(n, bool)
    return RobotOutcome(b0, b0, f0, f0, f0, jnp.zeros(n, jnp.int32))


def make_rollout(env, apply: Callable, num_steps: int):
    """A jitted ``rollout(params, keys (N,), column (N,), velocity (N,)) -> RobotOutcome``.

    Spawns every robot with ``env.reset_at(key, column, 0)`` (row 0 of the evaluation grid),
    sets its command (:func:`set_commands`), steps ``num_steps`` control steps with
    ``apply(params, obs)`` and accumulates the first episode's outcome (a robot is masked from
    the step its episode ends, by termination or time-out).

    The environment is passed to one module-level jitted function as an argument (a pytree:
    its terrain and model arrays are inputs of the compiled program, not constants), so every
    ``make_rollout`` of equal environments, ``apply`` and ``num_steps`` shares one compilation.

    Args:
      env: the evaluation environment, or any pytree with its ``reset_at`` / ``step`` for one
        robot, ``config.commands.mode``, ``config.obs_scales.command`` and metrics with
        ``distance``, ``base_contact``, ``tracking_error`` and ``power``.
      apply: ``apply(params, obs (N, ...)) -> (N, A)``, pure and hashable (a function object).
      num_steps: control steps to simulate (the episode length).

    Returns:
      The jitted rollout; its inputs are ``keys (N,)`` PRNG keys, ``column (N,)`` int32 grid
      columns and ``velocity (N,)`` float32 m/s; its output a :class:`RobotOutcome` ``(N,)``.
    """
    return functools.partial(_protocol_rollout, env, apply=apply, num_steps=num_steps)


def _robot_keys(seed: int, robots) -> jax.Array:
    """``(N,)`` PRNG keys, robot ``i``'s is ``fold_in(PRNGKey(seed), i)``."""
    base = jax.random.PRNGKey(seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.asarray(robots))


def run_robots(rollout, params, task: Task, batch_size: int, seed: int = 0,
               progress: bool = False) -> RobotOutcome:
    """Simulate every robot of ``task`` in chunks of ``batch_size`` (the last one padded).

    Robot ``i`` gets the key ``fold_in(PRNGKey(seed), i)``, whatever the chunking.

    Args:
      rollout: from :func:`make_rollout`.
      params: the policy's parameters.
      task: the robots (:func:`make_tasks`).
      batch_size: robots per call (one compilation for this size).
      seed: seed of the robots' keys.
      progress: show a progress bar over chunks.

    Returns:
      A :class:`RobotOutcome` of host numpy arrays ``(N,)``.
    """
    total = task.column.shape[0]
    batch = min(batch_size, total)
    chunks = []
    starts = range(0, total, batch)
    if progress:
        from tqdm import tqdm

        starts = tqdm(starts, desc="evaluating", unit="chunk")
    for start in starts:
        idx = np.arange(start, start + batch) % total  # pad by wrapping
        keys = _robot_keys(seed, idx)
        out = rollout(params, keys, jnp.asarray(task.column[idx]), jnp.asarray(task.velocity[idx]))
        valid = min(batch, total - start)
        chunks.append(jax.tree.map(lambda x, v=valid: np.asarray(x)[:v], out))
    return RobotOutcome(*(np.concatenate(parts) for parts in zip(*chunks, strict=True)))


def _group_row(protocol, method, group, mask, outcome: RobotOutcome, threshold: float) -> dict:
    o = jax.tree.map(lambda x: x[mask], outcome)
    survived = ~o.terminated & ~o.base_contact
    steps = max(int(o.steps.sum()), 1)
    terrain, level, velocity = group
    return {
        "protocol": protocol, "method": method, "terrain": terrain, "level": int(level),
        "velocity": float(velocity),
        "success": float(np.mean(survived & (o.distance > threshold))),
        "survival": float(np.mean(survived)),
        "tracking_error": float(o.tracking_error_sum.sum() / steps),
        "power": float(o.power_sum.sum() / steps),
        "n": int(mask.sum()),
    }


def summarize(outcome: RobotOutcome, task: Task, cfg: EvalConfig, method: str) -> list[dict]:
    """Rows of :data:`CSV_COLUMNS` for both protocols.

    ``"terrain"`` rows: every (terrain, level) at ``cfg.velocity``, success threshold
    ``cfg.success_distance``. ``"velocity"`` rows: the sweep terrain at every sweep level and
    velocity, threshold ``v * duration / 2``.

    Args:
      outcome: per-robot results from :func:`run_robots`, each ``(N,)``.
      task: the robots' :class:`Task` (groups and each robot's group).
      cfg: the evaluation (which groups belong to which protocol, thresholds).
      method: the method name written to each row.

    Returns:
      One dict per (protocol, group), keys :data:`CSV_COLUMNS`; tracking error (m/s) and power
      (W) are means over all robot steps of the group.
    """
    rows = []
    for g, group in enumerate(task.groups):
        mask = task.group == g
        terrain, level, v = group
        if terrain in cfg.terrains and level in cfg.levels and v == cfg.velocity:
            rows.append(_group_row("terrain", method, group, mask, outcome, cfg.success_distance))
        sweep_levels = cfg.sweep_levels or cfg.levels
        if (terrain == cfg.sweep_terrain and level in sweep_levels
                and v in [float(u) for u in cfg.sweep_velocities]):
            rows.append(_group_row("velocity", method, group, mask, outcome,
                                   v * cfg.duration_s / 2))
    return rows


def evaluate_policy(policy: Policy | Callable[[Any], Policy], base: EnvConfig, cfg: EvalConfig,
                    progress: bool = False) -> list[dict]:
    """Run both protocols for one policy.

    Args:
      policy: a :class:`Policy`, or a function ``obs_example -> Policy`` (to load a checkpoint
        whose shapes come from the evaluation environment, e.g.
        ``lambda obs: load_policy(run, obs)``).
      base: the environment the policy was trained in (its robot, observation scales, foot map
        and command mode are kept; see :func:`eval_env_config`).
      cfg: the evaluation.
      progress: show a progress bar over chunks.

    Returns:
      Rows of :data:`CSV_COLUMNS` (see :func:`summarize`).
    """
    env, task = make_eval_env(base, cfg)
    policy = _resolve(policy, env)
    rollout = make_rollout(env, policy.apply, env.config.max_episode_steps)
    outcome = run_robots(rollout, policy.params, task, cfg.batch_size, cfg.seed, progress)
    return summarize(outcome, task, cfg, policy.name)
