"""Laws of the support-polygon margins, the CoP, the capture point and the stability reward.

The numpy references below build the hull explicitly (Andrew's monotone chain, float64) and take
the signed distance to its edge segments: an independent route from ``jaxloco.stability``'s
sort-free, hull-free formula. Every jitted function is compiled once per input shape (module-level
``jax.jit`` wrappers, fixed shapes per strategy), so the property tests cost little per example.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import stability

# Coordinates on a 1/8 m grid are exact in float32, so they produce exactly coincident feet,
# exactly collinear feet and points exactly on vertices and edges; continuous floats cover the rest.
coords = st.one_of(
    st.integers(-8, 8).map(lambda k: k / 8),
    st.floats(-1.0, 1.0, width=32, allow_subnormal=False),
)
feet_st = hnp.arrays(np.float32, (4, 2), elements=coords)
point_st = hnp.arrays(np.float32, (2,), elements=coords)
mask_st = hnp.arrays(np.bool_, (4,))
forces_st = hnp.arrays(
    np.float32,
    (4,),
    elements=st.one_of(st.just(0.0), st.floats(-20.0, 200.0, width=32, allow_subnormal=False)),
)

# float32 rounding of unit-scale inputs is about 1e-7 m. The near-degenerate inside decision of
# ``_signed_margin`` is bounded by 64 ulps of the scale (< 2e-5 m for coordinates in [-1, 1]);
# sweeps of near-collinear and near-coincident feet measured errors below 4e-7 m.
ATOL = 2e-6

margin_jit = jax.jit(stability.support_margin)
cop_jit = jax.jit(stability.center_of_pressure)
cop_margin_jit = jax.jit(stability.cop_margin)
com_margin_jit = jax.jit(stability.com_margin)
capture_point_jit = jax.jit(stability.capture_point)
cp_margin_jit = jax.jit(stability.capture_point_margin)


@functools.cache
def _cop_margin_with_threshold(min_force: float):
    return jax.jit(functools.partial(stability.cop_margin, min_force=min_force))


# ---------------------------------------------------------------------------------------------
# numpy references (float64)
# ---------------------------------------------------------------------------------------------


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def ref_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull without collinear vertices (monotone chain), ``(n, 2)``."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return np.array(pts, dtype=np.float64).reshape(-1, 2)
    lower: list = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


def ref_segment_distance(p, a, b) -> float:
    p, a, b = (np.asarray(x, np.float64) for x in (p, a, b))
    e = b - a
    den = float(e @ e)
    t = 0.0 if den == 0 else min(1.0, max(0.0, float((p - a) @ e) / den))
    return float(np.linalg.norm(p - (a + t * e)))


def ref_edges(hull: np.ndarray):
    return list(zip(hull, np.roll(hull, -1, axis=0), strict=True)) if len(hull) >= 3 else []


def ref_inside_ray_casting(p, hull: np.ndarray) -> bool:
    """Crossing-number point-in-polygon test (strict interior up to boundary ties)."""
    x, y = float(p[0]), float(p[1])
    inside = False
    for a, b in ref_edges(hull):
        if (a[1] > y) != (b[1] > y):
            x_cross = a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if x < x_cross:
                inside = not inside
    return inside


def ref_signed_distance(p, feet, mask) -> float:
    """Brute force: the hull, then +-(distance to its boundary), sign by edge orientation."""
    pts = np.asarray(feet, np.float64)[np.asarray(mask, bool)]
    if len(pts) == 0:
        return stability.NO_CONTACT_MARGIN
    hull = ref_hull(pts)
    if len(hull) == 1:
        return -float(np.linalg.norm(np.asarray(p, np.float64) - hull[0]))
    if len(hull) == 2:
        return -ref_segment_distance(p, hull[0], hull[1])
    dist = min(ref_segment_distance(p, a, b) for a, b in ref_edges(hull))
    inside = all(_cross(a, b, p) > 0 for a, b in ref_edges(hull))
    return dist if inside else -dist


def ref_width(hull: np.ndarray) -> float:
    """Minimum width of a convex polygon: min over edges of the farthest vertex's distance."""
    widths = []
    for a, b in ref_edges(hull):
        n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        widths.append(float(np.max(np.abs((hull - a) @ n))))
    return min(widths)


def ref_area(hull: np.ndarray) -> float:
    x, y = hull[:, 0], hull[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _has_area(feet, mask) -> bool:
    hull = ref_hull(np.asarray(feet, np.float64)[mask])
    return len(hull) >= 3 and ref_area(hull) > 1e-9


# ---------------------------------------------------------------------------------------------
# support_margin: geometry laws
# ---------------------------------------------------------------------------------------------


@given(point_st, feet_st, mask_st)
def test_margin_matches_bruteforce_signed_distance(p, feet, mask):
    got = float(margin_jit(p, feet, mask))
    assert got == pytest.approx(ref_signed_distance(p, feet, mask), abs=ATOL)


@given(point_st, feet_st, mask_st)
def test_margin_sign_agrees_with_point_in_polygon(p, feet, mask):
    got = float(margin_jit(p, feet, mask))
    if not mask.any():
        assert got == stability.NO_CONTACT_MARGIN
        return
    hull = ref_hull(feet.astype(np.float64)[mask])
    ref = ref_signed_distance(p, feet, mask)
    if abs(ref) > 10 * ATOL:  # away from the boundary the sign is unambiguous
        assert (got > 0) == ref_inside_ray_casting(p, hull)
    else:
        assert abs(got) <= 11 * ATOL


@given(point_st, feet_st, mask_st, st.floats(-math.pi, math.pi), point_st)
def test_margin_is_invariant_under_rotating_and_translating_everything(p, feet, mask, theta,
                                                                       shift):
    R = _rotation(theta)
    p2 = (R @ p.astype(np.float64) + shift).astype(np.float32)
    feet2 = (feet.astype(np.float64) @ R.T + shift).astype(np.float32)
    got = margin_jit(np.stack([p, p2]), np.stack([feet, feet2]), np.stack([mask, mask]))
    assert float(got[1]) == pytest.approx(float(got[0]), abs=2 * ATOL)


@given(point_st, feet_st, mask_st, st.permutations(range(4)))
def test_margin_is_invariant_under_permuting_the_feet(p, feet, mask, perm):
    perm = list(perm)
    got = margin_jit(np.stack([p, p]), np.stack([feet, feet[perm]]), np.stack([mask, mask[perm]]))
    assert float(got[1]) == pytest.approx(float(got[0]), abs=ATOL)


@given(point_st, feet_st, mask_st)
def test_inside_margin_is_bounded_by_the_inscribed_circle(p, feet, mask):
    # An inside margin m is the radius of a disc centred at p inside the polygon, so m is at most
    # half the polygon's minimum width, at most sqrt(area / pi), at most the distance from p to
    # each hull edge's line, and at most the distance from p to each hull vertex (a contacted
    # foot inside the hull is no bound: p may sit on it).
    got = float(margin_jit(p, feet, mask))
    if got <= 0:
        return
    assert _has_area(feet, mask) or got <= ATOL  # a point or segment has no inside
    hull = ref_hull(feet.astype(np.float64)[mask])
    if len(hull) < 3:
        return
    assert got <= 0.5 * ref_width(hull) + ATOL
    assert got <= math.sqrt(ref_area(hull) / math.pi) + ATOL
    for a, b in ref_edges(hull):
        line_dist = abs(_cross(a, b, p)) / np.linalg.norm(b - a)
        assert got <= line_dist + ATOL
    assert got <= np.min(np.linalg.norm(hull - p, axis=-1)) + ATOL


@given(feet_st, mask_st, st.integers(0, 3), st.floats(0.0, 1.0))
def test_margin_is_zero_on_edges_and_vertices(feet, mask, edge, t):
    if not mask.any():
        return
    hull = ref_hull(feet.astype(np.float64)[mask])
    a = hull[edge % len(hull)]
    b = hull[(edge + 1) % len(hull)]
    on_boundary = (a + t * (b - a)).astype(np.float32)  # t = 0 or 1: a vertex
    assert abs(float(margin_jit(on_boundary, feet, mask))) <= ATOL
    assert abs(float(margin_jit(a.astype(np.float32), feet, mask))) <= ATOL


def test_margin_worked_examples():
    # Stance rectangle 0.4 m x 0.2 m: FR (0.2, -0.1), FL (0.2, 0.1), RR (-0.2, -0.1), RL (-0.2, 0.1)
    feet = np.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]], np.float32)
    all4 = np.ones(4, bool)
    cases = [
        ((0.0, 0.0), all4, 0.1),  # centre: 0.1 m to both side edges
        ((0.15, 0.02), all4, 0.05),  # 0.05 m to the front edge x = 0.2
        ((0.5, 0.0), all4, -0.3),  # 0.3 m in front of the front edge
        ((0.5, 0.5), all4, -0.5),  # 0.3 m in x and 0.4 m in y beyond FL: -hypot = -0.5
        ((0.2, 0.1), all4, 0.0),  # on the FL vertex
        # FR + RL (trot diagonal): a segment; the centre is on it, (0, 0.1) is 0.2/sqrt(5) off it
        ((0.0, 0.0), np.array([1, 0, 0, 1], bool), 0.0),
        ((0.0, 0.1), np.array([1, 0, 0, 1], bool), -0.2 / math.sqrt(5)),
        ((0.5, 0.0), np.array([1, 0, 0, 0], bool), -math.hypot(0.3, 0.1)),  # FR alone
        ((0.3, 0.3), np.zeros(4, bool), stability.NO_CONTACT_MARGIN),  # flight
    ]
    for p, mask, want in cases:
        got = float(margin_jit(np.array(p, np.float32), feet, mask))
        assert got == pytest.approx(want, abs=1e-6), (p, mask)


@pytest.mark.parametrize(
    "name, feet, mask",
    [
        ("collinear", [[0.0, 0.0], [0.1, 0.05], [0.3, 0.15], [-0.2, -0.1]], [1, 1, 1, 1]),
        ("coincident", [[0.1, 0.1], [0.1, 0.1], [0.1, 0.1], [0.4, 0.5]], [1, 1, 1, 0]),
        ("two feet, rotated", [[0.13, -0.07], [0.5, 0.5], [-0.11, 0.09], [0.5, 0.5]], [1, 0, 1, 0]),
    ],
)
def test_degenerate_support_margin_is_minus_distance_to_point_or_segment(name, feet, mask):
    feet = np.asarray(feet, np.float32)
    mask = np.asarray(mask, bool)
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(-0.6, 0.6, (200, 2)), feet[mask]]).astype(np.float32)
    got = np.asarray(margin_jit(pts, feet, mask))
    want = np.array([ref_signed_distance(p, feet, mask) for p in pts])
    assert np.all(want <= 0)
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_collinear_supports_rounded_to_float32_are_segments():
    # Feet on random lines, rounded to float32, so collinear only up to rounding. Every edge-line
    # term of such a support is within rounding of 0 and can come out positive, yet a point on
    # the line beyond the contacted feet is outside by its distance to the segment they span.
    # (Dropping the ``dist <= g + slack`` inside test of ``_signed_margin`` fails here, with
    # errors up to 0.8 m on 14 of these 4096 cases.)
    rng = np.random.default_rng(4)
    n = 4096
    theta = rng.uniform(-np.pi, np.pi, n)
    d = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    base = rng.uniform(-1.0, 1.0, (n, 2))
    s = rng.uniform(-0.3, 0.3, (n, 4))  # feet at base + s d
    t = rng.uniform(-1.0, 1.0, n)  # the point at base + t d
    feet = (base[:, None] + s[..., None] * d[:, None]).astype(np.float32)
    p = (base + t[:, None] * d).astype(np.float32)
    mask = rng.uniform(size=(n, 4)) < 0.85
    lo = np.where(mask, s, np.inf).min(axis=-1)
    hi = np.where(mask, s, -np.inf).max(axis=-1)
    want = -np.maximum(np.maximum(lo - t, t - hi), 0.0)
    want = np.where(mask.any(axis=-1), want, stability.NO_CONTACT_MARGIN)
    np.testing.assert_allclose(margin_jit(p, feet, mask), want, atol=ATOL)


# ---------------------------------------------------------------------------------------------
# centre of pressure and cop_margin
# ---------------------------------------------------------------------------------------------


@given(feet_st, mask_st, st.floats(0.5, 500.0, width=32))
def test_cop_of_equal_forces_is_the_centroid_of_the_loaded_feet(feet, mask, force):
    got = np.asarray(cop_jit(feet, force * mask.astype(np.float32)))
    want = feet[mask].mean(axis=0) if mask.any() else feet.mean(axis=0)  # unloaded: mean of all
    np.testing.assert_allclose(got, want, atol=1e-5)


@given(feet_st, forces_st)
def test_cop_is_the_weighted_mean_of_the_clamped_forces(feet, forces):
    got = np.asarray(cop_jit(feet, forces))
    w = np.maximum(forces.astype(np.float64), 0.0)
    want = (w @ feet) / w.sum() if w.sum() > 1e-6 else feet.mean(axis=0)
    np.testing.assert_allclose(got, want, atol=1e-5)
    # clamped weights are convex: the CoP never leaves the loaded feet's bounding box
    loaded = feet[w > 0] if w.sum() > 1e-6 else feet
    assert np.all(got >= loaded.min(axis=0) - 1e-5) and np.all(got <= loaded.max(axis=0) + 1e-5)


@given(feet_st, forces_st, st.sampled_from([0.0, 1.0, 5.0]))
def test_cop_margin_is_the_support_margin_of_the_cop(feet, forces, min_force):
    got = float(_cop_margin_with_threshold(min_force)(feet, forces))
    cop = np.asarray(cop_jit(feet, forces))
    want = ref_signed_distance(cop, feet, forces > min_force)
    assert got == pytest.approx(want, abs=ATOL)


def test_cop_margin_worked_examples():
    feet = np.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]], np.float32)
    # Equal load: CoP at the centre, 0.1 m from the side edges.
    assert float(cop_margin_jit(feet, np.full(4, 30.0))) == pytest.approx(0.1, abs=1e-6)
    # Front-heavy 3:1: CoP x = (0.2 * 3 - 0.2) / 4 = 0.1, so 0.1 m from the front and the sides.
    f = np.array([45.0, 45.0, 15.0, 15.0])
    assert float(cop_margin_jit(feet, f)) == pytest.approx(0.1, abs=1e-6)
    # Trot (FR + RL): the CoP is on the diagonal, margin 0.
    assert float(cop_margin_jit(feet, np.array([60.0, 0.0, 0.0, 60.0]))) == pytest.approx(
        0.0, abs=1e-6
    )
    # Trot with FL grazing at 0.5 N, below the 1 N threshold: FL spans nothing but still pulls
    # the CoP off the FR-RL diagonal by its force share times its distance to that line,
    # 0.5 / 120.5 * 0.2 / sqrt(1.25) = 0.742 mm.
    f = np.array([60.0, 0.5, 0.0, 60.0])
    want = -0.5 / 120.5 * 0.2 / math.sqrt(1.25)
    assert float(cop_margin_jit(feet, f)) == pytest.approx(want, abs=1e-6)
    # No foot above min_force: flight.
    assert float(cop_margin_jit(feet, np.array([0.9, 0.0, -3.0, 0.2]))) == (
        stability.NO_CONTACT_MARGIN
    )


# ---------------------------------------------------------------------------------------------
# capture point, com and cp margins
# ---------------------------------------------------------------------------------------------


@given(point_st, hnp.arrays(np.float32, (), elements=st.floats(-1.0, 2.0, width=32)))
def test_capture_point_equals_com_at_zero_velocity(com, height):
    got = np.asarray(capture_point_jit(com, np.zeros(2, np.float32), height))
    np.testing.assert_array_equal(got, com)


def test_capture_point_worked_example_and_height_clamp():
    # z = 0.2725 m, g = 9.81: omega0 = sqrt(36) = 6 /s; v = (0.6, -0.3) m/s -> offset (0.1, -0.05).
    cp = stability.capture_point(np.array([1.0, 2.0]), np.array([0.6, -0.3]), 0.2725)
    np.testing.assert_allclose(cp, [1.1, 1.95], atol=1e-6)
    # Lunar gravity 1.6 m/s^2 at z = 0.4: omega0 = 2 /s; v = 1 m/s -> 0.5 m.
    cp = stability.capture_point(np.zeros(2), np.array([1.0, 0.0]), 0.4, gravity=1.6)
    np.testing.assert_allclose(cp, [0.5, 0.0], atol=1e-6)
    # CoM at or below the ground: clamped height 0, the CP collapses onto the CoM.
    cp = stability.capture_point(np.zeros((2, 2)), np.ones((2, 2)), np.array([0.0, -0.3]))
    np.testing.assert_array_equal(cp, np.zeros((2, 2)))


@given(point_st, point_st, feet_st, mask_st)
def test_com_and_capture_point_margins_are_support_margins(com, vel, feet, mask):
    height = np.float32(0.3)
    cp = np.asarray(capture_point_jit(com, vel, height))
    want_cp = ref_signed_distance(cp, feet, mask)
    got_cp = float(cp_margin_jit(com, vel, height, feet, mask))
    assert got_cp == pytest.approx(want_cp, abs=3 * ATOL)
    got_com = float(com_margin_jit(com, feet, mask))
    assert got_com == pytest.approx(ref_signed_distance(com, feet, mask), abs=ATOL)


# ---------------------------------------------------------------------------------------------
# stability_reward
# ---------------------------------------------------------------------------------------------


@given(hnp.arrays(np.float32, (8,),
                  elements=st.floats(-2.0, 2.0, width=32, allow_subnormal=False)))
def test_reward_is_the_margin_inside_and_a_bounded_continuous_penalty_outside(m):
    r = np.asarray(stability.stability_reward(m, outside_penalty=0.2, outside_slope=5.0))
    inside = m >= 0
    np.testing.assert_array_equal(r[inside], m[inside])
    out = r[~inside]
    assert np.all(out < 0) and np.all(out >= -0.2)
    np.testing.assert_allclose(out, np.maximum(5.0 * m[~inside], -0.2), rtol=1e-6)


def test_reward_defaults_and_continuity_at_the_boundary():
    r = stability.stability_reward(np.array([0.13, 0.0, -1e-8, -0.05, -3.0], np.float32))
    # default: slope 1, bounded by OUTSIDE_PENALTY = 0.1
    np.testing.assert_allclose(r, [0.13, 0.0, -1e-8, -0.05, -0.1], rtol=1e-6)
    assert stability.stability_reward(stability.NO_CONTACT_MARGIN) == 0.0


# ---------------------------------------------------------------------------------------------
# NaN in, NaN out (issue 15: NaN and inf became 0.0, the feet's mean or com_xy)
# ---------------------------------------------------------------------------------------------

# Mostly finite elements with NaN and +-inf mixed in, so that hypothesis shrinks a failure to the
# one non-finite entry that matters.
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
maybe_bad = st.one_of(coords, coords, non_finite)
feet_bad_st = hnp.arrays(np.float32, (4, 2), elements=maybe_bad)
point_bad_st = hnp.arrays(np.float32, (2,), elements=maybe_bad)
forces_bad_st = hnp.arrays(
    np.float32, (4,), elements=st.one_of(st.floats(-20.0, 200.0, width=32), non_finite)
)
height_bad_st = hnp.arrays(np.float32, (), elements=st.one_of(st.floats(-1.0, 2.0, width=32),
                                                              non_finite))


def _takes_part_non_finite(point, feet, mask) -> bool:
    """The reference rule: the point or a contacted foot holds a NaN or inf."""
    return not (np.isfinite(point).all() and np.isfinite(feet[mask]).all())


@given(point_bad_st, feet_bad_st, mask_st)
def test_nan_in_nan_out_support_margin(p, feet, mask):
    got = float(margin_jit(p, feet, mask))
    if _takes_part_non_finite(p, feet, mask):
        assert math.isnan(got)
    else:  # a non-finite foot out of contact is ignored: the same value as with a finite one
        clean = np.where(np.isfinite(feet), feet, np.float32(0.5))
        assert got == float(margin_jit(p, clean, mask)) and math.isfinite(got)


@given(point_bad_st, feet_bad_st, mask_st)
def test_nan_in_nan_out_com_margin(com, feet, mask):
    got = float(com_margin_jit(com, feet, mask))
    assert math.isnan(got) == _takes_part_non_finite(com, feet, mask)


@given(feet_bad_st, forces_bad_st)
def test_nan_in_nan_out_center_of_pressure(feet, forces):
    got = np.asarray(cop_jit(feet, forces))
    bad = not (np.isfinite(feet).all() and np.isfinite(forces).all())
    assert np.isnan(got).all() if bad else np.isfinite(got).all()


@given(feet_bad_st, forces_bad_st, st.sampled_from([0.0, 1.0]))
def test_nan_in_nan_out_cop_margin(feet, forces, min_force):
    got = float(_cop_margin_with_threshold(min_force)(feet, forces))
    bad = not (np.isfinite(feet).all() and np.isfinite(forces).all())
    assert math.isnan(got) == bad
    # ... and the reward keeps it NaN, for the training loop's NaN guard to see
    assert math.isnan(float(stability.stability_reward(got))) == bad


@given(point_bad_st, point_bad_st, height_bad_st, feet_bad_st, mask_st)
def test_nan_in_nan_out_capture_point(com, vel, height, feet, mask):
    cp = np.asarray(capture_point_jit(com, vel, height))
    bad = not (np.isfinite(com).all() and np.isfinite(vel).all() and np.isfinite(height))
    assert np.isnan(cp).all() if bad else np.isfinite(cp).all()
    got = float(cp_margin_jit(com, vel, height, feet, mask))
    assert math.isnan(got) == (bad or not np.isfinite(feet[mask]).all())


_F = np.asarray([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]], np.float32)
_ALL = np.ones(4, bool)
_LOAD = np.full(4, 30.0, np.float32)


@pytest.mark.parametrize(
    "call",
    [  # the review's ten cases, each of which returned a finite value
        lambda: stability.support_margin([math.nan, 0.0], _F, _ALL),
        lambda: stability.support_margin([0.0, 0.0], np.where([[1, 0], [0, 0], [0, 0], [0, 0]],
                                                              np.float32(math.nan), _F), _ALL),
        lambda: stability.support_margin([math.inf, 0.0], _F, _ALL),
        lambda: stability.support_margin([0.0, 0.0], np.where([[0, 0], [0, 1], [0, 0], [0, 0]],
                                                              np.float32(math.inf), _F), _ALL),
        lambda: stability.center_of_pressure(_F, [math.nan, 30.0, 30.0, 30.0]),
        lambda: stability.cop_margin(_F, [math.nan, 30.0, 30.0, 30.0]),
        lambda: stability.cop_margin(np.where([[1, 0], [0, 0], [0, 0], [0, 0]],
                                              np.float32(math.nan), _F), _LOAD),
        lambda: stability.cop_margin(_F, [math.inf, 30.0, 30.0, 30.0]),
        lambda: stability.com_margin([math.nan, 0.0], _F, _ALL),
        lambda: stability.capture_point([0.0, 0.0], [0.6, 0.0], math.nan),
    ],
)
def test_nan_in_nan_out_the_reviews_cases(call):
    assert np.isnan(np.asarray(call())).all()


@given(point_st, feet_st, mask_st, forces_st, point_st,
       hnp.arrays(np.float32, (), elements=st.floats(-1.0, 2.0, width=32)))
def test_finite_in_finite_out_on_every_legal_input(p, feet, mask, forces, vel, height):
    """The NaN checks leave legal input alone: no contact, coincident feet, zero forces and a
    height <= 0 all give finite values."""
    for value in (margin_jit(p, feet, mask), com_margin_jit(p, feet, mask),
                  cop_jit(feet, forces), cop_margin_jit(feet, forces),
                  capture_point_jit(p, vel, height), cp_margin_jit(p, vel, height, feet, mask)):
        assert np.isfinite(np.asarray(value)).all()


def test_nan_in_one_robot_leaves_the_others_alone():
    feet = np.broadcast_to(_F, (3, 4, 2)).copy()
    feet[1, 2, 0] = np.nan
    got = np.asarray(cop_margin_jit(feet, np.broadcast_to(_LOAD, (3, 4))))
    assert np.isnan(got[1]) and got[0] == got[2] == pytest.approx(0.1, abs=1e-6)


# ---------------------------------------------------------------------------------------------
# batching, jit, vmap, grad
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "p_shape, feet_shape", [((), ()), ((5,), (5,)), ((2, 3), (2, 3)), ((3, 1), (4,)), ((6,), ())]
)
def test_batch_axes_of_any_rank_give_the_same_answers_as_a_loop(p_shape, feet_shape):
    rng = np.random.default_rng(1)
    p = rng.uniform(-0.4, 0.4, p_shape + (2,)).astype(np.float32)
    feet = rng.uniform(-0.3, 0.3, feet_shape + (4, 2)).astype(np.float32)
    forces = rng.uniform(-10.0, 80.0, feet_shape + (4,)).astype(np.float32)
    mask = forces > 5.0
    batch = np.broadcast_shapes(p_shape, feet_shape)
    got = np.asarray(margin_jit(p, feet, mask))
    got_cop = np.asarray(cop_margin_jit(feet, forces))
    assert got.shape == batch and got_cop.shape == feet_shape
    pb = np.broadcast_to(p, batch + (2,))
    fb = np.broadcast_to(feet, batch + (4, 2))
    mb = np.broadcast_to(mask, batch + (4,))
    for i in np.ndindex(*batch):
        assert got[i] == pytest.approx(float(margin_jit(pb[i], fb[i], mb[i])), abs=1e-6)
    for i in np.ndindex(*feet_shape):
        assert got_cop[i] == pytest.approx(float(cop_margin_jit(feet[i], forces[i])), abs=1e-6)


def test_vmap_matches_batch_axes():
    rng = np.random.default_rng(2)
    feet = rng.uniform(-0.3, 0.3, (16, 4, 2)).astype(np.float32)
    forces = rng.uniform(-10.0, 80.0, (16, 4)).astype(np.float32)
    cop_margin = functools.partial(stability.cop_margin, min_force=2.0)
    vmapped = jax.jit(jax.vmap(cop_margin))(feet, forces)
    np.testing.assert_allclose(vmapped, jax.jit(cop_margin)(feet, forces), atol=1e-7)


_FEET = [[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]]
_DEGENERATE = {
    "centre": ([0.0, 0.0], _FEET, [1, 1, 1, 1]),
    "on a vertex": ([0.2, 0.1], _FEET, [1, 1, 1, 1]),
    "on an edge": ([0.2, 0.0], _FEET, [1, 1, 1, 1]),
    "all coincident": ([0.0, 0.0], [[0.1, 0.1]] * 4, [1, 1, 1, 1]),
    "point on coincident feet": ([0.1, 0.1], [[0.1, 0.1]] * 4, [1, 1, 1, 1]),
    "two coincident + one": ([0.0, 0.0], [[0.1, 0.1], [0.1, 0.1], [-0.1, 0.0], [9.0, 9.0]],
                             [1, 1, 1, 0]),
    "collinear, point on the line": ([0.05, 0.025], [[0.0, 0.0], [0.1, 0.05], [0.2, 0.1],
                                                     [0.3, 0.15]], [1, 1, 1, 1]),
    "collinear, point off the line": ([0.0, 0.2], [[0.0, 0.0], [0.1, 0.05], [0.2, 0.1],
                                                   [0.3, 0.15]], [1, 1, 1, 1]),
    "one foot, point on it": ([0.2, -0.1], _FEET, [1, 0, 0, 0]),
    "two feet, point on the segment": ([0.0, 0.0], _FEET, [1, 0, 0, 1]),
    "no contact": ([0.0, 0.0], _FEET, [0, 0, 0, 0]),
}


def _all_finite(tree) -> bool:
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree_util.tree_leaves(tree))


@jax.jit
def _degenerate_values_and_grads(p, feet, mask, z):
    """Value and gradient of every margin at one configuration (compiled once for all cases)."""
    forces = 50.0 * mask.astype(jnp.float32)  # the same support, as forces through the CoP
    return (
        jax.value_and_grad(stability.support_margin, argnums=(0, 1))(p, feet, mask),
        jax.value_and_grad(stability.cop_margin, argnums=(0, 1))(feet, forces),
        jax.value_and_grad(stability.com_margin, argnums=(0, 1))(p, feet, mask),
        jax.value_and_grad(
            lambda c, v, z_, f: stability.capture_point_margin(c, v, z_, f, mask),
            argnums=(0, 1, 2, 3),
        )(p, jnp.array([0.3, -0.2]), z, feet),
    )


@pytest.mark.parametrize("case", list(_DEGENERATE))
@pytest.mark.parametrize("com_height", [0.0, 0.3])
def test_gradients_are_finite_on_degenerate_inputs(case, com_height):
    p, feet, mask = (np.asarray(x, np.float32) for x in _DEGENERATE[case])
    out = _degenerate_values_and_grads(p, feet, mask.astype(bool), np.float32(com_height))
    assert _all_finite(out)


def test_degenerate_gradients_stay_finite_when_xla_compiles_with_other_rounding():
    # law: the gradients above are finite whatever XLA's code generation, not by its accident.
    # At backend optimisation level 0 XLA recomputes the fused margin's operands with other
    # rounding; jnp.min / jnp.max's gradient (divided among the elements equal to the result)
    # was 0 / 0 there on exactly collinear feet and on a vertex (NaN in 6 of these cases).
    script = (
        "import sys; sys.path.insert(0, 'tests')\n"
        "import numpy as np, test_stability as T\n"
        "for case, (p, feet, mask) in T._DEGENERATE.items():\n"
        "    for z in (0.0, 0.3):\n"
        "        p_, f_, m_ = (np.asarray(x, np.float32) for x in (p, feet, mask))\n"
        "        out = T._degenerate_values_and_grads(p_, f_, m_.astype(bool), np.float32(z))\n"
        "        print(case, z, T._all_finite(out))\n"
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu",
           "XLA_FLAGS": "--xla_backend_optimization_level=0 --xla_cpu_multi_thread_eigen=false"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, cwd=Path(__file__).resolve().parents[1], timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.splitlines()
    assert len(lines) == 2 * len(_DEGENERATE)
    assert [line for line in lines if not line.endswith("True")] == []


def test_gradients_are_finite_at_zero_and_negative_forces():
    feet = np.asarray(_FEET, np.float32)
    grads = jax.jit(jax.grad(
        lambda fe, fo: jnp.sum(stability.center_of_pressure(fe, fo)) + stability.cop_margin(fe, fo),
        argnums=(0, 1),
    ))
    for forces in ([0.0, 0.0, 0.0, 0.0], [-5.0, 0.0, 0.0, 0.0], [1e-7, 0.0, 0.0, 0.0],
                   [0.0, 3.0, 0.0, 0.0]):
        assert _all_finite(grads(feet, np.asarray(forces, np.float32)))
    # zero forces: the CoP is the mean of the feet
    np.testing.assert_allclose(stability.center_of_pressure(feet, np.zeros(4)), [0.0, 0.0],
                               atol=1e-7)


def test_inside_gradient_is_the_inward_normal_of_the_nearest_edge():
    # Near the front edge (x = 0.2) of the stance rectangle the margin is 0.2 - x: d/dp = (-1, 0).
    feet = np.asarray(_FEET, np.float32)
    g = jax.jit(jax.grad(stability.support_margin))(np.array([0.15, 0.02], np.float32), feet,
                                                    np.ones(4, bool))
    np.testing.assert_allclose(g, [-1.0, 0.0], atol=1e-6)


def test_second_call_with_the_same_shapes_does_not_retrace():
    traces = []

    @jax.jit
    def step(feet, forces, com, vel, z, margin):
        traces.append(None)  # runs only while tracing
        contact = forces > 1.0
        return (
            stability.cop_margin(feet, forces, min_force=2.0),
            stability.com_margin(com, feet, contact),
            stability.capture_point_margin(com, vel, z, feet, contact),
            stability.stability_reward(margin, outside_penalty=0.5),
        )

    rng = np.random.default_rng(3)
    for _ in range(3):
        step(rng.normal(size=(8, 4, 2)).astype(np.float32),
             rng.normal(size=(8, 4)).astype(np.float32),
             rng.normal(size=(8, 2)).astype(np.float32),
             rng.normal(size=(8, 2)).astype(np.float32),
             rng.normal(size=(8,)).astype(np.float32),
             rng.normal(size=(8,)).astype(np.float32))
    assert len(traces) == 1


# ---------------------------------------------------------------------------------------------
# argument checks and documentation
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: stability.support_margin(np.zeros(2), np.zeros((4, 3)), np.ones(4, bool)),
         r"support_margin: argument 'feet_xy' has shape \(4, 3\); expected \(\.\.\., 4, 2\)"),
        (lambda: stability.support_margin(np.zeros(3), np.zeros((4, 2)), np.ones(4, bool)),
         r"support_margin: argument 'point_xy' has shape \(3,\); expected \(\.\.\., 2\)"),
        (lambda: stability.support_margin(np.zeros(2), np.zeros((4, 2)), np.ones(3, bool)),
         r"support_margin: argument 'in_contact' has shape \(3,\); expected \(\.\.\., 4\)"),
        (lambda: stability.support_margin(np.zeros((3, 2)), np.zeros((5, 4, 2)),
                                          np.ones(4, bool)),
         r"support_margin: batch axes do not broadcast"),
        (lambda: stability.center_of_pressure(np.zeros((3, 2)), np.zeros(4)),
         r"center_of_pressure: argument 'feet_xy' has shape \(3, 2\)"),
        (lambda: stability.cop_margin(np.zeros((4, 2)), np.zeros((4, 1))),
         r"cop_margin: argument 'normal_forces' has shape \(4, 1\)"),
        (lambda: stability.com_margin(np.zeros(3), np.zeros((4, 2)), np.ones(4, bool)),
         r"com_margin: argument 'com_xy' has shape \(3,\)"),
        (lambda: stability.capture_point(np.zeros(2), np.zeros(3), 0.3),
         r"capture_point: argument 'com_vel_xy' has shape \(3,\)"),
        (lambda: stability.capture_point_margin(np.zeros(2), np.zeros(3), 0.3, np.zeros((4, 2)),
                                                np.ones(4, bool)),
         r"capture_point_margin: argument 'com_vel_xy' has shape \(3,\)"),
        (lambda: stability.capture_point_margin(np.zeros(2), np.zeros(2), 0.3, np.zeros((4, 2)),
                                                np.ones(2, bool)),
         r"capture_point_margin: argument 'in_contact' has shape \(2,\)"),
        (lambda: stability.capture_point_margin(np.zeros(2), np.zeros((3, 2)), 0.3,
                                                np.zeros((5, 4, 2)), np.ones(4, bool)),
         r"capture_point_margin: batch axes do not broadcast: 'com_xy' \(\), "
         r"'com_vel_xy' \(3,\), 'com_height' \(\), 'feet_xy' \(5,\)"),
        (lambda: stability.cop_margin(np.zeros((4, 2)), np.zeros(4), min_force=-1.0),
         r"cop_margin: argument 'min_force' must be >= 0"),
        (lambda: stability.capture_point(np.zeros(2), np.zeros(2), 0.3, gravity=0.0),
         r"capture_point: argument 'gravity' must be > 0"),
        (lambda: stability.stability_reward(0.1, outside_penalty=-0.1),
         r"stability_reward: argument 'outside_penalty' must be >= 0"),
        (lambda: stability.stability_reward(0.1, outside_slope=math.inf),
         r"stability_reward: argument 'outside_slope' must be > 0 and finite"),
    ],
)
def test_bad_arguments_raise_value_error_naming_function_and_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_non_boolean_mask_and_traced_hyper_parameters_raise_type_error():
    with pytest.raises(TypeError, match="support_margin: argument 'in_contact' must be a bool"):
        stability.support_margin(np.zeros(2), np.zeros((4, 2)), np.full(4, 0.5))
    # integer masks are accepted (nonzero = contact)
    got = margin_jit(np.zeros(2, np.float32), np.asarray(_FEET, np.float32), np.ones(4, np.int32))
    assert float(got) == pytest.approx(0.1, abs=1e-6)
    with pytest.raises(TypeError, match="cop_margin: argument 'min_force' must be a Python float"):
        jax.jit(stability.cop_margin)(np.zeros((4, 2)), np.zeros(4), min_force=1.0)


def test_every_public_function_has_an_example():
    # The examples run with the suite (--doctest-modules, pyproject.toml); Args / Returns are
    # checked for every module by test_api_docs.
    public = [(name, getattr(stability, name)) for name in stability.__all__]
    missing = [name for name, obj in public if callable(obj) and ">>>" not in obj.__doc__]
    assert not missing, missing
