"""The out-of-domain footholds and holes off the stone lattice: ``beams``, ``pallets``,
``circles`` (narrow footholds) and ``pits``, ``gaps`` (holes in flat ground); the shared
arguments, notches included, in ``_signature``."""

from __future__ import annotations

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
    _notch_reach,
    _platform_distance,
    _randint,
    _shallow_floor,
    _signed,
    _static_cells,
    _with_platform,
)
from jaxloco._terrain_generators._signature import _Context, _generator
from jaxloco._terrain_generators._tile import Ramp


@_generator()
def beams(
    c: _Context,
    *,
    width: Ramp = (0.50, 0.20),
    pitch: float = 1.0,
    height: Ramp = (0.0, 0.05),
) -> jax.Array:
    """OOD: parallel beams along x, ``width`` m wide (their flat tops whole cells), ``pitch`` m
    apart, one centred on the tile's centre line, tops uniform in ``[-height, height]``, over a
    pit at ``-tile.pit_depth`` that opens ``pitch - width`` (a beam has one node more than its
    width's cells: ``jaxloco.terrain``'s "Pits as built"). From level 0 to 9 the width narrows
    0.50 -> 0.20 m and the half-range grows 0 -> 0.05 m.

    Args:
      width: m, beam width.
      pitch: m, distance between beam centre lines (whole cells, at least three).
      height: m, half-range of the beam tops.
    """
    t, d = c.t, c.d
    npitch = _static_cells(pitch, t.s, 3)
    nw = jnp.minimum(_cells(_lerp(width, d), t.s, 1) + 1, npitch - 2)
    half = t.n // npitch + 2
    j = _axis(t.n)
    c0 = (t.n - nw) // 2
    col = jnp.floor_divide(j - c0, npitch)
    on = (j - c0 - col * npitch) < nw
    (u,) = _draw(c.key, (2 * half + 1,))
    tops = _signed(u) * _lerp(height, d)
    top = tops[jnp.clip(col + half, 0, 2 * half)]
    out = jnp.broadcast_to(jnp.where(on, top, -c.tile.pit_depth)[None, :], (t.n, t.n))
    cut = _cut_gaps(t, jnp.broadcast_to(~on[None, :], (t.n, t.n)), npitch - nw)
    return _with_platform(t, jnp.where(cut, 0.0, out))


@_generator(unused=("pit_depth",), notches=True)
def pallets(
    c: _Context,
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
    (as built: whole cells, ``jaxloco.terrain``'s "Pits as built"; the end boards take the cells
    left over, so that a pallet ends in a board); a pallet's top is ``pallet_height`` plus a
    uniform draw in ``[0, extra_height]`` m; slots and spacing drop to the ground, or are
    notches where narrow. From level 0 to 9 the board narrows 0.15 -> 0.10 m, the slot widens
    0.05 -> 0.15 m, the spacing 0.05 -> 0.20 m and the extra height 0 -> 0.144 m.

    Args:
      board: m, width of a top board.
      slot: m, slot between boards.
      spacing: m, gap between pallets.
      footprint: ``(x, y)`` m, a pallet's size.
      pallet_height: m, the base height of a pallet's top.
      extra_height: m, the largest extra height drawn per pallet.
    """
    t, d = c.t, c.d
    slot_m, spacing_m = _lerp(slot, d), _lerp(spacing, d)
    nsl, slot_notch = _gap_nodes(slot_m, t.s, c.narrow_gap)
    nsp, spacing_notch = _gap_nodes(spacing_m, t.s, c.narrow_gap)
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
    (u,) = _draw(c.key, (2 * half + 1, 2 * half + 1))
    tops = (pallet_height + u * _lerp(extra_height, d))[rx[:, None], ry[None, :]]
    in_pallet = in_x[:, None] & in_y[None, :]
    notch = jnp.where(in_pallet, slot_notch, spacing_notch)
    reach = _notch_reach(t.s, c.narrow_gap)
    out = _shallow_floor(on_board, tops, notch, c.narrow_gap_depth, jnp.zeros_like(tops), reach)
    # Slots cut by the platform drop to its level (no gap); those cut by the tile edge rise to the
    # boards, so that a seam between two tiles is no narrower slot.
    cut = _cut_gaps(t, ~on_board, jnp.where(in_pallet, nsl, nsp), platform=False)
    return _with_platform(t, jnp.where(cut, tops, out))


@_generator(notches=True)
def circles(
    c: _Context,
    *,
    diameter: Ramp = (0.60, 0.30),
    gap: Ramp = (0.05, 0.20),
    jitter: Ramp = (0.0, 0.05),
    height: Ramp = (0.01, 0.08),
) -> jax.Array:
    """OOD: disc stones over a pit at ``-tile.pit_depth``, tops uniform in ``[-height, height]``.

    In whole cells (half up): discs whose flat tops are ``diameter`` across (a node is on a disc
    within ``diameter / 2 + 1/4`` cells of its centre, so that the disc has one node more than its
    diameter's cells: ``jaxloco.terrain``'s "Pits as built"), on a square lattice of pitch
    ``diameter + gap`` with one on the tile centre, so the gap between neighbours opens ``gap``;
    each disc moved by a whole number of cells up to ``jitter`` per axis, capped so that
    neighbours keep at least one pit node between them. From level 0 to 9 the diameter shrinks
    0.60 -> 0.30 m, the gap widens 0.05 -> 0.20 m (wider than the default ``narrow_gap``), the
    jitter 0 -> 0.05 m and the half-range 0.01 -> 0.08 m.

    Args:
      diameter: m, disc diameter.
      gap: m, the nominal gap between neighbouring discs.
      jitter: m, the largest per-axis displacement of a disc.
      height: m, half-range of the disc tops.
    """
    t, d = c.t, c.d
    g = _lerp(gap, d)
    ngc = _cells(g, t.s, 1)
    pitch = _cells(_lerp(diameter, d), t.s, 1) + ngc
    ng, notch = _gap_nodes(g, t.s, c.narrow_gap)
    nd = pitch - ng  # nodes across a disc
    nj = jnp.minimum(_cells(_lerp(jitter, d), t.s, 0), (ng - 1) // 2)
    half = _lattice_half(t, diameter, gap)
    m = 2 * half + 1
    u_jit, u_top = _draw(c.key, (m, m, 2), (m, m))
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
    reach = _notch_reach(t.s, c.narrow_gap)
    pit = jnp.full((t.n, t.n), -c.tile.pit_depth)
    out = _shallow_floor(on, tops[kx, ky], notch, c.narrow_gap_depth, pit, reach)
    cut = _cut_gaps(t, ~on, ng - 2 * nj)
    return _with_platform(t, jnp.where(cut, 0.0, out))


@_generator(unused=("pit_depth",), notches=True)
def pits(
    c: _Context,
    *,
    size: Ramp = (0.10, 0.50),
    depth: Ramp = (0.2, 1.0),
    pitch: float = 1.0,
) -> jax.Array:
    """OOD: flat ground (0) with one square hole ``size`` m wide and ``depth`` m deep in each
    ``pitch`` m lattice cell, placed at random in the middle half of the room the cell leaves, so
    neighbouring holes stay at least half of ``pitch - size`` apart. A hole opens ``size`` in
    whole cells (it has one node fewer: ``jaxloco.terrain``'s "Pits as built"); one narrower
    than ``narrow_gap`` is a notch ``narrow_gap_depth`` deep; holes the platform would cut are
    filled. From level 0 to 9 the hole widens 0.10 -> 0.50 m (wider than the default
    ``narrow_gap``) and deepens 0.2 -> 1.0 m: the depth is this terrain's, not the tile's.

    Args:
      size: m, hole width (at most ``pitch`` less one cell).
      depth: m, hole depth.
      pitch: m, lattice cell size (whole cells, at least two).
    """
    t, d = c.t, c.d
    npitch = _static_cells(pitch, t.s, 2)
    nodes, notch = _gap_nodes(_lerp(size, d), t.s, c.narrow_gap)
    ns = jnp.minimum(nodes, npitch - 1)
    room = npitch - ns
    cells = t.n // npitch + 1
    (u,) = _draw(c.key, (cells, cells, 2))
    offs = room // 4 + _randint(u, 0, room // 2)
    i = _axis(t.n)
    k = i // npitch
    a = i - k * npitch
    ox = offs[k[:, None], k[None, :], 0]
    oy = offs[k[:, None], k[None, :], 1]
    hole = (a[:, None] >= ox) & (a[:, None] < ox + ns) & (a[None, :] >= oy) & (a[None, :] < oy + ns)
    hole = hole & ~_cut_gaps(t, hole, ns)
    floor = jnp.where(notch, -c.narrow_gap_depth, -_lerp(depth, d))
    return _with_platform(t, jnp.where(hole, floor, 0.0))


@_generator(unused=("key",), notches=True)
def gaps(c: _Context, *, width: Ramp = (0.05, 0.30), land: float = 1.0) -> jax.Array:
    """OOD: concentric square trenches that open ``width`` m (in whole cells: a trench has one
    node fewer, ``jaxloco.terrain``'s "Pits as built") and are ``pit_depth`` deep, the first at
    the platform's edge, ``land`` m of ground (0) between; a trench narrower than ``narrow_gap``
    is a notch ``narrow_gap_depth`` deep; one the tile's edge cuts is filled. From level 0 to 9
    the width grows 0.05 -> 0.30 m (wider than the default ``narrow_gap``).

    Args:
      width: m, trench width.
      land: m, ground between trenches (whole cells, at least one).
    """
    t, d = c.t, c.d
    w = _lerp(width, d)
    ng, notch = _gap_nodes(w, t.s, c.narrow_gap)
    period = _cells(w, t.s, 1) + _static_cells(land, t.s, 1)
    r = _platform_distance(t)
    trench = (r >= 1) & (jnp.mod(r - 1, period) < ng)
    trench = trench & ~_cut_gaps(t, trench, ng)
    floor = jnp.where(notch, -c.narrow_gap_depth, -c.tile.pit_depth)
    return _with_platform(t, jnp.where(trench, floor, 0.0))
