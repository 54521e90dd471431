"""Laws of jaxloco.terrain: generators, the grid, height sampling, scans and the MuJoCo hfield.

Most tests read one module-wide grid of every terrain at difficulties 0, 0.5 and 1 on the tiny
``TEST`` config (4 m tiles, 0.1 m cells, 1 m platform), so each generator compiles once.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import importlib
import inspect
import math
import pkgutil
import textwrap

import chex
import hypothesis.extra.numpy as hnp
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from jaxloco import terrain as T
from jaxloco._terrain_generators import _signature as SIG
from jaxloco.footmap import scan_grid

KEY = jax.random.key(7)
CFG = T.TEST
S = CFG.horizontal_scale
N = T.tile_cells(CFG.tile_size, S)  # 40
P0 = (N - round(CFG.platform_size / S)) // 2  # first platform node: 15
P1 = N - P0  # 25
DIFFICULTY = (0.0, 0.5, 1.0)  # TEST has 3 levels
ALL_TYPES = tuple(T.GENERATORS)
# The laws of pits as built are read at the default resolution, on 4 m tiles with a 1 m platform.
LAW_TILE = T.TileSpec(4.0, T.TRAINING.horizontal_scale, platform_size=1.0)
LS = LAW_TILE.horizontal_scale
LN = LAW_TILE.cells
P0L = (LN - round(LAW_TILE.platform_size / LS)) // 2  # the platform's first node, both axes
P1L = LN - P0L


@pytest.fixture(scope="module")
def every():
    """Every terrain (columns, ``ALL_TYPES`` order) at levels 0, 1, 2 of ``TEST``."""
    return T.build_grid(KEY, CFG, types=ALL_TYPES)


def tile(grid, name, level):
    return np.asarray(T.tile_heights(grid, level, grid.type_names.index(name)))


def runs(line):
    """``[(value, start, length)]`` of the runs of equal values in a 1-D array."""
    line = np.asarray(line)
    edges = np.flatnonzero(np.diff(line)) + 1
    starts = np.concatenate([[0], edges])
    lengths = np.diff(np.concatenate([starts, [line.size]]))
    return [(line[a], a, k) for a, k in zip(starts, lengths, strict=True)]


def inner_runs(mask, value, p0=P0, p1=P1):
    """Lengths of runs of ``value`` in ``mask`` bounded on both sides (not at the tile edge), along
    both axes, on lines that miss the platform band."""
    n = mask.shape[0]
    keep = [j for j in range(n) if not p0 <= j < p1]
    out = []
    for m in (mask, mask.T):
        for j in keep:
            for v, a, k in runs(m[:, j]):
                if v == value and a > 0 and a + k < n:
                    out.append(k)
    return out


# --------------------------------------------------------------------------------- generators


@pytest.mark.parametrize("name", ALL_TYPES)
def test_shapes_dtypes_finite(every, name):
    for level in range(3):
        h = T.tile_heights(every, level, every.type_names.index(name))
        assert h.shape == (N, N) and h.dtype == jnp.float32
        assert np.isfinite(np.asarray(h)).all()


def test_grid_shape_dtype(every):
    b = round(CFG.border_size / S)
    assert every.heights.shape == (3 * N + 2 * b, len(ALL_TYPES) * N + 2 * b)
    assert every.heights.dtype == jnp.float32
    assert every.tile_origins.shape == (3, len(ALL_TYPES), 3)


def test_deterministic_by_key(every):
    names = ("stones", "discrete", "rough")
    again = T.build_grid(KEY, CFG, types=names)
    other = T.build_grid(jax.random.key(8), CFG, types=names)
    for c, name in enumerate(names):
        for level in range(3):
            np.testing.assert_array_equal(T.tile_heights(again, level, c), tile(every, name, level))
            assert not np.array_equal(T.tile_heights(other, level, c), tile(every, name, level))


def test_difficulty_traced_one_compilation():
    traces = []

    def gen(key, d):
        traces.append(1)
        return T.stairs_up(key, d, T.TileSpec(2.0, horizontal_scale=0.1, platform_size=0.6))

    f = jax.jit(gen)
    a, b = f(KEY, 0.1), f(KEY, 0.9)
    assert len(traces) == 1
    assert float(jnp.abs(b).max()) > float(jnp.abs(a).max())


@pytest.mark.parametrize("name", ALL_TYPES)
def test_platform_flat_at_spawn(every, name):
    col = every.type_names.index(name)
    for level in range(3):
        h = tile(every, name, level)
        plat = h[P0:P1, P0:P1]
        np.testing.assert_array_equal(plat, plat[0, 0])
        assert float(every.tile_origins[level, col, 2]) == plat[0, 0]


def test_slope_grows_with_difficulty(every):
    for level, d in enumerate(DIFFICULTY):
        h = tile(every, "smooth", level)
        slope = np.abs(np.diff(h, axis=0)).max() / S
        assert slope == pytest.approx(0.4 * d, abs=1e-5)


def test_roughness_grows_with_difficulty(every):
    # Second differences remove the slope (except on the pyramid's creases): what is left is the
    # noise, whose size is proportional to its half-range 0.025 + 0.05 d.
    rough = []
    for level in range(3):
        h = tile(every, "rough", level)
        lap = np.abs(np.diff(h, 2, axis=0))[:, np.r_[0:P0, P1:N]]
        rough.append(lap.mean())
    assert rough[0] < rough[1] < rough[2]
    assert rough[2] / rough[0] == pytest.approx(3.0, rel=0.35)


@pytest.mark.parametrize("name, sign", [("stairs_up", -1), ("stairs_down", 1)])
def test_step_height_grows_with_difficulty(every, name, sign):
    for level, d in enumerate(DIFFICULTY):
        h = tile(every, name, level)
        steps = np.diff(h[:, N // 2])[: N // 2 - 1]  # from the edge to the centre
        step = np.abs(steps).max()
        assert step == pytest.approx(0.05 + 0.18 * d, abs=1e-5)
        assert np.all(np.sign(steps[steps != 0]) == sign)  # stairs up: the centre is lowest
        assert h[0, 0] == 0.0


def test_obstacle_height_grows_with_difficulty(every):
    for level, d in enumerate(DIFFICULTY):
        h = tile(every, "discrete", level)
        top = 0.05 + 0.2 * d
        values = np.unique(np.abs(h[h != 0]))
        assert values.max() == pytest.approx(top, abs=1e-6)
        np.testing.assert_allclose(values, [top / 2, top][-len(values) :], atol=1e-6)


@pytest.mark.parametrize(
    "name", ["stones", "small_stones", "stones_rough", "stones_stairs_up", "stones_stairs_down"]
)
def test_stone_gap_grows_and_size_shrinks(name):
    # At the default resolution (0.1 m cells cannot tell the table's gaps apart): a gap has one
    # node fewer than its cells, a stone one more (jaxloco.terrain's "Pits as built").
    gaps, sizes = [], []
    for d in (0.0, 0.5, 1.0):
        pit = pit_mask(layout(name, d), name)
        gaps.append(min(inner_runs(pit, True, P0L, P1L)))
        sizes.append(max(inner_runs(pit, False, P0L, P1L)))
    assert gaps[0] < gaps[2] and gaps == sorted(gaps)
    assert sizes[0] > sizes[2] and sizes == sorted(sizes, reverse=True)
    assert gaps[0] >= 1


PAPER_STONES_TYPES = ["stones", "stones_rough", "stones_stairs_up", "stones_stairs_down"]
STONE_TYPES = PAPER_STONES_TYPES + ["small_stones"]


def layout(name, d, key=KEY):
    """A tile of ``LAW_TILE`` (the default resolution), for the terrains of stones with every
    notch 0.9 m deep: the lattice laws read stones and gaps from pits (the notches are tested
    below)."""
    params = {"narrow_gap_depth": 0.9} if name in STONE_TYPES else {}
    return np.asarray(T.GENERATORS[name](key, d, LAW_TILE, **params))


def pit_mask(h, name):
    """Pit nodes: more than half the pit depth below their neighbourhood's highest stone."""
    if name in ("stones_stairs_up", "stones_stairs_down"):
        local_top = ndimage.maximum_filter(h, size=2 * round(0.3 / LS) + 1)
        return h < local_top - CFG.pit_depth / 2
    return h < -CFG.pit_depth / 2


def test_beam_width_shrinks_with_difficulty(every):
    # A beam has one node more than its width's cells: its flat top is the width (read across
    # the beams, away from the platform, which reaches out to the beams beside it).
    widths = []
    for lv in range(3):
        beam = tile(every, "beams", lv)[:P0] > -0.5
        widths.append(max(k for line in beam for v, a, k in runs(line) if v and 0 < a < N - k))
    assert widths[0] > widths[1] > widths[2] >= 1
    assert widths[0] == round(0.5 / S) + 1 and widths[2] == round(0.2 / S) + 1


def test_pallet_slots_grow_with_difficulty():
    # At the default resolution (at 0.1 m a 5 cm slot is a notch): a slot has one node fewer
    # than its cells.
    slots = [min(inner_runs(layout("pallets", d) > 0.07, False, P0L, P1L)) for d in (0, 0.5, 1)]
    assert slots[0] < slots[2] and slots == sorted(slots)
    assert slots[0] == round(0.05 / LS + 1e-4) - 1


def test_circle_diameter_shrinks_with_difficulty(every):
    dia = [max(inner_runs(tile(every, "circles", lv) > -0.5, True)) for lv in range(3)]
    assert dia[0] > dia[1] > dia[2]
    assert abs(dia[0] * S - 0.6) <= S + 1e-9 and abs(dia[2] * S - 0.3) <= S + 1e-9


def test_pit_size_and_depth_grow_with_difficulty():
    # At the default resolution (at 0.1 m a 10 cm hole is a notch): a hole has one node fewer
    # than its cells.
    tiles = [layout("pits", d) for d in (0.0, 0.5, 1.0)]
    size = [max(inner_runs(h < 0, True, P0L, P1L)) for h in tiles]
    assert size[0] < size[1] < size[2]
    assert size[0] == round(0.10 / LS) - 1 and size[2] == round(0.50 / LS) - 1
    assert [-h.min() for h in tiles] == pytest.approx([0.2, 0.6, 1.0], abs=1e-6)


def test_gap_width_grows_with_difficulty():
    # At the default resolution: a trench has one node fewer than its cells.
    widths = [min(inner_runs(layout("gaps", d) < 0, True, P0L, P1L)) for d in (0.0, 0.5, 1.0)]
    assert widths[0] == round(0.05 / LS + 1e-4) - 1 and widths[0] < widths[1] < widths[2]


def test_stones_stairs_climb_or_descend_by_ring(every):
    for name, sign in (("stones_stairs_up", 1), ("stones_stairs_down", -1)):
        h = tile(every, name, 2)
        edge_stones = h[0][h[0] > h.min() + 0.5 * CFG.pit_depth]
        assert sign * (np.median(edge_stones) - h[N // 2, N // 2]) > 0.2


@pytest.mark.parametrize("level", [0, 9])
def test_stones_match_paper_table(level):
    # The paper's table at the default resolution (8 m tile, 3 m platform), as built: a stone
    # has one node more than its size's cells (its flat top is the size within half a cell), a
    # gap one node fewer than its cells (it opens the gap within half a cell; level 0's 2.5 cm
    # is a notch of one node, read here 0.9 m deep, and its stones a node short).
    size = 0.92 + (0.40 - 0.92) * level / 9
    gap = 0.025 + (0.20 - 0.025) * level / 9
    shift = 0.10 * level / 9
    height = 0.01 + (0.10 - 0.01) * level / 9
    tile_spec = T.TileSpec()
    s, n = tile_spec.horizontal_scale, tile_spec.cells
    np_ = round(tile_spec.platform_size / s)
    h = np.asarray(jax.jit(functools.partial(T.stones, narrow_gap_depth=0.9))(KEY, level / 9))
    p0 = (n - np_) // 2
    stone = h > -0.5
    labels, count = ndimage.label(stone)
    boxes = ndimage.find_objects(labels)
    full = []
    for k, (bx, by) in enumerate(boxes):
        touches_edge = bx.start == 0 or by.start == 0 or bx.stop == n or by.stop == n
        near_platform = (
            bx.start < p0 + np_ + 1 and bx.stop > p0 - 1 and by.start < p0 + np_ + 1
            and by.stop > p0 - 1
        )
        if not (touches_edge or near_platform):
            full.append((bx, by, k + 1))
    assert len(full) >= 10
    widths = {(b.stop - b.start, c.stop - c.start) for b, c, _ in full}
    assert len(widths) == 1
    ns = widths.pop()[0]
    ng = min(inner_runs(~stone, True, p0, p0 + np_))
    if gap < 1.5 * s:  # a notch of one node, taken from the stone (the pitch stays whole)
        assert ng == 1 and abs(ns * s - size) <= s / 2 + 1e-6
    else:
        assert abs((ns - 1) * s - size) <= s / 2 + 1e-6
        assert abs((ng + 1) * s - gap) <= s / 2 + 1e-6
    pitch = ns + ng
    assert pitch == round(size / s + 1e-4) + max(1, round(gap / s + 1e-4))
    c0 = (n - ns) // 2  # documented: the lattice has a stone on the tile centre
    offsets = {((c.start - c0 + pitch // 2) % pitch) - pitch // 2 for _, c, _ in full}
    assert abs(max(abs(o) for o in offsets) * s - shift) <= s
    tops = np.array([h[b, c][labels[b, c] == k].max() for b, c, k in full])
    flat_tops = [np.ptp(h[b, c][labels[b, c] == k]) for b, c, k in full]
    assert max(flat_tops) == 0.0
    assert np.abs(tops).max() <= height + 1e-6 and np.abs(tops).max() >= 0.5 * height
    assert h.min() == -1.0 or level == 0


def test_unknown_type_and_bad_levels_fail():
    with pytest.raises(ValueError, match="unknown"):
        T.build_grid(KEY, CFG, types=("lava",))
    with pytest.raises(ValueError, match="levels"):
        T.build_grid(KEY, CFG, levels=(3,))
    with pytest.raises(ValueError, match="unknown terrain types"):
        T.TerrainConfig(types=("lava",), proportions=(1.0,))
    with pytest.raises(ValueError, match="proportions"):
        T.TerrainConfig(proportions=(1.0,))
    with pytest.raises(ValueError, match="multiple"):
        T.TerrainConfig(tile_size=8.03)


def test_presets():
    assert T.TRAINING.types == T.TRAINING_TYPES and T.TRAINING.num_levels == 10
    assert sum(T.TRAINING.proportions) == pytest.approx(1.0)
    assert T.TRAINING.difficulty(9) == 1.0 and T.TRAINING.difficulty(3) == pytest.approx(1 / 3)
    assert set(T.EVALUATION.types) == set(T.TRAINING_TYPES + T.OOD_TYPES)
    assert T.FLAT.types == ("flat",)


# -------------------------------------------------------------------------------------- grid


def test_index_convention_and_tile_placement(every):
    # heights[i, j] is at origin + (i, j) * s; tile (l, t) is centred at ((l+.5) L, (t+.5) L)
    # and holds exactly what its generator makes from tile_key.
    col = every.type_names.index("gaps")
    ref = T.gaps(T.tile_key(KEY, "gaps", 2), 1.0, CFG.tile)
    np.testing.assert_array_equal(T.tile_heights(every, 2, col), ref)
    b = round(CFG.border_size / S)
    i, j = b + 2 * N + 3, b + col * N + 5
    W_xy = every.origin_xy + jnp.array([i, j]) * S
    assert float(T.sample_heights(every, W_xy)) == pytest.approx(float(every.heights[i, j]))
    centre = np.asarray(every.tile_origins[2, col])
    np.testing.assert_allclose(centre[:2], [2.5 * CFG.tile_size, (col + 0.5) * CFG.tile_size])
    assert float(T.sample_heights(every, centre[:2])) == pytest.approx(centre[2])


def test_border_flat_at_zero(every):
    b = round(CFG.border_size / S)
    h = np.asarray(every.heights)
    assert not h[:b].any() and not h[-b:].any() and not h[:, :b].any() and not h[:, -b:].any()


def test_evaluation_grid_has_training_tiles(every):
    names = ("stones", "rough", "gaps")
    ev = T.build_grid(KEY, CFG, types=names, levels=(2, 1, 0))
    for c, name in enumerate(names):
        for r, level in enumerate(ev.levels):
            np.testing.assert_array_equal(T.tile_heights(ev, r, c), tile(every, name, level))
    np.testing.assert_allclose(ev.type_weights, 1 / 3)


def test_repeated_type_gives_new_instance():
    g = T.build_grid(KEY, CFG, types=("stones", "rough", "stones"))
    assert not np.array_equal(T.tile_heights(g, 1, 0), T.tile_heights(g, 1, 2))


def test_spawn_origins_gather(every):
    rows = jnp.array([[0, 2], [1, 1]])
    cols = jnp.array([[3, 0], [5, 99]])
    o = T.spawn_origins(every, rows, cols)
    assert o.shape == (2, 2, 3)
    np.testing.assert_array_equal(o[1, 1], every.tile_origins[1, len(ALL_TYPES) - 1])


# ---------------------------------------------------------------------------------- sampling

SMALL = np.random.default_rng(0).uniform(-1, 1, (6, 7)).astype(np.float32)
SMALL_GRID = T.grid_from_heights(SMALL, horizontal_scale=0.25, origin_xy=(-1.0, 0.5))


def node_xy(i, j):
    return np.array([-1.0 + 0.25 * i, 0.5 + 0.25 * j], np.float32)


@given(st.integers(0, 5), st.integers(0, 6), st.sampled_from(["bilinear", "triangle"]))
def test_sampling_exact_at_nodes(i, j, method):
    assert float(T.sample_heights(SMALL_GRID, node_xy(i, j), method=method)) == SMALL[i, j]


@given(st.integers(0, 5), st.integers(0, 5), st.floats(0, 1), st.booleans())
def test_sampling_linear_along_cell_edges(i, j, t, along_x):
    if along_x:
        p, a, b = node_xy(i, j) + [0.25 * t, 0], SMALL[i, j], SMALL[i + 1, j]
    else:
        p, a, b = node_xy(i, j) + [0, 0.25 * t], SMALL[i, j], SMALL[i, j + 1]
    for method in ("bilinear", "triangle"):
        got = float(T.sample_heights(SMALL_GRID, p, method=method))
        assert got == pytest.approx((1 - t) * a + t * b, abs=1e-5)


@given(hnp.arrays(np.float32, (16, 2), elements=st.floats(0, 1, width=32)))
def test_bilinear_bounded_by_cell_corners(frac):
    rng = np.random.default_rng(1)
    cells = rng.integers(0, [5, 6], size=(16, 2))
    p = node_xy(cells[:, 0], cells[:, 1]).T + 0.25 * frac * 0.999
    got = np.asarray(T.sample_heights(SMALL_GRID, p))
    corners = np.stack([SMALL[cells[:, 0] + a, cells[:, 1] + b] for a in (0, 1) for b in (0, 1)])
    assert (got >= corners.min(0) - 1e-6).all() and (got <= corners.max(0) + 1e-6).all()
    tri = np.asarray(T.sample_heights(SMALL_GRID, p, method="triangle"))
    c = corners[0] - corners[1] - corners[2] + corners[3]  # h00 - h01 - h10 + h11
    assert (np.abs(got - tri) <= np.abs(c) / 4 + 1e-6).all()


@given(hnp.arrays(np.float32, (8, 2), elements=st.floats(-20, 20, width=32)))
def test_sampling_outside_clamps_to_edge(p):
    clamped = np.clip(p, [-1.0, 0.5], [-1.0 + 5 * 0.25, 0.5 + 6 * 0.25])
    np.testing.assert_allclose(
        T.sample_heights(SMALL_GRID, p), T.sample_heights(SMALL_GRID, clamped), atol=1e-6
    )


@pytest.mark.parametrize("batch", [(), (3,), (2, 4)])
def test_sampling_batch_shapes(batch):
    assert T.sample_heights(SMALL_GRID, np.zeros(batch + (2,))).shape == batch


def test_sampling_rejects_bad_shape():
    with pytest.raises(ValueError, match="'W_points_xy' has shape \\(4, 3\\)"):
        T.sample_heights(SMALL_GRID, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="method"):
        T.sample_heights(SMALL_GRID, np.zeros(2), method="cubic")


# ------------------------------------------------------------------------------- height scan

SCAN = scan_grid()
ROT = np.random.default_rng(2).uniform(-0.5, 0.5, (40, 30)).astype(np.float32)
ROT_GRID = T.grid_from_heights(ROT, horizontal_scale=0.1, origin_xy=(0.3, -1.7))
# The same terrain turned +90 degrees about the world origin: h'(x, y) = h(y, -x).
ROT_GRID_90 = T.grid_from_heights(
    np.rot90(ROT), horizontal_scale=0.1, origin_xy=(-(-1.7 + 29 * 0.1), 0.3)
)


@given(st.floats(1.5, 2.5), st.floats(-0.5, 0.5), st.floats(0.2, 0.6), st.floats(-math.pi, math.pi))
def test_scan_rotates_with_yaw(x, y, z, yaw):
    a = T.height_scan(ROT_GRID, np.array([x, y, z]), yaw, SCAN)
    b = T.height_scan(ROT_GRID_90, np.array([-y, x, z]), yaw + math.pi / 2, SCAN)
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_scan_is_relative_to_base():
    pos = np.array([2.0, 0.4, 0.5], np.float32)
    out = T.height_scan(ROT_GRID, pos, 0.0, SCAN)
    np.testing.assert_array_equal(out[..., :2], SCAN)
    want = T.sample_heights(ROT_GRID, pos[:2] + SCAN) - pos[2]
    np.testing.assert_allclose(out[..., 2], want, atol=1e-6)


def test_scan_drift_and_noise():
    pos, yaw = np.array([2.0, 0.4, 0.5]), 0.7
    drift = np.array([0.03, -0.04, 0.05])
    noise = np.full(SCAN.shape[:2], 0.01)
    got = T.height_scan(ROT_GRID, pos, yaw, SCAN, drift=drift, z_noise=noise)
    shift = np.asarray(jax.numpy.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]))
    moved = np.concatenate([pos[:2] + shift @ drift[:2], pos[2:]])
    ref = T.height_scan(ROT_GRID, moved, yaw, SCAN)
    np.testing.assert_allclose(got[..., :2], SCAN)
    np.testing.assert_allclose(got[..., 2], ref[..., 2] + 0.05 + 0.01, atol=1e-5)


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_scan_batch_shapes(batch):
    pos = np.broadcast_to([2.0, 0.4, 0.5], batch + (3,))
    out = T.height_scan(ROT_GRID, pos, np.zeros(batch), SCAN, drift=np.zeros(batch + (3,)))
    assert out.shape == batch + SCAN.shape[:2] + (3,)


def test_scan_jit_does_not_recompile():
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def scan(grid, pos, yaw, points):
        return T.height_scan(grid, pos, yaw, points)

    scan(ROT_GRID, jnp.zeros((4, 3)), jnp.zeros(4), SCAN)
    scan(ROT_GRID, jnp.ones((4, 3)), jnp.ones(4), SCAN)
    # another grid of the same shapes: the grid is an argument, not a constant
    scan(ROT_GRID.replace(heights=ROT_GRID.heights + 1.0), jnp.ones((4, 3)), jnp.ones(4), SCAN)


def test_grid_is_a_pytree_of_its_arrays_with_static_metadata():
    # The four arrays are the leaves; the geometry is static (part of the treedef), so a jitted
    # function retraces for another scale but not for other heights.
    leaves, treedef = jax.tree.flatten(ROT_GRID)
    assert [x.shape for x in leaves] == [ROT.shape, (2,), (1, 1, 3), (1,)]
    back = jax.tree.unflatten(treedef, leaves)
    assert back.horizontal_scale == 0.1 and back.type_names == ROT_GRID.type_names
    other = ROT_GRID.replace(heights=ROT_GRID.heights + 1.0)
    assert jax.tree.structure(other) == treedef
    np.testing.assert_allclose(other.heights, np.asarray(ROT_GRID.heights) + 1.0)
    assert jax.tree.structure(ROT_GRID.replace(horizontal_scale=0.2)) != treedef
    with pytest.raises(dataclasses.FrozenInstanceError):
        ROT_GRID.heights = None
    shifted = jax.jit(lambda g: g.replace(origin_xy=g.origin_xy + 1.0))(ROT_GRID)
    np.testing.assert_allclose(shifted.origin_xy, [1.3, -0.7], atol=1e-6)


def test_scan_rejects_bad_shapes():
    with pytest.raises(ValueError, match="'W_base_pos' has shape \\(2,\\)"):
        T.height_scan(ROT_GRID, np.zeros(2), 0.0, SCAN)
    with pytest.raises(ValueError, match="batch axes"):
        T.height_scan(ROT_GRID, np.zeros((4, 3)), np.zeros(3), SCAN)


# ----------------------------------------------------------------------------- MuJoCo hfield


@pytest.fixture(scope="module")
def test_grid():
    return T.build_grid(KEY, CFG)


def ray_heights(model, W_xy):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geomid = np.zeros(1, np.int32)
    out = []
    for x, y in W_xy:
        dist = mujoco.mj_ray(
            model, data, np.array([x, y, 10.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid
        )
        out.append(10.0 - dist)
    return np.array(out)


def test_hfield_layout(test_grid):
    hf = T.to_hfield(test_grid)
    nx, ny = test_grid.heights.shape
    assert (hf.nrow, hf.ncol) == (ny, nx) and hf.data.shape == (ny, nx)
    assert hf.data.dtype == np.float32 and hf.data.min() == 0.0 and hf.data.max() == 1.0
    h = np.asarray(test_grid.heights)
    np.testing.assert_allclose(hf.pos[2] + hf.data * hf.size[2], h.T, atol=1e-5)
    np.testing.assert_allclose(hf.pos[:2] - hf.size[:2], test_grid.origin_xy, atol=1e-6)


def test_mujoco_ray_sees_our_heights(test_grid):
    spec = mujoco.MjSpec()
    T.add_hfield_to_spec(spec, T.to_hfield(test_grid))
    model = spec.compile()
    rng = np.random.default_rng(3)
    nx, ny = test_grid.heights.shape
    s, o = test_grid.horizontal_scale, np.asarray(test_grid.origin_xy, np.float64)
    # Grid nodes: exact.
    ij = rng.integers(0, [nx, ny], size=(150, 2))
    ray = ray_heights(model, o + ij * s)
    np.testing.assert_allclose(ray, np.asarray(test_grid.heights)[ij[:, 0], ij[:, 1]], atol=1e-4)
    # Anywhere: MuJoCo's triangles; bilinear within a quarter of the cell's twist.
    W_xy = o + rng.uniform(0, [nx - 1, ny - 1], size=(300, 2)) * s
    ray = ray_heights(model, W_xy)
    W32 = W_xy.astype(np.float32)
    np.testing.assert_allclose(T.sample_heights(test_grid, W32, method="triangle"), ray, atol=2e-4)
    h = np.asarray(test_grid.heights)
    i, j = np.floor((W_xy - o) / s).astype(int).T
    twist = np.abs(h[i, j] - h[i + 1, j] - h[i, j + 1] + h[i + 1, j + 1])
    bil = np.asarray(T.sample_heights(test_grid, W32))
    assert (np.abs(bil - ray) <= twist / 4 + 2e-4).all()


def test_mjcf_snippets_and_data_match_spec():
    h = np.random.default_rng(4).uniform(-0.3, 0.2, (9, 6)).astype(np.float32)
    grid = T.grid_from_heights(h, horizontal_scale=0.2, origin_xy=(1.0, -2.0))
    hf = T.to_hfield(grid)
    asset, geom = T.hfield_mjcf(hf)
    model = mujoco.MjModel.from_xml_string(
        f"<mujoco><asset>{asset}</asset><worldbody>{geom}</worldbody></mujoco>"
    )
    T.write_hfield_data(model, hf)
    W_xy = np.array([1.0, -2.0]) + np.random.default_rng(5).uniform(0, [1.6, 1.0], (50, 2))
    np.testing.assert_allclose(
        ray_heights(model, W_xy), T.sample_heights(grid, W_xy, method="triangle"), atol=1e-5
    )
    with pytest.raises(ValueError, match="no hfield"):
        T.write_hfield_data(model, hf, name="other")


def test_flat_grid_hfield():
    hf = T.to_hfield(T.grid_from_heights(np.zeros((3, 4)), horizontal_scale=1.0))
    assert hf.size[2] == 1.0 and not hf.data.any()


# -- narrow stone gaps (issue 13: a foot must not wedge into a level-0 gap) -------------------


def test_narrow_gaps_are_shallow_and_wide_gaps_are_pits():
    for level, shallow in ((0, True), (1, False), (9, False)):
        h = np.asarray(T.stones(jax.random.key(3), level / 9))
        assert (h.min() > -0.05) == shallow, (level, h.min())


@pytest.mark.parametrize("name", PAPER_STONES_TYPES)
def test_no_terrain_of_the_paper_stones_has_a_pit_at_level0(name):
    # The law: where the paper's gap is narrower than a foot (level 0) no node of any terrain
    # built on the paper's stones lies more than 0.2 m below a neighbour (the drop is the
    # narrow-gap depth plus the stones' relief, ring steps, noise); the gaps are its notches (a
    # deeper notch deepens them); at the wide gaps (level 9) narrow_gap changes nothing.
    gen = T.GENERATORS[name]

    def deepest_drop(h):
        return float((ndimage.maximum_filter(h, size=3) - h).max())

    key0, key9 = T.tile_key(KEY, name, 0), T.tile_key(KEY, name, 9)
    assert deepest_drop(np.asarray(gen(key0, 0.0))) < 0.2
    assert deepest_drop(np.asarray(gen(key0, 0.0, narrow_gap_depth=0.9))) > 0.85
    np.testing.assert_array_equal(gen(key9, 1.0), gen(key9, 1.0, narrow_gap=0.0))


@pytest.mark.parametrize("level", [0, 9])
def test_narrow_gaps_lower_only_the_gap_nodes(level):
    # The narrow-gap floor changes the gaps and nothing else: the stones are those of the lattice
    # with every gap deep, and a gap node lies below every stone node around it.
    h = np.asarray(T.stones(KEY, level / 9))
    h_pit = np.asarray(T.stones(KEY, level / 9, narrow_gap_depth=0.9))
    stone = h_pit > -0.5
    np.testing.assert_array_equal(h[stone], h_pit[stone])
    highest_stone_around = ndimage.maximum_filter(np.where(stone, h_pit, -np.inf), size=3)
    gap = ~stone & np.isfinite(highest_stone_around)
    assert gap.any() and (h[gap] < highest_stone_around[gap]).all()
    if level == 0:  # gap 2.5 cm < narrow_gap: 1 cm below the lowest top around
        assert h[~stone].min() > -0.05
    else:
        np.testing.assert_array_equal(h, h_pit)


def test_a_foot_resting_over_a_level0_gap_stays_within_1cm_of_the_stone_tops():
    # C MuJoCo: a 2 cm sphere carrying a quarter of the A1's weight (3.1 kg) dropped over the
    # middle of a level-0 gap at 5 cm cells (a one-node notch, 10 cm wide at the top); it must
    # come to rest within 1 cm of the lower neighbouring top.
    import mujoco

    s = 0.05
    spec = T.TileSpec(tile_size=3.0, horizontal_scale=s, platform_size=0.05)
    h = np.asarray(T.stones(jax.random.key(3), 0.0, spec))
    gaps = np.argwhere(h < h.max() - 0.015)  # gap nodes (stone tops are within +-1 cm)
    i, j = gaps[len(gaps) // 2]
    lo_top = min(h[a, b] for a in range(i - 1, i + 2) for b in range(j - 1, j + 2)
                 if h[a, b] >= h.max() - 0.02 - 1e-6 and (a, b) != (i, j))
    hf = T.to_hfield(T.grid_from_heights(h, horizontal_scale=s))
    xml = f"""<mujoco><option timestep="0.002"/>
      <asset><hfield name="t" nrow="{hf.nrow}" ncol="{hf.ncol}"
        size="{' '.join(map(str, hf.size))}"/></asset>
      <worldbody><geom type="hfield" hfield="t" pos="{' '.join(map(str, hf.pos))}"/>
        <body pos="{i * s} {j * s} {h.max() + 0.05}"><freejoint/>
          <geom type="sphere" size="0.02" mass="3.1"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    model.hfield_data[:] = hf.data.ravel()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=1000)
    bottom = data.qpos[2] - 0.02
    assert abs(data.qvel[2]) < 0.05  # at rest
    assert bottom > lo_top - 0.01, (bottom, lo_top)


# -- the shared tile spec (issue 14) ---------------------------------------------------------


def test_every_generator_takes_one_tile_spec():
    # The four geometry keywords are no longer repeated: each generator is (key, difficulty,
    # tile, *, its own parameters), tile defaulting to TileSpec().
    for name, gen in T.GENERATORS.items():
        params = inspect.signature(gen).parameters
        assert list(params)[:3] == ["key", "difficulty", "tile"], name
        assert params["tile"].default == T.TileSpec(), name
        assert not {"tile_size", "horizontal_scale", "platform_size", "pit_depth"} & set(params)
        assert all(p.kind is p.KEYWORD_ONLY for p in list(params.values())[3:]), name


@pytest.mark.parametrize("name", ALL_TYPES)
def test_the_old_keywords_still_work_and_warn(name):
    gen = T.GENERATORS[name]
    key = T.tile_key(KEY, name, 1)
    spec = T.TileSpec(tile_size=2.0, horizontal_scale=0.1, platform_size=0.6, pit_depth=0.7)
    with pytest.deprecated_call(match="tile=TileSpec"):
        old = gen(key, 0.7, tile_size=2.0, horizontal_scale=0.1, platform_size=0.6, pit_depth=0.7)
    np.testing.assert_array_equal(old, gen(key, 0.7, spec))
    with pytest.deprecated_call():  # a keyword replaces that field of tile; the rest stay
        np.testing.assert_array_equal(gen(key, 0.7, spec, pit_depth=1.0),
                                      gen(key, 0.7, dataclasses.replace(spec, pit_depth=1.0)))


def test_tile_spec_checks_itself_and_generators_check_their_tile():
    assert T.TileSpec().cells == 400 and T.TileSpec(4.0, 0.1).cells == 40
    with pytest.raises(ValueError, match="multiple"):
        T.TileSpec(tile_size=8.03)
    with pytest.raises(ValueError, match="'platform_size' 0.0"):
        T.TileSpec(platform_size=0.0)
    with pytest.raises(ValueError, match="'platform_size' 9.0"):
        T.TileSpec(platform_size=9.0)
    with pytest.raises(TypeError, match="stones: argument 'tile' is a TerrainConfig"):
        T.stones(KEY, 0.0, CFG)
    with pytest.raises(dataclasses.FrozenInstanceError):
        T.TileSpec().tile_size = 4.0


def test_config_tile_is_the_grids_tile_and_shares_its_defaults():
    assert CFG.tile == T.TileSpec(4.0, 0.1, platform_size=1.0, pit_depth=1.0)
    assert T.TRAINING.tile == T.TileSpec()  # one source for the defaults
    for f in dataclasses.fields(T.TileSpec):
        assert getattr(T.TerrainConfig(), f.name) == f.default
    with pytest.raises(ValueError, match="platform_size"):
        T.TerrainConfig(platform_size=0.0)


def test_the_shared_arguments_are_documented_once_and_in_every_generator():
    # Written once: no generator's own (source) docstring documents key, difficulty, tile or the
    # notch arguments; its public docstring has them, first in Args (the notch ones last) in the
    # words of _signature._ARGS / _NOTCH_ARGS, one entry per parameter in the signature's order,
    # and a Returns section with the tile's shape.
    shared = {"key", "difficulty", "tile", "narrow_gap", "narrow_gap_depth"}
    for name, gen in T.GENERATORS.items():
        (node,) = ast.parse(textwrap.dedent(inspect.getsource(gen))).body
        written = ast.get_docstring(node)
        assert not {a for a in shared if f"\n  {a}:" in written}, name
        doc = inspect.getdoc(gen)
        args = doc.split("\nArgs:\n")[1].split("\n\n")[0]
        assert [line.split(":")[0].strip() for line in args.splitlines()
                if not line.startswith("    ")] == list(inspect.signature(gen).parameters), name
        for a, (used, unused) in SIG._ARGS.items():
            assert any("\n".join(SIG._indent([e])) in args for e in (used, unused)), (name, a)
        if "narrow_gap" in inspect.signature(gen).parameters:
            assert args.endswith("\n".join(SIG._indent(list(SIG._NOTCH_ARGS)))), name
        assert "\nReturns:\n  ``(n, n)``" in doc, name


def _unused(gen, arg):
    """Whether the docstring says the shared input ``arg`` (or the tile's pit_depth) is unused."""
    doc = inspect.getdoc(gen)
    entry = next(line for line in doc.splitlines() if line.startswith(f"  {arg}:"))
    rest = doc[doc.index(entry) + len(entry):].split("\n  ")[0]
    return ("pit_depth`` is" if arg == "tile" else "(unused)") in entry + rest


@pytest.mark.parametrize("name", ALL_TYPES)
def test_what_the_docs_call_unused_changes_nothing_and_the_rest_changes_the_tile(name):
    # The docs' "(unused)" is true: an unused key, difficulty or pit depth changes no height;
    # every input not called unused changes some tile (at the hardest level, a few keys).
    gen, spec = T.GENERATORS[name], T.TileSpec(2.0, 0.05, platform_size=0.5, pit_depth=0.5)
    keys = [jax.random.key(k) for k in range(4)]
    base = np.asarray(gen(keys[0], 1.0, spec))
    variants = {
        "key": [gen(k, 1.0, spec) for k in keys[1:]],
        "difficulty": [gen(keys[0], 0.5, spec)],
        "tile": [gen(keys[0], 1.0, dataclasses.replace(spec, pit_depth=0.9))],
    }
    for arg, outs in variants.items():
        same = all(np.array_equal(base, o) for o in outs)
        assert same == _unused(gen, arg), (name, arg)


# -- the layout: one stage per private module, terrain.py the public face ---------------------

STAGES = ("_terrain_generators", "_terrain_grid", "_terrain_sampling", "_terrain_mujoco")
# What each stage may import of the others (docs/architecture.md: imports point down only).
MAY_IMPORT = {
    "_terrain_generators": set(),
    "_terrain_grid": {"_terrain_generators"},
    "_terrain_sampling": {"_terrain_grid"},
    "_terrain_mujoco": {"_terrain_grid"},
}


def _stage_modules(stage):
    """A stage's module, or a package stage's modules: its ``__init__`` and its rooms."""
    mod = importlib.import_module(f"jaxloco.{stage}")
    rooms = pkgutil.iter_modules(getattr(mod, "__path__", []), f"{mod.__name__}.")
    return [mod] + [importlib.import_module(r.name) for r in rooms]


def _module_tree(mod):
    return ast.parse(inspect.getsource(mod))


def test_the_generators_stage_is_a_package_of_rooms():
    # the reader below sees the rooms, not just the package's face
    rooms = {m.__name__.rsplit(".")[-1] for m in _stage_modules("_terrain_generators")}
    assert {"_tile", "_signature", "_stones"} <= rooms, rooms


@pytest.mark.parametrize("stage", STAGES)
def test_each_stage_imports_only_the_stages_before_it_and_no_mujoco(stage):
    top = [n for mod in _stage_modules(stage) for n in _module_tree(mod).body
           if isinstance(n, ast.Import | ast.ImportFrom)]
    names = {a.name for n in top if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in top if isinstance(n, ast.ImportFrom) and n.module}
    stages = {m.split(".")[1] for m in names if m.startswith("jaxloco._terrain")} - {stage}
    assert stages == MAY_IMPORT[stage], (stage, stages)
    assert not {m for m in names if m.split(".")[0] in ("mujoco", "flax", "optax")}, names


def _defined_names(tree):
    """Top-level public names a module defines -> whether a string literal follows (constants)."""
    out = {}
    for i, node in enumerate(tree.body):
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            out[node.name] = True
            continue
        targets = []
        if isinstance(node, ast.Assign):
            targets = [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            targets = [node.target.id]
        nxt = tree.body[i + 1] if i + 1 < len(tree.body) else None
        doc = isinstance(nxt, ast.Expr) and isinstance(getattr(nxt, "value", None), ast.Constant)
        out.update({t: doc for t in targets})
    return {n: d for n, d in out.items() if not n.startswith("_")}


def test_terrain_reexports_every_public_name_of_its_stages_and_each_constant_is_documented():
    # test_api_docs reads constant docstrings from terrain.py's own source, where the names are
    # now imported: check them where they are assigned.
    seen = {}
    for mod in (m for stage in STAGES for m in _stage_modules(stage)):
        stage = mod.__name__
        for name, documented in _defined_names(_module_tree(mod)).items():
            assert name in T.__all__ and getattr(T, name) is getattr(mod, name), (stage, name)
            assert documented, f"{stage}.{name}: constant without a docstring"
            seen[name] = stage
    assert set(T.__all__) == set(seen) | {"update_levels"}


# -- pits as built (issue 44): the opening of every gap, and the notches ----------------------
# MuJoCo builds the surface from triangles between nodes, so a run of k low nodes between high
# ones opens (k + 1) cells at the top with walls sloping over one cell. The generators give a
# gap one node fewer than its cells (and the feature beside it one more), and lay a gap
# narrower than the foot as a shallow notch. The laws are read at the default resolution on
# 4 m tiles, the opening with MuJoCo's own rays.

FOOT_RADIUS = 0.02  # the A1's foot sphere (jaxloco/robots/a1.xml)
NOTCH_DEPTH = inspect.signature(T.stones).parameters["narrow_gap_depth"].default
PIT_TERRAINS = (
    "stones", "stones_rough", "stones_stairs_up", "stones_stairs_down", "small_stones", "beams",
    "pallets", "circles", "pits", "gaps",
)  # fmt: skip
NOTCH_PARAM = {  # the parameter that sets a terrain's gap (its nominal width)
    "stones": "gap", "small_stones": "gap", "circles": "gap", "pallets": "slot", "pits": "size",
    "gaps": "width",
}  # fmt: skip
LAW_PARAMS = {"circles": {"jitter": (0.0, 0.0)}}  # jitter moves the discs off their nominal gap


def _default(name, param):
    return inspect.signature(T.GENERATORS[name]).parameters[param].default


def _lerp(ramp, d):
    return ramp[0] + (ramp[1] - ramp[0]) * d


def nominal_gaps(name, d):
    """The nominal widths (m) of a terrain's gaps at difficulty ``d`` (its defaults)."""
    if name == "beams":
        return [_default(name, "pitch") - _lerp(_default(name, "width"), d)]
    if name == "pallets":
        return [_lerp(_default(name, "slot"), d), _lerp(_default(name, "spacing"), d)]
    param = NOTCH_PARAM.get(name, "gap")
    return [_lerp(_default(name if name in NOTCH_PARAM else "stones", param), d)]


@functools.cache
def law_generator(name):
    return jax.jit(functools.partial(T.GENERATORS[name], tile=LAW_TILE, **LAW_PARAMS.get(name, {})))


def tile_model(h, s):
    """A MuJoCo model of one tile's heightfield (the tile's node (0, 0) at the world origin)."""
    hf = T.to_hfield(T.grid_from_heights(h, horizontal_scale=s))
    asset, geom = T.hfield_mjcf(hf)
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="0.002"/><asset>{asset}</asset><worldbody>{geom}'
        '<body name="foot" pos="0 0 5"><freejoint/>'
        f'<geom type="sphere" size="{FOOT_RADIUS}" mass="3.1"/></body></worldbody></mujoco>'
    )
    T.write_hfield_data(model, hf)
    return model


def low_nodes(h, name):
    """Pit nodes: the ground between pallets (their boards stand >= 0.144 m), the holes of
    ``pits`` (>= 0.2 m deep), or more than 0.5 m below the highest node within 0.5 m (the
    pits of 1 m; stone tops differ by less, rings of stairs included)."""
    if name == "pallets":
        return h < 0.07
    if name == "pits":
        return h < -0.1
    return h < ndimage.maximum_filter(h, size=2 * round(0.5 / LS) + 1) - 0.5


def slot_lines(h, name):
    """``(axis, index)`` of node lines that cross the terrain's gaps at right angles."""
    if name in ("pallets", "circles", "gaps"):
        return [(0, LN // 2)]  # along x through the centre: slots, spacing, discs, trenches
    if name == "pits":  # along x through the centre row of each hole
        labels, _ = ndimage.label(low_nodes(h, name))
        return [(0, (sy.start + sy.stop - 1) // 2) for _, sy in ndimage.find_objects(labels)]
    return [(1, LN // 2)]  # along y through the centre row of stones, across the beams


def bounded_runs(line):
    """``[(start, stop)]`` of the runs of True in ``line`` not touching its ends."""
    d = np.diff(np.concatenate([[0], line.astype(int), [0]]))
    return [(a, b) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True)
            if a > 0 and b < line.size]


def opening_as_built(model, h, axis, index, a, b, s, below=0.01, step=2.5e-4):
    """The width of the hole between nodes ``a - 1`` and ``b`` (high) along the line, measured
    with ``mj_ray`` where the surface has dropped ``below`` under each side's top; and the
    horizontal run of that ``below`` on each wall (what the probe depth takes off the top)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    line = h[:, index] if axis == 0 else h[index, :]
    top = np.array([line[a - 1], line[b]], np.float64)
    u = np.arange((a - 1) * s, b * s + step / 2, step)
    z = []
    for v in u:  # 1 um off the node lines (the triangles' edges, which a ray may slip through)
        xy = (v + 1e-6, index * s + 1e-6) if axis == 0 else (index * s + 1e-6, v + 1e-6)
        dist = mujoco.mj_ray(model, data, np.array([*xy, 10.0]), np.array([0.0, 0.0, -1.0]),
                             None, 1, 1, np.zeros(1, np.int32))
        z.append(10.0 - dist)
    z = np.array(z)
    left = u[np.flatnonzero(z < top[0] - below)[0]]
    right = u[np.flatnonzero(z < top[1] - below)[-1]]
    drops = top - np.array([line[a], line[b - 1]])
    return right - left + step, float((s * below / drops).sum() + 2 * step)


@pytest.mark.parametrize("name", PIT_TERRAINS)
@settings(max_examples=6, deadline=None)
@given(level=st.integers(0, 9), seed=st.integers(0, 2**16))
def test_the_opening_as_built_matches_the_nominal_gap_within_half_a_cell(name, level, seed):
    # Every gap a foot can enter (nominal >= the foot's diameter), on the lines that cross the
    # terrain's gaps: the hole MuJoCo builds, 1 cm under the walkable tops on either side, is
    # the nominal width within half a cell (plus the 1 cm probe's run down each steep wall).
    d = level / 9
    h = np.asarray(law_generator(name)(jax.random.key(seed), d))
    nominal = nominal_gaps(name, d)
    model = tile_model(h, LS)
    low = low_nodes(h, name)
    measured = 0
    for axis, index in slot_lines(h, name):
        line = low[:, index] if axis == 0 else low[index, :]
        for a, b in bounded_runs(line):
            if P0L <= index < P1L and a < P1L and b > P0L:
                continue  # the platform: ground level, not a gap (pallets)
            opening, probe = opening_as_built(model, h, axis, index, a, b, LS)
            assert opening == pytest.approx((b - a + 1) * LS, abs=probe)  # (k + 1) cells
            err = min(abs(opening - g) for g in nominal)
            assert err <= LS / 2 + probe, (name, level, a, b, opening, nominal)
            measured += 1
    if min(nominal) >= 2 * FOOT_RADIUS:
        assert measured, (name, level)  # gaps the foot can enter are pits, never notches


def notch_nodes(gen, key, d, params):
    """The notch nodes of a tile, those a deeper notch moves, and the tile."""
    h = np.asarray(gen(key, d, LAW_TILE, **params))
    deeper = np.asarray(gen(key, d, LAW_TILE, **params, narrow_gap_depth=NOTCH_DEPTH + 0.3))
    return h, np.abs(deeper - h) > 0.1


@pytest.mark.parametrize("name", PAPER_STONES_TYPES + [n for n in NOTCH_PARAM if n != "stones"])
@settings(max_examples=4, deadline=None)
@given(data=st.data())
def test_a_foot_sized_sphere_dropped_on_a_gap_narrower_than_the_foot_sinks_no_more_than_a_notch(
    name, data
):
    # MuJoCo C: a 2 cm sphere carrying a quarter of the A1 (3.1 kg) dropped over a notch (a gap
    # narrower than the foot's 4 cm) comes to rest at most the notch's depth (1 cm, below the
    # lowest top around it) down, plus 1 mm of contact penetration. The paper's stones at level
    # 0 (2.5 cm), or a terrain whose gap parameter is drawn narrower than the foot.
    gen = T.GENERATORS[name]
    seed = data.draw(st.integers(0, 2**16), "seed")
    if name in NOTCH_PARAM:
        g = data.draw(st.floats(0.005, 2 * FOOT_RADIUS - 1e-3), "gap")
        d = data.draw(st.floats(0.0, 1.0), "difficulty")
        params = {NOTCH_PARAM[name]: (g, g)}
    else:
        d, params = 0.0, {}
    h, notch = notch_nodes(gen, jax.random.key(seed), d, params)
    deep = h < ndimage.maximum_filter(h, size=7) - 0.5
    r = round(0.3 / LS)  # nodes away from the tile's edge; and 2 nodes from any pit
    candidates = np.argwhere(notch & ~ndimage.binary_dilation(deep, iterations=2))
    candidates = candidates[(candidates.min(1) >= r) & (candidates.max(1) < LN - r)]
    assert len(candidates), (name, params)
    i, j = candidates[data.draw(st.integers(0, len(candidates) - 1), "node")]
    model = tile_model(h, LS)
    mdata = mujoco.MjData(model)
    mdata.qpos[:3] = [i * LS, j * LS, h[i - 1 : i + 2, j - 1 : j + 2].max() + FOOT_RADIUS + 0.005]
    mujoco.mj_step(model, mdata, nstep=300)
    # Where it came to rest (a notch follows the tops beside it, so it may roll along it):
    # the lowest top within 3 nodes of that point.
    i, j = np.clip(np.round(mdata.qpos[:2] / LS).astype(int), 3, LN - 4)
    around = h[i - 3 : i + 4, j - 3 : j + 4]
    lowest_top = around[~notch[i - 3 : i + 4, j - 3 : j + 4]].min()
    bottom = mdata.qpos[2] - FOOT_RADIUS
    assert abs(mdata.qvel[2]) < 0.05  # at rest
    assert bottom >= lowest_top - NOTCH_DEPTH - 1e-3, (name, params, bottom, lowest_top)


@pytest.mark.parametrize(
    "name", [n for n, g in T.GENERATORS.items() if "narrow_gap" in inspect.signature(g).parameters]
)
def test_a_bad_notch_argument_is_named(name):
    gen = T.GENERATORS[name]
    with pytest.raises(ValueError, match=f"{name}: argument 'narrow_gap' must be >= 0"):
        gen(KEY, 0.0, CFG.tile, narrow_gap=-0.01)
    with pytest.raises(ValueError, match=f"{name}: argument 'narrow_gap_depth' must be > 0"):
        gen(KEY, 0.0, CFG.tile, narrow_gap_depth=0.0)


@pytest.mark.parametrize("nodes", [201, 4900, 6500])
def test_mjx_collides_a_foot_with_3x3_cells_at_the_default_resolution(nodes):
    # MJX collides a 2 cm foot with ceil(2 r / spacing) + 1 cells per axis; to_hfield rounds the
    # half extents up by ulps so that the spacing MuJoCo derives is not one ulp short of 2 cm,
    # which made the training grid's 6500 nodes 4 cells (1.8 x the prisms).
    from mujoco.mjx._src import collision_driver

    from jaxloco import robot

    h = np.zeros((nodes, 3), np.float32)
    h[0, 0] = 1.0
    hf = T.to_hfield(T.grid_from_heights(h, horizontal_scale=LS))
    assert 2 * hf.size[0] / (nodes - 1) >= LS and hf.size[0] == pytest.approx((nodes - 1) * LS / 2)
    model = robot.build_model(hfield_data=hf.data, hfield_size=hf.size, hfield_pos=hf.pos)
    patches = {k.subgrid_size for k in collision_driver._geom_groups(model) if k.subgrid_size}
    assert {int(a) for a, _ in patches} == {math.ceil(2 * FOOT_RADIUS / LS - 1e-9) + 1}
