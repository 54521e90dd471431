"""Rotations between the world (``W_``), base (``B_``) and yaw-aligned base (``Y_``) frames.

Conventions:
  * Quaternions are MuJoCo's ``(w, x, y, z)``, unit norm, and rotate base-frame vectors into the
    world frame: ``W_v = R(quat) @ B_v``.
  * The yaw-aligned frame ``Y`` has the base's origin and heading but a vertical z axis: it is the
    frame the heightmap and the foot position map live in. ``W_v = Rz(yaw) @ Y_v``.
  * Angles are in radians; every function takes any leading batch axes, broadcast between its
    arguments (batch axes that do not broadcast raise a ValueError naming the arguments).
  * NaN in, NaN out: a NaN in a quaternion, a vector or an angle gives NaN in the results that
    depend on it. Values and gradients are finite for every finite input, the degenerate
    heading of a vertical base x axis included.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxloco import _validate

__all__ = [
    "quat_to_rotation",
    "rotate",
    "rotate_inverse",
    "yaw_of",
    "yaw_rotation",
    "world_to_yaw_xy",
    "yaw_to_world_xy",
    "base_to_yaw",
]


def quat_to_rotation(quat: jnp.ndarray) -> jnp.ndarray:
    """Rotation matrix of a unit quaternion.

    Args:
      quat: ``(..., 4)`` unit quaternion ``(w, x, y, z)``, base to world.

    Returns:
      ``(..., 3, 3)`` matrix ``R`` with ``W_v = R @ B_v``.
    """
    q = _validate.trailing("quat_to_rotation", "quat", quat, (4,))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def rotate(quat: jnp.ndarray, B_v: jnp.ndarray) -> jnp.ndarray:
    """Base-frame vectors to the world frame: ``W_v = R(quat) B_v``.

    Args:
      quat: ``(..., 4)`` unit quaternion (w, x, y, z).
      B_v: ``(..., 3)`` vectors in the base frame; batch axes broadcast with ``quat``'s.

    Returns:
      ``(..., 3)`` the same vectors in the world frame.

    Raises:
      ValueError: a wrong trailing shape, or batch axes that do not broadcast.
    """
    R = quat_to_rotation(quat)
    v = _validate.trailing("rotate", "B_v", B_v, (3,))
    _validate.broadcast_batch("rotate", quat=(R, 2), B_v=(v, 1))
    return jnp.einsum("...ij,...j->...i", R, v)


def rotate_inverse(quat: jnp.ndarray, W_v: jnp.ndarray) -> jnp.ndarray:
    """World-frame vectors to the base frame: ``B_v = R(quat)^T W_v``.

    Projected gravity is ``rotate_inverse(quat, [0, 0, -1])``.

    Args:
      quat: ``(..., 4)`` unit quaternion (w, x, y, z).
      W_v: ``(..., 3)`` vectors in the world frame; batch axes broadcast with ``quat``'s.

    Returns:
      ``(..., 3)`` the same vectors in the base frame.

    Raises:
      ValueError: a wrong trailing shape, or batch axes that do not broadcast.
    """
    R = quat_to_rotation(quat)
    v = _validate.trailing("rotate_inverse", "W_v", W_v, (3,))
    _validate.broadcast_batch("rotate_inverse", quat=(R, 2), W_v=(v, 1))
    return jnp.einsum("...ji,...j->...i", R, v)


def yaw_of(quat: jnp.ndarray) -> jnp.ndarray:
    """Heading of the base: the angle of its x axis projected on the world xy plane.

    Args:
      quat: ``(..., 4)`` unit quaternion (w, x, y, z).

    Returns:
      ``(...)`` yaw in ``(-pi, pi]`` rad. For a base whose x axis is vertical (degenerate: the
      squared length of its horizontal projection is below the dtype's smallest normal number,
      about 1e-38 in float32) the value is 0 and the gradient is finite (zero). NaN for a NaN
      quaternion.

    Example:
      >>> import jax
      >>> import jax.numpy as jnp
      >>> round(float(yaw_of(jnp.array([jnp.cos(0.3), 0.0, 0.0, jnp.sin(0.3)]))), 4)  # 0.6 rad
      0.6
      >>> vertical_x = jnp.array([0.5, 0.5, -0.5, 0.5])  # base x axis pointing up
      >>> float(yaw_of(vertical_x)), jax.grad(yaw_of)(vertical_x).tolist()
      (0.0, [0.0, 0.0, 0.0, 0.0])
    """
    q = _validate.trailing("yaw_of", "quat", quat, (4,))
    q = q.astype(jnp.result_type(q, 1.0))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    s = 2 * (w * z + x * y)  # the base x axis in the world frame, (c, s, .)
    c = 1 - 2 * (y * y + z * z)
    # Double where: atan2's gradient is (c, -s) / (c^2 + s^2), NaN at c = s = 0 even where the
    # value is selected away, so the degenerate lanes get a harmless (1, 0) first.
    vertical = c * c + s * s < jnp.finfo(q.dtype).tiny
    yaw = jnp.arctan2(jnp.where(vertical, 0.0, s), jnp.where(vertical, 1.0, c))
    return jnp.where(vertical, jnp.zeros_like(yaw), yaw)


def yaw_rotation(yaw: jnp.ndarray) -> jnp.ndarray:
    """Planar rotation ``Rz(yaw)``.

    Args:
      yaw: ``(...)`` rad.

    Returns:
      ``(..., 2, 2)`` matrix ``[[cos, -sin], [sin, cos]]``.
    """
    yaw = jnp.asarray(yaw)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)


def world_to_yaw_xy(W_v_xy: jnp.ndarray, yaw: jnp.ndarray) -> jnp.ndarray:
    """Planar world-frame vectors into the yaw-aligned frame: ``Y_v = Rz(yaw)^T W_v``.

    Args:
      W_v_xy: ``(..., 2)`` world-frame xy components (m, m/s, ...).
      yaw: ``(...)`` rad; batch axes broadcast with ``W_v_xy``'s.

    Returns:
      ``(..., 2)`` the same vectors in the yaw frame.

    Raises:
      ValueError: a wrong trailing shape, or batch axes that do not broadcast.
    """
    v = _validate.trailing("world_to_yaw_xy", "W_v_xy", W_v_xy, (2,))
    yaw = jnp.asarray(yaw)
    _validate.broadcast_batch("world_to_yaw_xy", W_v_xy=(v, 1), yaw=(yaw, 0))
    return jnp.einsum("...ji,...j->...i", yaw_rotation(yaw), v)


def yaw_to_world_xy(Y_v_xy: jnp.ndarray, yaw: jnp.ndarray) -> jnp.ndarray:
    """Planar yaw-frame vectors into the world frame: ``W_v = Rz(yaw) Y_v``.

    Args:
      Y_v_xy: ``(..., 2)`` yaw-frame xy components.
      yaw: ``(...)`` rad; batch axes broadcast with ``Y_v_xy``'s.

    Returns:
      ``(..., 2)`` the same vectors in the world frame.

    Raises:
      ValueError: a wrong trailing shape, or batch axes that do not broadcast.
    """
    v = _validate.trailing("yaw_to_world_xy", "Y_v_xy", Y_v_xy, (2,))
    yaw = jnp.asarray(yaw)
    _validate.broadcast_batch("yaw_to_world_xy", Y_v_xy=(v, 1), yaw=(yaw, 0))
    return jnp.einsum("...ij,...j->...i", yaw_rotation(yaw), v)


def base_to_yaw(quat: jnp.ndarray, B_v: jnp.ndarray) -> jnp.ndarray:
    """Base-frame vectors into the yaw-aligned frame: ``Y_v = Rz(yaw)^T R(quat) B_v``.

    This removes roll and pitch but keeps the heading, as the heightmap does.

    Args:
      quat: ``(..., 4)`` unit quaternion (w, x, y, z).
      B_v: ``(..., 3)`` vectors in the base frame; batch axes broadcast with ``quat``'s (pass
        ``quat[..., None, :]`` for ``(..., N, 3)`` points).

    Returns:
      ``(..., 3)`` the same vectors in the yaw frame. For a vertical base x axis the heading is
      0 (``yaw_of``), so the result is the world-frame vector; values and gradients stay finite.

    Raises:
      ValueError: a wrong trailing shape, or batch axes that do not broadcast.
    """
    q = _validate.trailing("base_to_yaw", "quat", quat, (4,))
    v = _validate.trailing("base_to_yaw", "B_v", B_v, (3,))
    _validate.broadcast_batch("base_to_yaw", quat=(q, 1), B_v=(v, 1))
    W_v = rotate(quat, B_v)
    Y_xy = world_to_yaw_xy(W_v[..., :2], yaw_of(quat))
    return jnp.concatenate([Y_xy, W_v[..., 2:]], axis=-1)
