"""The heightmap's scan grid and the foot position map embedded in it.

The heightmap and the foot position map live in the yaw-aligned base frame ``Y`` (see
``jaxloco.frames``): origin at the base, x forward, y to the left, z up.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxloco import _validate

__all__ = ["scan_grid"]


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
      ValueError: a non-positive argument, or a length that is not a multiple of ``spacing``.
    """
    for name, v in (("length_x", length_x), ("length_y", length_y), ("spacing", spacing)):
        _validate.positive("scan_grid", name, v)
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
