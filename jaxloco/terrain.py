"""Terrain: sub-terrain generators, the curriculum grid, height sampling and MuJoCo heightfields.

Everything here is world-frame (``W_``) geometry in metres, except ``height_scan``'s output, which
is in the yaw-aligned base frame ``Y_`` (see ``jaxloco.frames``). The level update rule lives in
``jaxloco.curriculum`` (``update_levels`` is re-exported here).

Sub-terrain generators
----------------------
A generator is a pure function ``gen(key, difficulty, tile=TileSpec(), **params) -> (n, n)``
float32 heights, m. ``tile`` (a ``TileSpec``, the same for every generator) holds ``tile_size``,
``horizontal_scale``, ``platform_size`` and ``pit_depth``; ``n = tile_size / horizontal_scale``.
(The older form, those four as keywords, still works and warns.) ``difficulty`` is a scalar in
``[0, 1]`` (clipped), level ``L`` of ``0..9`` being ``L / 9``; it may be traced (one compilation
serves every level). Node ``(a, b)`` of a tile
sits at the centre of its ``horizontal_scale``-wide pixel, local coordinates
``((a - (n - 1) / 2) * s, (b - (n - 1) / 2) * s)`` from the tile centre, ``a`` along +x. Every
generator keeps a flat square platform of ``platform_size`` (legged_gym: 3 m) at the tile centre,
the spawn point. A parameter written ``(v0, v1)`` is the value at difficulty 0 and at difficulty 1,
linear in between. Lengths that define a feature (stone, gap, step, beam, slot) are rounded to whole
cells (half up) the way legged_gym counts pixels; a gap or slot is at least one cell.

Training terrains (the paper's six; legged_gym's parameters; ``d`` = difficulty):

==============  =========================================  ========================================
name            geometry                                   grows with difficulty
==============  =========================================  ========================================
``smooth``      pyramid slope, hill or valley (the key's   slope 0 -> 0.4 (rise / run)
                coin), flat top/bottom = the platform
``rough``       ``smooth``'s slope plus uniform noise on   slope 0 -> 0.4; noise half-range
                a 0.2 m lattice, 5 mm steps, bilinear      0.025 -> 0.075 m (legged_gym: 0.05 at
                                                           every level)
``stairs_up``   pyramid of 0.31 m steps (0.30 m at 5 cm    step height 0.05 + 0.18 d m
                cells), platform lowest: walking out climbs
``stairs_down`` the same, platform highest                 step height 0.05 + 0.18 d m
``discrete``    20 rectangles of 1-2 m, heights from       h = 0.05 + 0.2 d m
                {-h, -h/2, h/2, h}
``stones``      square stones on a lattice over a pit of   the paper's table: size 0.92 -> 0.40,
                ``pit_depth`` (reading below)              gap 0.025 -> 0.20, shift 0 -> 0.10,
                                                           height 0.01 -> 0.10 m
==============  =========================================  ========================================

Out-of-domain evaluation terrains (the paper names them but gives no parameters; ours):

======================  ====================================  ====================================
name                    geometry                              grows with difficulty
======================  ====================================  ====================================
``beams``               parallel beams along x, 1.0 m apart,  width 0.50 -> 0.20 m; each beam's
                        one on the tile's centre line, over   top uniform in +-(0 -> 0.05) m
                        a pit of ``pit_depth``
``pallets``             0.8 m (x) x 1.2 m (y) pallets, top    board 0.15 -> 0.10, slot
                        boards along y; slots and the space   0.05 -> 0.15, spacing 0.05 -> 0.20 m;
                        between pallets drop to the ground    top 0.144 m + U(0, 0 -> 0.144) m
                        (the platform's level)                per pallet
``circles``             disc stones on a square lattice over  diameter 0.60 -> 0.30, edge gap
                        a pit of ``pit_depth``, whole cells,  0.05 -> 0.20, centre jitter
                        gaps at least one cell                0 -> 0.05, top +-(0.01 -> 0.08) m
``small_stones``        the stones lattice, smaller, denser   size 0.30 -> 0.15, gap 0.05 -> 0.15,
                                                              shift 0 -> 0.05, height 0.01 -> 0.05
``pits``                one square hole per 1 m lattice       hole 0.10 -> 0.50 m, depth
                        cell, jittered, holes kept apart      0.2 -> 1.0 m
``gaps``                concentric square trenches from the   width 0.05 -> 0.30 m, 1.0 m of
                        platform edge out, ``pit_depth`` deep ground between trenches
``stones_rough`` S+R    ``stones`` with ``rough``'s noise on  the table; noise 0.025 -> 0.075 m
                        the stone tops
``stones_stairs_up``    ``stones``, each ring of stones       the table; step 0.05 + 0.18 d m
S+SU                    around the platform one step higher
``stones_stairs_down``  one step lower per ring               the table; step 0.05 + 0.18 d m
S+SD
``flat``                zero everywhere                       nothing
======================  ====================================  ====================================

Reading of the stones table (the paper's Table "Parameters of the stone terrain"): *size* is the
side of a square stone; *gap* the free space between neighbouring stones, along x between rows and
along y within a row; *max. shift* the largest offset of a row of stones along y from the aligned
lattice (each row draws an offset uniformly in whole cells from ``[-shift, shift]``), which
staggers the rows and keeps every gap exact (legged_gym's stepping stones likewise offset each row
by a random amount); *max. height* the largest deviation of a stone's top from the platform's
level: each stone's top is uniform in ``[-height, height]``. Between stones lies a pit
``pit_depth`` (1 m) below the platform. The lattice puts one stone on the tile centre; the
platform is overlaid on the stones it covers.

Resolution. The default ``horizontal_scale`` is 0.05 m. MJX collides a geom with the
``(ceil(2 r / s) + 1)^2`` cells under its bounding radius ``r``: for a 2 cm foot sphere that is
2 x 2 cells at 0.1 m and at 0.05 m but 3 x 3 at 0.025 m (2.25 x the prisms); for a 0.12 m calf
capsule 36 cells at 0.05 m, 121 at 0.025 m; the grid itself is 4 x larger at 0.025 m.
Measured on CPU (``bench/results/terrain.md``): MJX's collision of four 2 cm feet with the
heightfield takes the same time at 0.1 and 0.05 m and 2.1 x at 0.025 m, a few per cent of a whole
MJX step either way. At 0.05 m the table rounds to whole cells: level 0 is stones of 18 cells
(0.90 m) with a 1-cell gap (0.05 m: 2.5 cm rounds up to one cell below the stone tops, so a gap
is always present), level 9 is exactly 8 / 4 / 2 cells (0.40 / 0.20 / 0.10 m).
``horizontal_scale = 0.025`` represents level 0 (37 / 1 cells) almost exactly. MuJoCo
triangulates each cell, so a wall between a stone node and a pit node is a slope one cell wide: the
hole is ``(gap + s)`` wide at the stone tops, ``gap`` wide half-way down and ``(gap - s)`` at the
bottom (Isaac Gym's trimesh made such walls vertical).

Narrow gaps. A gap narrower than a foot (``narrow_gap`` = 0.04 m, the A1's foot diameter; the
table's levels 0 and 1) is not a pit for the foot: in the paper (vertical walls, exact widths) a
2 cm foot cannot enter a 2.5 cm gap, and level 0 is nearly flat. A one-cell gap 1 m deep becomes,
once triangulated, a V-groove 10 cm wide at the top into which a foot sphere wedges deeply. So
the nodes of a gap narrower than ``narrow_gap`` lie only ``narrow_gap_depth`` (1 cm) below the
lowest stone top around them (the 3 x 3 neighbourhood); wider gaps keep the pit.

The grid
--------
``build_grid`` tiles ``levels x types`` sub-terrains, legged_gym style: axis 0 (x) runs over the
levels, axis 1 (y) over the types, ``tile_size`` each, inside a flat border of ``border_size`` at
height 0 (the height every tile edge of the training terrains has). Tile ``(l, t)`` has its centre
at world ``((l + 0.5) * tile_size, (t + 0.5) * tile_size)``. Index convention: ``heights[i, j]`` is
the world height at ``x = origin_xy[0] + i * s``, ``y = origin_xy[1] + j * s``; with the half-cell
node placement, ``origin_xy = -border_size + s / 2``. legged_gym spreads the types over 20
columns in proportion; here each type has one column (robots never touch each other, in MJX as
in legged_gym's per-robot collision groups, so many may share a tile), ``proportions`` weight the
assignment of robots to columns (``jaxloco.curriculum.assign_types``), and a name repeated in
``types`` adds another random instance. A tile depends only on ``(key, type name, level)`` (and
the copy number of a repeated name), so an evaluation grid of chosen types and levels has the
same tiles as the training grid built from the same key.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
import zlib
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import _validate
from jaxloco.curriculum import update_levels
from jaxloco.frames import yaw_to_world_xy

__all__ = [
    "Ramp",
    "TileSpec",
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
    "GENERATORS",
    "TRAINING_TYPES",
    "OOD_TYPES",
    "TerrainConfig",
    "TRAINING",
    "EVALUATION",
    "FLAT",
    "TEST",
    "TerrainGrid",
    "build_grid",
    "grid_from_heights",
    "tile_key",
    "tile_cells",
    "tile_heights",
    "spawn_origins",
    "sample_heights",
    "height_scan",
    "HField",
    "to_hfield",
    "add_hfield_to_spec",
    "hfield_mjcf",
    "write_hfield_data",
    "update_levels",
]

Ramp = tuple[float, float]
"""A parameter linear in difficulty: ``(value at difficulty 0, value at difficulty 1)``."""

_EPS_CELLS = 1e-4  # makes the half-up rounding of lengths to cells immune to float32 error


# ---------------------------------------------------------------------------------------------
# Helpers shared by the generators
# ---------------------------------------------------------------------------------------------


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
      horizontal_scale: m, node spacing ``s``; the tile has ``n = tile_size / horizontal_scale``
        nodes per side (the module docstring's "Resolution").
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
    horizontal_scale: float = 0.05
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


def _accepts_tile_keywords(gen: Callable[..., jax.Array]) -> Callable[..., jax.Array]:
    """Let ``gen`` also take the tile's fields as keywords, the generators' signature before
    ``TileSpec`` (``stones(key, d, tile_size=4.0)``): they replace those fields of ``tile``, with
    a ``DeprecationWarning``."""

    @functools.wraps(gen)
    def with_tile_keywords(key, difficulty, tile: TileSpec = _DEFAULT_TILE, **params):
        fields = {k: params.pop(k) for k in _TILE_FIELDS if k in params}
        if fields:
            warnings.warn(
                f"{gen.__name__}: the keywords {', '.join(fields)} are deprecated; pass "
                f"tile=TileSpec({', '.join(f'{k}=...' for k in fields)})",
                DeprecationWarning,
                stacklevel=2,
            )
            tile = dataclasses.replace(tile, **fields)
        return gen(key, difficulty, tile, **params)

    return with_tile_keywords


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


def _lerp(ramp: Ramp, d: jax.Array) -> jax.Array:
    return ramp[0] + (ramp[1] - ramp[0]) * d


def _cells(length: jax.Array, s: float, minimum: int) -> jax.Array:
    """A length in whole cells, rounded half up, at least ``minimum`` (traceable)."""
    k = jnp.floor(jnp.asarray(length) / s + 0.5 + _EPS_CELLS).astype(jnp.int32)
    return jnp.maximum(k, minimum)


def _static_cells(length: float, s: float, minimum: int) -> int:
    return max(minimum, math.floor(length / s + 0.5 + _EPS_CELLS))


def _clip_difficulty(difficulty) -> jax.Array:
    return jnp.clip(jnp.asarray(difficulty, jnp.float32), 0.0, 1.0)


def _axis(n: int) -> jax.Array:
    return jnp.arange(n, dtype=jnp.int32)


def _platform_distance(t: _Tile) -> jax.Array:
    """``(n, n)`` Chebyshev distance in cells from the platform (0 on it, 1 just outside)."""
    i = _axis(t.n)
    dist = jnp.maximum(jnp.maximum(t.p0 - i, i - (t.p1 - 1)), 0)
    return jnp.maximum(dist[:, None], dist[None, :])


def _platform_mask(t: _Tile) -> jax.Array:
    return _platform_distance(t) == 0


def _edge_distance(t: _Tile) -> jax.Array:
    """``(n, n)`` cells from the tile's outermost ring of nodes (0 on it)."""
    i = _axis(t.n)
    e = jnp.minimum(i, t.n - 1 - i)
    return jnp.minimum(e[:, None], e[None, :])


def _with_platform(t: _Tile, h: jax.Array, level: float | jax.Array = 0.0) -> jax.Array:
    return jnp.where(_platform_mask(t), level, h).astype(jnp.float32)


def _bilerp_table(table: jax.Array, fi: jax.Array, fj: jax.Array) -> jax.Array:
    """Bilinear interpolation in ``table (A, B)`` at continuous indices (already in range)."""
    i0 = jnp.clip(jnp.floor(fi).astype(jnp.int32), 0, table.shape[0] - 2)
    j0 = jnp.clip(jnp.floor(fj).astype(jnp.int32), 0, table.shape[1] - 2)
    tx, ty = fi - i0, fj - j0
    h00, h10 = table[i0, j0], table[i0 + 1, j0]
    h01, h11 = table[i0, j0 + 1], table[i0 + 1, j0 + 1]
    return (1 - tx) * (1 - ty) * h00 + tx * (1 - ty) * h10 + (1 - tx) * ty * h01 + tx * ty * h11


def _draw(key: jax.Array, *shapes: tuple[int, ...]) -> list[jax.Array]:
    """Uniform ``[0, 1)`` arrays of the given shapes from a single draw (one random-number kernel
    per generator keeps compilation short)."""
    sizes = [math.prod(sh) for sh in shapes]
    u = jax.random.uniform(key, (sum(sizes),))
    out, start = [], 0
    for sh, k in zip(shapes, sizes, strict=True):
        out.append(u[start : start + k].reshape(sh))
        start += k
    return out


def _randint(u: jax.Array, lo, hi) -> jax.Array:
    """Integers uniform in ``[lo, hi]`` (inclusive, may be traced) from uniforms ``u``."""
    k = jnp.floor(u * (hi - lo + 1)).astype(jnp.int32)
    return lo + jnp.clip(k, 0, hi - lo)


def _signed(u: jax.Array) -> jax.Array:
    return 2.0 * u - 1.0


def _noise_shape(t: _Tile, lattice: float) -> tuple[int, int]:
    m = (t.n - 1) // max(1, round(lattice / t.s)) + 2
    return (m, m)


def _noise(u: jax.Array, t: _Tile, amplitude: jax.Array, lattice: float, step: float) -> jax.Array:
    """legged_gym's ``random_uniform_terrain`` from uniforms ``u`` of ``_noise_shape``: values in
    ``[-amplitude, amplitude]`` quantised to ``step`` on a ``lattice``-spaced grid, bilinear
    between (``(n, n)``, m)."""
    q = max(1, round(lattice / t.s))
    table = jnp.round(_signed(u) * amplitude / step) * step
    f = jnp.arange(t.n, dtype=jnp.float32) / q
    return _bilerp_table(table, f[:, None], f[None, :])


def _pyramid_slope(t: _Tile, slope: jax.Array, sign: jax.Array) -> jax.Array:
    """Height rising ``slope`` per metre from 0 at the tile's edge nodes to the platform."""
    return sign * slope * t.s * jnp.minimum(_edge_distance(t), t.p0).astype(jnp.float32)


def _random_sign(u: jax.Array) -> jax.Array:
    return jnp.where(u < 0.5, 1.0, -1.0)


def _stairs_index(t: _Tile, step_width: float) -> jax.Array:
    """``(n, n)`` number of steps between the tile edge and each node (constant on the platform)."""
    w = _static_cells(step_width, t.s, 1)
    return jnp.minimum(_edge_distance(t) // w, t.p0 // w)


class _Lattice(NamedTuple):
    on: jax.Array  # (n, n) bool: node on a stone
    top: jax.Array  # (n, n) m: the node's stone's top above the platform (also off stones)
    ring: jax.Array  # (n, n) int: lattice Chebyshev distance of that stone from the centre


def _lattice_half(t: _Tile, size: Ramp, gap: Ramp) -> int:
    """Lattice indices ``-half..half`` cover the tile for every difficulty."""
    min_pitch = max(2, math.floor(min(size[0] + gap[0], size[1] + gap[1]) / t.s) - 1)
    return t.n // min_pitch + 2


def _lattice_shapes(half: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    return (2 * half + 1,), (2 * half + 1, 2 * half + 1)


def _stone_lattice(
    u_shift: jax.Array,
    u_top: jax.Array,
    t: _Tile,
    d: jax.Array,
    size: Ramp,
    gap: Ramp,
    shift: Ramp,
    height: Ramp,
) -> _Lattice:
    """Square stones on a lattice whose rows (bands along x) are offset along y; the uniforms
    have the shapes ``_lattice_shapes(_lattice_half(t, size, gap))``."""
    ns = _cells(_lerp(size, d), t.s, 1)
    ng = _cells(_lerp(gap, d), t.s, 1)
    nsh = _cells(_lerp(shift, d), t.s, 0)
    pitch = ns + ng
    half = (u_shift.shape[0] - 1) // 2
    shifts = _randint(u_shift, -nsh, nsh)
    tops = _signed(u_top) * _lerp(height, d)

    i = _axis(t.n)
    c0 = (t.n - ns) // 2  # the centre stone covers nodes c0 .. c0 + ns - 1
    row = jnp.floor_divide(i - c0, pitch)
    on_x = (i - c0 - row * pitch) < ns
    row_ix = jnp.clip(row + half, 0, 2 * half)
    jj = i[None, :] - c0 - shifts[row_ix][:, None]
    col = jnp.floor_divide(jj, pitch)
    on_y = (jj - col * pitch) < ns
    col_ix = jnp.clip(col + half, 0, 2 * half)
    ring = jnp.maximum(jnp.abs(row)[:, None], jnp.abs(col))
    return _Lattice(on_x[:, None] & on_y, tops[row_ix[:, None], col_ix], ring)


# ---------------------------------------------------------------------------------------------
# Generators: gen(key, difficulty, tile, **params) -> (n, n) float32 heights, m,
# n = tile.cells = tile.tile_size / tile.horizontal_scale.
# ---------------------------------------------------------------------------------------------


@_accepts_tile_keywords
def flat(key: jax.Array, difficulty, tile: TileSpec = _DEFAULT_TILE) -> jax.Array:
    """Zero height everywhere (key and difficulty unused).

    Args:
      key: PRNG key (unused).
      difficulty: scalar (unused).
      tile: the tile's size, resolution and platform (``TileSpec``; it has no pits).

    Returns:
      ``(n, n)`` zeros, m.

    Example:
      >>> flat(jax.random.key(0), 0.0, TileSpec(1.0, 0.5, platform_size=0.5)).shape
      (2, 2)
    """
    t = _tile("flat", tile)
    return jnp.zeros((t.n, t.n), jnp.float32)


@_accepts_tile_keywords
def smooth(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    slope: Ramp = (0.0, 0.4),
) -> jax.Array:
    """A pyramid slope: 0 at the tile's edge, rising (hill) or falling (valley, the key's coin)
    ``slope`` m per m to the flat platform. legged_gym's ``pyramid_sloped_terrain`` with a true
    constant slope.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution and platform (``TileSpec``; it has no pits).
      slope: m per m, the pyramid's slope magnitude.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("smooth", tile)
    d = _clip_difficulty(difficulty)
    (u,) = _draw(key, ())
    return _pyramid_slope(t, _lerp(slope, d), _random_sign(u)).astype(jnp.float32)


@_accepts_tile_keywords
def rough(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    slope: Ramp = (0.0, 0.4),
    amplitude: Ramp = (0.025, 0.075),
    lattice: float = 0.2,
    step: float = 0.005,
) -> jax.Array:
    """legged_gym's rough slope: ``smooth`` plus uniform noise in ``[-amplitude, amplitude]`` m
    drawn on a ``lattice``-spaced grid in multiples of ``step`` and bilinear between; none on
    the platform.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution and platform (``TileSpec``; it has no pits).
      slope: m per m, the pyramid's slope magnitude (as ``smooth``).
      amplitude: m, half-range of the noise.
      lattice: m, spacing of the noise's nodes.
      step: m, the noise is a multiple of it.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("rough", tile)
    d = _clip_difficulty(difficulty)
    u_sign, u_noise = _draw(key, (), _noise_shape(t, lattice))
    base = _pyramid_slope(t, _lerp(slope, d), _random_sign(u_sign))
    noise = _noise(u_noise, t, _lerp(amplitude, d), lattice, step)
    return base + jnp.where(_platform_mask(t), 0.0, noise).astype(jnp.float32)


def _stairs(fn, sign, difficulty, tile, step_width, height):
    t = _tile(fn, tile)
    d = _clip_difficulty(difficulty)
    k = _stairs_index(t, step_width)
    return (sign * _lerp(height, d) * k).astype(jnp.float32)


@_accepts_tile_keywords
def stairs_up(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    step_width: float = 0.31,
    step_height: Ramp = (0.05, 0.23),
) -> jax.Array:
    """Pyramid stairs climbing from the platform (lowest) to the tile's edge (height 0).

    Steps are ``step_width`` rounded to whole cells wide and ``step_height`` high; as many as fit
    outside the platform (legged_gym's ``pyramid_stairs_terrain`` with a negative step).

    Args:
      key: PRNG key (unused).
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution and platform (``TileSpec``; it has no pits).
      step_width: m, tread width (rounded to whole cells).
      step_height: m, riser height.

    Returns:
      ``(n, n)`` heights, m (``<= 0``).
    """
    return _stairs("stairs_up", -1.0, difficulty, tile, step_width, step_height)


@_accepts_tile_keywords
def stairs_down(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    step_width: float = 0.31,
    step_height: Ramp = (0.05, 0.23),
) -> jax.Array:
    """Pyramid stairs descending from the platform (highest) to the tile's edge (height 0).

    Args:
      key: PRNG key (unused).
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution and platform (``TileSpec``; it has no pits).
      step_width: m, tread width (rounded to whole cells).
      step_height: m, riser height.

    Returns:
      ``(n, n)`` heights, m (``>= 0``).
    """
    return _stairs("stairs_down", 1.0, difficulty, tile, step_width, step_height)


@_accepts_tile_keywords
def discrete(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    height: Ramp = (0.05, 0.25),
    num_rects: int = 20,
    rect_size_range: tuple[float, float] = (1.0, 2.0),
) -> jax.Array:
    """legged_gym's discrete obstacles: ``num_rects`` axis-aligned rectangles with sides uniform
    in ``rect_size_range`` m, heights drawn from ``{-h, -h/2, h/2, h}``, later ones painted over
    earlier ones, on ground at 0.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution and platform (``TileSpec``; it has no pits).
      height: m, the obstacle height ``h``.
      num_rects: number of rectangles.
      rect_size_range: ``(min, max)`` m, side lengths (rounded to whole cells).

    Returns:
      ``(n, n)`` heights, m, within ``[-h, h]``.
    """
    t = _tile("discrete", tile)
    d = _clip_difficulty(difficulty)
    h = _lerp(height, d)
    u_size, u_pos, u_h = _draw(key, (num_rects, 2), (num_rects, 2), (num_rects,))
    lo, hi = (min(t.n, max(1, round(v / t.s))) for v in rect_size_range)
    sizes = _randint(u_size, lo, max(lo, hi))
    starts = _randint(u_pos, 0, t.n - sizes)
    levels = jnp.array([-1.0, -0.5, 0.5, 1.0]) * h
    rect_h = levels[_randint(u_h, 0, 3)]
    i = _axis(t.n)
    in_x = (i[None, :] >= starts[:, :1]) & (i[None, :] < starts[:, :1] + sizes[:, :1])
    in_y = (i[None, :] >= starts[:, 1:]) & (i[None, :] < starts[:, 1:] + sizes[:, 1:])
    inside = in_x[:, :, None] & in_y[:, None, :]  # (R, n, n)
    last = jnp.max(jnp.where(inside, jnp.arange(num_rects)[:, None, None], -1), axis=0)
    out = jnp.where(last >= 0, rect_h[jnp.maximum(last, 0)], 0.0)
    return _with_platform(t, out)


_PAPER_STONES = MappingProxyType(
    dict(size=(0.92, 0.40), gap=(0.025, 0.20), shift=(0.0, 0.10), height=(0.01, 0.10))
)
# The paper's stones table, m: ``stones``' defaults and the stones of S+R, S+SU and S+SD.


@_accepts_tile_keywords
def stones(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    size: Ramp = _PAPER_STONES["size"],
    gap: Ramp = _PAPER_STONES["gap"],
    shift: Ramp = _PAPER_STONES["shift"],
    height: Ramp = _PAPER_STONES["height"],
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """The paper's stepping stones (its table by default; the module docstring has our reading).

    Square stones ``size`` m wide, ``gap`` m apart (both rounded half up to whole cells, the gap
    to at least one), rows along y offset by whole cells uniform in ``[-shift, shift]``, tops
    uniform in ``[-height, height]``, over a pit at ``-tile.pit_depth``; a gap narrower than
    ``narrow_gap`` (before rounding) is only ``narrow_gap_depth`` deep (module docstring).

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      size: m, stone width.
      gap: m, gap between stones.
      shift: m, the largest row offset.
      height: m, half-range of the stone tops.
      narrow_gap: m, gaps narrower than this (a foot's diameter) are shallow, not pits.
      narrow_gap_depth: m, depth of a narrow gap below the lowest stone top around it.

    Returns:
      ``(n, n)`` heights, m.

    Example:
      >>> h = stones(jax.random.key(0), 9 / 9)  # level 9: 8-cell stones, 4-cell gaps at 5 cm
    """
    t = _tile("stones", tile)
    d = _clip_difficulty(difficulty)
    u_shift, u_top = _draw(key, *_lattice_shapes(_lattice_half(t, size, gap)))
    lat = _stone_lattice(u_shift, u_top, t, d, size, gap, shift, height)
    floor = _gap_floor(lat, _lerp(gap, d) < narrow_gap, narrow_gap_depth, tile.pit_depth)
    return _with_platform(t, jnp.where(lat.on, lat.top, floor))


def _gap_floor(lat: _Lattice, narrow: jax.Array, depth: float, pit_depth: float) -> jax.Array:
    """``(n, n)`` m: the floor of the gaps: ``depth`` below the lowest stone top in each node's
    3 x 3 neighbourhood where ``narrow`` (a traced bool), else (or with no stone around) the pit.
    """
    tops = jnp.where(lat.on, lat.top, jnp.inf)
    lowest = jax.lax.reduce_window(tops, jnp.inf, jax.lax.min, (3, 3), (1, 1), "SAME")
    shallow = jnp.where(jnp.isfinite(lowest), lowest - depth, -pit_depth)
    return jnp.where(narrow, shallow, -pit_depth)


@_accepts_tile_keywords
def small_stones(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    size: Ramp = (0.30, 0.15),
    gap: Ramp = (0.05, 0.15),
    shift: Ramp = (0.0, 0.05),
    height: Ramp = (0.01, 0.05),
) -> jax.Array:
    """OOD: ``stones`` with smaller, denser stones (see the module table).

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      size: m, stone width.
      gap: m, gap between stones.
      shift: m, the largest row offset.
      height: m, half-range of the stone tops.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("small_stones", tile)
    d = _clip_difficulty(difficulty)
    u_shift, u_top = _draw(key, *_lattice_shapes(_lattice_half(t, size, gap)))
    lat = _stone_lattice(u_shift, u_top, t, d, size, gap, shift, height)
    return _with_platform(t, jnp.where(lat.on, lat.top, -tile.pit_depth))


@_accepts_tile_keywords
def stones_rough(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    amplitude: Ramp = (0.025, 0.075),
    lattice: float = 0.2,
    step: float = 0.005,
) -> jax.Array:
    """OOD S+R: the paper's stones with ``rough``'s noise added to the stone tops.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      amplitude: m, half-range of the noise (as ``rough``).
      lattice: m, spacing of the noise's nodes.
      step: m, the noise is a multiple of it.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("stones_rough", tile)
    d = _clip_difficulty(difficulty)
    half = _lattice_half(t, _PAPER_STONES["size"], _PAPER_STONES["gap"])
    u_shift, u_top, u_noise = _draw(key, *_lattice_shapes(half), _noise_shape(t, lattice))
    lat = _stone_lattice(u_shift, u_top, t, d, **_PAPER_STONES)
    noise = _noise(u_noise, t, _lerp(amplitude, d), lattice, step)
    return _with_platform(t, jnp.where(lat.on, lat.top + noise, -tile.pit_depth))


def _stones_stairs(fn, sign, key, difficulty, tile, step_height):
    t = _tile(fn, tile)
    d = _clip_difficulty(difficulty)
    half = _lattice_half(t, _PAPER_STONES["size"], _PAPER_STONES["gap"])
    u_shift, u_top = _draw(key, *_lattice_shapes(half))
    lat = _stone_lattice(u_shift, u_top, t, d, **_PAPER_STONES)
    level = sign * _lerp(step_height, d) * lat.ring
    return _with_platform(t, jnp.where(lat.on, lat.top, -tile.pit_depth) + level)


@_accepts_tile_keywords
def stones_stairs_up(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    step_height: Ramp = (0.05, 0.23),
) -> jax.Array:
    """OOD S+SU: the paper's stones, each ring of stones around the centre one ``step_height``
    higher than the ring inside it (the pit follows, ``pit_depth`` below its ring).

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      step_height: m, rise from one ring of stones to the next.

    Returns:
      ``(n, n)`` heights, m.
    """
    return _stones_stairs("stones_stairs_up", 1.0, key, difficulty, tile, step_height)


@_accepts_tile_keywords
def stones_stairs_down(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    step_height: Ramp = (0.05, 0.23),
) -> jax.Array:
    """OOD S+SD: as ``stones_stairs_up`` but each ring ``step_height`` lower.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      step_height: m, drop from one ring of stones to the next.

    Returns:
      ``(n, n)`` heights, m.
    """
    return _stones_stairs("stones_stairs_down", -1.0, key, difficulty, tile, step_height)


@_accepts_tile_keywords
def beams(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    width: Ramp = (0.50, 0.20),
    pitch: float = 1.0,
    height: Ramp = (0.0, 0.05),
) -> jax.Array:
    """OOD: parallel beams along x, ``width`` m wide (whole cells), ``pitch`` m apart, one centred
    on the tile's centre line, tops uniform in ``[-height, height]``, over a pit at
    ``-tile.pit_depth``.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      width: m, beam width.
      pitch: m, distance between beam centre lines (whole cells, at least two).
      height: m, half-range of the beam tops.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("beams", tile)
    d = _clip_difficulty(difficulty)
    nw = _cells(_lerp(width, d), t.s, 1)
    npitch = _static_cells(pitch, t.s, 2)
    half = t.n // npitch + 2
    j = _axis(t.n)
    c0 = (t.n - nw) // 2
    col = jnp.floor_divide(j - c0, npitch)
    on = (j - c0 - col * npitch) < nw
    (u,) = _draw(key, (2 * half + 1,))
    tops = _signed(u) * _lerp(height, d)
    top = tops[jnp.clip(col + half, 0, 2 * half)]
    out = jnp.where(on, top, -tile.pit_depth)
    return _with_platform(t, jnp.broadcast_to(out[None, :], (t.n, t.n)))


@_accepts_tile_keywords
def pallets(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    board: Ramp = (0.15, 0.10),
    slot: Ramp = (0.05, 0.15),
    spacing: Ramp = (0.05, 0.20),
    footprint: tuple[float, float] = (0.8, 1.2),
    pallet_height: float = 0.144,
    extra_height: Ramp = (0.0, 0.144),
) -> jax.Array:
    """OOD: pallets on the ground (height 0, the platform's level).

    Pallets of ``footprint`` (x, y) m stand ``spacing`` m apart on a grid, the centre one on the
    tile centre; their top boards run along y, ``board`` m wide with ``slot`` m slots between
    (whole cells, slot and spacing at least one); a pallet's top is ``pallet_height`` plus a
    uniform draw in ``[0, extra_height]`` m; slots and spacing drop to the ground.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution and platform (``TileSpec``; it has no pits).
      board: m, width of a top board.
      slot: m, slot between boards.
      spacing: m, gap between pallets.
      footprint: ``(x, y)`` m, a pallet's size.
      pallet_height: m, the base height of a pallet's top.
      extra_height: m, the largest extra height drawn per pallet.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("pallets", tile)
    d = _clip_difficulty(difficulty)
    nb = _cells(_lerp(board, d), t.s, 1)
    nsl = _cells(_lerp(slot, d), t.s, 1)
    nsp = _cells(_lerp(spacing, d), t.s, 1)
    nfx, nfy = (_static_cells(f, t.s, 1) for f in footprint)
    half = t.n // min(nfx, nfy) + 2
    i = _axis(t.n)

    def along(nf):
        c0 = (t.n - nf) // 2
        k = jnp.floor_divide(i - c0, nf + nsp)
        a = i - c0 - k * (nf + nsp)
        return a, a < nf, jnp.clip(k + half, 0, 2 * half)

    ax, in_x, rx = along(nfx)
    _, in_y, ry = along(nfy)
    on_board = in_x & (jnp.mod(ax, nb + nsl) < nb)
    (u,) = _draw(key, (2 * half + 1, 2 * half + 1))
    tops = pallet_height + u * _lerp(extra_height, d)
    out = jnp.where(on_board[:, None] & in_y[None, :], tops[rx[:, None], ry[None, :]], 0.0)
    return _with_platform(t, out)


@_accepts_tile_keywords
def circles(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    diameter: Ramp = (0.60, 0.30),
    gap: Ramp = (0.05, 0.20),
    jitter: Ramp = (0.0, 0.05),
    height: Ramp = (0.01, 0.08),
) -> jax.Array:
    """OOD: disc stones over a pit at ``-tile.pit_depth``, tops uniform in ``[-height, height]``.

    In whole cells (half up): discs ``diameter`` across (a node is on a disc within
    ``(diameter - 1) / 2 + 1/4`` cells of its centre), on a square lattice of pitch ``diameter +
    gap`` with one on the tile centre, each moved by a whole number of cells up to ``jitter`` per
    axis, capped so that neighbours stay at least one cell apart.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      diameter: m, disc diameter.
      gap: m, the nominal gap between neighbouring discs.
      jitter: m, the largest per-axis displacement of a disc.
      height: m, half-range of the disc tops.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("circles", tile)
    d = _clip_difficulty(difficulty)
    nd = _cells(_lerp(diameter, d), t.s, 1)
    ng = _cells(_lerp(gap, d), t.s, 1)
    nj = jnp.minimum(_cells(_lerp(jitter, d), t.s, 0), (ng - 1) // 2)
    pitch = nd + ng
    half = _lattice_half(t, diameter, gap)
    m = 2 * half + 1
    u_jit, u_top = _draw(key, (m, m, 2), (m, m))
    i = _axis(t.n)
    c0 = (t.n - nd) // 2  # the centre disc's box covers nodes c0 .. c0 + nd - 1
    k = jnp.floor_divide(i - c0 + ng // 2, pitch)
    a = (i - c0 - k * pitch).astype(jnp.float32)  # position in the disc's nominal box
    kk = jnp.clip(k + half, 0, 2 * half)
    kx, ky = kk[:, None], kk[None, :]
    shift = _randint(u_jit, -nj, nj)
    centre = (nd - 1) / 2
    dx = a[:, None] - (centre + shift[kx, ky, 0])
    dy = a[None, :] - (centre + shift[kx, ky, 1])
    radius = centre + 0.25
    on = dx * dx + dy * dy <= radius * radius
    tops = _signed(u_top) * _lerp(height, d)
    return _with_platform(t, jnp.where(on, tops[kx, ky], -tile.pit_depth))


@_accepts_tile_keywords
def pits(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    size: Ramp = (0.10, 0.50),
    depth: Ramp = (0.2, 1.0),
    pitch: float = 1.0,
) -> jax.Array:
    """OOD: flat ground (0) with one square hole ``size`` m wide (whole cells) and ``depth`` m
    deep in each ``pitch`` m lattice cell, placed at random in the middle half of the room the
    cell leaves, so neighbouring holes stay at least half of ``pitch - size`` apart.
    (``pit_depth`` is unused: the depth is this terrain's difficulty.)

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile (``TileSpec``); its ``pit_depth`` is unused (``depth`` is this terrain's).
      size: m, hole width (at most ``pitch`` less one cell).
      depth: m, hole depth.
      pitch: m, lattice cell size (whole cells, at least two).

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("pits", tile)
    d = _clip_difficulty(difficulty)
    npitch = _static_cells(pitch, t.s, 2)
    ns = jnp.minimum(_cells(_lerp(size, d), t.s, 1), npitch - 1)
    room = npitch - ns
    cells = t.n // npitch + 1
    (u,) = _draw(key, (cells, cells, 2))
    offs = room // 4 + _randint(u, 0, room // 2)
    i = _axis(t.n)
    k = i // npitch
    a = i - k * npitch
    ox = offs[k[:, None], k[None, :], 0]
    oy = offs[k[:, None], k[None, :], 1]
    hole = (a[:, None] >= ox) & (a[:, None] < ox + ns) & (a[None, :] >= oy) & (a[None, :] < oy + ns)
    return _with_platform(t, jnp.where(hole, -_lerp(depth, d), 0.0))


@_accepts_tile_keywords
def gaps(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    width: Ramp = (0.05, 0.30),
    land: float = 1.0,
) -> jax.Array:
    """OOD: concentric square trenches ``width`` m wide (whole cells, at least one) and
    ``pit_depth`` deep, the first at the platform's edge, ``land`` m of ground (0) between.
    Key unused.

    Args:
      key: PRNG key (unused).
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      width: m, trench width.
      land: m, ground between trenches (whole cells, at least one).

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("gaps", tile)
    d = _clip_difficulty(difficulty)
    ng = _cells(_lerp(width, d), t.s, 1)
    nl = _static_cells(land, t.s, 1)
    r = _platform_distance(t)
    trench = (r >= 1) & (jnp.mod(r - 1, ng + nl) < ng)
    return _with_platform(t, jnp.where(trench, -tile.pit_depth, 0.0))


Generator = Callable[..., jax.Array]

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
      horizontal_scale: node spacing, m (see the module docstring's "Resolution").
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
"""The paper's curriculum: 10 levels x the six training terrains, 8 m tiles, 5 cm cells."""

EVALUATION = TerrainConfig(
    types=TRAINING_TYPES + OOD_TYPES, proportions=(1.0,) * (len(TRAINING_TYPES) + len(OOD_TYPES))
)
"""All training and OOD terrains, equal weights, 10 levels (evaluate one level at a time with
``build_grid(key, EVALUATION, levels=(L,))``)."""

FLAT = TerrainConfig(num_levels=1, types=("flat",), proportions=(1.0,), max_init_level=0)
"""One flat tile."""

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


# ---------------------------------------------------------------------------------------------
# Sampling
# ---------------------------------------------------------------------------------------------


def sample_heights(grid: TerrainGrid, W_points_xy: jax.Array, *, method: str = "bilinear"):
    """Terrain height under world points, from the grid array (gathers; no ray casting).

    Outside the grid, points are clamped to its edge: the height of the nearest edge point (the
    flat border's height, 0, for a built grid).

    Args:
      grid: the terrain grid (at least 2 x 2 nodes).
      W_points_xy: ``(..., 2)`` world xy, m.
      method: ``"bilinear"`` (exact at nodes, linear along cell edges, within the cell's corner
        min/max) or ``"triangle"``: MuJoCo's own surface, which splits each cell along the
        diagonal from node ``(i, j)`` to ``(i + 1, j + 1)`` and is linear on each triangle.

    Returns:
      ``(...)`` heights, m.

    Example:
      >>> grid = build_grid(jax.random.key(0), TEST)
      >>> sample_heights(grid, grid.tile_origins[..., :2]).shape
      (3, 6)
    """
    p = _validate.trailing("sample_heights", "W_points_xy", W_points_xy, (2,))
    h = grid.heights
    nx, ny = h.shape
    if nx < 2 or ny < 2:
        raise ValueError(f"sample_heights: grid heights {h.shape} must be at least (2, 2)")
    if method not in ("bilinear", "triangle"):
        raise ValueError(
            f"sample_heights: 'method' must be 'bilinear' or 'triangle'; got {method!r}"
        )
    s = grid.horizontal_scale
    fx = jnp.clip((p[..., 0] - grid.origin_xy[0]) / s, 0.0, nx - 1)
    fy = jnp.clip((p[..., 1] - grid.origin_xy[1]) / s, 0.0, ny - 1)
    i0 = jnp.clip(jnp.floor(fx).astype(jnp.int32), 0, nx - 2)
    j0 = jnp.clip(jnp.floor(fy).astype(jnp.int32), 0, ny - 2)
    tx, ty = fx - i0, fy - j0
    flat_h = h.reshape(-1)
    base = i0 * ny + j0
    h00, h01 = flat_h[base], flat_h[base + 1]
    h10, h11 = flat_h[base + ny], flat_h[base + ny + 1]
    if method == "bilinear":
        return (1 - tx) * (1 - ty) * h00 + tx * (1 - ty) * h10 + (1 - tx) * ty * h01 + tx * ty * h11
    lower = tx >= ty  # triangle (00, 10, 11), else (00, 01, 11)
    return jnp.where(
        lower,
        (1 - tx) * h00 + (tx - ty) * h10 + ty * h11,
        (1 - ty) * h00 + (ty - tx) * h01 + tx * h11,
    )


def height_scan(
    grid: TerrainGrid,
    W_base_pos: jax.Array,
    yaw: jax.Array,
    scan_xy: jax.Array,
    *,
    drift: jax.Array | None = None,
    z_noise: jax.Array | None = None,
    method: str = "bilinear",
) -> jax.Array:
    """The heightmap around a base: scan points rotated by the yaw, sampled, relative to the base.

    A scan point ``Y_q`` (yaw frame) samples the terrain at ``W = W_base_xy + Rz(yaw) (Y_q +
    drift_xy)`` and reports ``(Y_q, h(W) - W_base_z + drift_z + z_noise)``: a drift misregisters
    the whole map by ``(-drift_xy, drift_z)`` (the paper's heightmap-drift randomisation,
    ``[-0.05, 0.05]^3`` m, drawn per episode), the noise perturbs each point.

    Args:
      grid: the terrain grid.
      W_base_pos: ``(..., 3)`` base position, m, world frame.
      yaw: ``(...)`` base heading, rad (``frames.yaw_of(quat)``).
      scan_xy: ``(H, W, 2)`` scan points, m, ``Y_`` frame (``footmap.scan_grid()``).
      drift: optional ``(..., 3)`` m, yaw frame.
      z_noise: optional ``(..., H, W)`` m added to each point's height.
      method: ``sample_heights``' interpolation.

    Returns:
      ``(..., H, W, 3)`` ``Y_scan_xyz``, m: xy the scan points, z terrain height minus base height
      (negative below the base).
    """
    fn = "height_scan"
    pos = _validate.trailing(fn, "W_base_pos", W_base_pos, (3,))
    yaw = jnp.asarray(yaw)
    scan = _validate.trailing(fn, "scan_xy", scan_xy, (None, None, 2))
    if scan.ndim != 3:
        raise ValueError(f"{fn}: argument 'scan_xy' has shape {scan.shape}; expected (H, W, 2)")
    named = {"W_base_pos": (pos, 1), "yaw": (yaw, 0)}
    if drift is not None:
        drift = _validate.trailing(fn, "drift", drift, (3,))
        named["drift"] = (drift, 1)
    batch = _validate.broadcast_batch(fn, **named)
    q = scan
    if drift is not None:
        q = q + drift[..., None, None, :2]
    W_xy = pos[..., None, None, :2] + yaw_to_world_xy(q, yaw[..., None, None])
    z = sample_heights(grid, W_xy, method=method) - pos[..., None, None, 2]
    if drift is not None:
        z = z + drift[..., None, None, 2]
    if z_noise is not None:
        z = z + _validate.trailing(fn, "z_noise", z_noise, scan.shape[:2])
    shape = jnp.broadcast_shapes(batch, z.shape[:-2]) + scan.shape[:2]
    return jnp.concatenate(
        [jnp.broadcast_to(scan, shape + (2,)), jnp.broadcast_to(z, shape)[..., None]], axis=-1
    )


# ---------------------------------------------------------------------------------------------
# MuJoCo heightfield
# ---------------------------------------------------------------------------------------------


class HField(NamedTuple):
    """A MuJoCo heightfield (host numpy arrays).

    MuJoCo's convention: ``data[r, c]`` (row-major, ``nrow x ncol``) is the elevation at
    ``x = pos_x - size[0] + c * 2 size[0] / (ncol - 1)``, ``y = pos_y - size[1] + r * 2 size[1] /
    (nrow - 1)``: rows run along y, columns along x. Elevation ``= pos_z + data * size[2]``;
    ``size[3]`` is the base's depth below ``pos_z``. So ``data = (heights.T - min) / range``.

    Attributes:
      nrow: nodes along y (``Ny``).
      ncol: nodes along x (``Nx``).
      size: ``(4,)`` ``(half x extent, half y extent, elevation range, base depth)``, m.
      pos: ``(3,)`` the geom's position: the grid's centre and its lowest height, m.
      data: ``(nrow, ncol)`` float32 in ``[0, 1]`` (min 0, max 1 unless flat: MuJoCo
        renormalises user data to that range).
    """

    nrow: int
    ncol: int
    size: np.ndarray
    pos: np.ndarray
    data: np.ndarray


def to_hfield(grid: TerrainGrid, *, base_depth: float = 1.0) -> HField:
    """The grid as a MuJoCo heightfield (host function).

    Args:
      grid: the terrain grid.
      base_depth: ``size[3]``, m (``TerrainConfig.base_depth``).

    Returns:
      An ``HField``; a flat grid gets ``size[2] = 1`` and zero data.
    """
    _validate.positive("to_hfield", "base_depth", base_depth)
    h = np.asarray(grid.heights, np.float64)
    nx, ny = h.shape
    lo, hi = float(h.min()), float(h.max())
    span = hi - lo if hi > lo else 1.0
    s = grid.horizontal_scale
    half = np.array([(nx - 1) * s / 2, (ny - 1) * s / 2])
    origin = np.asarray(grid.origin_xy, np.float64)
    return HField(
        nrow=ny,
        ncol=nx,
        size=np.array([half[0], half[1], span, base_depth]),
        pos=np.array([origin[0] + half[0], origin[1] + half[1], lo]),
        data=np.ascontiguousarray(((h - lo) / span).T, dtype=np.float32),
    )


def add_hfield_to_spec(spec, hfield: HField, *, name: str = "terrain", **geom_attrs):
    """Add the heightfield asset and a world geom of it to a ``mujoco.MjSpec``.

    Args:
      spec: ``mujoco.MjSpec`` to modify in place.
      hfield: from ``to_hfield``.
      name: name of both the hfield asset and the geom.
      **geom_attrs: further ``MjsGeom`` attributes (``friction=...``, ``conaffinity=...``).

    Returns:
      The new ``mujoco.MjsGeom``.

    Example:
      >>> import mujoco
      >>> spec = mujoco.MjSpec()
      >>> hfield = to_hfield(build_grid(jax.random.key(0), TEST))
      >>> geom = add_hfield_to_spec(spec, hfield)
      >>> model = spec.compile()
      >>> model.nhfield, (int(model.hfield_nrow[0]), int(model.hfield_ncol[0])) == hfield.data.shape
      (1, True)
    """
    import mujoco

    spec.add_hfield(
        name=name,
        nrow=hfield.nrow,
        ncol=hfield.ncol,
        size=[float(v) for v in hfield.size],
        userdata=hfield.data.reshape(-1).tolist(),
    )
    geom = spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_HFIELD,
        hfieldname=name,
        pos=[float(v) for v in hfield.pos],
    )
    for attr, value in geom_attrs.items():
        setattr(geom, attr, value)
    return geom


def hfield_mjcf(hfield: HField, *, name: str = "terrain") -> tuple[str, str]:
    """MJCF snippets for an XML model: the ``<hfield>`` asset (without elevation data, which would
    be megabytes of text) and the world ``<geom>``. Fill the data after compiling with
    ``write_hfield_data``.

    Args:
      hfield: from ``to_hfield``.
      name: name of both the hfield asset and the geom.

    Returns:
      ``(asset_xml, geom_xml)``.
    """
    size = " ".join(f"{v:.9g}" for v in hfield.size)
    pos = " ".join(f"{v:.9g}" for v in hfield.pos)
    asset = f'<hfield name="{name}" nrow="{hfield.nrow}" ncol="{hfield.ncol}" size="{size}"/>'
    geom = f'<geom name="{name}" type="hfield" hfield="{name}" pos="{pos}"/>'
    return asset, geom


def write_hfield_data(model, hfield: HField, *, name: str = "terrain") -> None:
    """Copy ``hfield.data`` into a compiled ``mujoco.MjModel``'s heightfield ``name`` (do it
    before ``mjx.put_model``).

    Args:
      model: compiled ``mujoco.MjModel``, modified in place.
      hfield: from ``to_hfield`` (its ``data`` must be ``(nrow, ncol)`` like the model's).
      name: name of the model's heightfield.

    Raises:
      ValueError: the model's heightfield has another shape.
    """
    import mujoco

    hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, name)
    if hid < 0:
        raise ValueError(f"write_hfield_data: the model has no hfield named {name!r}")
    shape = (int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid]))
    if shape != hfield.data.shape:
        raise ValueError(
            f"write_hfield_data: hfield {name!r} is {shape}; the data is {hfield.data.shape}"
        )
    adr = int(model.hfield_adr[hid])
    model.hfield_data[adr : adr + hfield.data.size] = hfield.data.reshape(-1)
