"""The sixteen sub-terrain generators of ``jaxloco.terrain`` and the ``TileSpec`` they share.

Generation only: each generator is a pure function of ``(key, difficulty, tile, **params)`` that
returns one tile's ``(n, n)`` heights, m; nothing here knows of the grid, sampling or MuJoCo.
The terrains' geometry is documented in ``jaxloco.terrain``; import the names from there.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxloco import _validate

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


def _gap_nodes(gap: jax.Array, s: float, narrow_gap: float) -> tuple[jax.Array, jax.Array]:
    """The low nodes of a gap ``gap`` m wide between two high features, and whether it is a notch.

    MuJoCo opens a run of ``k`` low nodes between high ones ``(k + 1)`` cells wide at the top (its
    walls slope over one cell), so a gap of ``c = cells(gap)`` cells gets ``c - 1`` nodes and the
    high feature beside it one node more than its own cells: the opening and the feature's flat
    top are then both the nominal within half a cell. A gap narrower than ``narrow_gap`` (a foot
    cannot enter it), or one that rounds to fewer than two cells (no node to spare: one node opens
    two cells), is a notch: at least one node, laid shallow by the generator (traceable).

    Returns:
      ``(nodes, notch)``: int32 ``>= 1``, bool.
    """
    c = _cells(gap, s, 1)
    return jnp.maximum(c - 1, 1), (jnp.asarray(gap) < narrow_gap) | (c < 2)


def _notch_reach(s: float, narrow_gap: float) -> int:
    """Nodes from a notch node to its nearest high node (at least 1): a notch has at most
    ``max(1, cells(narrow_gap) - 1)`` nodes across."""
    return max(1, math.ceil((max(1, _static_cells(narrow_gap, s, 1) - 1)) / 2))


def _check_notch(fn: str, narrow_gap: float, narrow_gap_depth: float) -> None:
    v = _validate.real(fn, "narrow_gap", narrow_gap)
    if not (v >= 0 and math.isfinite(v)):
        raise ValueError(f"{fn}: argument 'narrow_gap' must be >= 0 and finite; got {narrow_gap!r}")
    _validate.finite_positive(fn, "narrow_gap_depth", narrow_gap_depth)


def _shallow_floor(
    high: jax.Array, top: jax.Array, notch: jax.Array, depth: float, floor: jax.Array, reach: int
) -> jax.Array:
    """``(n, n)`` m: ``top`` on the high nodes, the floor of the low ones elsewhere: ``depth``
    below the lowest high top within ``reach`` nodes (Chebyshev) where ``notch`` (a bool, traced,
    scalar or ``(n, n)``), else (or with no high node that near) ``floor`` (scalar or ``(n, n)``).
    """
    w = 2 * reach + 1
    lowest = jax.lax.reduce_window(
        jnp.where(high, top, jnp.inf), jnp.inf, jax.lax.min, (w, w), (1, 1), "SAME"
    )
    shallow = jnp.where(jnp.isfinite(lowest), lowest - depth, floor)
    return jnp.where(high, top, jnp.where(notch, shallow, floor))


def _run_lengths(low: jax.Array, axis: int) -> jax.Array:
    """``(n, n)`` int: along ``axis``, the length of the run of low nodes each low node lies in,
    bounded by high nodes or the tile's edge."""
    n = low.shape[axis]
    idx = jnp.arange(n)[:, None] if axis == 0 else jnp.arange(n)[None, :]
    idx = jnp.broadcast_to(idx, low.shape)
    last = jax.lax.cummax(jnp.where(low, -1, idx), axis=axis)
    after = jax.lax.cummin(jnp.where(low, n, idx), axis=axis, reverse=True)
    return after - last - 1


def _cut_gaps(t: _Tile, low: jax.Array, k: jax.Array, platform: bool = True) -> jax.Array:
    """``(n, n)`` bool: the low nodes of gaps cut by the platform (where it is high, with
    ``platform``) or by the tile's edge, which would open narrower than their kind, down to a
    one-node V at the seam between two tiles each made alone: low nodes in a run shorter than
    ``k`` nodes (traced, scalar or ``(n, n)``) along either axis, the platform and the world
    beyond the tile's edge counting as high (twice, for the runs a first fill cuts). The
    generators raise them (to the ground, the platform's level, or the feature's top)."""
    cut = jnp.zeros(low.shape, bool)
    for _ in range(2):
        free = low & ~cut & ~(_platform_mask(t) if platform else False)
        short = (_run_lengths(free, 0) < k) | (_run_lengths(free, 1) < k)
        cut = cut | (free & short)
    return cut


class _Lattice(NamedTuple):
    on: jax.Array  # (n, n) bool: node on a stone
    top: jax.Array  # (n, n) m: the node's stone's top above the platform (also off stones)
    ring: jax.Array  # (n, n) int: lattice Chebyshev distance of that stone from the centre
    gap_nodes: jax.Array  # () int: low nodes across a gap
    notch: jax.Array  # () bool: the gaps are notches (``_gap_nodes``)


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
    narrow_gap: float,
) -> _Lattice:
    """Square stones on a lattice whose rows (bands along x) are offset along y; the uniforms
    have the shapes ``_lattice_shapes(_lattice_half(t, size, gap))``. The pitch is the cells of
    size plus gap; a gap has ``_gap_nodes`` low nodes and a stone the rest, so that both the
    stone's flat top and the gap's opening are the nominal within half a cell."""
    g = _lerp(gap, d)
    pitch = _cells(_lerp(size, d), t.s, 1) + _cells(g, t.s, 1)
    ng, notch = _gap_nodes(g, t.s, narrow_gap)
    ns = pitch - ng
    nsh = _cells(_lerp(shift, d), t.s, 0)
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
    return _Lattice(on_x[:, None] & on_y, tops[row_ix[:, None], col_ix], ring, ng, notch)


def _on_stones(
    t: _Tile, lat: _Lattice, top: jax.Array, depth: float, pit: float | jax.Array, reach: int,
    ground: float | jax.Array = 0.0,
) -> jax.Array:
    """``(n, n)`` m: ``top`` on the stones, the pit (height ``pit``, scalar or ``(n, n)``) between
    them, or where the gaps are notches ``depth`` below the lowest stone top within ``reach``
    nodes (``_shallow_floor``); gaps cut by the platform or the tile's edge lie at ``ground``
    (``_cut_gaps``), before the platform is laid."""
    cut = _cut_gaps(t, ~lat.on, lat.gap_nodes)
    h = _shallow_floor(lat.on, top, lat.notch, depth, jnp.broadcast_to(pit, top.shape), reach)
    return jnp.where(cut, ground, h)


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
    """The paper's stepping stones (its table by default; ``jaxloco.terrain`` has our reading).

    Square stones whose flat tops are ``size`` m wide, ``gap`` m apart at the top (both rounded
    half up to whole cells as MuJoCo builds them: a gap has one node fewer than its cells, a
    stone one more; ``jaxloco.terrain``'s "Pits as built"), rows along y offset by whole cells
    uniform in ``[-shift, shift]``, tops uniform in ``[-height, height]``, over a pit at
    ``-tile.pit_depth``; a gap narrower than ``narrow_gap`` (before rounding), or one that rounds
    to less than two cells, is a notch only ``narrow_gap_depth`` deep; gaps the platform or the
    tile's edge would cut are filled.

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
      >>> h = stones(jax.random.key(0), 9 / 9)  # level 9 at 2 cm: 21-node stones, 9-node gaps
    """
    t = _tile("stones", tile)
    _check_notch("stones", narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    u_shift, u_top = _draw(key, *_lattice_shapes(_lattice_half(t, size, gap)))
    lat = _stone_lattice(u_shift, u_top, t, d, size, gap, shift, height, narrow_gap)
    reach = _notch_reach(t.s, narrow_gap)
    return _with_platform(t, _on_stones(t, lat, lat.top, narrow_gap_depth, -tile.pit_depth, reach))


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
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD: ``stones`` with smaller, denser stones (``jaxloco.terrain``'s table); narrow gaps as
    ``stones``'s.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      size: m, stone width.
      gap: m, gap between stones.
      shift: m, the largest row offset.
      height: m, half-range of the stone tops.
      narrow_gap: m, gaps narrower than this are shallow, not pits (as ``stones``; the default
        gaps are all wider).
      narrow_gap_depth: m, depth of a narrow gap below the lowest stone top around it.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("small_stones", tile)
    _check_notch("small_stones", narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    u_shift, u_top = _draw(key, *_lattice_shapes(_lattice_half(t, size, gap)))
    lat = _stone_lattice(u_shift, u_top, t, d, size, gap, shift, height, narrow_gap)
    reach = _notch_reach(t.s, narrow_gap)
    return _with_platform(t, _on_stones(t, lat, lat.top, narrow_gap_depth, -tile.pit_depth, reach))


@_accepts_tile_keywords
def stones_rough(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    amplitude: Ramp = (0.025, 0.075),
    lattice: float = 0.2,
    step: float = 0.005,
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD S+R: the paper's stones with ``rough``'s noise added to the stone tops; narrow gaps
    as ``stones``'s, below the noisy tops.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      amplitude: m, half-range of the noise (as ``rough``).
      lattice: m, spacing of the noise's nodes.
      step: m, the noise is a multiple of it.
      narrow_gap: m, gaps narrower than this are shallow, not pits (as ``stones``).
      narrow_gap_depth: m, depth of a narrow gap below the lowest stone top around it.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("stones_rough", tile)
    _check_notch("stones_rough", narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    half = _lattice_half(t, _PAPER_STONES["size"], _PAPER_STONES["gap"])
    u_shift, u_top, u_noise = _draw(key, *_lattice_shapes(half), _noise_shape(t, lattice))
    lat = _stone_lattice(u_shift, u_top, t, d, **_PAPER_STONES, narrow_gap=narrow_gap)
    noise = _noise(u_noise, t, _lerp(amplitude, d), lattice, step)
    reach = _notch_reach(t.s, narrow_gap)
    heights = _on_stones(t, lat, lat.top + noise, narrow_gap_depth, -tile.pit_depth, reach)
    return _with_platform(t, heights)


def _stones_stairs(fn, sign, key, difficulty, tile, step_height, narrow_gap, narrow_gap_depth):
    t = _tile(fn, tile)
    _check_notch(fn, narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    half = _lattice_half(t, _PAPER_STONES["size"], _PAPER_STONES["gap"])
    u_shift, u_top = _draw(key, *_lattice_shapes(half))
    lat = _stone_lattice(u_shift, u_top, t, d, **_PAPER_STONES, narrow_gap=narrow_gap)
    level = sign * _lerp(step_height, d) * lat.ring
    reach = _notch_reach(t.s, narrow_gap)
    heights = _on_stones(
        t, lat, lat.top + level, narrow_gap_depth, level - tile.pit_depth, reach, ground=level
    )
    return _with_platform(t, heights)


@_accepts_tile_keywords
def stones_stairs_up(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    step_height: Ramp = (0.05, 0.23),
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD S+SU: the paper's stones, each ring of stones around the centre one ``step_height``
    higher than the ring inside it (the pit follows, ``pit_depth`` below its ring); narrow gaps
    as ``stones``'s, below the lower stone around them.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      step_height: m, rise from one ring of stones to the next.
      narrow_gap: m, gaps narrower than this are shallow, not pits (as ``stones``).
      narrow_gap_depth: m, depth of a narrow gap below the lowest stone top around it.

    Returns:
      ``(n, n)`` heights, m.
    """
    return _stones_stairs(
        "stones_stairs_up", 1.0, key, difficulty, tile, step_height, narrow_gap, narrow_gap_depth
    )


@_accepts_tile_keywords
def stones_stairs_down(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    step_height: Ramp = (0.05, 0.23),
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD S+SD: as ``stones_stairs_up`` but each ring ``step_height`` lower.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      step_height: m, drop from one ring of stones to the next.
      narrow_gap: m, gaps narrower than this are shallow, not pits (as ``stones``).
      narrow_gap_depth: m, depth of a narrow gap below the lowest stone top around it.

    Returns:
      ``(n, n)`` heights, m.
    """
    return _stones_stairs(
        "stones_stairs_down", -1.0, key, difficulty, tile, step_height, narrow_gap, narrow_gap_depth
    )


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
    """OOD: parallel beams along x, ``width`` m wide (their flat tops whole cells), ``pitch`` m
    apart, one centred on the tile's centre line, tops uniform in ``[-height, height]``, over a
    pit at ``-tile.pit_depth`` that opens ``pitch - width`` (a beam has one node more than its
    width's cells: ``jaxloco.terrain``'s "Pits as built").

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      width: m, beam width.
      pitch: m, distance between beam centre lines (whole cells, at least three).
      height: m, half-range of the beam tops.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("beams", tile)
    d = _clip_difficulty(difficulty)
    npitch = _static_cells(pitch, t.s, 3)
    nw = jnp.minimum(_cells(_lerp(width, d), t.s, 1) + 1, npitch - 2)
    half = t.n // npitch + 2
    j = _axis(t.n)
    c0 = (t.n - nw) // 2
    col = jnp.floor_divide(j - c0, npitch)
    on = (j - c0 - col * npitch) < nw
    (u,) = _draw(key, (2 * half + 1,))
    tops = _signed(u) * _lerp(height, d)
    top = tops[jnp.clip(col + half, 0, 2 * half)]
    out = jnp.broadcast_to(jnp.where(on, top, -tile.pit_depth)[None, :], (t.n, t.n))
    cut = _cut_gaps(t, jnp.broadcast_to(~on[None, :], (t.n, t.n)), npitch - nw)
    return _with_platform(t, jnp.where(cut, 0.0, out))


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
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD: pallets on the ground (height 0, the platform's level).

    Pallets of ``footprint`` (x, y) m stand ``spacing`` m apart on a grid, the centre one on the
    tile centre; their top boards run along y, ``board`` m wide with ``slot`` m slots between
    (as built: whole cells, ``jaxloco.terrain``'s "Pits as built"; the end boards take the cells
    left over, so that a pallet ends in a board); a pallet's top is
    ``pallet_height`` plus a uniform draw in ``[0, extra_height]`` m; slots and spacing drop to
    the ground, or are notches ``narrow_gap_depth`` deep where narrower than ``narrow_gap``.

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
      narrow_gap: m, slots or spacing narrower than this (a foot's diameter) are shallow notches.
      narrow_gap_depth: m, depth of a notch below the lowest board top around it.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("pallets", tile)
    _check_notch("pallets", narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    slot_m, spacing_m = _lerp(slot, d), _lerp(spacing, d)
    nsl, slot_notch = _gap_nodes(slot_m, t.s, narrow_gap)
    nsp, spacing_notch = _gap_nodes(spacing_m, t.s, narrow_gap)
    board_period = _cells(_lerp(board, d), t.s, 1) + _cells(slot_m, t.s, 1)
    nb = board_period - nsl
    nfx, nfy = (_static_cells(f, t.s, 1) for f in footprint)
    period = [nf + _cells(spacing_m, t.s, 1) for nf in (nfx, nfy)]
    half = t.n // min(nfx, nfy) + 2
    i = _axis(t.n)

    def along(p):
        nf = p - nsp  # the pallet's nodes: one more than its footprint's cells
        c0 = (t.n - nf) // 2
        k = jnp.floor_divide(i - c0, p)
        a = i - c0 - k * p
        return a, a < nf, jnp.clip(k + half, 0, 2 * half)

    ax, in_x, rx = along(period[0])
    _, in_y, ry = along(period[1])
    # As many whole board periods as fit, the leftover nodes widening the two end boards, so
    # that a pallet ends in a board on both sides (no slot merges into the spacing).
    nfx_nodes = period[0] - nsp
    span = ((nfx_nodes - nb) // board_period) * board_period + nb
    a = ax - (nfx_nodes - span) // 2
    board_x = (a < 0) | (a >= span) | (jnp.mod(a, board_period) < nb)
    on_board = (in_x & board_x)[:, None] & in_y[None, :]
    (u,) = _draw(key, (2 * half + 1, 2 * half + 1))
    tops = (pallet_height + u * _lerp(extra_height, d))[rx[:, None], ry[None, :]]
    in_pallet = in_x[:, None] & in_y[None, :]
    notch = jnp.where(in_pallet, slot_notch, spacing_notch)
    out = _shallow_floor(
        on_board, tops, notch, narrow_gap_depth, jnp.zeros_like(tops), _notch_reach(t.s, narrow_gap)
    )
    # Slots cut by the platform drop to its level (no gap); those cut by the tile edge rise to the
    # boards, so that a seam between two tiles is no narrower slot.
    cut = _cut_gaps(t, ~on_board, jnp.where(in_pallet, nsl, nsp), platform=False)
    return _with_platform(t, jnp.where(cut, tops, out))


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
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD: disc stones over a pit at ``-tile.pit_depth``, tops uniform in ``[-height, height]``.

    In whole cells (half up): discs whose flat tops are ``diameter`` across (a node is on a disc
    within ``diameter / 2 + 1/4`` cells of its centre, so that the disc has one node more than its
    diameter's cells: ``jaxloco.terrain``'s "Pits as built"), on a square lattice of pitch
    ``diameter + gap`` with one on the tile centre, so the gap between neighbours opens ``gap``;
    each disc moved by a whole number of cells up to ``jitter`` per axis, capped so that
    neighbours keep at least one pit node between them. A ``gap`` narrower than ``narrow_gap`` is
    a notch ``narrow_gap_depth`` below the lower disc around it.

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      diameter: m, disc diameter.
      gap: m, the nominal gap between neighbouring discs.
      jitter: m, the largest per-axis displacement of a disc.
      height: m, half-range of the disc tops.
      narrow_gap: m, gaps narrower than this (a foot's diameter) are shallow notches (the default
        gaps are all wider).
      narrow_gap_depth: m, depth of a notch below the lowest disc top around it.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("circles", tile)
    _check_notch("circles", narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    g = _lerp(gap, d)
    ngc = _cells(g, t.s, 1)
    pitch = _cells(_lerp(diameter, d), t.s, 1) + ngc
    ng, notch = _gap_nodes(g, t.s, narrow_gap)
    nd = pitch - ng  # nodes across a disc
    nj = jnp.minimum(_cells(_lerp(jitter, d), t.s, 0), (ng - 1) // 2)
    half = _lattice_half(t, diameter, gap)
    m = 2 * half + 1
    u_jit, u_top = _draw(key, (m, m, 2), (m, m))
    i = _axis(t.n)
    c0 = (t.n - nd) // 2  # the centre disc's box covers nodes c0 .. c0 + nd - 1
    k = jnp.floor_divide(i - c0 + ngc // 2, pitch)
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
    reach = _notch_reach(t.s, narrow_gap)
    out = _shallow_floor(
        on, tops[kx, ky], notch, narrow_gap_depth, jnp.full((t.n, t.n), -tile.pit_depth), reach
    )
    cut = _cut_gaps(t, ~on, ng - 2 * nj)
    return _with_platform(t, jnp.where(cut, 0.0, out))


@_accepts_tile_keywords
def pits(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    size: Ramp = (0.10, 0.50),
    depth: Ramp = (0.2, 1.0),
    pitch: float = 1.0,
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD: flat ground (0) with one square hole ``size`` m wide and ``depth`` m deep in each
    ``pitch`` m lattice cell, placed at random in the middle half of the room the cell leaves, so
    neighbouring holes stay at least half of ``pitch - size`` apart. A hole opens ``size`` in
    whole cells (it has one node fewer: ``jaxloco.terrain``'s "Pits as built"); one narrower
    than ``narrow_gap`` is a notch ``narrow_gap_depth`` deep; holes the platform would cut are
    filled. (``pit_depth`` is unused: the depth is this terrain's difficulty.)

    Args:
      key: PRNG key of the tile's random draws.
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile (``TileSpec``); its ``pit_depth`` is unused (``depth`` is this terrain's).
      size: m, hole width (at most ``pitch`` less one cell).
      depth: m, hole depth.
      pitch: m, lattice cell size (whole cells, at least two).
      narrow_gap: m, holes narrower than this (a foot's diameter) are shallow notches (the
        default holes are all wider).
      narrow_gap_depth: m, depth of such a notch.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("pits", tile)
    _check_notch("pits", narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    npitch = _static_cells(pitch, t.s, 2)
    nodes, notch = _gap_nodes(_lerp(size, d), t.s, narrow_gap)
    ns = jnp.minimum(nodes, npitch - 1)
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
    hole = hole & ~_cut_gaps(t, hole, ns)
    floor = jnp.where(notch, -narrow_gap_depth, -_lerp(depth, d))
    return _with_platform(t, jnp.where(hole, floor, 0.0))


@_accepts_tile_keywords
def gaps(
    key: jax.Array,
    difficulty,
    tile: TileSpec = _DEFAULT_TILE,
    *,
    width: Ramp = (0.05, 0.30),
    land: float = 1.0,
    narrow_gap: float = 0.04,
    narrow_gap_depth: float = 0.01,
) -> jax.Array:
    """OOD: concentric square trenches that open ``width`` m (in whole cells: a trench has one
    node fewer, ``jaxloco.terrain``'s "Pits as built") and are ``pit_depth`` deep, the first at
    the platform's edge, ``land`` m of ground (0) between; a trench narrower than ``narrow_gap``
    is a notch ``narrow_gap_depth`` deep; one the tile's edge cuts is filled. Key unused.

    Args:
      key: PRNG key (unused).
      difficulty: scalar in ``[0, 1]`` (clipped); every ``Ramp`` parameter is linear in it.
      tile: the tile's size, resolution, platform and pit depth (``TileSpec``).
      width: m, trench width.
      land: m, ground between trenches (whole cells, at least one).
      narrow_gap: m, trenches narrower than this (a foot's diameter) are shallow notches (the
        default trenches are all wider).
      narrow_gap_depth: m, depth of such a notch.

    Returns:
      ``(n, n)`` heights, m.
    """
    t = _tile("gaps", tile)
    _check_notch("gaps", narrow_gap, narrow_gap_depth)
    d = _clip_difficulty(difficulty)
    w = _lerp(width, d)
    ng, notch = _gap_nodes(w, t.s, narrow_gap)
    period = _cells(w, t.s, 1) + _static_cells(land, t.s, 1)
    r = _platform_distance(t)
    trench = (r >= 1) & (jnp.mod(r - 1, period) < ng)
    trench = trench & ~_cut_gaps(t, trench, ng)
    floor = jnp.where(notch, -narrow_gap_depth, -tile.pit_depth)
    return _with_platform(t, jnp.where(trench, floor, 0.0))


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
