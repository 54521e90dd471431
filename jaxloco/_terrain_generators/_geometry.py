"""Node geometry the generators share: cells, draws, the platform, noise, stairs and gaps.

Everything here works on a tile's ``_Tile`` node geometry (``(n, n)`` arrays, heights in m) and is
traceable in the difficulty; the gap helpers build gaps the way MuJoCo's heightfield surface opens
them (``jaxloco.terrain``'s "Pits as built").
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxloco import _validate
from jaxloco._terrain_generators._tile import Ramp, _Tile

_EPS_CELLS = 1e-4  # makes the half-up rounding of lengths to cells immune to float32 error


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


def _lattice_half(t: _Tile, size: Ramp, gap: Ramp) -> int:
    """Lattice indices ``-half..half`` cover the tile for every difficulty."""
    min_pitch = max(2, math.floor(min(size[0] + gap[0], size[1] + gap[1]) / t.s) - 1)
    return t.n // min_pitch + 2
