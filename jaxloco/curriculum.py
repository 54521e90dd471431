"""The terrain curriculum (legged_gym's rule): which level and column of the grid a robot uses.

A robot's grid column (terrain type) is drawn when it is first reset, with probabilities in
proportion to the column weights (``LocomotionEnv.reset``; legged_gym instead assigns contiguous
blocks of robots, which :func:`assign_types` computes for a batch), and it starts on a random level
up to ``TerrainConfig.max_init_level`` (:func:`initial_levels`). At each reset a robot moves
up a level if it walked farther than half a tile, down if it walked less than half of its
commanded distance (:func:`level_moves`); past the top level it goes to a random level. Levels
here are grid rows: for the training grid, row ``l`` is level ``l``
(``jaxloco.terrain.spawn_origins`` turns rows and columns into spawn points).

What training logs of it, per terrain type (:func:`type_groups` pools the columns of one name,
:func:`stats_by_type` reduces a batch): the mean level of the robots on the type and the share
of its resets promoted and demoted, so that one terrain stuck at a low level shows beside the
others instead of vanishing into the mean over all robots.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import _validate

__all__ = [
    "level_moves",
    "update_levels",
    "assign_types",
    "initial_levels",
    "TypeStats",
    "type_groups",
    "stats_by_type",
]


def level_moves(
    distance_walked: jax.Array, commanded_distance: jax.Array, *, tile_size: float
) -> tuple[jax.Array, jax.Array]:
    """The curriculum's verdict on an episode (legged_gym's rule): up, down or neither.

    ``up = distance_walked > tile_size / 2``; ``down = distance_walked < commanded_distance / 2``
    and not up. :func:`update_levels` applies it; training logs it as the share of resets
    promoted / demoted (a demotion at level 0 counts though the level stays 0, a promotion past
    the top counts though the robot goes to a random level).

    Args:
      distance_walked: ``(...)`` m, xy distance from the spawn point at the episode's end.
      commanded_distance: ``(...)`` m, ``|v_cmd_xy| * episode duration``.
      tile_size: m.

    Returns:
      ``(up, down)``, bool arrays of the broadcast shape ``(...)``, never both true.

    Example:
      >>> up, down = level_moves(jnp.array([5.0, 4.0, 0.5]), 8.0, tile_size=8.0)
      >>> up.tolist(), down.tolist()
      ([True, False, False], [False, False, True])
    """
    walked = jnp.asarray(distance_walked)
    up = walked > tile_size / 2
    down = (walked < 0.5 * jnp.asarray(commanded_distance)) & ~up
    return up, down


def update_levels(
    key: jax.Array,
    levels: jax.Array,
    distance_walked: jax.Array,
    commanded_distance: jax.Array,
    *,
    tile_size: float,
    num_levels: int,
) -> jax.Array:
    """legged_gym's terrain curriculum update, for the robots being reset.

    ``up`` and ``down`` of :func:`level_moves`; ``level + up - down``, clipped at 0; a robot
    reaching ``num_levels`` (past the top) gets a uniform random level in ``[0, num_levels)``.

    Args:
      key: PRNG key for the random levels.
      levels: ``(...)`` int current levels in ``[0, num_levels)``.
      distance_walked: ``(...)`` m, xy distance from the spawn point at the episode's end.
      commanded_distance: ``(...)`` m, ``|v_cmd_xy| * episode duration`` (legged_gym uses the
        full episode length, even after an early termination).
      tile_size: m.
      num_levels: levels in the curriculum (>= 1).

    Returns:
      ``(...)`` int32 new levels (apply them only to the robots being reset, e.g. with
      ``jnp.where(done, new, levels)``).

    Example:
      >>> update_levels(jax.random.key(0), jnp.array([3, 3, 3]), jnp.array([5.0, 4.0, 0.5]),
      ...               jnp.array([8.0, 8.0, 8.0]), tile_size=8.0, num_levels=10)
      Array([4, 3, 2], dtype=int32)
    """
    _validate.positive("update_levels", "tile_size", tile_size)
    if num_levels < 1:
        raise ValueError(f"update_levels: 'num_levels' must be >= 1; got {num_levels}")
    levels = jnp.asarray(levels, jnp.int32)
    walked = jnp.asarray(distance_walked)
    commanded = jnp.asarray(commanded_distance)
    shape = _validate.broadcast_batch(
        "update_levels",
        levels=(levels, 0),
        distance_walked=(walked, 0),
        commanded_distance=(commanded, 0),
    )
    up, down = level_moves(walked, commanded, tile_size=tile_size)
    new = jnp.broadcast_to(levels + up.astype(jnp.int32) - down.astype(jnp.int32), shape)
    random_level = jax.random.randint(key, shape, 0, num_levels, dtype=jnp.int32)
    return jnp.where(new >= num_levels, random_level, jnp.maximum(new, 0))


def assign_types(num_envs: int, proportions: Sequence[float] | jax.Array) -> np.ndarray:
    """Assign robots to grid columns in proportion to the weights, in contiguous blocks
    (legged_gym's ``terrain_types``); deterministic (host function).

    Column ``t`` gets ``round`` of its share by the largest-remainder method, so the counts sum
    to ``num_envs`` and differ from ``num_envs * w_t`` by less than one.

    Args:
      num_envs: number of robots (>= 0).
      proportions: ``(T,)`` non-negative weights (``TerrainGrid.type_weights``).

    Returns:
      ``(num_envs,)`` int32 column of each robot, non-decreasing.

    Example:
      >>> assign_types(5, [0.5, 0.5]).tolist()
      [0, 0, 0, 1, 1]
    """
    w = np.asarray(proportions, np.float64)
    if w.ndim != 1 or w.size == 0 or (w < 0).any() or not w.sum() > 0:
        raise ValueError(
            f"assign_types: argument 'proportions' {w.tolist()} must be a non-empty vector of "
            "weights >= 0 with a positive sum"
        )
    if num_envs < 0:
        raise ValueError(f"assign_types: 'num_envs' must be >= 0; got {num_envs}")
    share = num_envs * w / w.sum()
    counts = np.floor(share).astype(np.int64)
    order = np.argsort(-(share - counts), kind="stable")
    counts[order[: num_envs - counts.sum()]] += 1
    return np.repeat(np.arange(w.size, dtype=np.int32), counts)


def initial_levels(key: jax.Array, shape: Sequence[int], max_init_level: int) -> jax.Array:
    """Starting levels, uniform in ``[0, max_init_level]`` (legged_gym).

    Args:
      key: PRNG key.
      shape: batch shape, e.g. ``(num_envs,)``.
      max_init_level: highest starting level (>= 0).

    Returns:
      ``shape`` int32 levels.
    """
    if max_init_level < 0:
        raise ValueError(f"initial_levels: 'max_init_level' must be >= 0; got {max_init_level}")
    return jax.random.randint(key, tuple(shape), 0, max_init_level + 1, dtype=jnp.int32)


class TypeStats(NamedTuple):
    """The curriculum per terrain type, from :func:`stats_by_type`; ``(K,)`` float32 each, one
    entry per type of :func:`type_groups` (its columns pooled).

    Attributes:
      level: mean level of the samples (robot-steps) on the type; NaN where it has none.
      promoted: share of the type's resets whose verdict was up (:func:`level_moves`); NaN where
        the type had no reset.
      demoted: share of its resets whose verdict was down; NaN where it had no reset.
      samples: number of samples on the type.
      resets: number of its resets (episode ends).
    """

    level: jax.Array
    promoted: jax.Array
    demoted: jax.Array
    samples: jax.Array
    resets: jax.Array


def type_groups(type_names: Sequence[str]) -> tuple[tuple[str, ...], np.ndarray]:
    """The terrain types of a grid's columns, a repeated name pooled (host function).

    Args:
      type_names: ``(C,)`` terrain name of each grid column (``TerrainGrid.type_names``; a name
        may repeat, as in ``TerrainConfig.types``).

    Returns:
      ``(names, group)``: the ``K`` distinct names in the order they first appear, and
      ``(C,)`` int32 ``group[c]``, the index in ``names`` of column ``c``.

    Example:
      >>> names, group = type_groups(["stairs_up", "stones", "stairs_up"])
      >>> names, group.tolist()
      (('stairs_up', 'stones'), [0, 1, 0])
    """
    names = tuple(dict.fromkeys(type_names))
    if not names:
        raise ValueError("type_groups: argument 'type_names' must name at least one column")
    group = np.asarray([names.index(n) for n in type_names], np.int32)
    return names, group


def stats_by_type(
    terrain_type: jax.Array,
    terrain_level: jax.Array,
    reset: jax.Array,
    promoted: jax.Array,
    demoted: jax.Array,
    group: np.ndarray | jax.Array,
    num_groups: int,
) -> TypeStats:
    """The mean level and the shares of resets promoted / demoted per terrain type of a batch.

    Every argument but ``group`` is an array of the same shape ``(...)``, e.g. ``[T, B]``: one
    sample per robot and step. The reduction is one sum over a ``(..., K)`` one-hot mask (no
    loop over robots), so it runs inside ``jit`` at a fixed size.

    Args:
      terrain_type: ``(...)`` int, the grid column of each sample.
      terrain_level: ``(...)`` the level of each sample (int or float).
      reset: ``(...)`` bool or 0 / 1, the sample's episode ended (its robot was reset).
      promoted: ``(...)`` bool or 0 / 1, it ended with the verdict up (counted only where
        ``reset``).
      demoted: ``(...)`` bool or 0 / 1, it ended with the verdict down (only where ``reset``).
      group: ``(C,)`` int, the type of each column (:func:`type_groups`).
      num_groups: ``K``, the number of types (static).

    Returns:
      A :class:`TypeStats` of ``(K,)`` float32 arrays.

    Example:
      >>> s = stats_by_type(jnp.array([0, 1, 2]), jnp.array([1, 4, 3]), jnp.array([1, 1, 0]),
      ...                   jnp.array([1, 0, 0]), jnp.array([0, 1, 0]), np.array([0, 1, 0]), 2)
      >>> s.level.tolist(), s.promoted.tolist(), s.demoted.tolist()
      ([2.0, 4.0], [1.0, 0.0], [0.0, 1.0])
    """
    kind = jnp.take(jnp.asarray(group, jnp.int32), jnp.asarray(terrain_type, jnp.int32))
    mask = (kind[..., None] == jnp.arange(num_groups)).astype(jnp.float32)  # (..., K)
    axes = tuple(range(mask.ndim - 1))

    def total(x):
        return jnp.sum(mask * jnp.asarray(x, jnp.float32)[..., None], axis=axes)

    ended = jnp.asarray(reset, jnp.float32)
    samples = jnp.sum(mask, axis=axes)
    resets = total(ended)

    def share(num, den):
        return jnp.where(den > 0, num / jnp.maximum(den, 1.0), jnp.nan)

    return TypeStats(
        level=share(total(terrain_level), samples),
        promoted=share(total(ended * jnp.asarray(promoted, jnp.float32)), resets),
        demoted=share(total(ended * jnp.asarray(demoted, jnp.float32)), resets),
        samples=samples,
        resets=resets,
    )
