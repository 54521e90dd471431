"""Laws of the frame conversions in ``jaxloco.frames``."""

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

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
