"""The tile every generator fills: ``TileSpec`` (public) and its node geometry ``_Tile``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

from jaxloco import _validate

Ramp = tuple[float, float]
"""A parameter linear in difficulty: ``(value at difficulty 0, value at difficulty 1)``."""


def tile_cells(tile_size: float, horizontal_scale: float) -> int:
    """Nodes along one side of a tile: ``tile_size / horizontal_scale``, which must be whole.

    Args:
      tile_size: m, side of the square tile.
      horizontal_scale: m, node spacing.

    Returns:
      ``n``, the tile's nodes per side (>= 2).

    Raises:
      ValueError: a non-positive argument or a tile size that is not a multiple of the scale.
    """
    _validate.positive("tile_cells", "tile_size", tile_size)
    _validate.positive("tile_cells", "horizontal_scale", horizontal_scale)
    n = round(tile_size / horizontal_scale)
    if n < 2 or abs(n * horizontal_scale - tile_size) > 1e-6 * max(1.0, tile_size):
        raise ValueError(
            f"tile_cells: 'tile_size' {tile_size} must be a multiple (>= 2) of "
            f"'horizontal_scale' {horizontal_scale}"
        )
    return n


@dataclass(frozen=True)
class TileSpec:
    """The square tile every generator fills: its size, resolution, spawn platform and pit depth.

    The one argument the sixteen generators share (``gen(key, difficulty, tile, **params)``);
    ``TerrainConfig.tile`` is the grid's. Frozen and hashable, so a jitted generator closes over
    it (``functools.partial(gen, tile=spec)``). Checked when made.

    Attributes:
      tile_size: m, side of the square tile, a whole multiple (>= 2) of ``horizontal_scale``
        (legged_gym: 8).
      horizontal_scale: m, node spacing ``s`` (2 cm, ``jaxloco.terrain``'s "Pits as built");
        the tile has ``n = tile_size / horizontal_scale`` nodes per side.
      platform_size: m, side of the flat spawn platform at the tile's centre, rounded to whole
        cells, at least one cell and at most the tile (legged_gym: 3).
      pit_depth: m, depth of the sparse terrains' pits below the platform.

    Raises:
      ValueError: a tile that is not a whole number of cells, or a platform outside
        ``[one cell, tile_size]``.

    Example:
      >>> TileSpec(tile_size=4.0, horizontal_scale=0.1).cells
      40
    """

    tile_size: float = 8.0
    horizontal_scale: float = 0.02
    platform_size: float = 3.0
    pit_depth: float = 1.0

    def __post_init__(self):
        n = tile_cells(self.tile_size, self.horizontal_scale)
        if not 1 <= round(self.platform_size / self.horizontal_scale) <= n:
            raise ValueError(
                f"TileSpec: 'platform_size' {self.platform_size} must be between one cell and "
                f"'tile_size' {self.tile_size}"
            )

    @property
    def cells(self) -> int:
        """``n``, the tile's nodes per side: ``tile_cells(tile_size, horizontal_scale)``."""
        return tile_cells(self.tile_size, self.horizontal_scale)


_DEFAULT_TILE = TileSpec()
_TILE_FIELDS = tuple(f.name for f in dataclasses.fields(TileSpec))


class _Tile(NamedTuple):
    n: int  # nodes per side
    s: float  # horizontal scale, m
    p0: int  # first platform node (both axes)
    p1: int  # one past the last platform node


def _tile(fn: str, tile: TileSpec) -> _Tile:
    """The node geometry of a (checked) tile spec; ``fn`` names the generator in errors."""
    if not isinstance(tile, TileSpec):
        raise TypeError(f"{fn}: argument 'tile' is a {type(tile).__name__}; expected a TileSpec")
    n = tile.cells
    p = round(tile.platform_size / tile.horizontal_scale)
    p0 = (n - p) // 2
    return _Tile(n, float(tile.horizontal_scale), p0, p0 + p)
