"""Laws of the frame conversions in ``jaxloco.frames``."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import frames

angles = st.floats(-np.pi, np.pi, allow_nan=False)


def _yaw_quat(yaw):
    return jnp.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _random_quat(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_rotation_is_orthonormal_and_inverse_composes_to_identity():
    rng = np.random.default_rng(0)
    q = _random_quat(rng, 64)
    R = np.asarray(frames.quat_to_rotation(q))
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-5)
    v = rng.normal(size=(64, 3))
    back = frames.rotate_inverse(q, frames.rotate(q, v))
    np.testing.assert_allclose(back, v, atol=1e-5)


@given(angles)
def test_yaw_of_a_pure_yaw_quaternion_is_its_angle(yaw):
    got = float(frames.yaw_of(_yaw_quat(yaw)))
    assert abs(np.angle(np.exp(1j * (got - yaw)))) < 1e-5


def test_base_to_yaw_removes_roll_and_pitch_but_keeps_heading():
    rng = np.random.default_rng(1)
    q = _random_quat(rng, 32)
    v = rng.normal(size=(32, 3))
    Y_v = np.asarray(frames.base_to_yaw(q, v))
    W_v = np.asarray(frames.rotate(q, v))
    # same length, same height, and rotating back by the yaw gives the world vector
    np.testing.assert_allclose(np.linalg.norm(Y_v, axis=-1), np.linalg.norm(v, axis=-1), atol=1e-5)
    np.testing.assert_allclose(Y_v[:, 2], W_v[:, 2], atol=1e-5)
    W_xy = frames.yaw_to_world_xy(Y_v[:, :2], frames.yaw_of(q))
    np.testing.assert_allclose(W_xy, W_v[:, :2], atol=1e-5)


def test_wrong_shape_names_the_argument():
    with pytest.raises(ValueError, match="'quat' has shape \\(3,\\)"):
        frames.yaw_of(jnp.zeros(3))


# -- degenerate heading: the base x axis vertical (issue 15: NaN gradients there) -------------

# Quaternion components: continuous values plus the exact ones of the degenerate orientations
# (0, +-1/2, +-1/sqrt(2)), so that vertical x axes, exactly representable, come up often.
# (each a float32 value: hypothesis refuses a float64 element that float32 would round, which it
# drew only now and then, so the test failed at random)
_R = float(np.float32(math.sqrt(0.5)))
_exact = st.sampled_from([0.0, 0.5, -0.5, _R, -_R, 1.0, -1.0])
quat_st = hnp.arrays(np.float32, (4,), elements=st.one_of(
    _exact, st.floats(-1.0, 1.0, width=32, allow_subnormal=False))).filter(
    lambda q: np.linalg.norm(q) > 1e-3).map(lambda q: (q / np.linalg.norm(q)).astype(np.float32))
vec_st = hnp.arrays(np.float32, (3,), elements=st.floats(-2.0, 2.0, width=32))

VERTICAL_X = np.array([0.5, 0.5, -0.5, 0.5], np.float32)  # the review's case: x axis up

yaw_grad = jax.jit(jax.value_and_grad(frames.yaw_of))
base_to_yaw_jac = jax.jit(jax.jacobian(frames.base_to_yaw, argnums=(0, 1)))


def _vertical_x_quat(theta: float, up: bool) -> np.ndarray:
    """qz(theta) * qy(-+pi/2): the base x axis points straight up (or down), any roll."""
    qz = np.array([math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)])
    b = -math.pi / 4 if up else math.pi / 4
    qy = np.array([math.cos(b), 0.0, math.sin(b), 0.0])
    w1, x1, y1, z1 = qz
    w2, x2, y2, z2 = qy
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2],
                    np.float32)


# The 8 quaternions of +-1/2 components whose base x axis is exactly vertical in float32.
_EXACT_VERTICAL = [q for q in (np.array(signs, np.float32) / 2
                               for signs in itertools.product((1, -1), repeat=4))
                   if q[0] * q[3] + q[1] * q[2] == 0]  # then c = 1 - 2 (y^2 + z^2) = 0 too
assert len(_EXACT_VERTICAL) == 8


@given(st.one_of(quat_st, st.sampled_from(_EXACT_VERTICAL),
                 st.builds(_vertical_x_quat, st.floats(-math.pi, math.pi), st.booleans())),
       vec_st)
def test_finite_gradients_at_every_orientation(quat, v):
    value, g = yaw_grad(quat)
    # within [-pi, pi] up to float32 rounding (float32(pi) = 3.14159274 > math.pi)
    pi32 = float(np.float32(math.pi))
    assert np.isfinite(float(value)) and -pi32 <= float(value) <= pi32
    assert np.isfinite(np.asarray(g)).all()
    assert all(np.isfinite(np.asarray(j)).all() for j in base_to_yaw_jac(quat, v))


def test_a_vertical_base_x_axis_has_yaw_zero_and_zero_gradient():
    # exact in float32 (x axis up, the same orientation, x axis down); _vertical_x_quat's
    # rounded ones are 1e-8 off vertical and have large but finite gradients
    for quat in (VERTICAL_X, -VERTICAL_X, np.array([0.5, 0.5, 0.5, -0.5], np.float32)):
        R = np.asarray(frames.quat_to_rotation(quat))
        assert abs(abs(R[2, 0]) - 1.0) < 1e-6  # the base x axis is vertical
        value, g = yaw_grad(quat)
        assert float(value) == 0.0
        np.testing.assert_array_equal(np.asarray(g), 0.0)
    # base_to_yaw with heading 0 is the world-frame vector
    v = np.array([0.1, 0.2, 0.3], np.float32)
    np.testing.assert_allclose(frames.base_to_yaw(VERTICAL_X, v), frames.rotate(VERTICAL_X, v),
                               atol=1e-7)


@given(hnp.arrays(np.float32, (4,), elements=st.one_of(
    st.floats(-1.0, 1.0, width=32), st.sampled_from([math.nan]))))
def test_nan_in_nan_out_yaw_of(quat):
    # every component enters the heading (0 * NaN is NaN), and the degenerate-heading test
    # (a comparison, False for NaN) does not turn a NaN into the degenerate value 0
    assert math.isnan(float(frames.yaw_of(quat))) == bool(np.isnan(quat).any())


@pytest.mark.parametrize(
    "call, message",
    [  # issue 15: these raised einsum's "Size of label 'c' for operand 1 ..."
        (lambda: frames.rotate(jnp.ones((5, 4)), jnp.ones((3, 3))),
         r"rotate: batch axes do not broadcast: 'quat' \(5,\), 'B_v' \(3,\)"),
        (lambda: frames.rotate_inverse(jnp.ones((5, 4)), jnp.ones((3, 3))),
         r"rotate_inverse: batch axes do not broadcast: 'quat' \(5,\), 'W_v' \(3,\)"),
        (lambda: frames.world_to_yaw_xy(jnp.ones((5, 2)), jnp.ones(3)),
         r"world_to_yaw_xy: batch axes do not broadcast: 'W_v_xy' \(5,\), 'yaw' \(3,\)"),
        (lambda: frames.yaw_to_world_xy(jnp.ones((5, 2)), jnp.ones(3)),
         r"yaw_to_world_xy: batch axes do not broadcast: 'Y_v_xy' \(5,\), 'yaw' \(3,\)"),
        (lambda: frames.base_to_yaw(jnp.ones((5, 4)), jnp.ones((3, 3))),
         r"base_to_yaw: batch axes do not broadcast: 'quat' \(5,\), 'B_v' \(3,\)"),
        (lambda: frames.base_to_yaw(jnp.ones(4), jnp.ones(2)),
         r"base_to_yaw: argument 'B_v' has shape \(2,\); expected \(\.\.\., 3\)"),
    ],
)
def test_mismatched_batch_axes_name_the_function_and_arguments(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize("q_shape, v_shape", [((4,), (6, 3)), ((6, 1, 4), (5, 3)), ((2, 4), (3,))])
def test_broadcasting_batch_axes_still_work(q_shape, v_shape):
    rng = np.random.default_rng(2)
    q = _random_quat(rng, int(np.prod(q_shape[:-1]))).reshape(q_shape)
    v = rng.normal(size=v_shape)
    batch = np.broadcast_shapes(q_shape[:-1], v_shape[:-1])
    assert frames.rotate(q, v).shape == batch + (3,)
    assert frames.base_to_yaw(q, v).shape == batch + (3,)
