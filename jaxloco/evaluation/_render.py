"""A rollout of one robot as a GIF (``mujoco.Renderer``; needs an OpenGL context)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco.config import EnvConfig
from jaxloco.env import LocomotionEnv
from jaxloco.evaluation._policies import Policy, _resolve
from jaxloco.evaluation._setup import EvalConfig, make_eval_env

__all__ = ["render_gif"]


@jax.jit
def _reset_at_one(env: LocomotionEnv, key: jax.Array, column, row):
    return env.reset_at(key, column, row)


@jax.jit
def _step_one(env: LocomotionEnv, state, action):
    return env.step(state, action)


@functools.partial(jax.jit, static_argnames="apply")
def _act(params, obs, *, apply):
    return apply(params, obs)


def render_gif(
    policy: Policy | Callable[[Any], Policy],
    base: EnvConfig,
    terrain_name: str,
    level: int,
    path: str | Path,
    duration_s: float = 5.0,
    velocity: float = 1.0,
    seed: int = 0,
    terrain_seed: int = 1,
    size: tuple[int, int] = (320, 240),
) -> str | None:
    """Render one robot's rollout on one (terrain, level) tile to a GIF with ``mujoco.Renderer``.

    Needs an OpenGL context (``MUJOCO_GL=egl`` on a GPU machine, ``osmesa`` on a CPU).

    Args:
      policy: a :class:`Policy` or a loader ``obs_example -> Policy`` (as
        :func:`evaluate_policy`).
      base: the run's environment config.
      terrain_name, level: the tile.
      path: the GIF to write.
      duration_s, velocity: the walk.
      seed, terrain_seed: robot and tile seeds.
      size: ``(width, height)`` pixels.

    Returns:
      ``None`` on success, else why nothing was written (no GL context, ...).
    """
    import mujoco

    cfg = EvalConfig(terrains=(terrain_name,), levels=(level,), num_robots=1,
                     duration_s=duration_s, velocity=velocity, sweep_terrain=None, batch_size=1,
                     seed=seed, terrain_seed=terrain_seed)
    env, _ = make_eval_env(base, cfg)
    policy = _resolve(policy, env)
    state = _reset_at_one(env, jax.random.PRNGKey(seed), jnp.int32(0), jnp.int32(0))
    try:
        renderer = mujoco.Renderer(env.mj_model, height=size[1], width=size[0])
    except Exception as e:  # noqa: BLE001 - any GL failure means: no video here
        return f"no video: cannot create an OpenGL context ({type(e).__name__}: {e}); " \
               "set MUJOCO_GL=egl (GPU) or MUJOCO_GL=osmesa (CPU)"
    data = mujoco.MjData(env.mj_model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = int(env.index.trunk_body)
    camera.distance, camera.elevation, camera.azimuth = 2.0, -20.0, 120.0
    # The robot's geoms are class "collision", group 3, which MuJoCo hides by default; show
    # groups 0-3 (the terrain is group 0).
    option = mujoco.MjvOption()
    for g in range(4):
        option.geomgroup[g] = 1
    frames = []
    every = max(1, round(0.04 / env.config.dt))  # 25 frames per second
    for t in range(env.config.max_episode_steps):
        state = _step_one(env, state, _act(policy.params, state.obs, apply=policy.apply))
        if t % every:
            continue
        data.qpos[:] = np.asarray(state.data.qpos)
        mujoco.mj_forward(env.mj_model, data)
        renderer.update_scene(data, camera, scene_option=option)
        frames.append(renderer.render().copy())
        if float(state.termination) > 0 or float(state.truncation) > 0:
            break
    renderer.close()
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:],
                   duration=round(1000 * every * env.config.dt), loop=0)
    return None
