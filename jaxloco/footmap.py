"""The heightmap's scan grid and the foot position map embedded in it.

The heightmap and the foot position map live in the yaw-aligned base frame ``Y`` (see
``jaxloco.frames``): origin at the base, x forward, y to the left, z up.

The foot position map (the paper's section "Foot Position Map Generation") has one channel per
foot (FR, FL, RR, RL), ``f_k(x) = w exp(-d_k(x)^2 / (2 sigma^2))`` with ``d_k`` the planar
distance from grid point ``x`` to foot ``k``; ``w = 10``, ``sigma = 0.1`` m. At deployment the
feet come from forward kinematics of the measured joint angles (``foot_map_from_joints``).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from jaxloco import _validate, frames, kinematics

Grid = jnp.ndarray | tuple[jnp.ndarray, jnp.ndarray]
"""A scan grid: ``(*G, H, W, 2)`` points, or the ``(xs (*G, H), ys (*G, W))`` axes of a
tensor-product grid (``scan_grid()`` or ``scan_axes()``)."""

__all__ = [
    "Grid",
    "scan_grid",
    "scan_axes",
    "FootMapConfig",
    "PAPER_FOOTMAP",
    "foot_position_map",
    "feet_in_yaw_frame",
    "foot_map_from_joints",
]


def scan_grid(
    length_x: float = 1.6, length_y: float = 1.0, spacing: float = 0.1
) -> jnp.ndarray:
    """The paper's heightmap sample points, centred on the base, in the yaw frame.

    Axis order: axis 0 (``H``) runs along +x (rear to front), axis 1 (``W``) along +y (right to
    left): ``grid[i, j] = (-length_x / 2 + i * spacing, -length_y / 2 + j * spacing)``. With the
    defaults ``H x W = 17 x 11`` (187 points) covering ``[-0.8, 0.8] x [-0.5, 0.5]`` m.

    Args:
      length_x: extent along the base's x axis, m.
      length_y: extent along the base's y axis, m.
      spacing: distance between neighbouring points, m; must divide both lengths.

    Returns:
      ``(H, W, 2)`` xy coordinates, m, ``Y_`` frame, float32.

    Raises:
      ValueError: a non-positive, NaN or infinite argument, or a length that is not a multiple
        of ``spacing``.
      TypeError: an argument that is not a real number (a string, a traced array, ...).
    """
    length_x, length_y, spacing = (
        _validate.finite_positive("scan_grid", name, v)
        for name, v in (("length_x", length_x), ("length_y", length_y), ("spacing", spacing))
    )
    n = []
    for name, length in (("length_x", length_x), ("length_y", length_y)):
        k = round(length / spacing)
        if abs(k * spacing - length) > 1e-6 * max(1.0, length):
            raise ValueError(
                f"scan_grid: argument '{name}' = {length} is not a multiple of spacing {spacing}"
            )
        n.append(k + 1)
    xs = -length_x / 2 + spacing * jnp.arange(n[0], dtype=jnp.float32)
    ys = -length_y / 2 + spacing * jnp.arange(n[1], dtype=jnp.float32)
    gx, gy = jnp.meshgrid(xs, ys, indexing="ij")
    return jnp.stack([gx, gy], axis=-1)


@dataclasses.dataclass(frozen=True)
class FootMapConfig:
    """The foot position map's settings, the paper's values as defaults (hashable: usable as a
    static argument of ``jax.jit``).

    Attributes:
      weight: ``w``, the map's peak value (paper: 10.0).
      sigma: ``sigma``, m, the Gaussian's standard deviation (paper: 0.1).
      length_x: m, the scan's extent along the base x axis (paper: 1.6).
      length_y: m, the scan's extent along the base y axis (paper: 1.0).
      spacing: m, distance between grid points (paper: 0.1), so ``H x W = 17 x 11``.

    Every field must be a finite number > 0 and the lengths multiples of ``spacing``; otherwise
    construction raises ``ValueError`` (``TypeError`` for a non-number) naming the field.
    """

    weight: float = 10.0
    sigma: float = 0.1
    length_x: float = 1.6
    length_y: float = 1.0
    spacing: float = 0.1

    def __post_init__(self) -> None:
        for name in ("weight", "sigma", "length_x", "length_y", "spacing"):
            _validate.finite_positive("FootMapConfig", name, getattr(self, name))
        for name in ("length_x", "length_y"):
            length = getattr(self, name)
            k = round(length / self.spacing)
            if abs(k * self.spacing - length) > 1e-6 * max(1.0, length):
                raise ValueError(
                    f"FootMapConfig: argument '{name}' = {length} is not a multiple of spacing "
                    f"{self.spacing}"
                )

    def grid(self) -> jnp.ndarray:
        """``(H, W, 2)`` the scan grid, ``Y_`` frame, m (``scan_grid`` with these lengths)."""
        return scan_grid(self.length_x, self.length_y, self.spacing)

    def axes(self) -> tuple[jnp.ndarray, jnp.ndarray]:
        """``(xs (H,), ys (W,))`` the grid's axes (``scan_axes``): the fast form of ``grid()``."""
        return scan_axes(self.length_x, self.length_y, self.spacing)

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the grid (17 x 11 with the defaults)."""
        return (
            round(self.length_x / self.spacing) + 1,
            round(self.length_y / self.spacing) + 1,
        )


PAPER_FOOTMAP = FootMapConfig()
"""The paper's foot position map: w = 10, sigma = 0.1 m on the 1.6 m x 1.0 m, 0.1 m grid."""


def scan_axes(
    length_x: float = 1.6, length_y: float = 1.0, spacing: float = 0.1
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """The scan grid's two coordinate axes: ``scan_grid(...)[i, j] == (xs[i], ys[j])`` exactly.

    Pass ``(xs, ys)`` instead of the ``(H, W, 2)`` points to ``foot_position_map`` or
    ``foot_map_from_joints`` for the separable (faster) evaluation.

    Args:
      length_x, length_y, spacing: as for ``scan_grid``.

    Returns:
      ``(xs (H,), ys (W,))`` m, ``Y_`` frame, float32: with the defaults ``H = 17``, ``W = 11``.

    Raises:
      ValueError: as ``scan_grid``.
    """
    grid = scan_grid(length_x, length_y, spacing)
    return grid[:, 0, 0], grid[0, :, 1]


def foot_position_map(
    Y_feet_xy: jnp.ndarray,
    grid_xy: Grid,
    *,
    weight: float = PAPER_FOOTMAP.weight,
    sigma: float = PAPER_FOOTMAP.sigma,
) -> jnp.ndarray:
    """The paper's foot position map: one Gaussian bump per foot, sampled on the scan grid.

    ``f[..., i, j, k] = weight * exp(-|x_ij - Y_feet_xy[..., k]|^2 / (2 sigma^2))`` with ``x_ij``
    the grid's points.

    The grid is given either as its points, ``(*G, H, W, 2)``, which may be any sample pattern, or
    (the fast path) as the pair ``(xs, ys)`` of a tensor-product grid ``x_ij = (xs[i], ys[j])``,
    as ``scan_axes()`` returns. The pair uses that the Gaussian factors,
    ``exp(-(dx^2 + dy^2) / 2 s^2) = exp(-dx^2 / 2 s^2) exp(-dy^2 / 2 s^2)``: ``H + W`` instead of
    ``H W`` exponentials per foot, about 10x faster on CPU, the same values to float32 rounding
    (relative 1e-6 at the peak; both give exactly ``weight`` on a grid point).

    Example::

      >>> fmap = foot_position_map(jnp.zeros((4096, 4, 2)), scan_grid())
      >>> fast = foot_position_map(jnp.zeros((4096, 4, 2)), scan_axes())   # the same values
      >>> fmap.shape, bool(jnp.allclose(fmap, fast, rtol=1e-5))
      ((4096, 17, 11, 4), True)

    Args:
      Y_feet_xy: ``(..., 4, 2)`` m, foot xy positions (FR, FL, RR, RL) in the yaw-aligned base
        frame, i.e. the same frame as the grid.
      grid_xy: m, either ``(*G, H, W, 2)`` points (``scan_grid()``) or a tuple ``(xs, ys)`` of
        ``(*G, H)`` and ``(*G, W)`` axis coordinates (``scan_axes()``); leading axes ``G``, if
        any, broadcast with the feet's batch axes (one grid per robot).
      weight: the peak value ``w`` (> 0, a Python float).
      sigma: m, the standard deviation (> 0, a Python float).

    Returns:
      ``(..., H, W, 4)``, one channel per foot, values in ``[0, weight]``: exactly ``weight``
      where a foot sits on a grid point, and underflowing to ``0`` (never negative, never NaN)
      for a foot far off the grid (beyond about ``13 sigma`` in float32), an infinitely far
      one included. A NaN foot gives NaN in its own channel. Coincident feet give identical
      channels. Each channel depends only on its own foot.

    Raises:
      ValueError: a wrong shape (the message names the argument), batch axes that do not
        broadcast, or a ``weight`` or ``sigma`` that is not finite and > 0.
    """
    fn = "foot_position_map"
    feet = _validate.trailing(fn, "Y_feet_xy", Y_feet_xy, (4, 2))
    weight = _validate.finite_positive(fn, "weight", weight)
    sigma = _validate.finite_positive(fn, "sigma", sigma)
    scale = -0.5 / sigma**2
    if isinstance(grid_xy, tuple):
        if len(grid_xy) != 2:
            raise ValueError(
                f"{fn}: argument 'grid_xy' as a tuple must be (xs, ys); got {len(grid_xy)} items"
            )
        xs = _validate.trailing(fn, "grid_xy[0]", grid_xy[0], (None,))
        ys = _validate.trailing(fn, "grid_xy[1]", grid_xy[1], (None,))
        _validate.broadcast_batch(
            fn, Y_feet_xy=(feet, 2), **{"grid_xy[0]": (xs, 1), "grid_xy[1]": (ys, 1)}
        )
        dtype = jnp.result_type(feet.dtype, xs.dtype, ys.dtype, jnp.float32)
        feet, xs, ys = feet.astype(dtype), xs.astype(dtype), ys.astype(dtype)
        dx = xs[..., :, None] - feet[..., None, :, 0]  # (..., H, 4)
        dy = ys[..., :, None] - feet[..., None, :, 1]  # (..., W, 4)
        fx = jnp.exp(dx * dx * scale)
        fy = jnp.exp(dy * dy * scale)
        return weight * fx[..., :, None, :] * fy[..., None, :, :]
    grid = _validate.trailing(fn, "grid_xy", grid_xy, (None, None, 2))
    _validate.broadcast_batch(fn, Y_feet_xy=(feet, 2), grid_xy=(grid, 3))
    dtype = jnp.result_type(feet.dtype, grid.dtype, jnp.float32)
    feet, grid = feet.astype(dtype), grid.astype(dtype)
    # x and y apart (not a (..., H, W, 4, 2) difference summed over its last axis): the same
    # values, about twice as fast on CPU (no reduction over a length-2 axis).
    dx = grid[..., 0][..., None] - feet[..., None, None, :, 0]  # (..., H, W, 4)
    dy = grid[..., 1][..., None] - feet[..., None, None, :, 1]
    return weight * jnp.exp((dx * dx + dy * dy) * scale)


def feet_in_yaw_frame(B_p_feet: jnp.ndarray, quat: jnp.ndarray) -> jnp.ndarray:
    """Base-frame foot positions into the yaw-aligned base frame (the heightmap's frame).

    ``Y_p = Rz(yaw)^T R(quat) B_p``: roll and pitch are removed, the heading is kept, the origin
    stays at the base.

    Args:
      B_p_feet: ``(..., 4, 3)`` m, foot positions in the base frame (``kinematics.foot_positions``).
      quat: ``(..., 4)`` base orientation ``(w, x, y, z)``, base to world; batch axes broadcast with
        ``B_p_feet``'s.

    Returns:
      ``(..., 4, 3)`` m, ``Y_p_feet``: the same points in the yaw frame (z up, relative to the
      base). A base pitched exactly +-90 deg has an undefined heading; ``frames.yaw_of`` then
      returns 0 and the result is still finite.

    Raises:
      ValueError: a wrong shape, or batch axes that do not broadcast.
    """
    fn = "feet_in_yaw_frame"
    feet = _validate.trailing(fn, "B_p_feet", B_p_feet, (4, 3))
    quat = _validate.trailing(fn, "quat", quat, (4,))
    _validate.broadcast_batch(fn, B_p_feet=(feet, 2), quat=(quat, 1))
    return frames.base_to_yaw(quat[..., None, :], feet)


def foot_map_from_joints(
    q: jnp.ndarray,
    quat: jnp.ndarray,
    grid_xy: Grid,
    geometry: kinematics.LegGeometry = kinematics.A1_GEOMETRY,
    *,
    weight: float = PAPER_FOOTMAP.weight,
    sigma: float = PAPER_FOOTMAP.sigma,
) -> jnp.ndarray:
    """Joint angles and base orientation to the foot position map (what the env calls each step).

    Forward kinematics (``kinematics.foot_positions``) -> yaw frame (``feet_in_yaw_frame``) ->
    ``foot_position_map`` of the feet's xy. As the paper deploys it: foot positions come from the
    measured joint angles, not from the simulator's foot bodies.

    Args:
      q: ``(..., 12)`` rad, joint angles FR, FL, RR, RL x (hip abduction, thigh, calf).
      quat: ``(..., 4)`` base orientation ``(w, x, y, z)``; batch axes broadcast with ``q``'s.
      grid_xy: m, the scan grid in the yaw frame: ``(*G, H, W, 2)`` points (``scan_grid()``) or,
        faster, the ``(xs, ys)`` axes (``scan_axes()``); see ``foot_position_map``.
      geometry: the legs' dimensions (a Python constant).
      weight: the map's peak value (> 0).
      sigma: m, the Gaussian's standard deviation (> 0).

    Returns:
      ``(..., H, W, 4)`` the foot position map, values in ``[0, weight]``. A base whose x axis is
      vertical has heading 0 (``frames.yaw_of``): the map and its gradients stay finite there.
      NaN joint angles or quaternion give NaN.

    Raises:
      ValueError: a wrong shape (naming the argument) or non-broadcasting batch axes.
    """
    fn = "foot_map_from_joints"
    q = _validate.trailing(fn, "q", q, (12,))
    quat = _validate.trailing(fn, "quat", quat, (4,))
    _validate.broadcast_batch(fn, q=(q, 1), quat=(quat, 1))
    B_p_feet = kinematics.foot_positions(q, geometry)
    Y_p_feet = feet_in_yaw_frame(B_p_feet, quat)
    return foot_position_map(Y_p_feet[..., :2], grid_xy, weight=weight, sigma=sigma)
