"""Laws of the scan grid and the foot position map in ``jaxloco.footmap``."""

import itertools
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import footmap as F
from jaxloco import frames
from jaxloco import kinematics as K

GRID = F.scan_grid()
AXES = F.scan_axes()
both_forms = pytest.mark.parametrize("grid", [GRID, AXES], ids=["points", "axes"])
SPACING = 0.1
W, SIGMA = F.PAPER_FOOTMAP.weight, F.PAPER_FOOTMAP.sigma

coord = st.floats(-2.0, 2.0, width=32, allow_subnormal=False)
feet_xy = hnp.arrays(np.float32, (4, 2), elements=coord)
angle = st.floats(-3.0, 3.0, width=32, allow_subnormal=False)
joints = hnp.arrays(np.float32, (12,), elements=angle)
unit = st.floats(-1.0, 1.0, width=32, allow_subnormal=False)

# jitted once, so that the many small calls of the property tests do not re-trace
fmap_jac = jax.jit(jax.jacfwd(F.foot_position_map))
map_from_joints = jax.jit(F.foot_map_from_joints)


def _yaw_quat(yaw):
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def _random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_scan_grid_is_the_papers_17_by_11_grid_in_the_yaw_frame():
    assert GRID.shape == (17, 11, 2) and GRID.dtype == jnp.float32
    np.testing.assert_allclose(GRID[0, 0], [-0.8, -0.5], atol=1e-6)
    np.testing.assert_allclose(GRID[-1, -1], [0.8, 0.5], atol=1e-6)
    np.testing.assert_allclose(GRID[8, 5], [0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.diff(GRID[:, 0, 0]), SPACING, atol=1e-6)  # axis 0 along +x
    np.testing.assert_allclose(np.diff(GRID[0, :, 1]), SPACING, atol=1e-6)  # axis 1 along +y


def test_scan_axes_are_the_scan_grids_axes_exactly():
    xs, ys = AXES
    assert xs.shape == (17,) and ys.shape == (11,)
    gx, gy = np.meshgrid(np.asarray(xs), np.asarray(ys), indexing="ij")
    np.testing.assert_array_equal(np.stack([gx, gy], -1), GRID)
    for got, want in zip(F.PAPER_FOOTMAP.axes(), AXES, strict=True):
        np.testing.assert_array_equal(got, want)


@given(hnp.arrays(np.float32, st.tuples(st.integers(1, 3), st.just(4), st.just(2)),
                  elements=coord))
def test_the_separable_axes_form_equals_the_points_form(feet):
    slow = np.asarray(F.foot_position_map(feet, GRID))
    fast = np.asarray(F.foot_position_map(feet, AXES))
    np.testing.assert_allclose(fast, slow, rtol=2e-5, atol=1e-6)


@both_forms
@given(feet_xy)
def test_matches_the_papers_equation_point_by_point(grid, feet):
    fmap = np.asarray(F.foot_position_map(feet, grid))
    points = np.asarray(GRID, np.float64)
    for k in range(4):
        d2 = np.sum((points - feet[k].astype(np.float64)) ** 2, axis=-1)
        np.testing.assert_allclose(fmap[..., k], W * np.exp(-d2 / (2 * SIGMA**2)),
                                   rtol=1e-4, atol=1e-6)


@both_forms
@given(hnp.arrays(np.float32, (4, 2), elements=st.floats(-1e3, 1e3, width=32)))
def test_values_lie_in_zero_to_weight_and_are_finite_however_far_the_feet(grid, feet):
    fmap = np.asarray(F.foot_position_map(feet, grid))
    assert fmap.shape == (17, 11, 4)
    assert np.all(np.isfinite(fmap))
    assert np.all(fmap >= 0.0) and np.all(fmap <= W)


@both_forms
@given(st.integers(0, 16), st.integers(0, 10), st.integers(0, 3), st.floats(0.5, 20.0),
       st.floats(0.02, 0.5))
def test_peak_equals_weight_where_a_foot_sits_on_a_grid_point(grid, i, j, k, weight, sigma):
    feet = np.full((4, 2), 5.0, np.float32)  # the other feet far away
    feet[k] = np.asarray(GRID[i, j])
    fmap = np.asarray(F.foot_position_map(feet, grid, weight=weight, sigma=sigma))
    assert fmap[i, j, k] == np.float32(weight)
    assert np.unravel_index(np.argmax(fmap[..., k]), (17, 11)) == (i, j)


@both_forms
@given(hnp.arrays(np.float32, (4, 2), elements=unit), st.sampled_from([0, 1]))
def test_moving_a_foot_one_grid_spacing_shifts_its_channel_one_cell(grid, feet, axis):
    feet = feet * np.float32([0.6, 0.4])  # inside the grid, at least one cell from the border
    step = np.zeros((4, 2), np.float32)
    step[:, axis] = SPACING
    before = np.asarray(F.foot_position_map(feet, grid))
    after = np.asarray(F.foot_position_map(feet + step, grid))
    if axis == 0:
        np.testing.assert_allclose(after[1:], before[:-1], atol=1e-4)
    else:
        np.testing.assert_allclose(after[:, 1:], before[:, :-1], atol=1e-4)


@both_forms
@given(feet_xy, st.integers(0, 3), hnp.arrays(np.float32, (2,), elements=unit))
def test_each_channel_depends_only_on_its_own_foot(grid, feet, k, move):
    moved = feet.copy()
    moved[k] += move
    a = np.asarray(F.foot_position_map(feet, grid))
    b = np.asarray(F.foot_position_map(moved, grid))
    others = [c for c in range(4) if c != k]
    np.testing.assert_array_equal(a[..., others], b[..., others])
    # and the Jacobian is block structured: d f[..., c] / d feet[k'] = 0 for c != k'
    J = np.asarray(fmap_jac(feet, grid))  # (17, 11, 4, 4, 2)
    for c in range(4):
        for kk in range(4):
            if c != kk:
                assert np.all(J[:, :, c, kk] == 0.0)


@both_forms
@given(feet_xy)
def test_the_map_is_invariant_to_permuting_feet_with_their_channels(grid, feet):
    perm = np.array([2, 0, 3, 1])
    a = np.asarray(F.foot_position_map(feet, grid))
    b = np.asarray(F.foot_position_map(feet[perm], grid))
    np.testing.assert_array_equal(b, a[..., perm])


@both_forms
def test_coincident_feet_give_identical_channels(grid):
    fmap = np.asarray(F.foot_position_map(np.zeros((4, 2), np.float32), grid))
    for k in range(1, 4):
        np.testing.assert_array_equal(fmap[..., k], fmap[..., 0])


@both_forms
@given(joints, st.floats(-np.pi, np.pi), st.integers(0, 2**31 - 1))
def test_yaw_rotating_the_base_with_its_feet_leaves_the_map_unchanged(grid, q, yaw, seed):
    quat = _random_quat(np.random.default_rng(seed))
    turned = _quat_mul(_yaw_quat(yaw), quat)  # the same body posture, a different heading
    a = np.asarray(map_from_joints(q, quat.astype(np.float32), grid))
    b = np.asarray(map_from_joints(q, turned.astype(np.float32), grid))
    np.testing.assert_allclose(a, b, atol=2e-4)


@given(joints)
def test_an_upright_base_maps_the_kinematic_feet_directly(q):
    identity = np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    B_p_feet = np.asarray(K.foot_positions(q))
    np.testing.assert_allclose(F.feet_in_yaw_frame(B_p_feet, identity), B_p_feet, atol=1e-7)
    np.testing.assert_allclose(F.foot_map_from_joints(q, identity, GRID),
                               F.foot_position_map(B_p_feet[:, :2], GRID), atol=1e-5)


def test_feet_in_yaw_frame_removes_roll_and_pitch_but_keeps_heading():
    rng = np.random.default_rng(0)
    quat = np.stack([_random_quat(rng) for _ in range(16)]).astype(np.float32)
    B_p = rng.normal(size=(16, 4, 3)).astype(np.float32)
    Y_p = np.asarray(F.feet_in_yaw_frame(B_p, quat))
    W_p = np.asarray(frames.rotate(quat[:, None, :], B_p))
    np.testing.assert_allclose(Y_p[..., 2], W_p[..., 2], atol=1e-6)  # heights are world heights
    W_xy = frames.yaw_to_world_xy(Y_p[..., :2], frames.yaw_of(quat)[:, None])
    np.testing.assert_allclose(W_xy, W_p[..., :2], atol=1e-5)


def test_the_default_stance_peaks_near_each_foot():
    quat = np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    fmap = np.asarray(F.foot_map_from_joints(K.A1_DEFAULT_JOINT_ANGLES, quat, GRID))
    feet = np.asarray(K.foot_positions(K.A1_DEFAULT_JOINT_ANGLES))[:, :2]
    for k in range(4):
        i, j = np.unravel_index(np.argmax(fmap[..., k]), (17, 11))
        assert np.all(np.abs(np.asarray(GRID[i, j]) - feet[k]) <= SPACING / 2 + 1e-6)
    # FR (right, front) peaks at +x, -y; RL (left, rear) at -x, +y.
    assert feet[0, 0] > 0 > feet[0, 1] and feet[3, 0] < 0 < feet[3, 1]


@both_forms
@pytest.mark.parametrize("batch", [(), (3,), (2, 5), (2, 1, 3)])
def test_batch_axes_of_any_rank_match_a_loop(grid, batch):
    rng = np.random.default_rng(len(batch))
    q = rng.uniform(-1, 1, batch + (12,)).astype(np.float32)
    quat = rng.normal(size=batch + (4,))
    quat = (quat / np.linalg.norm(quat, axis=-1, keepdims=True)).astype(np.float32)
    fmap = np.asarray(map_from_joints(q, quat, grid))
    assert fmap.shape == batch + (17, 11, 4)
    for idx in np.ndindex(*batch):
        np.testing.assert_allclose(fmap[idx], map_from_joints(q[idx], quat[idx], grid),
                                   atol=1e-5)


def test_one_grid_per_robot_broadcasts_with_the_feet():
    rng = np.random.default_rng(1)
    feet = rng.uniform(-0.5, 0.5, (3, 4, 2)).astype(np.float32)
    shifted = np.stack([np.asarray(GRID) + np.float32(0.05 * r) for r in range(3)])  # (3, H, W, 2)
    fmap = np.asarray(F.foot_position_map(feet, shifted))
    assert fmap.shape == (3, 17, 11, 4)
    for r in range(3):
        np.testing.assert_allclose(fmap[r], F.foot_position_map(feet[r], shifted[r]), atol=1e-6)


def test_one_axes_pair_per_robot_broadcasts_with_the_feet():
    rng = np.random.default_rng(2)
    feet = rng.uniform(-0.5, 0.5, (3, 4, 2)).astype(np.float32)
    xs = np.stack([np.asarray(AXES[0]) + np.float32(0.05 * r) for r in range(3)])  # (3, H)
    ys = np.stack([np.asarray(AXES[1]) - np.float32(0.02 * r) for r in range(3)])  # (3, W)
    fmap = np.asarray(F.foot_position_map(feet, (xs, ys)))
    assert fmap.shape == (3, 17, 11, 4)
    for r in range(3):
        np.testing.assert_allclose(fmap[r], F.foot_position_map(feet[r], (xs[r], ys[r])),
                                   atol=1e-6)


def test_config_defaults_are_the_papers_values():
    cfg = F.PAPER_FOOTMAP
    assert (cfg.weight, cfg.sigma) == (10.0, 0.1)
    assert (cfg.length_x, cfg.length_y, cfg.spacing) == (1.6, 1.0, 0.1)
    assert cfg.shape == (17, 11) == cfg.grid().shape[:2]
    np.testing.assert_array_equal(cfg.grid(), GRID)
    with pytest.raises(ValueError, match="'sigma'"):
        F.FootMapConfig(sigma=0.0)
    with pytest.raises(ValueError, match="'length_y'"):
        F.FootMapConfig(length_y=1.05)


def test_foot_map_from_joints_jits_without_retracing():
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def fmap(q, quat, grid):
        return F.foot_map_from_joints(q, quat, grid)

    quat = jnp.array([1.0, 0.0, 0.0, 0.0])
    fmap(jnp.zeros((8, 12)), jnp.broadcast_to(quat, (8, 4)), GRID)
    fmap(jnp.ones((8, 12)), jnp.broadcast_to(quat, (8, 4)), GRID)  # new values, same shapes


# -- gradients at every orientation (issue 15: NaN wrt quat at a vertical base x axis) --------

# quaternions of +-1/2 components with the base x axis exactly vertical in float32
_EXACT_VERTICAL = [q for q in (np.array(signs, np.float32) / 2
                               for signs in itertools.product((1, -1), repeat=4))
                   if q[0] * q[3] + q[1] * q[2] == 0]
quat_st = st.one_of(
    st.sampled_from(_EXACT_VERTICAL),
    hnp.arrays(np.float32, (4,), elements=st.one_of(st.sampled_from([0.0, 0.5, -0.5]), unit))
    .filter(lambda q: np.linalg.norm(q) > 1e-3)
    .map(lambda q: (q / np.linalg.norm(q)).astype(np.float32)),
)
_PROJ = np.random.default_rng(0).normal(size=(17, 11, 4)).astype(np.float32)
map_grads = jax.jit(jax.value_and_grad(
    lambda q, quat, grid: jnp.vdot(_PROJ, F.foot_map_from_joints(q, quat, grid)), argnums=(0, 1)))


@both_forms
@given(joints, quat_st)
def test_finite_gradients_at_every_orientation(grid, q, quat):
    value, (g_q, g_quat) = map_grads(q, quat, grid)
    assert np.isfinite(float(value))
    assert np.isfinite(np.asarray(g_q)).all() and np.isfinite(np.asarray(g_quat)).all()


def test_a_vertical_base_x_axis_has_a_finite_map_and_gradient():
    # the review's case: quat (0.5, 0.5, -0.5, 0.5), the base x axis pointing up
    quat = np.array([0.5, 0.5, -0.5, 0.5], np.float32)
    g = jax.grad(lambda qq: F.foot_map_from_joints(jnp.zeros(12), qq, AXES).sum())(quat)
    assert np.isfinite(np.asarray(g)).all()


@given(hnp.arrays(np.float32, (12,), elements=st.one_of(angle, st.just(math.nan))),
       hnp.arrays(np.float32, (4,), elements=st.one_of(unit, st.just(math.nan))))
def test_nan_in_nan_out_foot_map_from_joints(q, quat):
    out = np.asarray(map_from_joints(q, quat, AXES))
    if np.isnan(q).any() or np.isnan(quat).any():
        assert np.isnan(out).any()
    else:
        assert np.isfinite(out).all()


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [  # issue 15: inf raised an OverflowError and "1.6" a bare TypeError, neither named it
        ({"length_x": math.inf}, ValueError, r"scan_grid: argument 'length_x' must be > 0 and "
                                             r"finite; got inf"),
        ({"length_y": math.nan}, ValueError, r"scan_grid: argument 'length_y' must be > 0"),
        ({"spacing": -math.inf}, ValueError, r"scan_grid: argument 'spacing' must be > 0"),
        ({"length_x": "1.6"}, TypeError, r"scan_grid: argument 'length_x' must be a real "
                                         r"number; got '1.6'"),
        ({"spacing": None}, TypeError, r"scan_grid: argument 'spacing' must be a real number"),
    ],
)
def test_scan_grid_refuses_non_finite_or_non_numeric_lengths(kwargs, error, message):
    with pytest.raises(error, match=message):
        F.scan_grid(**kwargs)
    with pytest.raises(error, match=message.replace("scan_grid", "scan_axes|scan_grid")):
        F.scan_axes(**kwargs)


def test_config_and_map_refuse_infinite_settings():
    with pytest.raises(ValueError, match="FootMapConfig: argument 'length_x'.*finite"):
        F.FootMapConfig(length_x=math.inf)
    with pytest.raises(ValueError, match="foot_position_map: argument 'sigma'.*finite"):
        F.foot_position_map(jnp.zeros((4, 2)), AXES, sigma=math.inf)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: F.foot_position_map(jnp.zeros((3, 2)), GRID), r"'Y_feet_xy' has shape \(3, 2\)"),
        (lambda: F.foot_position_map(jnp.zeros((4, 3)), GRID), r"'Y_feet_xy' has shape \(4, 3\)"),
        (lambda: F.foot_position_map(jnp.zeros((4, 2)), jnp.zeros((17, 2))), r"'grid_xy'"),
        (lambda: F.foot_position_map(jnp.zeros((2, 4, 2)), jnp.zeros((3, 17, 11, 2))),
         r"'Y_feet_xy' \(2,\), 'grid_xy' \(3,\)"),
        (lambda: F.foot_position_map(jnp.zeros((4, 2)), (AXES[0],)), r"'grid_xy' as a tuple"),
        (lambda: F.foot_position_map(jnp.zeros((4, 2)), (AXES[0], jnp.zeros(()))),
         r"'grid_xy\[1\]' has shape \(\)"),
        (lambda: F.foot_position_map(jnp.zeros((2, 4, 2)), (jnp.zeros((3, 17)), AXES[1])),
         r"'Y_feet_xy' \(2,\), 'grid_xy\[0\]' \(3,\)"),
        (lambda: F.foot_position_map(jnp.zeros((4, 2)), GRID, sigma=0.0), r"'sigma'"),
        (lambda: F.foot_position_map(jnp.zeros((4, 2)), GRID, weight=-1.0), r"'weight'"),
        (lambda: F.feet_in_yaw_frame(jnp.zeros((4, 2)), jnp.zeros(4)), r"'B_p_feet'"),
        (lambda: F.feet_in_yaw_frame(jnp.zeros((4, 3)), jnp.zeros(3)), r"'quat'"),
        (lambda: F.foot_map_from_joints(jnp.zeros(11), jnp.zeros(4), GRID), r"'q'"),
        (lambda: F.foot_map_from_joints(jnp.zeros((2, 12)), jnp.zeros((3, 4)), GRID),
         r"'q' \(2,\), 'quat' \(3,\)"),
    ],
)
def test_errors_name_the_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call()
