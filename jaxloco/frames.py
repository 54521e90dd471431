"""Rotations between the world (``W_``), base (``B_``) and yaw-aligned base (``Y_``) frames.

Conventions:
  * Quaternions are MuJoCo's ``(w, x, y, z)``, unit norm, and rotate base-frame vectors into the
    world frame: ``W_v = R(quat) @ B_v``.
  * The yaw-aligned frame ``Y`` has the base's origin and heading but a vertical z axis: it is the
    frame the heightmap and the foot position map live in. ``W_v = Rz(yaw) @ Y_v``.
  * Angles are in radians; every function takes any leading batch axes.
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
    """
    R = quat_to_rotation(quat)
    v = _validate.trailing("rotate", "B_v", B_v, (3,))
    return jnp.einsum("...ij,...j->...i", R, v)


def rotate_inverse(quat: jnp.ndarray, W_v: jnp.ndarray) -> jnp.ndarray:
    """World-frame vectors to the base frame: ``B_v = R(quat)^T W_v``.

    Projected gravity is ``rotate_inverse(quat, [0, 0, -1])``.

    Args:
      quat: ``(..., 4)`` unit quaternion (w, x, y, z).
      W_v: ``(..., 3)`` vectors in the world frame; batch axes broadcast with ``quat``'s.

    Returns:
      ``(..., 3)`` the same vectors in the base frame.
    """
    R = quat_to_rotation(quat)
    v = _validate.trailing("rotate_inverse", "W_v", W_v, (3,))
    return jnp.einsum("...ji,...j->...i", R, v)


def yaw_of(quat: jnp.ndarray) -> jnp.ndarray:
    """Heading of the base: the angle of its x axis projected on the world xy plane.

    Args:
      quat: ``(..., 4)`` unit quaternion (w, x, y, z).

    Returns:
      ``(...)`` yaw in ``(-pi, pi]`` rad. For a base whose x axis is vertical (degenerate) the
      value is ``atan2(0, 0) = 0``.
    """
    q = _validate.trailing("yaw_of", "quat", quat, (4,))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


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
    """
    v = _validate.trailing("world_to_yaw_xy", "W_v_xy", W_v_xy, (2,))
    return jnp.einsum("...ji,...j->...i", yaw_rotation(yaw), v)


def yaw_to_world_xy(Y_v_xy: jnp.ndarray, yaw: jnp.ndarray) -> jnp.ndarray:
    """Planar yaw-frame vectors into the world frame: ``W_v = Rz(yaw) Y_v``.

    Args:
      Y_v_xy: ``(..., 2)`` yaw-frame xy components.
      yaw: ``(...)`` rad; batch axes broadcast with ``Y_v_xy``'s.

    Returns:
      ``(..., 2)`` the same vectors in the world frame.
    """
    v = _validate.trailing("yaw_to_world_xy", "Y_v_xy", Y_v_xy, (2,))
    return jnp.einsum("...ij,...j->...i", yaw_rotation(yaw), v)


def base_to_yaw(quat: jnp.ndarray, B_v: jnp.ndarray) -> jnp.ndarray:
    """Base-frame vectors into the yaw-aligned frame: ``Y_v = Rz(yaw)^T R(quat) B_v``.

    This removes roll and pitch but keeps the heading, as the heightmap does.

    Args:
      quat: ``(..., 4)`` unit quaternion (w, x, y, z).
      B_v: ``(..., 3)`` vectors in the base frame; batch axes broadcast with ``quat``'s (pass
        ``quat[..., None, :]`` for ``(..., N, 3)`` points).

    Returns:
      ``(..., 3)`` the same vectors in the yaw frame.
    """
    W_v = rotate(quat, B_v)
    Y_xy = world_to_yaw_xy(W_v[..., :2], yaw_of(quat))
    return jnp.concatenate([Y_xy, W_v[..., 2:]], axis=-1)
