"""Analytic forward kinematics of a quadruped's four 3-DoF legs, in the base frame ``B``.

Each leg is the chain of the Unitree A1 URDF (legged_gym ``resources/robots/a1``; MuJoCo Menagerie's
``unitree_a1`` has the same structure)::

    trunk --hip joint (x axis)--> hip --thigh joint (y axis)--> thigh --calf joint (y axis)--> calf
          at hip_positions[k]          at (0, side * thigh_offset, 0)      at (0, 0, -thigh_length)
                                                                   foot at (0, 0, -calf_length)

so, with ``Rx``/``Ry`` the right-handed rotations about the base x and y axes,

    B_p_foot = hip + Rx(q_hip) @ ((0, side * offset, 0) + Ry(q_thigh) @ ((0, 0, -l1)
                                                           + Ry(q_calf) @ (0, 0, -l2)))

``side`` is ``-1`` for the right legs (FR, RR) and ``+1`` for the left legs (FL, RL). At zero angles
the leg hangs straight down; ``Ry(t) @ (0, 0, -l) = (-l sin t, 0, -l cos t)``, so a positive thigh
angle swings the knee backward and a negative calf angle folds the foot forward (A1's calf range is
negative). The "foot" is the centre of the foot sphere (radius ``foot_radius``), not its contact
point.

Conventions: foot order FR, FL, RR, RL; joint order (12) per leg in that order, each
(hip abduction, thigh, calf); angles in rad, positions in m relative to the trunk's origin.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import _validate

__all__ = [
    "LEG_NAMES",
    "LEG_SIDES",
    "LegGeometry",
    "A1_GEOMETRY",
    "A1_DEFAULT_JOINT_ANGLES",
    "leg_body_positions",
    "foot_positions",
    "foot_jacobian",
]

LEG_NAMES = ("FR", "FL", "RR", "RL")
"""Leg order everywhere in jaxloco."""

LEG_SIDES = (-1.0, 1.0, -1.0, 1.0)
"""Sign of each leg's sideways thigh offset: ``-1`` right (FR, RR), ``+1`` left (FL, RL)."""


@dataclasses.dataclass(frozen=True)
class LegGeometry:
    """Link dimensions of a quadruped with three revolute joints per leg (hashable: usable as a
    static argument of ``jax.jit``).

    Defaults are the Unitree A1 (legged_gym's ``resources/robots/a1/urdf/a1.urdf``,
    https://github.com/leggedrobotics/legged_gym/blob/master/resources/robots/a1/urdf/a1.urdf).

    Attributes:
      hip_positions: per leg (FR, FL, RR, RL), the hip (abduction) joint's position in the base
        frame, m.
      thigh_offset: sideways distance from the hip joint to the thigh joint, m (> 0; applied along
        ``-y`` for right legs and ``+y`` for left legs, see ``LEG_SIDES``).
      thigh_length: thigh joint to calf (knee) joint, m, along the thigh's ``-z`` at zero angle.
      calf_length: calf joint to the foot sphere's centre, m.
      foot_radius: foot sphere radius, m (for reference: ``foot_positions`` returns the centre).
    """

    hip_positions: tuple[tuple[float, float, float], ...] = (
        (0.183, -0.047, 0.0),
        (0.183, 0.047, 0.0),
        (-0.183, -0.047, 0.0),
        (-0.183, 0.047, 0.0),
    )
    thigh_offset: float = 0.08505
    thigh_length: float = 0.2
    calf_length: float = 0.2
    foot_radius: float = 0.02

    def __post_init__(self) -> None:
        hips = tuple(tuple(float(c) for c in p) for p in self.hip_positions)
        if len(hips) != 4 or any(len(p) != 3 for p in hips):
            raise ValueError(
                "LegGeometry: argument 'hip_positions' must be 4 (x, y, z) triples (FR, FL, RR, "
                f"RL); got {self.hip_positions!r}"
            )
        object.__setattr__(self, "hip_positions", hips)
        for name in ("thigh_offset", "thigh_length", "calf_length"):
            _validate.positive("LegGeometry", name, getattr(self, name))
        if not self.foot_radius >= 0:
            raise ValueError(
                f"LegGeometry: argument 'foot_radius' must be >= 0; got {self.foot_radius!r}"
            )

    @property
    def max_reach(self) -> float:
        """Largest hip-joint-to-foot distance, m: ``sqrt(offset^2 + (l1 + l2)^2)`` (straight)."""
        return float(np.hypot(self.thigh_offset, self.thigh_length + self.calf_length))


A1_GEOMETRY = LegGeometry()
"""The Unitree A1 (legged_gym ``a1.urdf``)."""

A1_DEFAULT_JOINT_ANGLES = np.array(
    [-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5], dtype=np.float32
)
"""``(12,)`` rad, legged_gym's A1 default (nominal standing) angles: hip -0.1 (FR, RR) / +0.1
(FL, RL), thigh 0.8 front / 1.0 rear, calf -1.5; order FR, FL, RR, RL x (hip, thigh, calf).
The action offset: ``q_target = A1_DEFAULT_JOINT_ANGLES + 0.25 * a``."""
A1_DEFAULT_JOINT_ANGLES.setflags(write=False)


def _split_legs(fn: str, q) -> jnp.ndarray:
    q = _validate.trailing(fn, "q", q, (12,))
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.float32)
    return q.reshape(q.shape[:-1] + (4, 3))


def _chain(q_legs: jnp.ndarray, geometry: LegGeometry) -> jnp.ndarray:
    """``(..., 4, 3)`` leg angles -> ``(..., 4, 4, 3)`` hip, thigh, calf, foot origins in ``B``."""
    dtype = q_legs.dtype
    a, t, c = q_legs[..., 0], q_legs[..., 1], q_legs[..., 2]
    l1, l2 = geometry.thigh_length, geometry.calf_length
    hips = jnp.asarray(geometry.hip_positions, dtype)  # (4, 3)
    dy = geometry.thigh_offset * jnp.asarray(LEG_SIDES, dtype)  # (4,)

    # Points in the abducted hip frame (after Rx(a)); the sagittal ones lie in its x-z plane.
    zero = jnp.zeros_like(t)
    y = jnp.broadcast_to(dy, t.shape)
    knee_x, knee_z = -l1 * jnp.sin(t), -l1 * jnp.cos(t)
    foot_x, foot_z = knee_x - l2 * jnp.sin(t + c), knee_z - l2 * jnp.cos(t + c)
    local = jnp.stack(
        [
            jnp.stack([zero, y, zero], -1),  # thigh joint
            jnp.stack([knee_x, y, knee_z], -1),  # calf (knee) joint
            jnp.stack([foot_x, y, foot_z], -1),  # foot centre
        ],
        axis=-2,
    )  # (..., 4, 3 points, 3)

    # Rx(a): (x, y, z) -> (x, cos a y - sin a z, sin a y + cos a z)
    ca, sa = jnp.cos(a)[..., None], jnp.sin(a)[..., None]
    px, py, pz = local[..., 0], local[..., 1], local[..., 2]
    rotated = jnp.stack([px, ca * py - sa * pz, sa * py + ca * pz], -1)
    points = rotated + hips[:, None, :]
    hip_pts = jnp.broadcast_to(hips, q_legs.shape[:-1] + (3,))[..., None, :]
    return jnp.concatenate([hip_pts, points], axis=-2)


def leg_body_positions(q: jnp.ndarray, geometry: LegGeometry = A1_GEOMETRY) -> jnp.ndarray:
    """Base-frame origins of each leg's hip, thigh, calf and foot bodies (the URDF's frames).

    These are the hip joint, the thigh joint, the calf (knee) joint and the foot sphere's centre:
    what MuJoCo reports as the bodies' ``xpos`` (expressed in the trunk's frame) for a model built
    from the same geometry.

    Args:
      q: ``(..., 12)`` joint angles, rad, FR, FL, RR, RL x (hip abduction, thigh, calf). Integer
        input is cast to float32.
      geometry: link dimensions (a Python constant, static under ``jit``).

    Returns:
      ``(..., 4, 4, 3)`` m, base frame, relative to the trunk origin: axis -3 the leg
      (FR, FL, RR, RL), axis -2 the point (hip, thigh, calf, foot). Finite for any finite ``q``
      (no singular configurations in forward kinematics).

    Raises:
      ValueError: ``q``'s last axis is not 12.
    """
    return _chain(_split_legs("leg_body_positions", q), geometry)


def foot_positions(q: jnp.ndarray, geometry: LegGeometry = A1_GEOMETRY) -> jnp.ndarray:
    """Base-frame foot positions from the joint angles (forward kinematics).

    Example::

      >>> foot_positions(jnp.zeros(12))[0]      # FR hangs straight below its thigh joint
      Array([ 0.183     , -0.13205001, -0.4       ], dtype=float32)

    Args:
      q: ``(..., 12)`` joint angles, rad, FR, FL, RR, RL x (hip abduction, thigh, calf). Any
        leading batch axes; integer input is cast to float32.
      geometry: link dimensions (a Python constant, static under ``jit``).

    Returns:
      ``B_p_feet``: ``(..., 4, 3)`` m, foot sphere centres in the base frame, relative to the
      trunk origin, feet FR, FL, RR, RL. Each foot depends only on its own leg's three angles and
      lies within ``geometry.max_reach`` of its hip joint.

    Raises:
      ValueError: ``q``'s last axis is not 12.
    """
    return _chain(_split_legs("foot_positions", q), geometry)[..., 3, :]


def foot_jacobian(q: jnp.ndarray, geometry: LegGeometry = A1_GEOMETRY) -> jnp.ndarray:
    """Per-leg Jacobians of the base-frame foot positions w.r.t. the leg's own joint angles.

    The full ``(4, 3, 12)`` Jacobian of ``foot_positions`` is block diagonal (each foot depends
    only on its own leg's angles); this returns the four ``3 x 3`` diagonal blocks, computed with
    forward-mode autodiff (``jax.jacfwd``) of the analytic kinematics.

    Args:
      q: ``(..., 12)`` joint angles, rad, FR, FL, RR, RL x (hip abduction, thigh, calf).
      geometry: link dimensions (a Python constant, static under ``jit``).

    Returns:
      ``(..., 4, 3, 3)`` m/rad: ``J[..., k, i, j] = d B_p_feet[..., k, i] / d q[..., 3 k + j]``.

    Raises:
      ValueError: ``q``'s last axis is not 12.
    """
    q_legs = _split_legs("foot_jacobian", q)
    batch = q_legs.shape[:-2]

    def feet(qk: jnp.ndarray) -> jnp.ndarray:  # (4, 3) -> (4, 3); leg k uses only row k
        return _chain(qk, geometry)[..., 3, :]

    def blocks(qk: jnp.ndarray) -> jnp.ndarray:  # (4, 3) -> (4, 3, 3)
        full = jax.jacfwd(feet)(qk)  # (4, 3, 4, 3)
        return jnp.einsum("kikj->kij", full)

    flat = q_legs.reshape((-1, 4, 3))
    return jax.vmap(blocks)(flat).reshape(batch + (4, 3, 3))
