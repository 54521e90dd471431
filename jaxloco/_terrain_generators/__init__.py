"""The sixteen sub-terrain generators of ``jaxloco.terrain`` and the ``TileSpec`` they share.

Generation only: each generator is a pure function of ``(key, difficulty, tile, **params)`` that
returns one tile's ``(n, n)`` heights, m; nothing here knows of the grid, sampling or MuJoCo.
The terrains' geometry is documented in ``jaxloco.terrain``; import the names from there.

Rooms, each importing only those before it: ``_tile`` (``TileSpec``, ``Ramp``, the node geometry
of a tile), ``_geometry`` (cells, draws, platform, noise, gaps: what the generators share),
``_signature`` (the shared signature and its documentation, written once: the ``_generator``
decorator), then the generators by family: ``_surfaces`` (flat, smooth, rough, stairs, discrete),
``_stones`` (the stone lattice and its four variants), ``_footholds`` (beams, pallets, circles,
pits, gaps).
"""

from __future__ import annotations

from collections.abc import Callable
from types import MappingProxyType

import jax

from jaxloco._terrain_generators._footholds import beams, circles, gaps, pallets, pits
from jaxloco._terrain_generators._stones import (
    small_stones,
    stones,
    stones_rough,
    stones_stairs_down,
    stones_stairs_up,
)
from jaxloco._terrain_generators._surfaces import (
    discrete,
    flat,
    rough,
    smooth,
    stairs_down,
    stairs_up,
)
from jaxloco._terrain_generators._tile import _DEFAULT_TILE as _DEFAULT_TILE  # the grid's defaults
from jaxloco._terrain_generators._tile import Ramp, TileSpec, tile_cells

__all__ = [
    "Ramp",
    "TileSpec",
    "tile_cells",
    "flat",
    "smooth",
    "rough",
    "stairs_up",
    "stairs_down",
    "discrete",
    "stones",
    "beams",
    "pallets",
    "circles",
    "small_stones",
    "pits",
    "gaps",
    "stones_rough",
    "stones_stairs_up",
    "stones_stairs_down",
    "Generator",
    "GENERATORS",
    "TRAINING_TYPES",
    "OOD_TYPES",
]

Generator = Callable[..., jax.Array]
"""A generator's type: ``(key, difficulty, tile=TileSpec(), **params) -> (n, n)`` heights, m."""

GENERATORS: MappingProxyType[str, Generator] = MappingProxyType(
    {
        "flat": flat,
        "smooth": smooth,
        "rough": rough,
        "stairs_up": stairs_up,
        "stairs_down": stairs_down,
        "discrete": discrete,
        "stones": stones,
        "beams": beams,
        "pallets": pallets,
        "circles": circles,
        "small_stones": small_stones,
        "pits": pits,
        "gaps": gaps,
        "stones_rough": stones_rough,
        "stones_stairs_up": stones_stairs_up,
        "stones_stairs_down": stones_stairs_down,
    }
)
"""Every terrain by name (read-only)."""

TRAINING_TYPES = ("smooth", "rough", "stairs_up", "stairs_down", "discrete", "stones")
"""The paper's six training terrains, in the order of the curriculum grid's columns."""

OOD_TYPES = (
    "beams",
    "pallets",
    "circles",
    "small_stones",
    "pits",
    "gaps",
    "stones_rough",
    "stones_stairs_up",
    "stones_stairs_down",
)
"""The paper's out-of-domain evaluation terrains (S+R, S+SU, S+SD are the last three)."""
