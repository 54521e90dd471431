"""The curriculum grid of ``jaxloco.terrain``: ``TerrainConfig`` and its presets, and the grid
assembled from the generators' tiles (``build_grid``, the evaluation's ``build_eval_grid``,
``grid_from_heights``, tile look-ups).

Host-side assembly: it calls the generators (one jitted, vmapped function per terrain and tile)
and knows nothing of sampling or MuJoCo. Import the names from ``jaxloco.terrain``.
"""

from __future__ import annotations

import dataclasses
import functools
import zlib
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import _validate
from jaxloco._terrain_generators import (
    _DEFAULT_TILE,
    GENERATORS,
    OOD_TYPES,
    TRAINING_TYPES,
    TileSpec,
    tile_cells,
)

# ---------------------------------------------------------------------------------------------
# Config and presets
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TerrainConfig:
    """One source of truth for the terrain grid and the curriculum.

    Attributes:
      tile_size: side of a square sub-terrain, m (legged_gym: 8).
      num_levels: difficulty levels; level ``L`` has difficulty ``L / (num_levels - 1)``.
      types: terrain names (keys of ``GENERATORS``), one grid column each; a repeated name gives
        another random instance.
      proportions: per column, the weight with which robots are assigned to it (normalised). The
        paper gives none; ours favour its focus, stones.
      horizontal_scale: node spacing, m (``jaxloco.terrain``'s "Pits as built").
      border_size: flat border around the tiles, m (25, legged_gym's): a robot spawned on an
        edge tile 4 m from the tile's edge cannot walk off the world in a 20 s episode at the
        commands' top speed (1.4 m/s), and the height scan sees ground wherever a robot can be.
        ``sample_heights`` clamps to the border height (0) beyond it.
      platform_size: flat spawn platform at each tile's centre, m (legged_gym: 3).
      pit_depth: depth of the sparse terrains' pits below the platform, m.
      base_depth: the MuJoCo heightfield's base thickness below its lowest point, m
        (``size[3]``).
      max_init_level: robots start on levels ``0..max_init_level`` (legged_gym: 5).
    """

    tile_size: float = _DEFAULT_TILE.tile_size
    num_levels: int = 10
    types: tuple[str, ...] = TRAINING_TYPES
    proportions: tuple[float, ...] = (0.1, 0.1, 0.2, 0.2, 0.15, 0.25)
    horizontal_scale: float = _DEFAULT_TILE.horizontal_scale
    border_size: float = 25.0
    platform_size: float = _DEFAULT_TILE.platform_size
    pit_depth: float = _DEFAULT_TILE.pit_depth
    base_depth: float = 1.0
    max_init_level: int = 5

    def __post_init__(self):
        unknown = [t for t in self.types if t not in GENERATORS]
        if unknown:
            raise ValueError(
                f"TerrainConfig: unknown terrain types {unknown}; known: {sorted(GENERATORS)}"
            )
        if len(self.proportions) != len(self.types):
            raise ValueError(
                f"TerrainConfig: 'proportions' has {len(self.proportions)} entries for "
                f"{len(self.types)} types"
            )
        if any(p < 0 for p in self.proportions) or not sum(self.proportions) > 0:
            raise ValueError(
                f"TerrainConfig: 'proportions' {self.proportions} must be >= 0 with a sum > 0"
            )
        if self.num_levels < 1:
            raise ValueError(f"TerrainConfig: 'num_levels' must be >= 1; got {self.num_levels}")
        if not 0 <= self.max_init_level < self.num_levels:
            raise ValueError(
                f"TerrainConfig: 'max_init_level' {self.max_init_level} must be in [0, num_levels)"
            )
        _ = self.tile  # TileSpec checks itself: whole cells, a platform that fits
        b = self.border_size / self.horizontal_scale
        if self.border_size < 0 or abs(b - round(b)) > 1e-6 * max(1.0, b):
            raise ValueError(
                f"TerrainConfig: 'border_size' {self.border_size} must be a non-negative multiple "
                f"of 'horizontal_scale' {self.horizontal_scale}"
            )
        _validate.positive("TerrainConfig", "pit_depth", self.pit_depth)
        _validate.positive("TerrainConfig", "base_depth", self.base_depth)

    @property
    def tile(self) -> TileSpec:
        """The grid's tile: ``TileSpec(tile_size, horizontal_scale, platform_size, pit_depth)``."""
        return TileSpec(self.tile_size, self.horizontal_scale, self.platform_size, self.pit_depth)

    def difficulty(self, level: int) -> float:
        """Difficulty in ``[0, 1]`` of a level."""
        return level / (self.num_levels - 1) if self.num_levels > 1 else 0.0


TRAINING = TerrainConfig()
"""The paper's curriculum: 10 levels x the six training terrains, 8 m tiles, 2 cm cells."""

EVALUATION = TerrainConfig(
    types=TRAINING_TYPES + OOD_TYPES, proportions=(1.0,) * (len(TRAINING_TYPES) + len(OOD_TYPES))
)
"""All training and OOD terrains, equal weights, 10 levels (evaluate one level at a time with
``build_grid(key, EVALUATION, levels=(L,))``)."""

FLAT = TerrainConfig(
    num_levels=1, types=("flat",), proportions=(1.0,), max_init_level=0, horizontal_scale=0.05
)
"""One flat tile, of 5 cm cells: with no pits the finer default buys nothing, and the cell size
changes the contact even on flat ground (a foot touches more prisms at 2 cm: 2-3 active contacts
in MJX instead of 1-2), so flat ground stays what ``policies/flat-mlp`` was trained on."""

TEST = TerrainConfig(
    tile_size=4.0,
    num_levels=3,
    horizontal_scale=0.1,
    border_size=1.0,
    platform_size=1.0,
    max_init_level=1,
)
"""A tiny grid for unit tests: 3 levels x six 4 m tiles of 0.1 m cells (140 x 260 nodes)."""


# ---------------------------------------------------------------------------------------------
# The grid
# ---------------------------------------------------------------------------------------------


def _static(**kwargs):
    """A dataclass field that ``jax.tree_util.register_dataclass`` treats as static (aux data)."""
    return dataclasses.field(metadata={"static": True}, **kwargs)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TerrainGrid:
    """Tiled sub-terrains in one height array, a pytree an environment can carry.

    A frozen dataclass registered as a pytree (the four arrays are its leaves, the rest is static);
    ``grid.replace(heights=...)`` returns a modified copy.

    Attributes:
      heights: ``(Nx, Ny)`` world heights, m; ``heights[i, j]`` is at world
        ``x = origin_xy[0] + i * horizontal_scale``, ``y = origin_xy[1] + j * horizontal_scale``.
      origin_xy: ``(2,)`` world xy of node ``(0, 0)``, m.
      tile_origins: ``(L, T, 3)`` world spawn point of each tile (row ``l`` = ``levels[l]``,
        column ``t`` = ``type_names[t]``): the tile centre and the platform's height, m.
      type_weights: ``(T,)`` column weights (sum 1) for assigning robots to columns.
      horizontal_scale: node spacing, m (static).
      tile_size: side of a tile, m (static).
      border_size: flat border around the tiles, m (static).
      type_names: terrain name of each column (static).
      levels: curriculum level of each row (static).
      num_levels: levels of the curriculum the rows come from (static).
    """

    heights: jax.Array
    origin_xy: jax.Array
    tile_origins: jax.Array
    type_weights: jax.Array
    horizontal_scale: float = _static()
    tile_size: float = _static()
    border_size: float = _static()
    type_names: tuple[str, ...] = _static()
    levels: tuple[int, ...] = _static()
    num_levels: int = _static()

    def replace(self, **changes) -> TerrainGrid:
        """A copy with the given fields replaced (``dataclasses.replace``).

        Args:
          **changes: new values of fields, by name.

        Returns:
          A new ``TerrainGrid``.
        """
        return dataclasses.replace(self, **changes)


def _name_id(name: str) -> int:
    return zlib.crc32(name.encode()) & 0x7FFFFFFF


@functools.lru_cache(maxsize=64)
def _batched_generator(name: str, tile: TileSpec):
    """``(keys (B,), difficulty (B,)) -> (B, n, n)``: terrain ``name`` on ``tile``, jitted."""
    return jax.jit(jax.vmap(functools.partial(GENERATORS[name], tile=tile)))


def tile_key(key: jax.Array, name: str, level: int, copy: int = 0) -> jax.Array:
    """The key ``build_grid`` gives the tile of terrain ``name`` at ``level`` (``copy``-th column
    of that name).

    Args:
      key: the grid's terrain PRNG key.
      name: terrain name (a key of ``GENERATORS``).
      level: difficulty level (the tile's row in a curriculum grid).
      copy: which column of that terrain, counting from 0.

    Returns:
      A PRNG key, shaped like ``key``: ``key`` folded with the name's CRC32, ``copy``, ``level``.
    """
    return jax.random.fold_in(
        jax.random.fold_in(jax.random.fold_in(key, _name_id(name)), copy), level
    )


def build_grid(
    key: jax.Array,
    config: TerrainConfig = TRAINING,
    *,
    types: Sequence[str] | None = None,
    levels: Sequence[int] | None = None,
    proportions: Sequence[float] | None = None,
) -> TerrainGrid:
    """Tile ``levels x types`` sub-terrains into one grid with a flat border (host function).

    Args:
      key: PRNG key; tile ``(level, name)`` uses ``tile_key(key, name, level, copy)``.
      config: tile size, scale, platform, border, pit depth, levels and default types.
      types: column terrain names; default ``config.types``.
      levels: row levels, each in ``[0, config.num_levels)``; default all levels in order.
      proportions: column weights; default ``config.proportions`` when ``types`` is the
        config's, else equal.

    Returns:
      A ``TerrainGrid`` of ``(len(levels) * n + 2 b, len(types) * n + 2 b)`` heights,
      ``n = tile_size / horizontal_scale``, ``b = border_size / horizontal_scale``.

    Example:
      >>> grid = build_grid(jax.random.key(0), TEST)
      >>> grid.heights.shape, grid.tile_origins.shape
      ((140, 260), (3, 6, 3))
    """
    names = tuple(config.types if types is None else types)
    unknown = [t for t in names if t not in GENERATORS]
    if not names or unknown:
        raise ValueError(f"build_grid: unknown or no terrain types {list(names)}")
    rows = tuple(range(config.num_levels)) if levels is None else tuple(int(v) for v in levels)
    if not rows or not all(0 <= v < config.num_levels for v in rows):
        raise ValueError(
            f"build_grid: 'levels' {list(rows)} must be non-empty, each in [0, {config.num_levels})"
        )
    if proportions is None:
        proportions = config.proportions if names == config.types else (1.0,) * len(names)
    weights = np.asarray(proportions, np.float64)
    if weights.shape != (len(names),) or (weights < 0).any() or not weights.sum() > 0:
        raise ValueError(
            f"build_grid: 'proportions' {list(proportions)} must be {len(names)} weights >= 0"
        )
    s = config.horizontal_scale
    n = tile_cells(config.tile_size, s)
    b = round(config.border_size / s)
    difficulty = jnp.asarray([config.difficulty(v) for v in rows], jnp.float32)
    copies: Counter[str] = Counter()
    columns = []
    for name in names:
        keys = jnp.stack([tile_key(key, name, v, copies[name]) for v in rows])
        copies[name] += 1
        gen = _batched_generator(name, config.tile)
        columns.append(gen(keys, difficulty))
    tiles = jnp.stack(columns, axis=1)  # (L, T, n, n)
    num_rows, num_cols = tiles.shape[:2]
    heights = tiles.transpose(0, 2, 1, 3).reshape(num_rows * n, num_cols * n)
    heights = jnp.pad(heights, b, constant_values=0.0)
    centres = (jnp.arange(num_rows)[:, None], jnp.arange(num_cols)[None, :])
    origins = jnp.stack(
        [
            jnp.broadcast_to((centres[0] + 0.5) * config.tile_size, (num_rows, num_cols)),
            jnp.broadcast_to((centres[1] + 0.5) * config.tile_size, (num_rows, num_cols)),
            tiles[:, :, n // 2, n // 2],
        ],
        axis=-1,
    ).astype(jnp.float32)
    return TerrainGrid(
        heights=heights.astype(jnp.float32),
        origin_xy=jnp.full((2,), -config.border_size + s / 2, jnp.float32),
        tile_origins=origins,
        type_weights=jnp.asarray(weights / weights.sum(), jnp.float32),
        horizontal_scale=float(s),
        tile_size=float(config.tile_size),
        border_size=float(config.border_size),
        type_names=names,
        levels=rows,
        num_levels=config.num_levels,
    )


def build_eval_grid(
    key: jax.Array,
    config: TerrainConfig,
    columns: Sequence[tuple[str, int]],
    rows: int,
) -> TerrainGrid:
    """The evaluation's grid: one column per ``(terrain, level)``, ``rows`` copies of its tile
    along +x.

    Tiles are ``build_grid``'s (same key, name and level give the same heights), so a column
    holds one difficulty level however far a robot walks along +x (``jaxloco.evaluation``'s
    protocol and the player's worlds, ``jaxloco.export.build_world_model``, are built on it).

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
        grid = build_grid(key, config, types=names, levels=(level,) * rows)
        blocks.append((names, level, grid))
    # reorder to the requested column order
    by_col = {}
    for names, level, grid in blocks:
        inner = grid.heights[b: grid.heights.shape[0] - b, b: grid.heights.shape[1] - b]
        n = tile_cells(config.tile_size, s)
        for j, name in enumerate(names):
            by_col[(name, level)] = (inner[:, j * n:(j + 1) * n], grid.tile_origins[:, j])
    heights = jnp.concatenate([by_col[c][0] for c in columns], axis=1)
    for j, c in enumerate(columns):
        o = by_col[c][1]
        origins.append(o.at[:, 1].set((j + 0.5) * config.tile_size))
    return TerrainGrid(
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


def grid_from_heights(
    heights: jax.Array,
    *,
    horizontal_scale: float,
    origin_xy: Sequence[float] = (0.0, 0.0),
    spawn_xyz: Sequence[float] | None = None,
) -> TerrainGrid:
    """Wrap any height array (a custom or measured map) as a one-tile ``TerrainGrid``.

    Args:
      heights: ``(Nx, Ny)`` m, ``heights[i, j]`` at ``origin_xy + (i, j) * horizontal_scale``.
      horizontal_scale: node spacing, m.
      origin_xy: world xy of node ``(0, 0)``, m.
      spawn_xyz: the single tile's spawn point; default the array's centre at height 0.

    Returns:
      A grid with one row (level 0) and one column named ``"custom"``; ``tile_size`` is the
      array's larger extent, ``border_size`` 0.
    """
    h = jnp.asarray(heights, jnp.float32)
    if h.ndim != 2 or min(h.shape) < 2:
        raise ValueError(
            f"grid_from_heights: argument 'heights' has shape {h.shape}; expected (Nx, Ny), "
            "each >= 2"
        )
    _validate.positive("grid_from_heights", "horizontal_scale", horizontal_scale)
    origin = jnp.asarray(origin_xy, jnp.float32).reshape(2)
    if spawn_xyz is None:
        centre = origin + (jnp.asarray(h.shape, jnp.float32) - 1) * horizontal_scale / 2
        spawn = jnp.concatenate([centre, jnp.zeros(1)])
    else:
        spawn = jnp.asarray(spawn_xyz, jnp.float32).reshape(3)
    return TerrainGrid(
        heights=h,
        origin_xy=origin,
        tile_origins=spawn.reshape(1, 1, 3),
        type_weights=jnp.ones((1,), jnp.float32),
        horizontal_scale=float(horizontal_scale),
        tile_size=float(max(h.shape) * horizontal_scale),
        border_size=0.0,
        type_names=("custom",),
        levels=(0,),
        num_levels=1,
    )


def tile_heights(grid: TerrainGrid, row: int, col: int) -> jax.Array:
    """The ``(n, n)`` heights of tile ``(row, col)`` (static indices), as its generator made them.

    Args:
      grid: the terrain grid.
      row: tile row (static int, in ``[0, rows)``).
      col: tile column (static int, in ``[0, columns)``).

    Returns:
      ``(n, n)`` heights, m, ``n = tile_cells(grid.tile_size, grid.horizontal_scale)``; a view
      of ``grid.heights`` without the border.

    Raises:
      ValueError: the tile is outside the grid.

    Example:
      >>> grid = build_grid(jax.random.key(0), TEST)
      >>> tile_heights(grid, 2, grid.type_names.index("stones")).shape
      (40, 40)
    """
    n = tile_cells(grid.tile_size, grid.horizontal_scale)
    num_rows, num_cols = grid.tile_origins.shape[:2]
    if not (0 <= row < num_rows and 0 <= col < num_cols):
        raise ValueError(
            f"tile_heights: tile ({row}, {col}) is outside the grid's {num_rows} x {num_cols}"
        )
    b = round(grid.border_size / grid.horizontal_scale)
    return grid.heights[b + row * n : b + (row + 1) * n, b + col * n : b + (col + 1) * n]


def spawn_origins(grid: TerrainGrid, rows: jax.Array, cols: jax.Array) -> jax.Array:
    """World spawn points of tiles: ``grid.tile_origins[rows, cols]``.

    Args:
      grid: the terrain grid.
      rows: ``(...)`` int grid rows (the level for a grid of all levels), clipped into range.
      cols: ``(...)`` int grid columns (terrain types), clipped; broadcasts with ``rows``.

    Returns:
      ``(..., 3)`` tile centre xy and platform height z, m, world frame.
    """
    num_rows, num_cols = grid.tile_origins.shape[:2]
    r = jnp.clip(jnp.asarray(rows), 0, num_rows - 1)
    c = jnp.clip(jnp.asarray(cols), 0, num_cols - 1)
    return grid.tile_origins[r, c]
