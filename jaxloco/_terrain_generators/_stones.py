"""The stone lattice and its terrains: ``stones`` (the paper's table), ``small_stones``,
``stones_rough`` (S+R), ``stones_stairs_up`` (S+SU) and ``stones_stairs_down`` (S+SD), each over
a pit of ``tile.pit_depth`` (the shared arguments, notches included, in ``_signature``)."""

from __future__ import annotations

from types import MappingProxyType
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxloco._terrain_generators._geometry import (
    _axis,
    _cells,
    _cut_gaps,
    _draw,
    _gap_nodes,
    _lattice_half,
    _lerp,
    _noise,
    _noise_shape,
    _notch_reach,
    _randint,
    _shallow_floor,
    _signed,
    _with_platform,
)
from jaxloco._terrain_generators._signature import _Context, _generator
from jaxloco._terrain_generators._tile import Ramp, _Tile


class _Lattice(NamedTuple):
    on: jax.Array  # (n, n) bool: node on a stone
    top: jax.Array  # (n, n) m: the node's stone's top above the platform (also off stones)
    ring: jax.Array  # (n, n) int: lattice Chebyshev distance of that stone from the centre
    gap_nodes: jax.Array  # () int: low nodes across a gap
    notch: jax.Array  # () bool: the gaps are notches (``_gap_nodes``)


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


_PAPER_STONES = MappingProxyType(
    dict(size=(0.92, 0.40), gap=(0.025, 0.20), shift=(0.0, 0.10), height=(0.01, 0.10))
)
# The paper's stones table, m: ``stones``' defaults and the stones of S+R, S+SU and S+SD.


def _stones(c: _Context, size: Ramp, gap: Ramp, shift: Ramp, height: Ramp) -> jax.Array:
    """``stones`` with these parameters (``small_stones`` too)."""
    t = c.t
    u_shift, u_top = _draw(c.key, *_lattice_shapes(_lattice_half(t, size, gap)))
    lat = _stone_lattice(u_shift, u_top, t, c.d, size, gap, shift, height, c.narrow_gap)
    reach = _notch_reach(t.s, c.narrow_gap)
    pit = -c.tile.pit_depth
    return _with_platform(t, _on_stones(t, lat, lat.top, c.narrow_gap_depth, pit, reach))


@_generator(notches=True)
def stones(
    c: _Context,
    *,
    size: Ramp = _PAPER_STONES["size"],
    gap: Ramp = _PAPER_STONES["gap"],
    shift: Ramp = _PAPER_STONES["shift"],
    height: Ramp = _PAPER_STONES["height"],
) -> jax.Array:
    """The paper's stepping stones (its table by default; ``jaxloco.terrain`` has our reading).

    Square stones whose flat tops are ``size`` m wide, ``gap`` m apart at the top (both rounded
    half up to whole cells as MuJoCo builds them: a gap has one node fewer than its cells, a
    stone one more; ``jaxloco.terrain``'s "Pits as built"), rows along y offset by whole cells
    uniform in ``[-shift, shift]``, tops uniform in ``[-height, height]``, over a pit at
    ``-tile.pit_depth``; from level 0 to 9 the size shrinks 0.92 -> 0.40 m, the gap widens
    0.025 -> 0.20 m, the shift 0 -> 0.10 m and the height 0.01 -> 0.10 m. A narrow gap (level
    0's) is a notch; gaps the platform or the tile's edge would cut are filled.

    Args:
      size: m, stone width.
      gap: m, gap between stones.
      shift: m, the largest row offset.
      height: m, half-range of the stone tops.

    Example:
      >>> h = stones(jax.random.key(0), 9 / 9)  # level 9 at 2 cm: 21-node stones, 9-node gaps
    """
    return _stones(c, size, gap, shift, height)


@_generator(notches=True)
def small_stones(
    c: _Context,
    *,
    size: Ramp = (0.30, 0.15),
    gap: Ramp = (0.05, 0.15),
    shift: Ramp = (0.0, 0.05),
    height: Ramp = (0.01, 0.05),
) -> jax.Array:
    """OOD: ``stones`` with smaller, denser stones (``jaxloco.terrain``'s table); from level 0 to
    9 the size shrinks 0.30 -> 0.15 m, the gap widens 0.05 -> 0.15 m (wider than the default
    ``narrow_gap`` at every level), the shift 0 -> 0.05 m and the height 0.01 -> 0.05 m.

    Args:
      size: m, stone width.
      gap: m, gap between stones.
      shift: m, the largest row offset.
      height: m, half-range of the stone tops.
    """
    return _stones(c, size, gap, shift, height)


def _paper_lattice(c: _Context, *more: tuple[int, ...]) -> tuple[_Lattice, list[jax.Array]]:
    """The paper's stone lattice of ``c``, and further uniforms of the shapes ``more`` from the
    same draw (after the lattice's)."""
    half = _lattice_half(c.t, _PAPER_STONES["size"], _PAPER_STONES["gap"])
    u_shift, u_top, *rest = _draw(c.key, *_lattice_shapes(half), *more)
    lat = _stone_lattice(u_shift, u_top, c.t, c.d, **_PAPER_STONES, narrow_gap=c.narrow_gap)
    return lat, rest


@_generator(notches=True)
def stones_rough(
    c: _Context,
    *,
    amplitude: Ramp = (0.025, 0.075),
    lattice: float = 0.2,
    step: float = 0.005,
) -> jax.Array:
    """OOD S+R: the paper's stones with ``rough``'s noise (half-range 0.025 -> 0.075 m from
    level 0 to 9) added to the stone tops; narrow gaps as ``stones``'s, below the noisy tops.

    Args:
      amplitude: m, half-range of the noise (as ``rough``).
      lattice: m, spacing of the noise's nodes.
      step: m, the noise is a multiple of it.
    """
    t = c.t
    lat, (u_noise,) = _paper_lattice(c, _noise_shape(t, lattice))
    noise = _noise(u_noise, t, _lerp(amplitude, c.d), lattice, step)
    reach = _notch_reach(t.s, c.narrow_gap)
    pit = -c.tile.pit_depth
    heights = _on_stones(t, lat, lat.top + noise, c.narrow_gap_depth, pit, reach)
    return _with_platform(t, heights)


def _stones_stairs(c: _Context, sign: float, step_height: Ramp) -> jax.Array:
    t = c.t
    lat, _ = _paper_lattice(c)
    level = sign * _lerp(step_height, c.d) * lat.ring
    reach = _notch_reach(t.s, c.narrow_gap)
    heights = _on_stones(
        t, lat, lat.top + level, c.narrow_gap_depth, level - c.tile.pit_depth, reach, ground=level
    )
    return _with_platform(t, heights)


@_generator(notches=True)
def stones_stairs_up(c: _Context, *, step_height: Ramp = (0.05, 0.23)) -> jax.Array:
    """OOD S+SU: the paper's stones, each ring of stones around the centre one ``step_height``
    (0.05 + 0.18 d m at difficulty d) higher than the ring inside it (the pit follows,
    ``pit_depth`` below its ring); narrow gaps as ``stones``'s, below the lower stone around
    them.

    Args:
      step_height: m, rise from one ring of stones to the next.
    """
    return _stones_stairs(c, 1.0, step_height)


@_generator(notches=True)
def stones_stairs_down(c: _Context, *, step_height: Ramp = (0.05, 0.23)) -> jax.Array:
    """OOD S+SD: as ``stones_stairs_up`` but each ring ``step_height`` lower.

    Args:
      step_height: m, drop from one ring of stones to the next.
    """
    return _stones_stairs(c, -1.0, step_height)
