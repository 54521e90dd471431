"""Support-polygon stability margins and the paper's stability reward.

The paper rewards the distance of the centre of pressure (CoP) to the nearest edge of the support
polygon (``r_stability = min_i d_i``, section "Stability Rewards") and applies a negative penalty
when the CoP is outside; its ablation uses the projected centre of mass (CoM, static criterion)
and the capture point (CP) instead of the CoP. This module computes all three margins and the
reward from plain arrays; it needs jax alone.

Frames and units:
  * Every ``*_xy`` argument of one call is a horizontal position (m) or velocity (m/s) in one and
    the same frame with a vertical z axis: the world frame ``W_`` or the yaw-aligned base frame
    ``Y_`` (``jaxloco.frames``). Results are invariant under translating and rotating that frame
    (property-tested), so use whichever is at hand; a robot-local frame (``Y_``, or world minus
    the base position) keeps float32 rounding near 1e-7 m, world coordinates 100 m from the
    origin round to about 1e-5 m.
  * Foot order FR, FL, RR, RL; always four feet, with a contact mask (or forces) saying which of
    them support the robot. Forces in N, heights in m, gravity in m/s^2, margins in m.

Conventions:
  * Support polygon: the convex hull of the xy positions of the feet in contact.
  * Margin (signed, m): inside the polygon, the distance to its nearest edge (> 0); outside, minus
    the distance to the polygon (< 0); 0 on the boundary.
  * One or two feet in contact, or contacted feet that are all coincident or collinear: the
    polygon is a point or a segment, which has no inside: the margin is minus the distance to it
    (0 on it; a trotting robot's CoP, on its diagonal, gets 0).
  * No foot in contact: ``NO_CONTACT_MARGIN`` (0.0), see its comment.
  * All functions take any leading batch axes (broadcast between arguments) and are jit-, vmap-
    and grad-safe: values and gradients are finite for every legal input (coincident or
    collinear feet, zero forces, a point on a vertex or an edge). Python-scalar
    hyper-parameters (``min_force``, ``gravity``, ...) are checked eagerly; close over them
    (``functools.partial``) rather than passing them as traced arguments.
  * NaN in, NaN out: a NaN or +-inf in an input that takes part in a result makes that result
    NaN (per batch element), never a plausible finite number. Taking part: the point and the
    contacted feet of a margin (a foot out of contact is ignored), every foot and force of the
    CoP (and so of ``cop_margin``), every input of the capture point. An infinite coordinate
    gives NaN rather than -inf because it marks a broken state, not a far point, and
    ``stability_reward`` would turn -inf into its finite ``-outside_penalty``. The
    degenerate-but-legal cases above keep their finite values.

Example:
  >>> import jax.numpy as jnp
  >>> from jaxloco.stability import cop_margin, stability_reward
  >>> Y_feet_xy = jnp.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]])  # FR FL RR RL
  >>> forces = jnp.array([30.0, 30.0, 30.0, 30.0])  # N, vertical
  >>> margin = cop_margin(Y_feet_xy, forces)  # CoP at the centre, 0.1 m from the side edges
  >>> round(float(stability_reward(margin)), 4)
  0.1
"""

from __future__ import annotations

import math
import numbers

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from jaxloco import _validate

__all__ = [
    "NO_CONTACT_MARGIN",
    "MIN_CONTACT_FORCE",
    "OUTSIDE_PENALTY",
    "OUTSIDE_SLOPE",
    "GRAVITY",
    "support_margin",
    "center_of_pressure",
    "cop_margin",
    "com_margin",
    "capture_point",
    "capture_point_margin",
    "stability_reward",
]

NO_CONTACT_MARGIN: float = 0.0
"""Margin (m) when no foot is in contact (flight phase, a leap, a robot lifted off the ground).

No support polygon and no CoP exist, so the value is a choice. 0 neither rewards nor penalises
flight: it equals the margin of a two-foot (trot) support, which the CoP lies on, so the reward
does not jump between a trot's stance and its flight phase, and it sits below every three- or
four-foot stance (> 0) and above every outside case (< 0). A negative value would discourage the
leaps the paper's policy learns over gaps.
"""

MIN_CONTACT_FORCE: float = 1.0
"""Default normal force (N) above which ``cop_margin`` counts a foot as in contact.

legged_gym's contact test (``contact_forces[..., 2] > 1.0``), the paper's framework; small next to
an A1's weight (about 122 N) and above a simulator's resting-contact noise.
"""

OUTSIDE_PENALTY: float = 0.1
"""Default bound (reward units) of ``stability_reward``'s penalty outside the support polygon.

The paper gives no value. 0.1 is about the largest inside margin of an A1 stance (feet about
0.37 m x 0.26 m apart, so 0.13 m at the centre), so the reward spans about [-0.1, 0.13]: the worst
outside case costs about what the best stance earns.
"""

OUTSIDE_SLOPE: float = 1.0
"""Default slope (reward per m) of ``stability_reward``'s penalty just outside the polygon.

1.0 makes the reward the signed margin itself, bounded below by ``-OUTSIDE_PENALTY``.
"""

GRAVITY: float = 9.81
"""Default gravitational acceleration (m/s^2) of the capture point."""

# Numerically zero total force (N): below it ``center_of_pressure`` returns the mean of the feet.
_ZERO_FORCE = 1e-6
# The inside test accepts a point when its distance to the contacted segments is at most its
# edge-line margin plus this many float ulps of the problem's scale (see ``_signed_margin``).
_SLACK_ULPS = 64

# The 6 foot pairs, and 10 segments = the 4 feet as degenerate segments (i, i) then the 6 pairs.
_SEG_I = (0, 1, 2, 3, 0, 0, 0, 1, 1, 2)
_SEG_J = (0, 1, 2, 3, 1, 2, 3, 2, 3, 3)
_N_POINTS = 4


# ---------------------------------------------------------------------------------------------
# Argument checks
# ---------------------------------------------------------------------------------------------


def _hyper(fn: str, name: str, value: float, *, strict: bool) -> float:
    """Check a Python-scalar hyper-parameter: a finite real number, > 0 (strict) or >= 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(
            f"{fn}: argument '{name}' must be a Python float (close over it rather than passing "
            f"it traced); got {type(value).__name__}"
        )
    value = float(value)
    if not math.isfinite(value) or (value <= 0 if strict else value < 0):
        raise ValueError(f"{fn}: argument '{name}' must be {'>' if strict else '>='} 0 and "
                         f"finite; got {value!r}")
    return value


def _float_dtype(*xs: jax.Array) -> jnp.dtype:
    return jnp.result_type(*xs, 1.0)


def _contact_mask(fn: str, name: str, x: ArrayLike) -> jax.Array:
    m = _validate.trailing(fn, name, x, (4,))
    if m.dtype == jnp.bool_:
        return m
    if jnp.issubdtype(m.dtype, jnp.integer):
        return m != 0
    raise TypeError(
        f"{fn}: argument '{name}' must be a bool (or integer) mask; got dtype {m.dtype}. "
        "Threshold forces explicitly, e.g. forces > 1.0, or use cop_margin"
    )


def _take(x: jax.Array, idx: tuple[int, ...]) -> jax.Array:
    """``x[..., idx]`` for a static index tuple, as slices (XLA gathers are slow on CPU)."""
    return jnp.stack([x[..., i] for i in idx], axis=-1)


def _min_of(x: jax.Array) -> jax.Array:
    """``min`` over the last axis, its gradient all on one minimal element (the first).

    ``jnp.min``'s gradient divides among the elements equal to the result. Where XLA fuses the
    reduction and recomputes its operand with other rounding (seen on the CPU at backend
    optimisation level 0, on exactly collinear feet), no element compares equal and the
    gradient is 0 / 0 = NaN. Picking the element by index first keeps it finite.
    """
    i = jnp.argmin(x, axis=-1, keepdims=True)
    return jnp.take_along_axis(x, i, axis=-1)[..., 0]


def _max_of(x: jax.Array) -> jax.Array:
    """``max`` over the last axis, its gradient all on one maximal element (see ``_min_of``)."""
    return -_min_of(-x)


def _safe_sqrt(x: jax.Array) -> jax.Array:
    """``sqrt(x)`` for ``x >= 0`` with a zero (not infinite) gradient at ``x = 0``.

    NaN gives 0: callers that must propagate NaN test their inputs' finiteness themselves.
    """
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


def _signed_margin(p: jax.Array, feet: jax.Array, contact: jax.Array) -> jax.Array:
    """Signed distance of ``p (..., 2)`` to the hull of ``feet (..., 4, 2)`` where ``contact``.

    All arguments are broadcast to one batch shape and one float dtype. A non-finite ``p`` or
    contacted foot gives NaN (the comparisons below are False for NaN and would otherwise pick
    a finite branch).

    Method (no hull construction, no sort; 10 segments and 6 directions, vectorised):
      * Outside: the distance to the hull is the distance to its boundary, whose edges are
        segments between contacted feet; the other contacted segments (diagonals) and the feet
        themselves lie in the hull, so ``dist = min`` over the 6 contacted pair segments and the 4
        contacted points (the points cover one contact and coincident feet).
      * Inside: for every unit ``u``, ``h(u) - u.p`` (``h`` the hull's support function) is the
        distance from ``p`` to a line that leaves the hull on one side, so it is >= the distance
        to the boundary, with equality at the nearest edge's outward normal. Every hull edge
        joins two contacted feet, so ``g = min`` over the normals of the 6 contacted pairs, both
        signs, of ``max_k u.(f_k - p)`` is exactly the inside margin. Wrong or extra directions
        (diagonals, nearly coincident feet) can only raise a term, never lower the minimum; pairs
        shorter than the rounding scale are skipped (their direction is noise).
      * ``g > 0`` exactly when ``p`` is inside a polygon of positive area: outside, the edge
        that separates ``p`` gives a negative term; a point or segment has ``g <= 0`` (the two
        signs of its normal sum to its zero width). In floating point ``g`` of a degenerate
        (collinear) support can round to a tiny positive value while ``p`` is far away along the
        segment's line, so inside is also required to satisfy ``dist <= g`` (true inside,
        where ``dist`` <= the distance to the nearest edge = ``g``), up to a slack of
        ``_SLACK_ULPS`` ulps of the problem's scale. A wrong decision is possible only where both
        candidate values are within that slack of 0, so the error is bounded by about
        ``1e-5 * scale`` m in float32.
    """
    dtype = feet.dtype
    big = jnp.asarray(jnp.finfo(dtype).max, dtype)
    # Feet relative to the point, x and y apart: (..., 4) arrays keep the vector lanes full.
    x = feet[..., 0] - p[..., None, 0]
    y = feet[..., 1] - p[..., None, 1]
    any_contact = jnp.any(contact, axis=-1)

    # Rounding scale of the problem: the largest coordinate of a contacted foot seen from p.
    scale = jnp.max(jnp.where(contact, jnp.maximum(jnp.abs(x), jnp.abs(y)), 0.0), axis=-1)
    slack = jax.lax.stop_gradient(_SLACK_ULPS * jnp.finfo(dtype).eps * scale)

    # Distance to the contacted segments and points (closest point a + t e, origin at p).
    ax, ay = _take(x, _SEG_I), _take(y, _SEG_I)  # (..., 10)
    ex, ey = _take(x, _SEG_J) - ax, _take(y, _SEG_J) - ay
    len2 = ex * ex + ey * ey
    has_len = len2 > 0
    t = -(ax * ex + ay * ey) / jnp.where(has_len, len2, 1.0)
    t = jnp.where(has_len, jnp.clip(t, 0.0, 1.0), 0.0)
    rx, ry = ax + t * ex, ay + t * ey  # residual, computed directly: no cancellation in |r|
    seg_contact = _take(contact, _SEG_I) & _take(contact, _SEG_J)
    d2 = _min_of(jnp.where(seg_contact, rx * rx + ry * ry, big))
    dist = _safe_sqrt(jnp.where(any_contact, d2, 0.0))

    # Edge-line margin g over the unit normals u of the 6 contacted pairs.
    len2_pair = len2[..., _N_POINTS:]  # (..., 6)
    pair_ok = seg_contact[..., _N_POINTS:] & (len2_pair > (slack * slack)[..., None])
    inv_len = jnp.where(pair_ok, jax.lax.rsqrt(jnp.where(pair_ok, len2_pair, 1.0)), 0.0)
    ux, uy = -ey[..., _N_POINTS:] * inv_len, ex[..., _N_POINTS:] * inv_len
    proj = ux[..., :, None] * x[..., None, :] + uy[..., :, None] * y[..., None, :]  # (..., 6, 4)
    c = contact[..., None, :]
    hi = _max_of(jnp.where(c, proj, -big))  # max_k  u.(f_k - p)
    lo = _min_of(jnp.where(c, proj, big))  # -max_k -u.(f_k - p)
    g = _min_of(jnp.where(pair_ok, jnp.minimum(hi, -lo), big))

    inside = jnp.any(pair_ok, axis=-1) & (g > 0) & (dist <= g + slack)
    margin = jnp.where(inside, g, 0.0 - dist)  # 0 - dist: +0.0, not -0.0, on the boundary
    margin = jnp.where(any_contact, margin, jnp.asarray(NO_CONTACT_MARGIN, dtype))
    finite = jnp.all(jnp.isfinite(p), axis=-1) & jnp.all(
        jnp.isfinite(feet).all(axis=-1) | ~contact, axis=-1
    )
    return jnp.where(finite, margin, jnp.asarray(jnp.nan, dtype))


def _margin_of(fn: str, point_name: str, point_xy, feet_xy, in_contact) -> jax.Array:
    p = _validate.trailing(fn, point_name, point_xy, (2,))
    feet = _validate.trailing(fn, "feet_xy", feet_xy, (4, 2))
    contact = _contact_mask(fn, "in_contact", in_contact)
    batch = _validate.broadcast_batch(
        fn, **{point_name: (p, 1), "feet_xy": (feet, 2), "in_contact": (contact, 1)}
    )
    dtype = _float_dtype(p, feet)
    p = jnp.broadcast_to(p, batch + (2,)).astype(dtype)
    feet = jnp.broadcast_to(feet, batch + (4, 2)).astype(dtype)
    contact = jnp.broadcast_to(contact, batch + (4,))
    return _signed_margin(p, feet, contact)


def support_margin(point_xy: ArrayLike, feet_xy: ArrayLike, in_contact: ArrayLike) -> jax.Array:
    """Signed distance of a point to the support polygon of the feet in contact.

    Args:
      point_xy: ``(..., 2)`` m, the point (CoP, projected CoM, capture point, ...).
      feet_xy: ``(..., 4, 2)`` m, foot positions, order FR, FL, RR, RL, the same frame as
        ``point_xy``.
      in_contact: ``(..., 4)`` bool (or integer, nonzero = contact), which feet support.
      Batch axes broadcast between the three arguments.

    Returns:
      ``(...)`` m: inside the convex hull of the contacted feet, the distance to its nearest
      edge (> 0); outside, minus the distance to the hull (< 0); 0 on the boundary.
      Degenerate supports: one foot, two feet, or contacted feet that are coincident or
      collinear make the hull a point or a segment, and the result is minus the distance to it
      (0 on it, up to about 1e-7 m of rounding). No foot in contact: ``NO_CONTACT_MARGIN``.
      Gradients flow to ``point_xy`` and the contacted feet; they are finite everywhere, zero at
      a point exactly on a foot. NaN where ``point_xy`` or a contacted foot has a NaN or inf
      coordinate (no contact included); a foot out of contact is ignored, NaN or not.

    Raises:
      ValueError: a wrong trailing shape, or batch axes that do not broadcast.
      TypeError: a floating-point ``in_contact``.

    Example:
      >>> import jax.numpy as jnp
      >>> feet = jnp.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]])
      >>> all4 = jnp.array([True, True, True, True])
      >>> round(float(support_margin(jnp.array([0.0, 0.05]), feet, all4)), 4)  # 0.05 to FL-RL
      0.05
      >>> round(float(support_margin(jnp.array([0.5, 0.0]), feet, all4)), 4)  # 0.3 beyond front
      -0.3
      >>> trot = jnp.array([True, False, False, True])  # FR + RL: a segment
      >>> round(float(support_margin(jnp.array([0.0, 0.0]), feet, trot)), 4)
      0.0
    """
    return _margin_of("support_margin", "point_xy", point_xy, feet_xy, in_contact)


def com_margin(com_xy: ArrayLike, feet_xy: ArrayLike, in_contact: ArrayLike) -> jax.Array:
    """Static stability margin: the support margin of the projected centre of mass.

    The paper's "CoM" ablation criterion (statically stable iff the margin is > 0).

    Args:
      com_xy: ``(..., 2)`` m, horizontal position of the centre of mass.
      feet_xy: ``(..., 4, 2)`` m, foot positions (FR, FL, RR, RL), the same frame.
      in_contact: ``(..., 4)`` bool contact mask.

    Returns:
      ``(...)`` m, as ``support_margin`` (degenerate cases included): NaN for a NaN or inf
      ``com_xy`` or contacted foot.

    Example:
      >>> import jax.numpy as jnp
      >>> feet = jnp.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]])
      >>> three = jnp.array([False, True, True, True])  # FR in swing: triangle FL, RR, RL
      >>> round(float(com_margin(jnp.array([0.1, 0.0]), feet, three)), 4)  # beyond the diagonal
      -0.0447
    """
    return _margin_of("com_margin", "com_xy", com_xy, feet_xy, in_contact)


# ---------------------------------------------------------------------------------------------
# Centre of pressure
# ---------------------------------------------------------------------------------------------


def _cop(fn: str, feet_xy, normal_forces) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Validated, broadcast ``(feet, forces, cop)``."""
    feet = _validate.trailing(fn, "feet_xy", feet_xy, (4, 2))
    f = _validate.trailing(fn, "normal_forces", normal_forces, (4,))
    batch = _validate.broadcast_batch(fn, feet_xy=(feet, 2), normal_forces=(f, 1))
    dtype = _float_dtype(feet, f)
    feet = jnp.broadcast_to(feet, batch + (4, 2)).astype(dtype)
    f = jnp.broadcast_to(f, batch + (4,)).astype(dtype)
    w = jnp.maximum(f, 0.0)
    total = jnp.sum(w, axis=-1)
    ok = total > _ZERO_FORCE  # False for a NaN total: the finiteness test below catches it
    weighted = jnp.sum(w[..., None] * feet, axis=-2) / jnp.where(ok, total, 1.0)[..., None]
    cop = jnp.where(ok[..., None], weighted, jnp.mean(feet, axis=-2))
    finite = jnp.all(jnp.isfinite(f), axis=-1) & jnp.all(jnp.isfinite(feet), axis=(-2, -1))
    return feet, f, jnp.where(finite[..., None], cop, jnp.asarray(jnp.nan, dtype))


def center_of_pressure(feet_xy: ArrayLike, normal_forces: ArrayLike) -> jax.Array:
    """Centre of pressure: the normal-force-weighted mean of the foot positions.

    ``cop = sum_k max(f_k, 0) p_k / sum_k max(f_k, 0)``.

    Args:
      feet_xy: ``(..., 4, 2)`` m, foot positions (FR, FL, RR, RL).
      normal_forces: ``(..., 4)`` N, the ground's normal (vertical) force on each foot; batch
        axes broadcast with ``feet_xy``'s.

    Returns:
      ``(..., 2)`` m, in the frame of ``feet_xy``. Negative forces are clamped at 0: the ground
      can only push, so a pull (a foot caught under an edge) carries no pressure; the CoP is
      therefore always in the convex hull of the loaded feet. A total force below 1e-6 N
      (no load) gives the mean of the four feet, a finite point with finite gradients. A NaN
      or inf in any force or any foot gives ``[nan, nan]`` (an inf force is not a foot
      carrying all the load, and a NaN one is not "no load").

    Example:
      >>> import jax.numpy as jnp
      >>> feet = jnp.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]])
      >>> cop = center_of_pressure(feet, jnp.array([30.0, 10.0, 0.0, -5.0]))  # RL pulls: ignored
      >>> [round(x, 4) for x in cop.tolist()]
      [0.2, -0.05]
    """
    return _cop("center_of_pressure", feet_xy, normal_forces)[2]


def cop_margin(
    feet_xy: ArrayLike, normal_forces: ArrayLike, *, min_force: float = MIN_CONTACT_FORCE
) -> jax.Array:
    """Dynamic stability margin: the support margin of the centre of pressure.

    The paper's ``r_stability`` before weighting (feed it to ``stability_reward``).

    Args:
      feet_xy: ``(..., 4, 2)`` m, foot positions (FR, FL, RR, RL).
      normal_forces: ``(..., 4)`` N, normal (vertical) ground force on each foot.
      min_force: N, Python float >= 0; feet with a force above it are in contact and span the
        support polygon. Default ``MIN_CONTACT_FORCE`` (1 N).

    Returns:
      ``(...)`` m: ``support_margin(center_of_pressure(feet_xy, normal_forces), feet_xy,
      normal_forces > min_force)``. The CoP takes every (clamped) force, so a foot loaded at or
      below ``min_force`` still pulls it a little (at most its share of the total force times the
      distance) off the polygon it does not span. Two feet in contact (trot) give about 0, since
      the CoP lies on their segment; no foot above ``min_force`` gives ``NO_CONTACT_MARGIN``.
      NaN where any force or foot is NaN or inf (the CoP is NaN then).

    Example:
      >>> import jax.numpy as jnp
      >>> feet = jnp.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]])
      >>> # FR in swing: the CoP is the centroid (-0.0667, 0.0333) of the triangle FL, RR, RL,
      >>> # 0.0596 m from the diagonal FL-RR (its nearest edge)
      >>> round(float(cop_margin(feet, jnp.array([0.0, 40.0, 40.0, 40.0]))), 4)
      0.0596
    """
    fn = "cop_margin"
    min_force = _hyper(fn, "min_force", min_force, strict=False)
    feet, f, cop = _cop(fn, feet_xy, normal_forces)
    return _signed_margin(cop, feet, f > min_force)


# ---------------------------------------------------------------------------------------------
# Capture point
# ---------------------------------------------------------------------------------------------


def capture_point(
    com_xy: ArrayLike,
    com_vel_xy: ArrayLike,
    com_height: ArrayLike,
    gravity: float = GRAVITY,
) -> jax.Array:
    """Instantaneous capture point of the linear inverted pendulum.

    ``cp = com_xy + com_vel_xy / omega0`` with ``omega0 = sqrt(gravity / com_height)``.

    Args:
      com_xy: ``(..., 2)`` m, horizontal CoM position.
      com_vel_xy: ``(..., 2)`` m/s, horizontal CoM velocity, the same frame.
      com_height: ``(...)`` m, CoM height above the support surface (e.g. CoM z minus the mean z
        of the feet in contact).
      gravity: m/s^2, Python float > 0.
      Batch axes broadcast between the three arrays.

    Returns:
      ``(..., 2)`` m. A height <= 0 (CoM at or below the ground) is clamped at 0, which gives
      ``cp = com_xy`` (the limit of ``1 / omega0 -> 0``) with zero gradient in the height. A NaN
      or inf in any input (the height included) gives ``[nan, nan]``, not ``com_xy``.

    Example:
      >>> import jax.numpy as jnp
      >>> # z = 0.2725 m: omega0 = sqrt(9.81 / 0.2725) = 6 /s, so 0.6 m/s moves the CP 0.1 m
      >>> cp = capture_point(jnp.zeros(2), jnp.array([0.6, 0.0]), 0.2725)
      >>> [round(x, 4) for x in cp.tolist()]
      [0.1, 0.0]
    """
    return _capture_point("capture_point", com_xy, com_vel_xy, com_height, gravity)


def _capture_point(fn: str, com_xy, com_vel_xy, com_height, gravity) -> jax.Array:
    gravity = _hyper(fn, "gravity", gravity, strict=True)
    c = _validate.trailing(fn, "com_xy", com_xy, (2,))
    v = _validate.trailing(fn, "com_vel_xy", com_vel_xy, (2,))
    z = _validate.trailing(fn, "com_height", com_height, ())
    batch = _validate.broadcast_batch(fn, com_xy=(c, 1), com_vel_xy=(v, 1), com_height=(z, 0))
    dtype = _float_dtype(c, v, z)
    c = jnp.broadcast_to(c, batch + (2,)).astype(dtype)
    v = jnp.broadcast_to(v, batch + (2,)).astype(dtype)
    z = jnp.broadcast_to(z, batch).astype(dtype)
    time_constant = _safe_sqrt(jnp.maximum(z, 0.0) / gravity)  # 1 / omega0, s
    cp = c + v * time_constant[..., None]
    # _safe_sqrt maps a NaN height to 0 (cp = com_xy): test the inputs instead
    finite = jnp.all(jnp.isfinite(c) & jnp.isfinite(v), axis=-1) & jnp.isfinite(z)
    return jnp.where(finite[..., None], cp, jnp.asarray(jnp.nan, dtype))


def capture_point_margin(
    com_xy: ArrayLike,
    com_vel_xy: ArrayLike,
    com_height: ArrayLike,
    feet_xy: ArrayLike,
    in_contact: ArrayLike,
    gravity: float = GRAVITY,
) -> jax.Array:
    """Capture-point stability margin: the support margin of the capture point.

    The paper's "CP" ablation criterion.

    Args:
      com_xy: ``(..., 2)`` m, horizontal CoM position.
      com_vel_xy: ``(..., 2)`` m/s, horizontal CoM velocity.
      com_height: ``(...)`` m, CoM height above the support surface (<= 0 clamped, see
        ``capture_point``).
      feet_xy: ``(..., 4, 2)`` m, foot positions (FR, FL, RR, RL), the same frame.
      in_contact: ``(..., 4)`` bool contact mask.
      gravity: m/s^2, Python float > 0.

    Returns:
      ``(...)`` m, ``support_margin(capture_point(...), feet_xy, in_contact)``: NaN for a NaN
      or inf CoM input or contacted foot.

    Example:
      >>> import jax.numpy as jnp
      >>> feet = jnp.array([[0.2, -0.1], [0.2, 0.1], [-0.2, -0.1], [-0.2, 0.1]])
      >>> m = capture_point_margin(jnp.zeros(2), jnp.array([0.6, 0.0]), 0.2725, feet,
      ...                          jnp.array([True, True, True, True]))
      >>> round(float(m), 4)  # CP at x = 0.1: 0.1 from the front edge and from the sides
      0.1
    """
    fn = "capture_point_margin"
    _validate.broadcast_batch(  # all five at once, so that a mismatch names the right ones
        fn,
        com_xy=(_validate.trailing(fn, "com_xy", com_xy, (2,)), 1),
        com_vel_xy=(_validate.trailing(fn, "com_vel_xy", com_vel_xy, (2,)), 1),
        com_height=(_validate.trailing(fn, "com_height", com_height, ()), 0),
        feet_xy=(_validate.trailing(fn, "feet_xy", feet_xy, (4, 2)), 2),
        in_contact=(_contact_mask(fn, "in_contact", in_contact), 1),
    )
    cp = _capture_point(fn, com_xy, com_vel_xy, com_height, gravity)
    return _margin_of(fn, "capture point", cp, feet_xy, in_contact)


# ---------------------------------------------------------------------------------------------
# Reward
# ---------------------------------------------------------------------------------------------


def stability_reward(
    margin: ArrayLike,
    *,
    outside_penalty: float = OUTSIDE_PENALTY,
    outside_slope: float = OUTSIDE_SLOPE,
) -> jax.Array:
    """The paper's stability reward from a signed margin.

    ``r = margin`` for ``margin >= 0`` (the paper's ``min_i d_i``); outside (``margin < 0``) the
    paper applies "a negative penalty" of unstated form: here
    ``r = max(outside_slope * margin, -outside_penalty)``. Why this form: it is continuous at the
    boundary, so a CoP that rounding puts 1e-8 m outside a two-foot (trot) support costs 1e-8,
    not a full penalty that would flip at random every step; it grows with the distance, which
    tells the policy which way is better; and it is bounded, so a capture point far outside at
    high speed cannot dominate the return. A large ``outside_slope`` approaches a constant
    ``-outside_penalty`` (a literal reading of the paper).

    Args:
      margin: ``(...)`` m, from ``cop_margin`` (or ``com_margin``, ``capture_point_margin``).
      outside_penalty: Python float >= 0, the most the reward can lose outside.
      outside_slope: Python float > 0, reward per metre just outside.

    Returns:
      ``(...)``, in ``[-outside_penalty, inf)``; multiply by the reward weight (paper: 1.0).
      A NaN margin gives NaN (the margins are NaN for non-finite input, so it reaches the
      training loop's NaN guard instead of becoming a finite penalty).

    Example:
      >>> import jax.numpy as jnp
      >>> r = stability_reward(jnp.array([0.08, -0.02, -0.5]))
      >>> [round(x, 4) for x in r.tolist()]
      [0.08, -0.02, -0.1]
    """
    fn = "stability_reward"
    outside_penalty = _hyper(fn, "outside_penalty", outside_penalty, strict=False)
    outside_slope = _hyper(fn, "outside_slope", outside_slope, strict=True)
    m = jnp.asarray(margin)
    m = m.astype(_float_dtype(m))
    return jnp.where(m >= 0, m, jnp.maximum(outside_slope * m, -outside_penalty))
