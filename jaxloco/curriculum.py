"""The terrain curriculum (legged_gym's rule): which level and column of the grid a robot uses.

A robot's grid column (terrain type) is drawn when it is first reset, with probabilities in
proportion to the column weights (``LocomotionEnv.reset``; legged_gym instead assigns contiguous
blocks of robots, which :func:`assign_types` computes for a batch), and it starts on a random level
up to ``TerrainConfig.max_init_level`` (:func:`initial_levels`). At each reset a robot moves
up a level if it walked farther than half a tile, down if it walked less than half of its
commanded distance; past the top level it goes to a random level. Levels here are grid rows:
for the training grid, row ``l`` is level ``l`` (``jaxloco.terrain.spawn_origins`` turns rows
and columns into spawn points).
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import _validate

__all__ = ["update_levels", "assign_types", "initial_levels"]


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

    ``up = distance_walked > tile_size / 2``; ``down = distance_walked < commanded_distance / 2``
    and not up; ``level + up - down``, clipped at 0; a robot reaching ``num_levels`` (past the
    top) gets a uniform random level in ``[0, num_levels)``.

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
    up = walked > tile_size / 2
    down = (walked < 0.5 * commanded) & ~up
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
