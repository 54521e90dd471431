"""Sim-to-sim: one policy's success on the same robots in MJX (the evaluation protocol) and in C
MuJoCo (the player's :class:`~jaxloco.play.Simulation`), on one tile or a grid of terrains x
levels."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import play
from jaxloco.config import load_config
from jaxloco.evaluation._protocol import make_rollout, run_robots
from jaxloco.evaluation._setup import EvalConfig, make_eval_env, set_commands
from jaxloco.policy import Policy, load_policy

__all__ = ["compare_with_mjx", "compare_grid"]


def _spawned(env, task, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``qpos (N, nq)`` and ``W_command (N, 3)`` (float64) of the robots ``run_robots`` spawns:
    robot ``i`` with key ``fold_in(PRNGKey(seed), i)`` on column ``task.column[i]``, row 0, its
    command set to ``task.velocity[i]``."""
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(seed), i))(
        jnp.arange(task.column.shape[0]))
    col = jnp.asarray(task.column)
    state = jax.jit(jax.vmap(env.reset_at))(keys, col, jnp.zeros_like(col))
    state = set_commands(env, state, jnp.asarray(task.velocity))
    return np.asarray(state.data.qpos, np.float64), np.asarray(state.W_command, np.float64)


def _c_mujoco_walk(sim, steps: int, success_distance: float) -> dict[str, Any]:
    """Run ``sim`` (a ``play.Simulation``) for ``steps`` control steps; its robots' success,
    falls and mean distance (m), the falls by reason, the leg touches and the wall time (s)."""
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    wall = time.perf_counter() - t0
    res = sim.results()
    dist = np.array([r["distance_m"] for r in res])
    fell = np.array([r["fell"] for r in res])
    reasons: dict[str, int] = {}
    touches: dict[str, int] = {}
    for r in res:
        if r["fell"]:
            reasons[r["fell_reason"]] = reasons.get(r["fell_reason"], 0) + 1
        if r["leg_touch"]:
            touches[r["leg_touch"]] = touches.get(r["leg_touch"], 0) + 1
    return {"success": float(np.mean(~fell & (dist > success_distance))),
            "fell": float(fell.mean()), "distance_m": float(dist.mean()),
            "fall_reasons": reasons, "leg_touches": touches, "wall_s": wall}


def compare_grid(
    run_dir: str | Path,
    c_policy: Policy | None = None,
    *,
    terrains: Sequence[str] = ("flat",),
    levels: Sequence[int] = (0,),
    num_robots: int = 32,
    duration_s: float = 20.0,
    velocity: float = 1.0,
    success_distance: float = 4.0,
    seed: int = 0,
    native_ccd: bool = False,
    on_cell: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """:func:`compare_with_mjx` on every ``(terrain, level)`` of ``terrains x levels`` at once.

    MJX runs every cell's robots in one evaluation environment (:func:`make_eval_env`: one grid
    column per cell, one compiled rollout for all of them); C MuJoCo then runs each cell's robots
    in that environment's ``MjModel``, from the states MJX spawned them in. Robot ``i`` of the
    whole grid (cells in ``terrains x levels`` order, ``num_robots`` each) has the key
    ``fold_in(PRNGKey(seed), i)``, as in :func:`run_robots`.

    Args:
      run_dir, c_policy: as :func:`compare_with_mjx`.
      terrains, levels: the grid's terrain names and levels.
      num_robots: robots per cell.
      duration_s, velocity, success_distance, seed: the protocol's settings.
      native_ccd: C MuJoCo with its native CCD, its default collision
        (:func:`~jaxloco.play.player_model`), instead of the player's setting.
      on_cell: called with each cell's result as soon as its C MuJoCo run is done.

    Returns:
      One :func:`compare_with_mjx` dict per cell, in ``terrains x levels`` order; ``mjx.wall_s``
      is the MJX time of the whole grid (with compilation).
    """
    config = load_config(run_dir)
    cfg = EvalConfig(terrains=tuple(terrains), levels=tuple(levels), num_robots=num_robots,
                        duration_s=duration_s, velocity=velocity, sweep_terrain=None,
                        batch_size=min(4096, num_robots * len(terrains) * len(levels)),
                        seed=seed, success_distance=success_distance)
    env, task = make_eval_env(config.env, cfg)
    steps = env.config.max_episode_steps
    policy = load_policy(run_dir, obs_example=jax.jit(env.reset)(jax.random.PRNGKey(0)).obs)

    t0 = time.perf_counter()
    rollout = make_rollout(env, policy.apply, steps)
    out = run_robots(rollout, policy.params, task, cfg.batch_size, seed)
    mjx_wall = time.perf_counter() - t0
    mjx_ok = ~out.terminated & ~out.base_contact & (out.distance > success_distance)

    qpos0, W_cmd = _spawned(env, task, seed)

    c_policy = policy if c_policy is None else c_policy  # the run's, through JAX, by default
    spec = play.PolicySpec.from_metadata(policy.meta)  # export.policy_metadata(config)
    rows = []
    for g, (terrain, level, v) in enumerate(task.groups):
        robots = task.group == g
        sim = play.Simulation(c_policy, spec, env.mj_model, qpos0[robots], W_cmd[robots],
                         native_ccd=native_ccd)
        row = {
            "run": str(run_dir), "terrain": terrain, "level": int(level),
            "num_robots": int(robots.sum()), "duration_s": duration_s, "velocity": float(v),
            "seed": seed, "c_policy_backend": c_policy.backend, "native_ccd": native_ccd,
            "mjx": {"success": float(mjx_ok[robots].mean()),
                    "fell": float(out.terminated[robots].mean()),
                    "distance_m": float(out.distance[robots].mean()), "wall_s": mjx_wall},
            "mujoco": _c_mujoco_walk(sim, steps, success_distance),
        }
        rows.append(row)
        if on_cell is not None:
            on_cell(row)
    return rows


def compare_with_mjx(
    run_dir: str | Path,
    c_policy: Policy | None = None,
    *,
    terrain: str = "flat",
    level: int = 0,
    num_robots: int = 32,
    duration_s: float = 20.0,
    velocity: float = 1.0,
    success_distance: float = 4.0,
    seed: int = 0,
    native_ccd: bool = False,
) -> dict[str, Any]:
    """Success of one policy on the same robots in MJX (the evaluation protocol) and C MuJoCo.

    MJX: the evaluation's rollout of ``num_robots`` robots on the evaluation grid's
    ``(terrain, level)`` column (success: never terminated and more than ``success_distance`` m
    from the start). C MuJoCo: the same compiled ``MjModel`` (``env.mj_model``, the model MJX
    was put from) with the player's collision setting (:func:`~jaxloco.play.player_model`), each
    robot started from the ``qpos`` MJX's ``reset_at`` gave it, with the same stored command,
    stepped by :class:`~jaxloco.play.Simulation` (success: never fell,
    :func:`~jaxloco.play.fall_state`, the environment's termination, and the same distance).

    Args:
      run_dir: the training run (its checkpoint drives MJX, and C MuJoCo unless ``c_policy``).
      c_policy: the policy for C MuJoCo (e.g. the ONNX export); default the run's, via JAX.
      terrain, level: the evaluation tile.
      num_robots, duration_s, velocity, success_distance, seed: the protocol's settings.
      native_ccd: C MuJoCo with its native CCD (its default collision) instead of the player's.

    Returns:
      ``{"mjx": {...}, "mujoco": {...}, ...}``: per engine ``success`` (fraction), ``fell``
      (fraction), mean ``distance_m`` and the wall time ``wall_s``; for C MuJoCo also the fall
      reasons and the hip and thigh touches (:func:`~jaxloco.play.leg_touch`, no falls) by kind.
    """
    return compare_grid(run_dir, c_policy, terrains=(terrain,), levels=(level,),
                        num_robots=num_robots, duration_s=duration_s, velocity=velocity,
                        success_distance=success_distance, seed=seed, native_ccd=native_ccd)[0]
