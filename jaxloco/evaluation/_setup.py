"""The evaluation's world: :class:`EvalConfig`, the environment a policy is evaluated in, its grid
of one column per (terrain, level), the robots (:class:`Task`) and their commands."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import commands as commands_lib
from jaxloco import terrain as terrain_lib
from jaxloco.config import EnvConfig
from jaxloco.env import LocomotionEnv
from jaxloco.observation import PROPRIO_SLICES
from jaxloco.randomization import NO_RANDOMIZATION

__all__ = [
    "EvalConfig",
    "eval_env_config",
    "Task",
    "make_tasks",
    "set_commands",
    "make_eval_env",
]


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """What to evaluate; defaults are the paper's protocol.

    Attributes:
      terrains: terrain names (keys of ``jaxloco.terrain.GENERATORS``).
      levels: difficulty levels (each in ``[0, terrain.num_levels)``).
      num_robots: robots per (terrain, level, velocity).
      duration_s: s, commanded walk (and episode) length.
      velocity: m/s, the forward command of the ``"terrain"`` protocol.
      success_distance: m, the ``"terrain"`` protocol's distance threshold.
      sweep_terrain: terrain of the velocity sweep (``None``: no sweep).
      sweep_velocities: m/s, commands of the sweep.
      sweep_levels: levels of the sweep (``None``: ``levels``).
      batch_size: robots simulated at once (one compiled rollout of this size).
      seed: seed of the robots' keys.
      terrain_seed: seed of the evaluation tiles (training uses 0).
      terrain: tile size, resolution, number of levels of the evaluation tiles.
      observation_noise: keep the run's observation noise (default off, as legged_gym's play).
      action_delay_s: s, the evaluated robot's action delay (rounded to whole physics substeps);
        every other randomization row is off. 0 (default): the simulator's robot, which acts on
        an action at once; the paper's training range is [0, 40] ms.
      random_heading: spawn headings uniform in ``[-pi, pi]`` instead of facing +x; the command
        stays ``velocity`` m/s along world +x (the tile column's walking direction: at an angle
        ``-yaw`` in the robot's frame, a sideways or backwards walk for many robots) with no yaw
        rate. Not the paper's protocol (which walks ahead): a
        test of the global velocity commands the policy was trained to track.
      spawn_heading_deg: degrees (world frame, counter-clockwise from +x), the heading every
        robot spawns with and holds (without ``random_heading``); the command stays along
        world +x, the column's walking direction. 0 (default): the paper's protocol, straight
        ahead; 180: the same walk backwards, 90: sideways to the right. A diagnostic of which
        way the policy learned to cross terrain.
    """

    terrains: tuple[str, ...] = terrain_lib.TRAINING_TYPES + terrain_lib.OOD_TYPES
    levels: tuple[int, ...] = tuple(range(10))
    num_robots: int = 1000
    duration_s: float = 20.0
    velocity: float = 1.0
    success_distance: float = 4.0
    sweep_terrain: str | None = "stones"
    sweep_velocities: tuple[float, ...] = tuple(round(0.1 * i, 1) for i in range(1, 11))
    sweep_levels: tuple[int, ...] | None = None
    batch_size: int = 4096
    seed: int = 0
    terrain_seed: int = 1
    terrain: terrain_lib.TerrainConfig = terrain_lib.EVALUATION
    observation_noise: bool = False
    action_delay_s: float = 0.0
    random_heading: bool = False
    spawn_heading_deg: float = 0.0

    def __post_init__(self) -> None:
        unknown = [t for t in self.terrains + ((self.sweep_terrain,) if self.sweep_terrain else ())
                   if t not in terrain_lib.GENERATORS]
        if unknown:
            raise ValueError(f"EvalConfig: unknown terrains {unknown}; known: "
                             f"{sorted(terrain_lib.GENERATORS)}")
        bad = [v for v in self.all_levels if not 0 <= v < self.terrain.num_levels]
        if bad:
            raise ValueError(f"EvalConfig: levels {bad} outside [0, {self.terrain.num_levels})")
        for name in ("num_robots", "batch_size", "duration_s", "velocity"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EvalConfig: argument '{name}' must be > 0; "
                                 f"got {getattr(self, name)!r}")
        if not math.isfinite(self.spawn_heading_deg):
            raise ValueError(f"EvalConfig: argument 'spawn_heading_deg' must be finite; "
                             f"got {self.spawn_heading_deg!r}")
        if not self.action_delay_s >= 0:
            raise ValueError(f"EvalConfig: argument 'action_delay_s' must be >= 0 s; "
                             f"got {self.action_delay_s!r}")

    @property
    def all_levels(self) -> tuple[int, ...]:
        """Sorted union of ``levels`` and the sweep's levels (``sweep_levels or levels``, if any
        sweep): every level an evaluation tile is built for."""
        sweep = () if self.sweep_terrain is None else (self.sweep_levels or self.levels)
        return tuple(sorted(set(self.levels) | set(sweep)))


def eval_env_config(base: EnvConfig, cfg: EvalConfig) -> EnvConfig:
    """``base`` (a run's environment) set up for evaluation.

    Facing +x (``spawn_yaw_range = 0``; ``cfg.spawn_heading_deg`` turns it), no domain
    randomization but the action delay
    ``cfg.action_delay_s``, no observation noise (unless ``cfg.observation_noise``), episodes of
    ``cfg.duration_s``, the command fixed at ``(cfg.velocity, 0, 0)`` and never resampled within
    the episode, ``cfg.terrain`` tiles. A policy trained with heading commands keeps them:
    :func:`set_commands` makes the spawn heading the target, so the yaw-rate command is 0 while
    the robot holds that heading and steers it back when it turns away (legged_gym's play
    does the same); without them the yaw rate stays 0.

    Args:
      base: the environment the policy was trained in.
      cfg: the evaluation.

    Returns:
      A copy of ``base`` with the fields above replaced.
    """
    heading = base.commands.heading
    command = commands_lib.CommandConfig(
        lin_vel_x=(cfg.velocity, cfg.velocity), lin_vel_y=(0.0, 0.0),
        yaw_rate=base.commands.yaw_rate if heading else (0.0, 0.0),  # heading: the rate's clip
        mode=base.commands.mode, resampling_time=2.0 * cfg.duration_s, zero_below=0.0,
        heading=heading, heading_gain=base.commands.heading_gain,
    )
    return dataclasses.replace(
        base,
        spawn_yaw_range=0.0,
        spawn_yaw=math.radians(cfg.spawn_heading_deg),
        randomization=dataclasses.replace(
            NO_RANDOMIZATION,
            action_delay_s=(cfg.action_delay_s, cfg.action_delay_s) if cfg.action_delay_s else None,
        ),
        noise=base.noise if cfg.observation_noise else None,
        episode_length_s=cfg.duration_s,
        commands=command,
        terrain=cfg.terrain,
    )


def _rows_needed(cfg: EvalConfig, spawn_xy_range: float) -> int:
    v_max = max((cfg.velocity,) + (cfg.sweep_velocities if cfg.sweep_terrain else ()))
    reach = cfg.terrain.tile_size / 2 + spawn_xy_range + 1.25 * v_max * cfg.duration_s
    return max(1, math.ceil(reach / cfg.terrain.tile_size))


class Task(NamedTuple):
    """The robots to simulate, one entry per robot (host numpy arrays ``(N,)``).

    Attributes:
      column: grid column (index into the evaluation grid's columns).
      velocity: m/s, forward command.
      group: index into ``groups``.
      groups: ``(terrain, level, velocity)`` of each group.
      columns: ``(terrain, level)`` of each grid column.
    """

    column: np.ndarray
    velocity: np.ndarray
    group: np.ndarray
    groups: list[tuple[str, int, float]]
    columns: list[tuple[str, int]]


def make_tasks(cfg: EvalConfig) -> Task:
    """Robots for both protocols; the sweep reuses the terrain protocol's robots where the
    (terrain, level, velocity) is the same.

    Args:
      cfg: the evaluation (terrains, levels, sweep, ``num_robots`` per group).

    Returns:
      A :class:`Task`: ``cfg.num_robots`` robots per group, groups in order; grid columns are
      the distinct ``(terrain, level)`` pairs sorted by level, then terrain.
    """
    groups: list[tuple[str, int, float]] = [
        (t, lv, float(cfg.velocity)) for t in cfg.terrains for lv in cfg.levels
    ]
    if cfg.sweep_terrain is not None:
        for lv in cfg.sweep_levels or cfg.levels:
            for v in cfg.sweep_velocities:
                g = (cfg.sweep_terrain, lv, float(v))
                if g not in groups:
                    groups.append(g)
    columns = sorted({(t, lv) for t, lv, _ in groups}, key=lambda c: (c[1], c[0]))
    col_index = {c: i for i, c in enumerate(columns)}
    n = cfg.num_robots
    column = np.repeat([col_index[(t, lv)] for t, lv, _ in groups], n).astype(np.int32)
    velocity = np.repeat([v for _, _, v in groups], n).astype(np.float32)
    group = np.repeat(np.arange(len(groups)), n).astype(np.int32)
    return Task(column, velocity, group, groups, columns)


def set_commands(env: LocomotionEnv, state, velocity: jnp.ndarray,
                 direction: jnp.ndarray | float = 0.0, yaw: jnp.ndarray | float = 0.0,
                 heading: jnp.ndarray | float | None = None):
    """Give freshly reset robots a linear command of ``velocity`` m/s, ``direction`` rad to the
    left of where each one faces (default 0: straight ahead), with no yaw rate (with heading
    commands: the spawn heading, or ``heading``, as the target heading).

    Writes ``W_command`` (in the mode's frame) and the command entries of the first observation
    (the environment recomputes the observation from ``W_command`` at every step after that).

    Args:
      env: the evaluation environment.
      state: batched ``EnvState`` straight from ``reset_at``, leaves ``(N, ...)``.
      velocity: ``(N,)`` m/s.
      direction: ``(N,)`` or scalar rad, in each robot's heading frame at spawn.
      yaw: ``(N,)`` or scalar rad, the robots' spawn headings (default 0: the evaluation
        environment's, ``spawn_yaw_range = 0``).
      heading: ``(N,)`` or scalar rad (world frame), the target heading where the environment
        has heading commands (default ``None``: hold ``yaw``); ignored without them.

    Returns:
      The state with the new commands.
    """
    mode = env.config.commands.mode
    zeros = jnp.zeros_like(velocity)
    B_command = jnp.stack([velocity * jnp.cos(direction), velocity * jnp.sin(direction), zeros],
                          axis=-1)
    W_command = (commands_lib.local_to_world_command(B_command, yaw) if mode == "global"
                 else B_command)
    if env.config.commands.heading is not None:
        # heading commands: the third entry is the target heading; hold the spawn heading
        target = yaw if heading is None else commands_lib.wrap_angle(heading)
        W_command = W_command.at[..., 2].set(jnp.broadcast_to(target, velocity.shape))
    seen = commands_lib.command_observation(
        commands_lib.resolve_heading(W_command, yaw, env.config.commands), yaw, mode)
    seen = seen * jnp.asarray(env.config.obs_scales.command, jnp.float32)
    proprio = state.obs.proprio.at[:, PROPRIO_SLICES["command"]].set(seen)
    return state.replace(W_command=W_command, obs=state.obs._replace(proprio=proprio))


@functools.lru_cache(maxsize=4)
def make_eval_env(base: EnvConfig, cfg: EvalConfig) -> tuple[LocomotionEnv, Task]:
    """The evaluation environment of ``(base, cfg)`` and its robots.

    The environment is :func:`eval_env_config` of ``base`` on
    :func:`jaxloco.terrain.build_eval_grid`'s tiles (spawn headings uniform in ``[-pi, pi]``
    with ``cfg.random_heading``). The last few are kept (``lru_cache``), so evaluating several
    checkpoints of one run builds the grid and the model once.

    Args:
      base: the environment the policy was trained in.
      cfg: the evaluation.

    Returns:
      ``(env, task)``: the :class:`~jaxloco.env.LocomotionEnv` and the :class:`Task` of
      :func:`make_tasks`.
    """
    env_cfg = eval_env_config(base, cfg)
    task = make_tasks(cfg)
    grid = terrain_lib.build_eval_grid(jax.random.PRNGKey(cfg.terrain_seed), cfg.terrain,
                                       task.columns, _rows_needed(cfg, env_cfg.spawn_xy_range))
    if cfg.random_heading:
        env_cfg = dataclasses.replace(env_cfg, spawn_yaw_range=math.pi, spawn_yaw=0.0)
    return LocomotionEnv(env_cfg, grid=grid), task
