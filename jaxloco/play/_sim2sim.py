"""Sim-to-sim: one policy's success on the same robots in MJX (the evaluation protocol) and in C
MuJoCo (:class:`~jaxloco.play.Simulation`). Uses JAX."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from jaxloco.play._policy import Policy, load_policy
from jaxloco.play._run import Simulation
from jaxloco.play._spec import PolicySpec

__all__ = ["compare_with_mjx"]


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
) -> dict[str, Any]:
    """Success of one policy on the same robots in MJX (the evaluation protocol) and C MuJoCo.

    MJX: ``jaxloco.evaluation``'s rollout of ``num_robots`` robots on the evaluation grid's
    ``(terrain, level)`` column (success: never terminated and more than ``success_distance`` m
    from the start). C MuJoCo: the same compiled ``MjModel`` (``env.mj_model``, the model MJX
    was put from), each robot started from the ``qpos`` MJX's ``reset_at`` gave it, with the
    same stored command, stepped by :class:`Simulation` (success: never fell, see
    :func:`fall_state`, and the same distance). Uses JAX.

    Args:
      run_dir: the training run (its checkpoint drives MJX, and C MuJoCo unless ``c_policy``).
      c_policy: the policy for C MuJoCo (e.g. the ONNX export); default the run's, via JAX.
      terrain, level: the evaluation tile.
      num_robots, duration_s, velocity, success_distance, seed: the protocol's settings.

    Returns:
      ``{"mjx": {...}, "mujoco": {...}, ...}``: per engine ``success`` (fraction), ``fell``
      (fraction), mean ``distance_m``; for C MuJoCo also the fall reasons; the wall time of each.
    """
    import jax
    import jax.numpy as jnp

    from jaxloco import evaluation as ev
    from jaxloco import export
    from jaxloco.config import load_config

    base = load_config(run_dir).env
    cfg = ev.EvalConfig(terrains=(terrain,), levels=(level,), num_robots=num_robots,
                        duration_s=duration_s, velocity=velocity, sweep_terrain=None,
                        batch_size=num_robots, seed=seed, success_distance=success_distance)
    env, task = ev.make_eval_env(base, cfg)
    env_cfg = env.config
    policy = ev.load_policy(run_dir, jax.jit(env.reset)(jax.random.PRNGKey(0)).obs)

    t0 = time.perf_counter()
    rollout = ev.make_rollout(env, policy.apply, env_cfg.max_episode_steps)
    out = ev.run_robots(rollout, policy.params, task, num_robots, seed)
    mjx_wall = time.perf_counter() - t0
    mjx_ok = ~out.terminated & ~out.base_contact & (out.distance > success_distance)

    # the robots of run_robots: key fold_in(PRNGKey(seed), i), column task.column[i], row 0
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(seed), i))(
        jnp.arange(num_robots))
    col = jnp.asarray(task.column)
    state = jax.vmap(env.reset_at)(keys, col, jnp.zeros_like(col))
    state = ev.set_commands(env, state, jnp.asarray(task.velocity))
    qpos0 = np.asarray(state.data.qpos, np.float64)
    W_cmd = np.asarray(state.W_command, np.float64)

    if c_policy is None:
        c_policy, meta = load_policy(run_dir)
    else:
        meta = export.policy_metadata(load_config(run_dir))
    spec = PolicySpec.from_metadata(meta)
    t0 = time.perf_counter()
    sim = Simulation(c_policy, spec, env.mj_model, qpos0, W_cmd)
    for _ in range(env_cfg.max_episode_steps):
        sim.step()
    mj_wall = time.perf_counter() - t0
    res = sim.results()
    dist = np.array([r["distance_m"] for r in res])
    fell = np.array([r["fell"] for r in res])
    reasons: dict[str, int] = {}
    for r in res:
        if r["fell"]:
            reasons[r["fell_reason"]] = reasons.get(r["fell_reason"], 0) + 1
    return {
        "run": str(run_dir), "terrain": terrain, "level": level, "num_robots": num_robots,
        "duration_s": duration_s, "velocity": velocity, "c_policy_backend": c_policy.backend,
        "mjx": {"success": float(mjx_ok.mean()), "fell": float(out.terminated.mean()),
                "distance_m": float(out.distance.mean()), "wall_s": mjx_wall},
        "mujoco": {"success": float(np.mean(~fell & (dist > success_distance))),
                   "fell": float(fell.mean()), "distance_m": float(dist.mean()),
                   "fall_reasons": reasons, "wall_s": mj_wall},
    }
