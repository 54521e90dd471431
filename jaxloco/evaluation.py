"""The paper's evaluation protocol: success, survival, tracking error and power per terrain and
level, and the stones velocity sweep; CSV, Markdown and plots.

Protocol (the paper's section "Evaluation Details"):

* ``"terrain"``: every terrain (the six training ones and the out-of-domain ones) at every
  difficulty level 0..9, each level on its own (the robot never walks onto another level); N
  robots (1000) per terrain and level spawn facing world +x and are commanded 1.0 m/s forward in
  the world frame for 20 s, without domain randomization or observation noise, with the
  deterministic policy (the Gaussian's mean). **success**: the base never touched the terrain
  (the episode never terminated) and the robot ended more than 4 m from its start;
  **survival**: the episode never terminated (base contact, or tilt beyond ``max_tilt``).
* ``"velocity"``: stones at each level, commands 0.1..1.0 m/s; success: no termination and a
  distance of more than half the commanded distance (``v * 20 s / 2``).
* **tracking error** (m/s): mean over robot steps of ``|B_v_cmd_xy - B_v_xy|``
  (``EnvMetrics.tracking_error``); **power** (W): mean of ``EnvMetrics.power``
  (``sum |tau * qdot|``). Only each robot's first episode counts: the environment resets a robot
  inside ``step`` when its episode ends, and everything after that is masked out.

The evaluation grid (:func:`build_eval_grid`): one column per (terrain, level), ``rows`` copies
of that tile along +x (the walking direction), so a robot walks 20 m over one difficulty; the
tiles are those of ``jaxloco.terrain.build_grid`` with the same key (``terrain_seed``; training
uses 0, evaluation 1 by default, i.e. unseen instances of the same terrain families). All
(terrain, level) pairs share one environment and one compiled rollout; robots are simulated in
chunks of ``batch_size``.

Commands: the environment samples ``(v, 0, 0)`` with ``v = EvalConfig.velocity`` (its command
ranges are set to that point); robots of the velocity sweep get their own ``v`` written into
``EnvState.W_command`` and into the command entries of the first observation
(:func:`set_commands`), since ``LocomotionEnv.reset_at`` takes no command.

Example::

    cfg = EvalConfig(terrains=("smooth", "stones"), levels=(0, 5), num_robots=100)
    rows = evaluate_policy(constant_policy("zero"), EnvConfig(), cfg)
    write_csv(rows, "results.csv"); print(markdown_tables(rows))
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import checkpoint, frames
from jaxloco import commands as commands_lib
from jaxloco import rewards as rewards_lib
from jaxloco import terrain as terrain_lib
from jaxloco.config import EnvConfig
from jaxloco.env import LocomotionEnv
from jaxloco.observation import PROPRIO_SLICES
from jaxloco.randomization import NO_RANDOMIZATION

__all__ = [
    "EvalConfig",
    "Policy",
    "RobotOutcome",
    "Task",
    "CSV_COLUMNS",
    "DUMMY_ACTIONS",
    "constant_policy",
    "load_policy",
    "eval_env_config",
    "build_eval_grid",
    "make_tasks",
    "set_commands",
    "make_rollout",
    "run_robots",
    "summarize",
    "evaluate_policy",
    "SWEEP_DIRECTIONS_DEG",
    "direction_sweep",
    "HEADING_OFFSETS_DEG",
    "heading_response",
    "reward_breakdown",
    "write_csv",
    "read_csv",
    "markdown_tables",
    "plot_results",
    "render_gif",
]

CSV_COLUMNS = ("protocol", "method", "terrain", "level", "velocity", "success", "survival",
               "tracking_error", "power", "n")
"""Columns of the results CSV; success and survival are fractions in [0, 1]."""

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


# --------------------------------------------------------------------------------------------
# Policies
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# Environment and grid
# --------------------------------------------------------------------------------------------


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


def build_eval_grid(
    key: jax.Array,
    config: terrain_lib.TerrainConfig,
    columns: Sequence[tuple[str, int]],
    rows: int,
) -> terrain_lib.TerrainGrid:
    """One grid column per ``(terrain, level)``, ``rows`` copies of its tile along +x.

    Tiles are ``build_grid``'s (same key, name and level give the same heights), so a column
    holds one difficulty level however far a robot walks along +x.

    Args:
      key: terrain PRNG key.
      config: tile size, resolution, border, pit depth and ``num_levels`` (for the difficulty).
      columns: ``(terrain name, level)`` per column, in order.
      rows: tiles along x (>= 1).

    Returns:
      A ``TerrainGrid`` with ``tile_origins`` ``(rows, len(columns), 3)``; spawn at row 0.
      ``type_names`` are ``"<terrain>/<level>"``.
    """
    if not columns or rows < 1:
        raise ValueError(f"build_eval_grid: need columns and rows >= 1; got {len(columns)}, "
                         f"{rows}")
    s = config.horizontal_scale
    b = round(config.border_size / s)
    blocks, origins = [], []
    for level in sorted({lv for _, lv in columns}):
        names = [t for t, lv in columns if lv == level]
        grid = terrain_lib.build_grid(key, config, types=names, levels=(level,) * rows)
        blocks.append((names, level, grid))
    # reorder to the requested column order
    by_col = {}
    for names, level, grid in blocks:
        inner = grid.heights[b: grid.heights.shape[0] - b, b: grid.heights.shape[1] - b]
        n = terrain_lib.tile_cells(config.tile_size, s)
        for j, name in enumerate(names):
            by_col[(name, level)] = (inner[:, j * n:(j + 1) * n], grid.tile_origins[:, j])
    heights = jnp.concatenate([by_col[c][0] for c in columns], axis=1)
    for j, c in enumerate(columns):
        o = by_col[c][1]
        origins.append(o.at[:, 1].set((j + 0.5) * config.tile_size))
    return terrain_lib.TerrainGrid(
        heights=jnp.pad(heights, b, constant_values=0.0),
        origin_xy=jnp.full((2,), -config.border_size + s / 2, jnp.float32),
        tile_origins=jnp.stack(origins, axis=1),
        type_weights=jnp.full((len(columns),), 1.0 / len(columns), jnp.float32),
        horizontal_scale=float(s),
        tile_size=float(config.tile_size),
        border_size=float(config.border_size),
        type_names=tuple(f"{t}/{lv}" for t, lv in columns),
        levels=(0,) * rows,
        num_levels=config.num_levels,
    )


# --------------------------------------------------------------------------------------------
# Tasks and the rollout
# --------------------------------------------------------------------------------------------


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


@functools.lru_cache(maxsize=4)
def _eval_env(base: EnvConfig, cfg: EvalConfig) -> tuple[LocomotionEnv, Task]:
    """The evaluation environment for ``(base, cfg)`` (spawn headings uniform in ``[-pi, pi]``
    with ``cfg.random_heading``) and its tasks; the last few are kept (``lru_cache``), so evaluating
    several checkpoints of one run builds the grid and the model once."""
    env_cfg = eval_env_config(base, cfg)
    task = make_tasks(cfg)
    grid = build_eval_grid(jax.random.PRNGKey(cfg.terrain_seed), cfg.terrain, task.columns,
                           _rows_needed(cfg, env_cfg.spawn_xy_range))
    if cfg.random_heading:
        env_cfg = dataclasses.replace(env_cfg, spawn_yaw_range=math.pi, spawn_yaw=0.0)
    return LocomotionEnv(env_cfg, grid=grid), task


@jax.jit
def _reset_one(env: LocomotionEnv, key: jax.Array):
    return env.reset(key)


@jax.jit
def _reset_at_one(env: LocomotionEnv, key: jax.Array, column, row):
    return env.reset_at(key, column, row)


@jax.jit
def _step_one(env: LocomotionEnv, state, action):
    return env.step(state, action)


@functools.partial(jax.jit, static_argnames="apply")
def _act(params, obs, *, apply):
    return apply(params, obs)


def _resolve(policy: Policy | Callable[[Any], Policy], env) -> Policy:
    """A :class:`Policy`, loading it with an observation of ``env`` if it is a loader."""
    if isinstance(policy, Policy):
        return policy
    return policy(_reset_one(env, jax.random.PRNGKey(0)).obs)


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
    env, task = _eval_env(base, cfg)
    policy = _resolve(policy, env)
    rollout = make_rollout(env, policy.apply, env.config.max_episode_steps)
    outcome = run_robots(rollout, policy.params, task, cfg.batch_size, cfg.seed, progress)
    return summarize(outcome, task, cfg, policy.name)


SWEEP_DIRECTIONS_DEG = (0, 45, 90, 135, 180, 270)
"""Command directions of :func:`direction_sweep`, degrees to the left of the robot's heading."""


def direction_sweep(policy: Policy | Callable[[Any], Policy], base: EnvConfig,
                    directions_deg: Sequence[float] = SWEEP_DIRECTIONS_DEG, *,
                    num_robots: int = 16, duration_s: float = 3.0, velocity: float = 1.0,
                    terrain_name: str = "smooth", level: int = 0,
                    random_heading: bool = False, seed: int = 0) -> list[dict]:
    """How a policy walks when commanded in each direction of its own frame (a diagnostic, not
    the paper's protocol, which commands straight ahead only).

    The robots of :func:`eval_env_config` (nominal robot, no noise) spawn on one tile, facing
    +x or, with ``random_heading``, a uniform heading, and get ``velocity`` m/s at
    ``direction`` to the left of their heading (:func:`set_commands`); every direction uses the
    same robot keys. Episodes that end are not followed past their end.

    Args:
      policy: a :class:`Policy` or a loader ``obs_example -> Policy``.
      base: the run's environment config.
      directions_deg: command directions, degrees counter-clockwise from the heading.
      num_robots: robots per direction.
      duration_s: s simulated.
      velocity: m/s, the command's speed.
      terrain_name, level: the tile.
      random_heading: spawn headings uniform in ``[-pi, pi]`` instead of 0.
      seed: seed of the robots' keys.

    Returns:
      One dict per direction: ``direction_deg``; ``path_m``, the mean path length of the base
      (m); ``speed_along`` (m/s), the mean velocity along the commanded direction over the
      second half; ``base_z`` (m, world), the mean base height over the second half;
      ``max_abs_action``, the mean over steps and robots of the largest ``|action|``;
      ``survival``, the fraction of robots whose episode did not end by failure.
    """
    cfg = EvalConfig(terrains=(terrain_name,), levels=(level,), num_robots=num_robots,
                     duration_s=duration_s, velocity=velocity, sweep_terrain=None,
                     batch_size=num_robots, seed=seed, random_heading=random_heading)
    env, _ = _eval_env(base, cfg)
    policy = _resolve(policy, env)
    num_steps = env.config.max_episode_steps
    keys = _robot_keys(seed, np.arange(num_robots))
    rows = []
    for deg in directions_deg:
        out = _sweep_rollout(env, policy.params, keys, jnp.float32(np.deg2rad(deg)),
                             jnp.float32(velocity), apply=policy.apply, num_steps=num_steps)
        rows.append({"direction_deg": float(deg), **{k: float(v) for k, v in out.items()}})
    return rows


def _accumulate_sweep(W_unit, half: int, dt: float):
    def accumulate(acc, t, state, action, alive):
        v = state.data.qvel[:, :2]
        walking = _walking(state, alive)
        late = (t >= half) & walking
        out = (jnp.where(walking, jnp.linalg.norm(v, axis=-1) * dt, 0.0),
               jnp.where(late, jnp.sum(v * W_unit, axis=-1), 0.0),
               jnp.where(late, state.data.qpos[:, 2], 0.0), late.astype(jnp.float32),
               jnp.max(jnp.abs(action), axis=-1))
        return acc, (out, alive & (state.termination > 0))

    return accumulate


@functools.partial(jax.jit, static_argnames=("apply", "num_steps"))
def _sweep_rollout(env, params, keys, direction, velocity, *, apply, num_steps) -> dict:
    """:func:`direction_sweep`'s rollout for one direction (rad) and speed (m/s)."""
    n = keys.shape[0]
    state = jax.vmap(env.reset_at)(keys, jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32))
    yaw0 = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
    state = set_commands(env, state, jnp.full(n, velocity, jnp.float32), direction, yaw0)
    W_unit = state.W_command[:, :2] / velocity
    if env.config.commands.mode == "local":  # the stored command is in the spawn frame
        W_unit = frames.yaw_to_world_xy(W_unit, yaw0)
    accumulate = _accumulate_sweep(W_unit, num_steps // 2, env.config.dt)
    _, ((path, along, z, late, amax), failed) = _first_episode_scan(
        env, apply, params, state, num_steps, accumulate, None)
    count = jnp.maximum(late.sum(), 1.0)
    return dict(path_m=path.sum(0).mean(), speed_along=along.sum() / count,
                base_z=z.sum() / count, max_abs_action=amax.mean(),
                survival=1.0 - failed.any(0).mean())


HEADING_OFFSETS_DEG = (0, 45, 90, 135, 180, -90)
"""Target headings of :func:`heading_response`, degrees to the left of the spawn heading."""


def heading_response(policy: Policy | Callable[[Any], Policy], base: EnvConfig,
                     offsets_deg: Sequence[float] = HEADING_OFFSETS_DEG, *,
                     num_robots: int = 16, duration_s: float = 8.0, velocity: float = 1.0,
                     threshold_deg: float = 15.0, terrain_name: str = "smooth", level: int = 0,
                     random_heading: bool = False, seed: int = 0) -> list[dict]:
    """Whether a policy trained with heading commands turns to a new target heading (a
    diagnostic of the heading habit, RESULTS.md; not the paper's protocol).

    The robots of :func:`eval_env_config` spawn on one tile (facing +x, or a uniform heading
    with ``random_heading``) and get, as after a command resample in training, a target heading
    ``offset`` to the left of their spawn heading and ``velocity`` m/s along it (world frame,
    held): at 180 degrees the command starts straight behind the robot and the heading command
    says turn around. The yaw-rate command is ``clip(heading_gain * error)`` (:func:`jaxloco.
    commands.resolve_heading`; 0.5/s and 1 rad/s in training), so a robot that follows it
    exactly turns through 180 degrees to within 15 in about 5.2 s (1.1 s at the rate's limit,
    then a 2 s time constant). Every offset uses the same robot keys; an episode that ends is
    not followed past its end.

    Args:
      policy: a :class:`Policy` or a loader ``obs_example -> Policy``.
      base: the run's environment config; its commands must have ``heading`` set.
      offsets_deg: target headings, degrees counter-clockwise from the spawn heading.
      num_robots: robots per offset.
      duration_s: s simulated.
      velocity: m/s along the target heading (0: turn on the spot).
      threshold_deg: degrees; a robot has turned once its heading error is at most this.
      terrain_name, level: the tile.
      random_heading: spawn headings uniform in ``[-pi, pi]`` instead of 0.
      seed: seed of the robots' keys.

    Returns:
      One dict per offset: ``offset_deg``; ``final_error_deg``, the mean absolute heading error
      over the last second of the robots still walking (degrees; 0 when none is); ``turned``,
      the fraction of robots whose error was at most ``threshold_deg`` at some step;
      ``time_to_turn_s``, their mean first time to get there (s; ``nan`` when none did);
      ``speed_along``, the mean velocity along the target heading over the last second (m/s);
      ``survival``, the fraction of robots whose episode did not end by failure.

    Raises:
      ValueError: ``base`` has no heading commands, ``duration_s`` is under 1 s, or
        ``velocity`` is negative or not finite.
    """
    if base.commands.heading is None:
        raise ValueError("heading_response: argument 'base' must have heading commands "
                         "(base.commands.heading set); got CommandConfig(heading=None), whose "
                         "policies see a yaw rate and no target heading")
    if not duration_s >= 1.0:
        raise ValueError(f"heading_response: argument 'duration_s' must be >= 1 s (the final "
                         f"error is a mean over the last second); got {duration_s!r}")
    if not (math.isfinite(velocity) and velocity >= 0):
        raise ValueError(f"heading_response: argument 'velocity' must be >= 0 m/s and finite; "
                         f"got {velocity!r}")
    # the environment's own command range is never sampled here (set_commands overwrites the
    # spawn's command), so a standing probe builds it with a nominal 1 m/s
    cfg = EvalConfig(terrains=(terrain_name,), levels=(level,), num_robots=num_robots,
                     duration_s=duration_s, velocity=velocity if velocity > 0 else 1.0,
                     sweep_terrain=None, batch_size=num_robots, seed=seed,
                     random_heading=random_heading)
    env, _ = _eval_env(base, cfg)
    policy = _resolve(policy, env)
    keys = _robot_keys(seed, np.arange(num_robots))
    rows = []
    for deg in offsets_deg:
        out = _heading_rollout(env, policy.params, keys, jnp.float32(np.deg2rad(deg)),
                               jnp.float32(velocity), jnp.float32(np.deg2rad(threshold_deg)),
                               apply=policy.apply, num_steps=env.config.max_episode_steps)
        rows.append({"offset_deg": float(deg), **{k: float(v) for k, v in out.items()}})
    return rows


@functools.partial(jax.jit, static_argnames=("apply", "num_steps"))
def _heading_rollout(env, params, keys, offset, velocity, threshold, *, apply,
                     num_steps) -> dict:
    """:func:`heading_response`'s rollout for one offset (rad), speed (m/s), threshold (rad)."""
    n = keys.shape[0]
    state = jax.vmap(env.reset_at)(keys, jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32))
    yaw0 = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
    target = commands_lib.wrap_angle(yaw0 + offset)
    state = set_commands(env, state, jnp.full(n, velocity, jnp.float32), offset, yaw0, target)
    W_unit = jnp.stack([jnp.cos(target), jnp.sin(target)], axis=-1)
    last = num_steps - max(1, round(1.0 / env.config.dt))

    def accumulate(acc, t, state, action, alive):
        del acc, action
        yaw = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
        error = jnp.abs(commands_lib.wrap_angle(target - yaw))
        along = jnp.sum(state.data.qvel[:, :2] * W_unit, axis=-1)
        walking = _walking(state, alive)
        return None, (error, along, walking, alive & (state.termination > 0), t >= last)

    _, (error, along, walking, failed, late) = _first_episode_scan(
        env, apply, params, state, num_steps, accumulate, None)
    reached = walking & (error <= threshold)  # (T, N)
    turned = reached.any(0)
    first = jnp.argmax(reached, axis=0).astype(jnp.float32) + 1.0  # steps, where turned
    count = jnp.sum(turned)
    end = walking & late[:, None]
    ends = jnp.maximum(end.sum(), 1)
    return dict(
        final_error_deg=jnp.rad2deg(jnp.sum(jnp.where(end, error, 0.0)) / ends),
        turned=turned.mean(),
        time_to_turn_s=jnp.where(count > 0, jnp.sum(jnp.where(turned, first, 0.0))
                                 / jnp.maximum(count, 1) * env.config.dt, jnp.nan),
        speed_along=jnp.sum(jnp.where(end, along, 0.0)) / ends,
        survival=1.0 - failed.any(0).mean(),
    )


def reward_breakdown(policy: Policy | Callable[[Any], Policy], base: EnvConfig,
                     spawn_headings_deg: Sequence[float] = (0.0, 180.0), *,
                     terrain_name: str = "smooth", level: int = 0, num_robots: int = 16,
                     duration_s: float = 10.0, velocity: float = 1.0,
                     seed: int = 0, settle_s: float = 1.0) -> list[dict]:
    """Where the reward goes on one tile of the protocol, walked facing each of several ways, and
    what each foot does there (a diagnostic of why a policy stops, e.g. ahead against backwards;
    not the paper's protocol).

    For each spawn heading the robots of :func:`eval_env_config` (``spawn_heading_deg`` set to
    it) get the protocol's command, ``velocity`` m/s along world +x holding that heading: at 0
    they walk ahead, at 180 backwards, over the same tile. Every heading uses the same robot
    keys; an episode that ends is not followed past its end.

    Args:
      policy: a :class:`Policy` or a loader ``obs_example -> Policy`` (loaded once).
      base: the run's environment config.
      spawn_headings_deg: world headings, degrees counter-clockwise from +x.
      terrain_name, level: the tile.
      num_robots: robots per heading.
      duration_s: s simulated.
      velocity: m/s along +x.
      seed: seed of the robots' keys.
      settle_s: s after the spawn (its drop to the ground) that the foot statistics leave out.

    Returns:
      One dict per heading: ``spawn_heading_deg``; ``distance_m``, the mean distance from the
      spawn when the first episode ended or the time ran out (the protocol's success needs
      4 m); ``tracking_error`` (m/s) and ``power`` (W), means over the steps walked;
      ``survival``, the fraction of robots whose episode did not end by failure; ``reward``,
      the mean reward per step walked; ``terms``, a dict of each weighted reward term's
      mean per step walked (``jaxloco.rewards.RewardTerms`` names, the reward's units: their
      sum is ``reward`` unless the clip at 0 of ``only_positive_rewards`` acts); and ``feet``,
      a dict of ``(4,)`` lists (FR, FL, RR, RL) over the steps walked after ``settle_s``:
      ``air_fraction``, the share of them with the foot out of contact; ``swing_clearance_m``,
      the foot sphere's mean height above the terrain under its centre while out of contact
      (0 for a foot never out of contact); ``peak_clearance_m``, each robot's highest such
      height, averaged over the robots (0 for a robot with no step counted); and
      ``stumble_fraction``, the share of them with the foot's contact force mostly horizontal
      (``jaxloco.rewards.striking_feet``: a foot striking an edge).

    Raises:
      ValueError: ``duration_s`` not above one control step, ``velocity`` not finite and > 0,
        or ``settle_s`` negative or not below ``duration_s``.
    """
    if not (math.isfinite(velocity) and velocity > 0):
        raise ValueError(f"reward_breakdown: argument 'velocity' must be > 0 m/s and finite; "
                         f"got {velocity!r}")
    if not duration_s > base.dt:
        raise ValueError(f"reward_breakdown: argument 'duration_s' must be more than one "
                         f"control step ({base.dt} s); got {duration_s!r}")
    if not 0.0 <= settle_s < duration_s:
        raise ValueError(f"reward_breakdown: argument 'settle_s' must be >= 0 s and below "
                         f"duration_s ({duration_s!r} s); got {settle_s!r}")
    keys = _robot_keys(seed, np.arange(num_robots))
    rows, loaded = [], None
    for deg in spawn_headings_deg:
        cfg = EvalConfig(terrains=(terrain_name,), levels=(level,), num_robots=num_robots,
                         duration_s=duration_s, velocity=velocity, sweep_terrain=None,
                         batch_size=num_robots, seed=seed, spawn_heading_deg=float(deg))
        env, _ = _eval_env(base, cfg)
        if loaded is None:
            loaded = _resolve(policy, env)
        out = _breakdown_rollout(env, loaded.params, keys, jnp.float32(velocity),
                                 jnp.int32(round(settle_s / env.config.dt)),
                                 apply=loaded.apply, num_steps=env.config.max_episode_steps)
        out = jax.device_get(out)
        terms = {k: float(v) for k, v in out.pop("terms").items()}
        feet = {k: [float(x) for x in v] for k, v in out.pop("feet").items()}
        rows.append({"spawn_heading_deg": float(deg), **{k: float(v) for k, v in out.items()},
                     "terms": terms, "feet": feet})
    return rows


class _FootSums(NamedTuple):
    """Per-robot ``(N,)`` step counts and per-robot, per-foot ``(N, 4)`` sums of
    :func:`reward_breakdown`'s foot statistics."""

    steps: jnp.ndarray
    air: jnp.ndarray
    air_clearance: jnp.ndarray
    peak_clearance: jnp.ndarray
    stumble: jnp.ndarray


def _accumulate_feet(env, sums: _FootSums, state, counted) -> _FootSums:
    """``sums`` plus the step that led to ``state`` for the robots of ``counted (N,)``."""
    m = jax.vmap(env.measure)(state)
    clearance = (m.W_feet[..., 2] - env.foot_radius
                 - terrain_lib.sample_heights(env.grid, m.W_feet[..., :2]))
    w = counted.astype(jnp.float32)[:, None]
    air = w * (~m.in_contact).astype(jnp.float32)
    striking = rewards_lib.striking_feet(m.W_f_feet).astype(jnp.float32)
    return _FootSums(
        steps=sums.steps + w[:, 0],
        air=sums.air + air,
        air_clearance=sums.air_clearance + air * clearance,
        peak_clearance=jnp.where(air > 0, jnp.maximum(sums.peak_clearance, clearance),
                                 sums.peak_clearance),
        stumble=sums.stumble + w * striking,
    )


def _foot_statistics(sums: _FootSums) -> dict:
    """The ``feet`` entry of :func:`reward_breakdown` from the summed :class:`_FootSums`."""
    steps = jnp.maximum(sums.steps.sum(), 1.0)
    robots = jnp.maximum(jnp.sum(sums.steps > 0), 1)
    # a peak is only raised by a counted step in the air: robots with none keep their 0
    return dict(air_fraction=sums.air.sum(0) / steps,
                swing_clearance_m=sums.air_clearance.sum(0) / jnp.maximum(sums.air.sum(0), 1.0),
                peak_clearance_m=sums.peak_clearance.sum(0) / robots,
                stumble_fraction=sums.stumble.sum(0) / steps)


@functools.partial(jax.jit, static_argnames=("apply", "num_steps"))
def _breakdown_rollout(env, params, keys, velocity, settle_steps, *, apply, num_steps) -> dict:
    """:func:`reward_breakdown`'s rollout for one spawn heading (that of ``env``)."""
    n = keys.shape[0]
    state = _protocol_commands(env, jax.vmap(env.reset_at)(keys, jnp.zeros(n, jnp.int32),
                                                           jnp.zeros(n, jnp.int32)),
                               jnp.full(n, velocity, jnp.float32))

    def accumulate(acc, t, state, action, active):
        outcome, terms, reward, feet = acc
        outcome, _ = _accumulate_outcome(outcome, t, state, action, active)
        w = active.astype(jnp.float32)
        terms = jax.tree.map(lambda a, v: a + jnp.sum(w * v), terms, state.metrics.reward_terms)
        # the state after an episode's last step is the next spawn: its feet are not counted
        feet = _accumulate_feet(env, feet, state, _walking(state, active) & (t >= settle_steps))
        return (outcome, terms, reward + jnp.sum(w * state.reward), feet), None

    zero, z4 = jnp.float32(0.0), jnp.zeros((n, 4), jnp.float32)
    acc0 = (_no_outcome(n), jax.tree.map(lambda _: zero, state.metrics.reward_terms), zero,
            _FootSums(jnp.zeros(n, jnp.float32), z4, z4, z4, z4))
    (outcome, terms, reward, feet), _ = _first_episode_scan(env, apply, params, state,
                                                            num_steps, accumulate, acc0)
    steps = jnp.maximum(outcome.steps.sum(), 1).astype(jnp.float32)
    return dict(distance_m=outcome.distance.mean(),
                tracking_error=outcome.tracking_error_sum.sum() / steps,
                power=outcome.power_sum.sum() / steps, survival=1.0 - outcome.terminated.mean(),
                reward=reward / steps, terms={k: v / steps for k, v in terms._asdict().items()},
                feet=_foot_statistics(feet))


# --------------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------------


def write_csv(rows: Sequence[dict], path: str | Path) -> None:
    """Write rows with the :data:`CSV_COLUMNS` header.

    Args:
      rows: dicts with (at least) the :data:`CSV_COLUMNS` keys, e.g. from :func:`summarize`.
      path: the CSV file to write (overwritten).
    """
    with Path(path).open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r[k] for k in CSV_COLUMNS})


def read_csv(path: str | Path) -> list[dict]:
    """Read rows written by :func:`write_csv` (numbers as numbers).

    Args:
      path: the CSV file.

    Returns:
      One dict per row, keys :data:`CSV_COLUMNS`; ``level`` and ``n`` int, metrics float.
    """
    with Path(path).open(newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["level"], r["n"] = int(r["level"]), int(r["n"])
        for k in ("velocity", "success", "survival", "tracking_error", "power"):
            r[k] = float(r[k])
    return rows


def _methods(rows) -> list[str]:
    return list(dict.fromkeys(r["method"] for r in rows))


def _mean(rows, key) -> float:
    return float(np.mean([r[key] for r in rows])) if rows else float("nan")


def _table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


PAPER_OVERALL: dict[str, tuple[float, float, float, float]] = {
    "MLP": (58.7, 62.1, 0.268, 69.3),
    "CNN": (69.8, 70.8, 0.249, 60.2),
    "Transformer": (56.8, 57.0, 0.229, 78.7),
    "Attention": (64.2, 68.7, 0.243, 60.2),
    "Ours": (77.0, 78.5, 0.169, 58.5),
}
"""The paper's Table "overall performance" (Isaac Gym, all 15 terrains x levels 0-9, 1000
robots each): success %, survival %, tracking error m/s, power W per method."""


def markdown_tables(rows: Sequence[dict], paper_reference: bool = False) -> str:
    """The paper's tables as Markdown: overall performance, success per terrain, stones by
    level, stones by velocity (rows = methods).

    Overall values are means over all (terrain, level) rows of the ``"terrain"`` protocol (the
    paper's "average success rates of all terrains and all difficulties").

    Args:
      rows: result rows (:data:`CSV_COLUMNS`), any number of methods.
      paper_reference: add the paper's own figures (:data:`PAPER_OVERALL`, rows "paper: ...")
        under the overall table, for comparison (they are over all 15 terrains).

    Returns:
      The Markdown text (success and survival in %, tracking error m/s, power W); sections
      without data are left out.
    """
    methods = _methods(rows)
    terr = [r for r in rows if r["protocol"] == "terrain"]
    sweep = [r for r in rows if r["protocol"] == "velocity"]
    out = ["## Overall performance", ""]
    body = []
    for m in methods:
        mr = [r for r in terr if r["method"] == m]
        body.append([m, f"{100 * _mean(mr, 'success'):.1f}", f"{100 * _mean(mr, 'survival'):.1f}",
                     f"{_mean(mr, 'tracking_error'):.3f}", f"{_mean(mr, 'power'):.1f}"])
    if paper_reference:
        body += [[f"paper: {m}", f"{a:.1f}", f"{b:.1f}", f"{c:.3f}", f"{d:.1f}"]
                 for m, (a, b, c, d) in PAPER_OVERALL.items()]
    out.append(_table(["Method", "Success rate [%] ↑", "Survival rate [%] ↑",
                       "Tracking error [m/s] ↓", "Power [W] ↓"], body))
    terrains = list(dict.fromkeys(r["terrain"] for r in terr))
    if terrains:
        out += ["", "## Success rate per terrain [%] (mean over levels; * out of domain)", ""]
        header = ["Method"] + [t + ("*" if t in terrain_lib.OOD_TYPES else "") for t in terrains]
        body = [[m] + [f"{100 * _mean([r for r in terr if r['method'] == m and r['terrain'] == t], 'success'):.1f}"  # noqa: E501
                       for t in terrains] for m in methods]
        out.append(_table(header, body))
    stones = [r for r in terr if r["terrain"] == "stones"]
    if stones:
        levels = sorted({r["level"] for r in stones})
        out += ["", "## Stones: success rate by level [%]", ""]
        body = [[m] + [f"{100 * _mean([r for r in stones if r['method'] == m and r['level'] == lv], 'success'):.1f}"  # noqa: E501
                       for lv in levels] for m in methods]
        out.append(_table(["Method"] + [str(lv) for lv in levels], body))
    if sweep:
        vels = sorted({r["velocity"] for r in sweep})
        out += ["", f"## {sweep[0]['terrain'].capitalize()}: success rate by commanded velocity "
                "[%] (mean over levels; success = distance > half the commanded)", ""]
        body = [[m] + [f"{100 * _mean([r for r in sweep if r['method'] == m and r['velocity'] == v], 'success'):.1f}"  # noqa: E501
                       for v in vels] for m in methods]
        out.append(_table(["Method"] + [f"{v:g} m/s" for v in vels], body))
    return "\n".join(out) + "\n"


def plot_results(rows: Sequence[dict], path: str | Path) -> None:
    """The paper's success figure as one PNG: (a) success per terrain (bars per method),
    (b) stones success by level, (c) stones success by commanded velocity.

    Builds a ``matplotlib.figure.Figure`` directly, so the caller's pyplot backend and state
    are left alone.

    Args:
      rows: result rows (:data:`CSV_COLUMNS`), any number of methods.
      path: the image file to write.
    """
    import matplotlib.ticker
    from matplotlib.figure import Figure

    methods = _methods(rows)
    terr = [r for r in rows if r["protocol"] == "terrain"]
    sweep = [r for r in rows if r["protocol"] == "velocity"]
    terrains = list(dict.fromkeys(r["terrain"] for r in terr))
    fig = Figure(figsize=(15, 3.8), layout="constrained")
    axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [2.2, 1, 1]})
    width = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        vals = [100 * _mean([r for r in terr if r["method"] == m and r["terrain"] == t],
                            "success") for t in terrains]
        axes[0].bar(np.arange(len(terrains)) + (i - (len(methods) - 1) / 2) * width, vals,
                    width, label=m)
    for j, t in enumerate(terrains):
        if t in terrain_lib.OOD_TYPES:
            axes[0].axvspan(j - 0.5, j + 0.5, color="0.9", zorder=0)
    axes[0].set_xticks(range(len(terrains)), terrains, rotation=45, ha="right")
    axes[0].set_title("(a) success per terrain (grey: out of domain)")
    for m in methods:
        st = sorted((r["level"], r["success"]) for r in terr
                    if r["method"] == m and r["terrain"] == "stones")
        if st:
            axes[1].plot([a for a, _ in st], [100 * b for _, b in st], "o-", label=m)
        sw = [r for r in sweep if r["method"] == m]
        vels = sorted({r["velocity"] for r in sw})
        if vels:
            axes[2].plot(vels, [100 * _mean([r for r in sw if r["velocity"] == v], "success")
                                for v in vels], "o-", label=m)
    axes[1].xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    axes[1].set_xlabel("stones difficulty level")
    axes[1].set_title("(b) stones, by level")
    axes[2].set_xlabel("commanded velocity (m/s)")
    axes[2].set_title("(c) stones, by velocity")
    for ax in axes:
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.savefig(path, dpi=110)


# --------------------------------------------------------------------------------------------
# Video (optional)
# --------------------------------------------------------------------------------------------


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
    env, _ = _eval_env(base, cfg)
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
